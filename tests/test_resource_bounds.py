"""Bounds that long runs rely on (docs/resources.md): every process-lifetime cache and history
stays within its entry bound under a stream of new keys, without DDS."""

from __future__ import annotations

import os

import numpy as np
import pytest

from avgen_bringup.memory import Series, sample, slope_per_1000, summarise, table
from avgen_bringup.navigation import MAX_REQUEST_IDS, EpisodeTracker
from avgen_perception.sync import DecisionSync, PoseBuffer
from avgen_sim.audio import AudioRenderer
from avgen_sim.env import BatchedNavEnv, EnvConfig, _DepthCache
from avgen_sim.episodes import load_split
from avgen_sim.simloop import SimConfig
from avgen_sim.world import SceneLibrary


def test_episode_tracker_stays_bounded_under_a_flood_of_request_ids():
    t = EpisodeTracker("e")
    for rid in range(20 * MAX_REQUEST_IDS):
        t.waypoint(rid, 1.0, 2.0)
    assert len(t._requests) == MAX_REQUEST_IDS
    assert t.progress.decisions == 20 * MAX_REQUEST_IDS  # each new id is one decision
    for rid in range(20 * MAX_REQUEST_IDS - 10, 20 * MAX_REQUEST_IDS):
        t.waypoint(rid, 1.0, 2.0)  # retries of recent requests count once
    assert t.progress.decisions == 20 * MAX_REQUEST_IDS


def test_pose_buffer_and_decision_sync_stay_bounded_when_stamps_crowd_their_window():
    buf = PoseBuffer(max_poses=64)
    for k in range(5000):
        buf.push(k * 1e-3, np.array([0.0, 0.0, 0.0]))  # 1 kHz: 5 s of history would be 5,000
    assert len(buf.stamps) == len(buf.poses) == 64
    sync = DecisionSync(waypoints=True)
    rng = np.random.default_rng(0)
    stamps = rng.uniform(0.0, 4.0, size=2000)
    for t in stamps:  # distinct stamps all within keep_s, out of order
        sync.add("audio", float(t), b"x")
        sync.request(int(t * 1e6), float(t), None)
    assert all(len(s) <= DecisionSync.MAX_STAMPS for s in sync.streams.values())
    assert max(sync.streams["audio"]) == float(stamps.max())  # the oldest stamps are the ones forgotten


def test_audio_and_depth_caches_never_exceed_their_entries_under_new_poses():
    library = SceneLibrary()
    ep = load_split("test_unheard")[0]
    audio = AudioRenderer(brir_cache=6, audio_cache=4)
    env = BatchedNavEnv(
        library, [ep], 1, EnvConfig(observations=("pose",), depth_cache_size=8), audio=audio, autoreset=False
    )
    env.reset_env(0, ep)
    positions = library.get(ep.scene_id).graph.positions
    for i in range(0, min(len(positions), 40), 2):
        for yaw in (0.0, np.pi / 2):
            audio.heard_intensity(0, positions[i], yaw, 0)
            audio.render_features(np.array([0]), [None], positions[i : i + 1], np.array([yaw]), np.array([0]))
        assert len(audio._brirs) <= 6 and len(audio._audio) <= 4
        assert len(audio._intensities) <= 16 * 4 and len(audio._features) <= 4 * 4
    assert len(audio._brirs) == 6 and len(audio._models) == 1
    cache = _DepthCache(8, (4, 4))
    cache.grow(1000)
    for key in range(0, 1000, 7):
        cache.lookup(np.array([key]), lambda k: np.full((4, 4), k, dtype=np.float32))
    assert cache.images.shape[0] == 8 and int((cache.slot_of >= 0).sum()) == 8


def test_sim_config_bounds_its_caches():
    with pytest.raises(ValueError, match="brir_cache"):
        SimConfig(brir_cache=0)
    assert SimConfig().brir_cache * 256 / 1024 <= 128  # MB, as docs/resources.md states


def test_memory_summary_is_flat_for_bounded_series_and_sees_a_leak():
    flat, leak = Series(), Series()
    for k in range(10):
        flat.add(k, 1000 * k, 100.0 + (k % 2) * 0.5, 101.0, [1])
        leak.add(k, 1000 * k, 100.0 + 3.0 * k, 100.0 + 3.0 * k, [2])
    assert abs(slope_per_1000(flat.steps, flat.rss)) < 0.2
    assert slope_per_1000(leak.steps, leak.rss) == pytest.approx(3.0)
    summary = summarise({"sim_node": flat, "policy_node": leak}, 9000)
    assert summary["nodes"]["sim_node"]["peak_rss_mb"] == 101.0
    assert summary["nodes"]["policy_node"]["rss_at_1000_steps_mb"] == 103.0
    assert "| sim_node | 101.0 |" in table(summary)


@pytest.mark.skipif(not os.path.exists("/proc/self/status"), reason="reads /proc (Linux)")
def test_memory_sample_reads_this_process():
    series: dict[str, Series] = {}
    sample(os.getpid(), 0.0, 0, series)
    assert series["main"].rss[0] > 1.0 and series["main"].pids == [os.getpid()]
