"""Write (or check) the fixed benchmark files: scene manifest and episode splits.

The files are deterministic functions of the code: `--check` regenerates them in memory and
fails if the committed ones differ (a changed scene generator must bump the benchmark version).
"""

from __future__ import annotations

import argparse
import json
import sys

from avgen_sim.cli import tool
from avgen_sim.episodes import benchmark_dir, benchmark_report, build_benchmark, manifest, save_episodes
from avgen_sim.world import SceneLibrary


@tool
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="ros2 run avgen_sim make_benchmark",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--check", action="store_true", help="verify the committed files instead of writing them")
    p.add_argument("--report", action="store_true", help="print the benchmark statistics as JSON")
    args = p.parse_args(argv)
    library = SceneLibrary()
    out_dir = benchmark_dir()
    splits = build_benchmark(library)
    man = manifest(library)
    if args.check:
        current = json.loads((out_dir / "manifest.json").read_text())
        bad = [] if current == man else ["manifest.json"]
        for split, eps in splits.items():
            doc = json.loads((out_dir / f"{split}.json").read_text())
            if doc["episodes"] != [e.to_dict() for e in eps]:
                bad.append(f"{split}.json")
        if bad:
            print(f"make_benchmark: out of date: {', '.join(bad)} (run make_benchmark)", file=sys.stderr)
            return 1
        print(f"benchmark {man['version']}: up to date")
    else:
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "manifest.json").write_text(json.dumps(man, indent=1) + "\n")
        for split, eps in splits.items():
            save_episodes(
                out_dir / f"{split}.json",
                split,
                eps,
                {"scenes": man["episode_splits"][split]["scenes"], "sounds": man["episode_splits"][split]["sounds"]},
            )
        print(f"wrote {out_dir}")
    if args.report:
        print(json.dumps(benchmark_report(library, splits), indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
