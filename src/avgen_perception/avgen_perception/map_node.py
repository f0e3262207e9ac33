"""What occupancy_node and acoustic_node share: a lifecycle node that feeds one sensor stream and
the odometry into a :class:`~avgen_perception.sync.MapFeed`, starting a new map on each new
episode (/avgen/episode) and on an odometry jump."""

from __future__ import annotations

from nav_msgs.msg import Odometry

from avgen_msgs.msg import EpisodeStatus
from avgen_perception.sync import MapFeed
from avgen_ros import convert, qos
from avgen_ros.lifecycle import LifecycleNode


class MapFeedNode(LifecycleNode):
    """Subclasses set ``self.feed`` in ``configure`` and call :meth:`subscribe_feed` in
    ``activate`` with their sensor's type, topic and callback."""

    feed: MapFeed | None = None
    episode_id: str | None = None

    def subscribe_feed(self, msg_type, topic: str, callback) -> None:
        self.episode_id = None
        self.subscribe(msg_type, topic, callback, qos.SENSOR)
        self.subscribe(Odometry, "/odom", self.on_odom, qos.SENSOR)
        self.subscribe(EpisodeStatus, "/avgen/episode", self.on_episode, qos.COMMAND)

    def on_episode(self, msg: EpisodeStatus) -> None:
        if msg.episode_id != self.episode_id:
            self.episode_id = msg.episode_id
            start = convert.seconds(msg.header.stamp)
            rebuilt = self.feed.new_episode(start)
            what = "rebuilt from its first observations" if rebuilt else "from its first observation"
            self.get_logger().info(f"new map for episode {msg.episode_id} at t={start:.3f} ({what})")

    def on_odom(self, msg: Odometry) -> None:
        stamped = convert.stamped_pose(msg, self.warn)
        if stamped is not None and self.feed.pose(*stamped):
            self.warn("odometry jumped (new episode, relocalisation or time reset): starting a new map")
