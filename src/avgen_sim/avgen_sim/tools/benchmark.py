"""Measure the simulator on this machine and print the figures as JSON.

- ``scene_build_ms``: generate a home, build its navigation graph and all-pairs geodesics.
- ``depth_ms``: one 128 x 128 depth render at a random continuous pose (median, no cache).
- ``steps_per_second``: batched low-level steps with a depth observation every step, after the
  depth cache has warmed up (random agents, ``--envs`` at once).
- ``steps_per_second_uncached``: the same with every depth image rendered (cache of one image).
- ``brir_ms_median``: one cold binaural RIR at a grid pose (every node and heading of test
  episodes; the per-source path field, computed once per episode, is ``source_field_ms``, and
  the grid graph it searches, built once per scene, ``grid_graph_ms``).
- ``heard_chain_*_ms``: the same poses' chain to the acoustic map's value (every low-level step
  of a waypoint agent), median per stage: ``brir``, ``folded_spectrum`` (the BRIR folded onto one
  second and its FFT), ``render`` (spectral product and inverse FFT: the steady-state audio),
  ``intensity``. The two FFTs are a floor no kernel removes.
- ``audio_steps_per_second``: full low-level steps with depth + audio + spectrogram + intensity,
  warm cache (the same episodes and actions replayed); ``audio_steps_per_second_cold`` the
  first pass, where every new pose renders its BRIR, audio and features.

Every figure is measured on the compiled kernels and then on the NumPy reference path in the same
run (:mod:`avgen_sim.kernels`): ``reference`` holds the reference figures and ``speedup`` the
ratios (times: reference / compiled; rates: compiled / reference). ``--kernels compiled`` or
``reference`` measures one path only. Runs pinned to one CPU core unless ``--all-cores``.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from avgen_sim import kernels, machine, sounds
from avgen_sim.acoustics import BRIRModel
from avgen_sim.audio import AudioRenderer
from avgen_sim.cli import pin_to_one_core, tool
from avgen_sim.env import BatchedNavEnv, EnvConfig
from avgen_sim.episodes import EpisodeSampler, load_split, resolve, scene_ids
from avgen_sim.features import intensity
from avgen_sim.homes import generate_home
from avgen_sim.navgraph import NavGraph
from avgen_sim.world import SceneLibrary


def bench_scene_build(n: int = 10) -> float:
    times = []
    for seed in range(1000, 1000 + n):
        t = time.perf_counter()
        g = NavGraph(generate_home(seed))
        g.distances_from(0)
        times.append(time.perf_counter() - t)
    return float(np.median(times) * 1e3)


def bench_depth(library: SceneLibrary, n: int = 300) -> float:
    rng = np.random.default_rng(0)
    times = []
    ids = scene_ids("test")
    for i in range(n):
        entry = library.get(ids[i % len(ids)])
        node = int(rng.integers(entry.graph.num_nodes))
        x, y = entry.graph.positions[node] + rng.uniform(-0.2, 0.2, 2)
        t = time.perf_counter()
        entry.depth.render(float(x), float(y), float(rng.uniform(-np.pi, np.pi)))
        times.append(time.perf_counter() - t)
    return float(np.median(times) * 1e3)


def bench_steps(library: SceneLibrary, envs: int, steps: int, cache: int, warmup: int) -> tuple[float, dict]:
    sampler = EpisodeSampler(library, scene_ids("train")[:10], sounds.split_ids("train"), seed=0)
    env = BatchedNavEnv(library, sampler, envs, EnvConfig(observations=("depth", "pose"), depth_cache_size=cache))
    env.reset()
    rng = np.random.default_rng(1)
    actions = rng.choice(4, size=(warmup + steps, envs), p=[0.02, 0.58, 0.2, 0.2])
    for a in actions[:warmup]:
        env.step(a)
    t = time.perf_counter()
    for a in actions[warmup:]:
        env.step(a)
    dt = time.perf_counter() - t
    return envs * steps / dt, env.depth_cache_stats


def bench_brir(library: SceneLibrary, episodes: int) -> tuple[float, float, float, dict]:
    """Median cold BRIR, per-source field and per-scene grid graph; then, through a fresh
    :class:`AudioRenderer` (cold again), the chain from a pose to the acoustic map's value (every
    low-level step of a waypoint agent), one renderer call per stage: the BRIR, its folded
    spectrum (fold + FFT), the steady render (spectral product + inverse FFT), the intensity;
    median ms per stage."""
    times, fields, graphs = [], [], []
    chain: dict[str, list[float]] = {"brir": [], "folded_spectrum": [], "render": [], "intensity": []}
    for ep in load_split("test_unheard")[:: max(1, 1000 // episodes)][:episodes]:
        res = resolve(ep, library)
        g = res.entry.graph
        model = BRIRModel(res.entry.scene)
        source = g.positions[res.goal_node]
        t = time.perf_counter()
        model.acoustics.grid_graph()  # once per scene, shared by all its sources
        graphs.append(time.perf_counter() - t)
        t = time.perf_counter()
        model.acoustics.source_field(source)
        fields.append(time.perf_counter() - t)
        for n in range(g.num_nodes):
            for h in range(4):
                t = time.perf_counter()
                model.brir(source, g.positions[n], h * np.pi / 2)
                times.append(time.perf_counter() - t)
        renderer = AudioRenderer(brir_cache=4 * g.num_nodes, audio_cache=4 * g.num_nodes)
        renderer.begin_episode(0, res)
        goal = np.asarray(ep.goal, dtype=np.float64)  # the renderer's source: the cache keys match
        renderer.model(res.entry).acoustics.source_field(goal)  # per episode, not per pose
        for n in range(g.num_nodes):
            for h in range(4):
                xy, yaw = g.positions[n], h * np.pi / 2
                t0 = time.perf_counter()
                renderer.brir(res.entry, goal, xy, yaw)
                t1 = time.perf_counter()
                renderer.folded(res.entry, goal, xy, yaw)  # the BRIR from the renderer's cache
                t2 = time.perf_counter()
                heard = renderer.heard(0, xy, yaw, 0)  # the folded spectrum from its cache
                t3 = time.perf_counter()
                intensity(heard)
                t4 = time.perf_counter()
                for stage, dt in zip(chain, (t1 - t0, t2 - t1, t3 - t2, t4 - t3), strict=True):
                    chain[stage].append(dt)
    medians = {k: round(float(np.median(v) * 1e3), 3) for k, v in chain.items()}
    return float(np.median(times) * 1e3), float(np.median(fields) * 1e3), float(np.median(graphs) * 1e3), medians


def bench_audio_steps(library: SceneLibrary, envs: int, steps: int) -> tuple[float, float]:
    sampler = EpisodeSampler(library, scene_ids("train")[:10], sounds.split_ids("train"), seed=3)
    episodes = [sampler.sample() for _ in range(envs)]
    audio = AudioRenderer()
    actions = np.random.default_rng(2).choice(4, size=(steps, envs), p=[0.0, 0.6, 0.2, 0.2])
    rates = []
    for _ in range(2):  # cold pass, then the same episodes and actions again: warm
        env = BatchedNavEnv(
            library,
            episodes,
            envs,
            EnvConfig(observations=("depth", "pose", "audio", "spectrogram", "intensity")),
            audio=audio,
            autoreset=False,
        )
        env.reset(episodes)
        t = time.perf_counter()
        for a in actions:
            env.step(a)
        rates.append(envs * steps / (time.perf_counter() - t))
    return rates[1], rates[0]


@tool
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="ros2 run avgen_sim benchmark", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--envs", type=int, default=32, help="environments stepped together (default 32)")
    p.add_argument("--steps", type=int, default=300, help="timed batched steps (default 300)")
    p.add_argument("--all-cores", action="store_true", help="do not pin to one CPU core")
    p.add_argument("--quick", action="store_true", help="fewer repetitions (for tests)")
    kernels.add_argument(p, "measure")
    args = p.parse_args(argv)
    cpu = None if args.all_cores else pin_to_one_core()
    result: dict = {"machine": machine.describe(), "pinned_cpu": cpu, "envs": args.envs}
    modes = ["compiled", "reference"] if args.kernels == "both" else [args.kernels]
    figures = []
    for mode in modes:
        kernels.select(mode)
        t0 = time.perf_counter()
        kernels.warm_up()
        compile_s = time.perf_counter() - t0
        figures.append(_figures(SceneLibrary(), args))  # a fresh library: no cache carried over
        if mode == "compiled":
            figures[-1]["kernel_warm_up_s"] = round(compile_s, 2)
    kernels.select(None)
    result["kernels"] = modes[0]
    result.update(figures[0])
    if len(figures) == 2:
        result["reference"] = ref = figures[1]
        rates = {k for k in ref if "per_second" in k}
        result["speedup"] = {
            k: round(figures[0][k] / ref[k] if k in rates else ref[k] / figures[0][k], 2)
            for k in ref
            if isinstance(ref[k], float) and figures[0][k] > 0
        }
    print(json.dumps(result, indent=1))
    return 0


def _figures(library: SceneLibrary, args: argparse.Namespace) -> dict:
    steps = 30 if args.quick else args.steps
    result: dict = {"scene_build_ms": round(bench_scene_build(3 if args.quick else 10), 2)}
    result["depth_ms"] = round(bench_depth(library, 30 if args.quick else 300), 3)
    sps, stats = bench_steps(library, args.envs, steps, 4096, warmup=50 if args.quick else 400)
    result["steps_per_second"] = round(sps, 1)
    result["depth_cache"] = stats
    sps_cold, _ = bench_steps(library, args.envs, max(5, steps // 10), 1, warmup=2)
    result["steps_per_second_uncached"] = round(sps_cold, 1)
    brir_ms, field_ms, graph_ms, chain = bench_brir(library, 2 if args.quick else 8)
    result["brir_ms_median"] = round(brir_ms, 3)
    result["source_field_ms"] = round(field_ms, 2)
    result["grid_graph_ms"] = round(graph_ms, 2)
    for stage, ms in chain.items():  # one cold pose's acoustic-map value, stage by stage
        result[f"heard_chain_{stage}_ms"] = ms
    warm, cold = bench_audio_steps(library, args.envs, 20 if args.quick else 150)
    result["audio_steps_per_second"] = round(warm, 1)
    result["audio_steps_per_second_cold"] = round(cold, 1)
    return result


if __name__ == "__main__":
    raise SystemExit(main())
