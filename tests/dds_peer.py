"""A publisher or a subscriber process for the DDS exchange test (run as a script).

  python dds_peer.py pub N_AUDIO N_ACTIONS   publish seeded BinauralAudio + DiscreteAction messages
  python dds_peer.py sub N_AUDIO N_ACTIONS   receive them, print one JSON line describing them

Both wait on conditions with timeouts (discovery, delivery), never on fixed sleeps.
"""

from __future__ import annotations

import hashlib
import json
import sys
import time

import numpy as np
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy

from avgen_msgs.msg import BinauralAudio, DiscreteAction

QOS = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
TIMEOUT_S = 30.0


def audio_block(i: int) -> np.ndarray:
    return np.random.default_rng(i).standard_normal((2, 16000)).astype(np.float32)


def describe_audio(data: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(data, dtype=np.float32).tobytes()).hexdigest()


def publish(n_audio: int, n_actions: int) -> int:
    node = rclpy.create_node("dds_peer_pub")
    audio_pub = node.create_publisher(BinauralAudio, "/test/audio", QOS)
    action_pub = node.create_publisher(DiscreteAction, "/test/action", QOS)
    deadline = time.monotonic() + TIMEOUT_S
    while audio_pub.get_subscription_count() < 1 or action_pub.get_subscription_count() < 1:
        if time.monotonic() > deadline:
            print("publisher: no subscriber discovered", file=sys.stderr)
            return 2
        rclpy.spin_once(node, timeout_sec=0.05)
    for i in range(n_audio):
        msg = BinauralAudio(sample_rate=16000, channels=2, samples_per_channel=16000)
        msg.header.stamp.sec = i
        msg.header.frame_id = "base_link"
        msg.data = audio_block(i).ravel()
        audio_pub.publish(msg)
    for i in range(n_actions):
        msg = DiscreteAction(action=i % 4)
        msg.header.stamp.sec = 100 + i
        action_pub.publish(msg)
    # One budget for both: the test gives this process 60 s in all.
    deadline = time.monotonic() + TIMEOUT_S
    ok = audio_pub.wait_for_all_acked(rclpy.duration.Duration(seconds=TIMEOUT_S))
    left = max(0.0, deadline - time.monotonic())
    ok = action_pub.wait_for_all_acked(rclpy.duration.Duration(seconds=left)) and ok
    return 0 if ok else 3


def subscribe(n_audio: int, n_actions: int) -> int:
    node = rclpy.create_node("dds_peer_sub")
    audio: list[dict] = []
    actions: list[dict] = []

    def on_audio(msg: BinauralAudio) -> None:
        data = np.asarray(msg.data, dtype=np.float32).reshape(msg.channels, msg.samples_per_channel)
        audio.append(
            {
                "stamp": msg.header.stamp.sec,
                "frame": msg.header.frame_id,
                "rate": msg.sample_rate,
                "shape": list(data.shape),
                "sha256": describe_audio(data),
            }
        )

    def on_action(msg: DiscreteAction) -> None:
        actions.append({"stamp": msg.header.stamp.sec, "action": msg.action})

    node.create_subscription(BinauralAudio, "/test/audio", on_audio, QOS)
    node.create_subscription(DiscreteAction, "/test/action", on_action, QOS)
    print("READY", flush=True)
    deadline = time.monotonic() + TIMEOUT_S
    while (len(audio) < n_audio or len(actions) < n_actions) and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    # Stay until the publisher has gone: it waits for this reader's acknowledgements, and a reader
    # that left right after the last message could leave it waiting out its timeout.
    while time.monotonic() < deadline and (
        node.count_publishers("/test/audio") or node.count_publishers("/test/action")
    ):
        rclpy.spin_once(node, timeout_sec=0.05)
    print(json.dumps({"audio": audio, "actions": actions}), flush=True)
    return 0 if len(audio) == n_audio and len(actions) == n_actions else 4


def main() -> int:
    role, n_audio, n_actions = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
    rclpy.init()
    try:
        return publish(n_audio, n_actions) if role == "pub" else subscribe(n_audio, n_actions)
    finally:
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
