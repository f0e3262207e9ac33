"""List the sound bank (id, family, split), or write it as WAV files to listen to.

ros2 run avgen_sim sounds                 table of the 102 sounds
ros2 run avgen_sim sounds --export DIR    DIR/<split>/<id>.wav
ros2 run avgen_sim sounds --folder DIR    check a folder of your own recordings
"""

from __future__ import annotations

import argparse
from pathlib import Path

from avgen_sim.cli import tool
from avgen_sim.sounds import FAMILIES, catalogue, load_sound_folder, synthesise, write_wav


@tool
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="ros2 run avgen_sim sounds", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--export", metavar="DIR", help="write every sound as DIR/<split>/<id>.wav")
    p.add_argument("--folder", metavar="DIR", help="load a folder of recordings and list what is usable")
    p.add_argument("--rate", type=int, default=16000, help="sample rate (default 16000)")
    args = p.parse_args(argv)
    if args.folder:
        clips = load_sound_folder(args.folder, args.rate)
        for sid, clip in sorted(clips.items()):
            print(f"{sid}\t{len(clip) / args.rate:.2f} s")
        return 0
    for spec in catalogue():
        if args.export:
            out = Path(args.export) / spec.split / f"{spec.sound_id}.wav"
            out.parent.mkdir(parents=True, exist_ok=True)
            write_wav(out, synthesise(spec.sound_id, args.rate), args.rate)
        print(f"{spec.sound_id}\t{spec.family}\t{spec.split}\t{FAMILIES[spec.family][2]}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
