"""Compile (or load from the disk cache) every compiled kernel of the workspace; JSON out.

  ros2 run avgen_bringup kernels

The first process on a machine that uses a kernel compiles it (Numba, cached on disk beside the
sources); ``make setup`` runs this once so that no node, training or test pays for it later. Prints
the kernels' mode (``AVGEN_KERNELS``), the seconds each module took and the total.
"""

from __future__ import annotations

import argparse
import importlib
import json
import time

from avgen_sim import kernels, machine
from avgen_sim.cli import tool

# Every module that registers kernels with avgen_sim.kernels, across the packages.
MODULES = (
    "avgen_sim.geometry",
    "avgen_sim.depth",
    "avgen_sim.hrtf",
    "avgen_sim.sounds",
    "avgen_sim.acoustics",
    "avgen_perception.occupancy",
    "avgen_planner.planner",
)


@tool
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="ros2 run avgen_bringup kernels", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.parse_args(argv)
    t0 = time.perf_counter()
    for name in MODULES:
        importlib.import_module(name)
    imported = time.perf_counter() - t0
    t1 = time.perf_counter()
    modules = kernels.warm_up()
    out = {
        "kernels": kernels.mode(),
        "import_s": round(imported, 2),
        "modules_s": modules,
        "total_s": round(time.perf_counter() - t1, 2),
        "cpu": machine.cpu_model(),
    }
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
