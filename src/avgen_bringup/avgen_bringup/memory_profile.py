"""Peak and growth of memory per node over a run of the node graph (or of any command).

  ros2 run avgen_bringup memory_profile --json mem.json -- \\
      ros2 run avgen_bringup stack --episodes 40 --split test_unheard --checkpoint av_wan --no-pictures

Runs the command after ``--``, samples VmRSS and VmHWM of every process under it every
``--interval`` s (/proc), by node (a restarted node keeps its label; ``ros2 run``'s waiting
wrappers are counted apart), and counts low-level steps from the command's episode lines
(``... actions N ...``, as ``stack`` and ``benchmark`` print them). Prints a table and JSON:
per node the peak RSS, the RSS at ``--after`` steps and at the end, and the least-squares slope
in MB per 1,000 steps past ``--after`` (flat memory: a slope near 0). Without episode lines (a
training run) the peaks alone are reported. Linux only.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from avgen_bringup.memory import ACTIONS, Series, sample, summarise, table
from avgen_sim.cli import tool
from avgen_sim.errors import AvgenError


@tool
def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if "--" not in argv:
        raise AvgenError("give the command to profile after --, e.g. -- ros2 run avgen_bringup stack --episodes 40")
    cut = argv.index("--")
    p = argparse.ArgumentParser(
        prog="ros2 run avgen_bringup memory_profile",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--interval", type=float, default=1.0, help="seconds between samples (default 1)")
    p.add_argument("--after", type=int, default=1000, help="steps of warm-up before the slope (default 1000)")
    p.add_argument("--json", help="also write the summary (and every sample) to this file")
    args = p.parse_args(argv[:cut])
    command = argv[cut + 1 :]
    if not command:
        raise AvgenError("no command after --")
    if not Path("/proc/self/status").exists():
        raise AvgenError("memory_profile reads /proc: Linux only")
    steps = [0]

    child = subprocess.Popen(command, stdout=subprocess.PIPE, text=True, bufsize=1, start_new_session=True)

    def follow() -> None:
        """Pass the command's output through, counting the steps of its episode lines."""
        assert child.stdout is not None
        for line in child.stdout:
            sys.stdout.write(line)
            sys.stdout.flush()
            m = ACTIONS.search(line)
            if m:
                steps[0] += int(m.group(1))

    reader = threading.Thread(target=follow, daemon=True)
    reader.start()
    series: dict[str, Series] = {}
    start = time.monotonic()
    try:
        while child.poll() is None:
            sample(child.pid, round(time.monotonic() - start, 2), steps[0], series)
            time.sleep(args.interval)
    except KeyboardInterrupt:
        os.killpg(child.pid, signal.SIGINT)
        child.wait()
    reader.join(timeout=5)
    if not series:
        raise AvgenError("the command ended before a sample was taken")
    summary = summarise(series, steps[0], args.after)
    summary["command"] = command
    summary["exit_status"] = child.returncode
    summary["wall_s"] = round(time.monotonic() - start, 1)
    print(table(summary))
    print(json.dumps(summary, indent=1))
    if args.json:
        samples = {n: {"t": s.t, "steps": s.steps, "rss_mb": [round(r, 1) for r in s.rss]} for n, s in series.items()}
        Path(args.json).write_text(json.dumps({**summary, "samples": samples}, indent=1))
    return 0 if child.returncode == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
