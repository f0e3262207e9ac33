"""The workspace's ``ros2`` command for environments where ros2cli is not installable.

Mirrors ros2cli's syntax, output formats and error messages for the verbs it implements. A
command is a module (``commands/run.py``) or a package whose submodules are its verbs
(``commands/pkg/list.py``); adding a verb means adding a module, nothing else.

Each command or verb module provides:
  ``add_arguments(parser: argparse.ArgumentParser) -> None``
  ``main(args: argparse.Namespace) -> int | str | None``   (a string is an error: printed to
  stderr, exit code 1, exactly as ros2cli does)
and its docstring's first line is the help text.
"""
