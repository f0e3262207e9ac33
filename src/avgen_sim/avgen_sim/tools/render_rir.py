"""Render the binaural room impulse response of a source heard at a listener pose (2-channel WAV).

Example:
  ros2 run avgen_sim render_rir --scene home-v1-00003 --source 2 3 --listener 7 5 --heading 90 \\
      --out rir.wav --json
Coordinates are metres in the scene (map) frame; heading is the listener's yaw in degrees,
counter-clockwise from +x (REP-103). The WAV holds float32 samples: left, right.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from avgen_sim.acoustics import AcousticConfig, BRIRModel
from avgen_sim.cli import tool
from avgen_sim.errors import SceneError
from avgen_sim.sounds import write_wav
from avgen_sim.world import SceneLibrary


def add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scene", required=True, help="home-v1-<seed>, a map_server .yaml, or a scene .json")
    p.add_argument("--source", nargs=2, type=float, required=True, metavar=("X", "Y"), help="source position [m]")
    p.add_argument("--listener", nargs=2, type=float, required=True, metavar=("X", "Y"), help="listener position [m]")
    p.add_argument("--heading", type=float, default=0.0, help="listener yaw [deg], CCW from +x (default 0)")
    p.add_argument("--rate", type=int, default=16000, choices=(16000, 44100), help="sample rate (default 16000)")
    p.add_argument("--sofa", help="measured HRTF (SOFA, SimpleFreeFieldHRIR) instead of the spherical head")
    p.add_argument("--out", required=True, help="output WAV file")


def model_from(args: argparse.Namespace) -> BRIRModel:
    entry = SceneLibrary().get(args.scene)
    return BRIRModel(entry.scene, AcousticConfig(sample_rate=args.rate, sofa_path=args.sofa))


def schroeder_t20(h: np.ndarray, fs: int) -> float | None:
    energy = (np.asarray(h, dtype=np.float64) ** 2).sum(axis=0)
    decay = np.cumsum(energy[::-1])[::-1]
    db = 10 * np.log10(decay / decay[0] + 1e-30)
    i5, i25 = int(np.argmax(db <= -5)), int(np.argmax(db <= -25))
    if i25 <= i5 + 2:
        return None
    t = np.arange(len(db)) / fs
    slope = np.polyfit(t[i5:i25], db[i5:i25], 1)[0]
    return float(-60.0 / slope) if slope < 0 else None


@tool
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="ros2 run avgen_sim render_rir", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    add_common(p)
    p.add_argument("--json", action="store_true", help="print arrival time, level and RT60 as JSON")
    args = p.parse_args(argv)
    model = model_from(args)
    brir = model.brir(args.source, args.listener, np.deg2rad(args.heading))
    write_wav(args.out, brir.data, brir.sample_rate)
    if args.json:
        arr = brir.arrivals
        energy = float((brir.data.astype(np.float64) ** 2).sum())
        if energy <= 0:
            raise SceneError("silent RIR")
        print(
            json.dumps(
                {
                    "out": args.out,
                    "sample_rate": brir.sample_rate,
                    "samples": int(brir.data.shape[1]),
                    "arrival_time_s": round(float(arr.times.min()), 6),
                    "level_db": round(10 * np.log10(energy), 2),
                    "rt60_eyring_s": round(brir.rt60, 3),
                    "rt60_t20_s": None
                    if (t20 := schroeder_t20(brir.data, brir.sample_rate)) is None
                    else round(t20, 3),
                    "line_of_sight": arr.line_of_sight,
                    "path_length_m": round(arr.path_length, 3),
                    "room": arr.enclosure.key,
                    "arrivals": len(arr.times),
                },
                indent=1,
            )
        )
    else:
        print(args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
