"""Show all of the parameters of a node in a YAML file format"""

from __future__ import annotations

import argparse
import os
import sys
from typing import Any

import yaml

from avgen_ros2cli.api.options import add_node_arguments, add_node_name_arguments, lookup_timeout

PARAMETER_SEPARATOR = "."  # rclpy.parameter.PARAMETER_SEPARATOR_STRING


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_node_arguments(parser)
    add_node_name_arguments(parser)
    parser.add_argument(
        "--output-dir", default=".", help="DEPRECATED: The absolute path where to save the generated file"
    )
    parser.add_argument("--print", action="store_true", help="DEPRECATED: Does nothing.")


def _insert(tree: dict[str, Any], name: str, value: Any) -> None:
    """``a.b.c = v`` as nested mappings, the layout of a ``--params-file``."""
    head, sep, rest = name.partition(PARAMETER_SEPARATOR)
    if sep:
        _insert(tree.setdefault(head, {}), rest, value)
    else:
        tree[name] = value


def main(args: argparse.Namespace) -> str | None:
    from avgen_ros2cli.api.graph import CliNode
    from avgen_ros2cli.api.params import find_node, get_parameters, list_parameters, python_value

    if args.print:
        print("WARNING: '--print' is deprecated; this utility prints to stdout by default", file=sys.stderr)
    if args.output_dir != ".":
        print("WARNING: '--output-dir' is deprecated; use redirection to save to a file", file=sys.stderr)
        if not os.path.isdir(args.output_dir):
            return f"'{args.output_dir}' is not a valid directory."
    with CliNode(args) as cli:
        node = find_node(cli, args.node_name, args.include_hidden_nodes, lookup_timeout(args))
        names = sorted(list_parameters(cli, node.full_name))
        values = get_parameters(cli, node.full_name, names) if names else []
    params: dict[str, Any] = {}
    for name, value in zip(names, values, strict=False):
        _insert(params, name, python_value(value))
    text = yaml.dump({node.full_name: {"ros__parameters": params}}, default_flow_style=False)
    if args.output_dir != ".":
        path = os.path.join(args.output_dir, node.full_name.lstrip("/").replace("/", "__") + ".yaml")
        print("Saving to: ", path)
        with open(path, "w") as handle:
            handle.write(text)
    else:
        print(text)
    return None
