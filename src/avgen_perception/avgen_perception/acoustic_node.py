"""acoustic_node: binaural audio + odometry in, the acoustic intensity map out.

  ros2 run avgen_perception acoustic_node --ros-args \\
      --params-file $(ros2 pkg prefix --share avgen_bringup)/config/acoustic_node.yaml

Subscribes /avgen/audio (avgen_msgs/BinauralAudio), /odom, /avgen/episode. Publishes
/avgen/acoustic_map (avgen_msgs/AcousticGrid, reliable + transient local; NaN = never visited)
stamped like the audio it includes. The intensity is avgen_sim.features.intensity, the same
function training uses. Audio with the wrong channel count, sample rate or length is dropped
with a rate-limited warning; a step received again (same stamp) is not averaged in twice
(sync.MapFeed). Parameters: ``acoustic.*`` (AcousticMapConfig), ``sample_rate``,
``sync.*``, ``frame_id``.
"""

from __future__ import annotations

import sys

from avgen_msgs.msg import AcousticGrid, BinauralAudio
from avgen_perception.acoustic_map import AcousticMap, AcousticMapConfig
from avgen_perception.map_node import MapFeedNode
from avgen_perception.sync import MapFeed
from avgen_ros import convert, qos
from avgen_ros.lifecycle import descriptor
from avgen_ros.node import run
from avgen_ros.params import declare_config, declare_frame_and_sync, read_config, read_frame_and_sync


class AcousticNode(MapFeedNode):
    def __init__(self, **kwargs) -> None:
        super().__init__("acoustic_node", **kwargs)
        declare_config(self, AcousticMapConfig, "acoustic", read=False)
        self.declare_parameter(
            "sample_rate", 16000, descriptor("Hz the audio must have; audio at another rate is dropped")
        )
        declare_frame_and_sync(self)

    def configure(self) -> None:
        self.config = read_config(self, AcousticMapConfig, "acoustic")
        self.sample_rate = int(self.get_parameter("sample_rate").value)
        if self.sample_rate < 1:
            raise ValueError(f"sample_rate must be positive, got {self.sample_rate}")
        self.frame_id, tolerance, max_jump = read_frame_and_sync(self)
        self.map = AcousticMap(self.config)
        self.feed = MapFeed(self.map, self.publish, tolerance=tolerance, max_jump=max_jump)
        self.pub = self.publisher(AcousticGrid, "/avgen/acoustic_map", qos.MAP)

    def activate(self) -> None:
        self.subscribe_feed(BinauralAudio, "/avgen/audio", self.on_audio)

    def cleanup(self) -> None:
        self.map = self.feed = None

    def on_audio(self, msg: BinauralAudio) -> None:
        try:
            audio = convert.msg_to_audio(msg, self.sample_rate)
        except ValueError as exc:
            self.warn(f"audio dropped: {exc}")
            return
        self.feed.observation(convert.seconds(msg.header.stamp), audio)

    def publish(self, t: float) -> None:
        self.pub.publish(
            convert.acoustic_to_msg(
                self.map.values, self.config.resolution, self.map.origin, convert.stamp(t), self.frame_id
            )
        )


def main(argv: list[str] | None = None) -> int:
    return run(AcousticNode, argv, __doc__)


if __name__ == "__main__":
    sys.exit(main())
