"""Render what a listener hears: a sound looping at a source, heard at a pose (2-channel WAV).

Example:
  ros2 run avgen_sim render_audio --scene home-v1-00003 --source 2 3 --listener 7 5 --heading 90 \\
      --sound telephone_1 --seconds 3 --out heard.wav
``--sound`` is a sound-bank id (``ros2 run avgen_sim sounds`` lists them) or an audio file.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from avgen_sim.audio import ONSET_MODES, render
from avgen_sim.cli import tool
from avgen_sim.sounds import SoundBank, read_audio, write_wav
from avgen_sim.tools.render_rir import add_common, model_from


@tool
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="ros2 run avgen_sim render_audio",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_common(p)
    p.add_argument("--sound", required=True, help="sound-bank id or WAV / FLAC / OGG file")
    p.add_argument("--seconds", type=int, default=3, help="seconds to render (one step each, default 3)")
    p.add_argument(
        "--onset-mode",
        choices=ONSET_MODES,
        default="steady",
        help="steady (default): looped source; soundspaces: each second starts silent",
    )
    args = p.parse_args(argv)
    model = model_from(args)
    clip = read_audio(args.sound, args.rate) if Path(args.sound).suffix else SoundBank(args.rate).clip(args.sound)
    rir = model.brir(args.source, args.listener, np.deg2rad(args.heading)).data
    samples = args.rate
    audio = np.concatenate([render(clip, rir, k, samples, args.onset_mode) for k in range(args.seconds)], axis=1)
    write_wav(args.out, audio, args.rate)
    print(args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
