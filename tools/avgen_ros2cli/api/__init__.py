"""Logic behind the verbs, kept apart from argument parsing (as ros2cli's ``api`` modules)."""
