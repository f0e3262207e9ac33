"""occupancy_node: depth + odometry in, an occupancy grid of the odom frame out.

  ros2 run avgen_perception occupancy_node --ros-args \\
      --params-file $(ros2 pkg prefix --share avgen_bringup)/config/occupancy_node.yaml

Subscribes /camera/depth/image_raw (sensor_msgs/Image, 32FC1 metres or 16UC1 mm, REP-118),
/odom (nav_msgs/Odometry), /avgen/episode (a new episode starts a new map). Publishes
/avgen/occupancy (nav_msgs/OccupancyGrid, reliable + transient local; 0..100 occupied
probability in percent, -1 unknown, as Nav2's costmaps) stamped like the depth image it
includes. Depth of the wrong size or encoding is dropped with a rate-limited warning; NaN / Inf
pixels are ignored (REP-118); an odometry jump starts a new map; a step received again (same
stamp) is not integrated twice, the map of that stamp is published again (sync.MapFeed).

A lifecycle node: ``configure`` reads the parameters (``--help`` lists them: ``map.*``
OccupancyConfig, ``camera.*`` DepthCamera, ``sync.*``, ``frame_id``) and builds an empty map;
``activate`` subscribes.
"""

from __future__ import annotations

import sys

from nav_msgs.msg import OccupancyGrid
from sensor_msgs.msg import Image

from avgen_perception.map_node import MapFeedNode
from avgen_perception.occupancy import OccupancyConfig, OccupancyMap
from avgen_perception.sync import MapFeed
from avgen_ros import convert, qos
from avgen_ros.node import run
from avgen_ros.params import declare_config, declare_frame_and_sync, read_config, read_frame_and_sync
from avgen_sim import kernels
from avgen_sim.depth import DepthCamera


class OccupancyNode(MapFeedNode):
    def __init__(self, **kwargs) -> None:
        super().__init__("occupancy_node", **kwargs)
        declare_config(self, OccupancyConfig, "map", read=False)
        declare_config(self, DepthCamera, "camera", read=False)
        declare_frame_and_sync(self)

    def configure(self) -> None:
        self.map_config = read_config(self, OccupancyConfig, "map")
        self.camera = read_config(self, DepthCamera, "camera")
        self.frame_id, tolerance, max_jump = read_frame_and_sync(self)
        self.map = OccupancyMap(self.map_config, self.camera)
        kernels.warm_up()  # compiled (or loaded from the cache) now, not in the first callback
        convert.warm_up_cdr()
        self.feed = MapFeed(self.map, self.publish, tolerance=tolerance, max_jump=max_jump)
        self.pub = self.publisher(OccupancyGrid, "/avgen/occupancy", qos.MAP)

    def activate(self) -> None:
        self.subscribe_feed(Image, "/camera/depth/image_raw", self.on_depth)

    def cleanup(self) -> None:
        self.map = self.feed = None

    def on_depth(self, msg: Image) -> None:
        try:
            depth = convert.msg_to_depth(msg, (self.camera.height, self.camera.width))
        except ValueError as exc:
            self.warn(f"depth image dropped: {exc}")
            return
        self.feed.observation(convert.seconds(msg.header.stamp), depth)

    def publish(self, t: float) -> None:
        self.pub.publish(  # serialised bytes: the same message, built 7x faster than by rclpy
            convert.occupancy_to_cdr(
                self.map.to_grid_values(), self.map.resolution, self.map.origin, convert.stamp(t), self.frame_id
            )
        )


def main(argv: list[str] | None = None) -> int:
    return run(OccupancyNode, argv, __doc__)


if __name__ == "__main__":
    sys.exit(main())
