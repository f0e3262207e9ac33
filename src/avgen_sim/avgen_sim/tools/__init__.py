"""Command-line tools of avgen_sim (installed under lib/avgen_sim, run with ``ros2 run``)."""
