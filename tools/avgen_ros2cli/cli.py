"""Top-level parser: discovers command and verb modules under ``avgen_ros2cli.commands``."""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import signal
import sys
from types import ModuleType

from avgen_ros2cli import commands


def _summary(module: ModuleType) -> str:
    return (module.__doc__ or "").strip().splitlines()[0] if module.__doc__ else ""


def _submodules(package: ModuleType) -> list[tuple[str, bool]]:
    return sorted(
        (info.name, info.ispkg) for info in pkgutil.iter_modules(package.__path__) if not info.name.startswith("_")
    )


def _load(name: str) -> ModuleType | None:
    """Import a command or verb module; one that fails to import is skipped with a warning (as
    ros2cli does with a broken entry point), so it cannot take every other command down."""
    try:
        return importlib.import_module(name)
    except Exception as exc:
        print(f"Failed to load entry point '{name.rsplit('.', 1)[-1]}': {exc}", file=sys.stderr)
        return None


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ros2",
        description="ros2 is an extensible command-line tool for ROS 2.\n"
        "(This is the AV-GeN workspace's implementation; a real ros2cli on PATH takes precedence.)",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(title="Commands", metavar="Call `ros2 <command> -h` for more detailed usage.")
    for name, is_pkg in _submodules(commands):
        module = _load(f"{commands.__name__}.{name}")
        if module is None:
            continue
        cmd_parser = sub.add_parser(name, help=_summary(module), description=_summary(module))
        if not is_pkg:
            module.add_arguments(cmd_parser)
            cmd_parser.set_defaults(_main=module.main)
            continue
        verbs = cmd_parser.add_subparsers(
            title="Commands", metavar=f"Call `ros2 {name} <command> -h` for more detailed usage."
        )
        cmd_parser.set_defaults(_main=None, _parser=cmd_parser)
        for verb, _ in _submodules(module):
            verb_module = _load(f"{module.__name__}.{verb}")
            if verb_module is None:
                continue
            verb_parser = verbs.add_parser(verb, help=_summary(verb_module), description=_summary(verb_module))
            verb_module.add_arguments(verb_parser)
            verb_parser.set_defaults(_main=verb_module.main)
    return parser


def main(argv: list[str] | None = None) -> int | str:
    parser = build_parser()
    args = parser.parse_args(argv)
    handler = getattr(args, "_main", None)
    if handler is None:
        (getattr(args, "_parser", None) or parser).print_help()
        return 0
    try:
        rc = handler(args)
    except KeyboardInterrupt:
        return int(signal.SIGINT)
    except RuntimeError as exc:  # ros2cli's convention: the message is the error
        rc = str(exc)
    except BrokenPipeError:  # `ros2 ... | head`
        sys.stderr.close()
        return 0
    return 0 if rc is None else rc
