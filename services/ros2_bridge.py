"""The ROS 2 bridge: FD-RIO as a ROS 2 node over Zenoh, with no ROS install.

It speaks rmw_zenoh's wire format (:mod:`fdrio.ros2.rmw_zenoh`): one node
(``/fdrio_bridge`` by default) with its liveliness tokens, publishing the
fused odometry (``nav_msgs/msg/Odometry`` on ``--odom-topic``), ``/tf``
(``odom -> base_link``) and ``/tf_static`` (``map -> odom``, ``base_link ->
radar``), all made by :class:`fdrio.ros2.view.RosView` as the MCAP log's
ROS 2 channels are; and subscribing to a ROS 2 ``sensor_msgs/msg/Imu`` topic
(``--imu-topic``, empty for none) whose samples enter FD-RIO as
``fdrio/<vehicle>/imu`` (:class:`fdrio.ros2.imu_input.ImuRelay`).

``/tf_static`` goes out when the run's initial pose arrives and again every
``--static-period`` seconds: rmw_zenoh's transient-local delivery needs a
Zenoh publication cache, so the bridge declares the topic volatile and
repeats it instead, which late-joining tf listeners pick up within a period.

Run: ``fdrio service ros2_bridge [--domain N] [--odom-topic /fdrio/odom] [--imu-topic /imu]``.
"""

from __future__ import annotations

import queue
import threading
import time

from fdrio.bus import Bus, BusSettings, ForeignPublisher, stop_on_signals
from fdrio.config import FdrioConfig
from fdrio.messages import Message, MessageError, Scan, decode_all
from fdrio.ros2.imu_input import ImuRelay
from fdrio.ros2.rmw_zenoh import Endpoint, Node
from fdrio.ros2.typesupport import IMU, ODOMETRY, TF_MESSAGE
from fdrio.ros2.view import TF_STATIC_TOPIC, TF_TOPIC, RosOutput, RosView

NODE_NAME = "fdrio_bridge"


class _RosSide:
    """The node's publishers: one Zenoh publisher and one rmw_zenoh endpoint per topic."""

    def __init__(self, bus: Bus, node: Node, odom_topic: str) -> None:
        self._bus = bus
        self._topics: dict[str, tuple[Endpoint, ForeignPublisher]] = {}
        for topic, typename, depth in ((odom_topic, ODOMETRY, 10), (TF_TOPIC, TF_MESSAGE, 100), (TF_STATIC_TOPIC, TF_MESSAGE, 1)):
            endpoint = node.publisher(topic, typename, depth=depth)
            self._topics[topic] = (endpoint, bus.foreign_publisher(endpoint.key))
            bus.declare_token(endpoint.token)

    def put(self, out: RosOutput) -> None:
        endpoint, publisher = self._topics[out.topic]
        publisher.put(out.data, endpoint.attachment(time.time_ns()))
        self._bus.stats.add(f"out:{out.topic}")


def run(
    config: FdrioConfig,
    settings: BusSettings,
    *,
    domain: int = 0,
    odom_topic: str = "/fdrio/odom",
    imu_topic: str = "/imu",
    node_name: str = NODE_NAME,
    static_period: float = 1.0,
    stop: threading.Event | None = None,
) -> int:
    """Bridge until a signal (or ``stop``)."""
    stop = stop or stop_on_signals()
    bus = Bus(settings, config.stream.vehicle, "ros2_bridge", config.stream.mode)
    try:
        node = Node(bus.session_id, node_name, domain=domain)
        bus.declare_token(node.token)
        ros = _RosSide(bus, node, odom_topic)
        view = RosView(odom_topic=odom_topic, imu_topic=None)
        # the scans only matter to the IMU input (their times order its samples)
        inbox = bus.inbox(bus.keys.init, bus.keys.state, bus.keys.pose, *([bus.keys.scan] if imu_topic else []))
        relay = ImuRelay()
        samples: queue.SimpleQueue[tuple[bytes, bytes | None]] = queue.SimpleQueue()
        imu_pub = bus.publisher(bus.keys.imu)
        if imu_topic:
            subscription = node.subscription(imu_topic, IMU)
            bus.subscribe_foreign(subscription.key, lambda key, payload, attachment: samples.put((payload, attachment)))
            bus.declare_token(subscription.token)
        bus.announce()
        bus.start_status()
        bus.stats.state = "running"
        statics: RosOutput | None = None
        next_static = 0.0
        while not stop.is_set():
            item = inbox.get(0.05)
            for message in _decode(item[1], bus) if item is not None else ():
                if isinstance(message, Scan):
                    relay.on_scan(message)
                    continue
                for out in view.feed(message):
                    ros.put(out)
                    if out.topic == TF_STATIC_TOPIC:
                        statics, next_static = out, time.monotonic() + static_period
            while not samples.empty():
                imu = relay.relay(*samples.get())
                if imu is not None:
                    imu_pub.put(imu)
            if statics is not None and time.monotonic() >= next_static:
                ros.put(statics)
                next_static = time.monotonic() + static_period
            bus.stats.set("imu_in", relay.relayed)
            for reason, count in relay.refused.items():
                bus.stats.set(f"imu_refused:{reason}", count)
            bus.stats.set("unpaired_poses", view.unpaired)
        bus.stats.state = "stopped"
    finally:
        bus.close()
    return 0  # a bridge runs until it is stopped: that is its normal end


def _decode(payload: bytes, bus: Bus) -> list[Message]:
    """The payload's messages (a batch's, in order); none, counted, when it is not valid."""
    try:
        return decode_all(payload)
    except MessageError:
        bus.stats.add("rejected")
        return []
