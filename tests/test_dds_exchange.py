"""Two separate processes exchange BinauralAudio (2 x 16000) and DiscreteAction over DDS.

Runs on this test process's isolated ROS_DOMAIN_ID (see conftest.py), localhost discovery.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from dds_peer import audio_block, describe_audio

PEER = Path(__file__).with_name("dds_peer.py")

pytestmark = pytest.mark.dds


def test_audio_and_actions_cross_process_intact():
    n_audio, n_actions = 3, 8
    env = dict(os.environ)
    sub = subprocess.Popen(
        [sys.executable, str(PEER), "sub", str(n_audio), str(n_actions)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        assert sub.stdout.readline().strip() == "READY"
        pub = subprocess.run(
            [sys.executable, str(PEER), "pub", str(n_audio), str(n_actions)],
            capture_output=True,
            text=True,
            timeout=60,
            env=env,
        )
        assert pub.returncode == 0, pub.stderr
        out, err = sub.communicate(timeout=60)
    finally:
        sub.kill()
    assert sub.returncode == 0, err
    got = json.loads(out.strip().splitlines()[-1])
    assert got["audio"] == [
        {"stamp": i, "frame": "base_link", "rate": 16000, "shape": [2, 16000], "sha256": describe_audio(audio_block(i))}
        for i in range(n_audio)
    ]
    assert got["actions"] == [{"stamp": 100 + i, "action": i % 4} for i in range(n_actions)]
