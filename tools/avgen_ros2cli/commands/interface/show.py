"""Output the interface definition"""

from __future__ import annotations

import argparse
import sys

from avgen_ros2cli.api.interfaces import show


class _ReadStdinPipe(argparse.Action):
    """`-` reads the type from stdin, so `ros2 topic type /x | ros2 interface show -` works."""

    def __call__(self, parser, namespace, values, option_string=None):
        if values == "-":
            if sys.stdin.isatty():
                parser.error("expected stdin pipe")
            values = sys.stdin.readline().strip()
        if not values:
            parser.error("the passed value is empty")
        setattr(namespace, self.dest, values)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    comments = parser.add_mutually_exclusive_group()
    comments.add_argument(
        "--all-comments", action="store_true", help="Show all comments, including for nested interface definitions"
    )
    comments.add_argument("--no-comments", action="store_true", help="Show no comments or whitespace")
    parser.add_argument(
        "type",
        action=_ReadStdinPipe,
        help="Show an interface definition (e.g. 'example_interfaces/msg/String'). Passing '-' "
        "reads the argument from stdin (e.g. 'ros2 topic type /chatter | ros2 interface show -').",
    )


def main(args: argparse.Namespace) -> str | None:
    try:
        lines = list(
            show(args.type, comments=args.all_comments or not args.no_comments, nested_comments=args.all_comments)
        )
    except (ValueError, LookupError, OSError) as exc:
        return str(exc)
    for line in lines:
        print(line)
    return None
