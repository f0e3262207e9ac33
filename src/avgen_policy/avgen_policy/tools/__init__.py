"""Command-line tools of avgen_policy (``ros2 run avgen_policy <tool> --help``)."""
