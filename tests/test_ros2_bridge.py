"""The ROS 2 bridge: rmw_zenoh's wire names, and the real bridge against a ROS 2 node played here.

The ROS 2 side is written from ros2/rmw_zenoh's docs/design.md alone (plain
zenoh, rosbags' CDR), not through fdrio's own helpers: it finds the bridge's
liveliness tokens, subscribes to the data key expressions a Jazzy node over
rmw_zenoh would, declares its own tokens, and publishes sensor_msgs/msg/Imu
with rmw_zenoh's attachment.
"""

from __future__ import annotations

import json
import struct
import threading
import time
from collections.abc import Iterator

import numpy as np
import pytest
import xxhash
import zenoh
from rosbags.typesys import Stores, get_typestore

from fdrio import messages as m
from fdrio.bus import Bus, free_port, loopback, zenoh_config
from fdrio.config import FdrioConfig
from fdrio.ros2 import rmw_zenoh
from fdrio.ros2.typesupport import dds_type_name, type_hash
from fdrio.services import ros2_bridge

# Published type hashes: std_msgs/String from rmw_zenoh's docs/design.md; the others as
# `ros2 topic info -v` prints them on Jazzy (the same values in rmw_zenoh users' captures).
PUBLISHED_HASHES = {
    "std_msgs/msg/String": "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18",
    "nav_msgs/msg/Odometry": "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0",
    "tf2_msgs/msg/TFMessage": "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087",
    "sensor_msgs/msg/Imu": "RIHS01_7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b",
}
STRING_HASH = PUBLISHED_HASHES["std_msgs/msg/String"]
STORE = get_typestore(Stores.ROS2_JAZZY)
ODOM_KEY = f"0/fdrio/odom/nav_msgs::msg::dds_::Odometry_/{PUBLISHED_HASHES['nav_msgs/msg/Odometry']}"
TF_STATIC_KEY = f"0/tf_static/tf2_msgs::msg::dds_::TFMessage_/{PUBLISHED_HASHES['tf2_msgs/msg/TFMessage']}"
IMU_KEY = f"0/imu/sensor_msgs::msg::dds_::Imu_/{PUBLISHED_HASHES['sensor_msgs/msg/Imu']}"
ORIGIN = (620_000.0, 4_840_000.0, 0.5)  # UTM-sized world coordinates


@pytest.mark.parametrize("typename", sorted(PUBLISHED_HASHES))
def test_type_hashes_are_the_published_ones(typename: str) -> None:
    assert type_hash(typename) == PUBLISHED_HASHES[typename]


def test_keys_and_tokens_are_the_design_documents_examples() -> None:
    assert rmw_zenoh.topic_key(0, "/chatter", "std_msgs/msg/String") == f"0/chatter/std_msgs::msg::dds_::String_/{STRING_HASH}"
    assert rmw_zenoh.topic_key(0, "/robot1/chatter", "std_msgs/msg/String").startswith("0/robot1/chatter/")
    listener = rmw_zenoh.Node("aac3178e146ba6f1fc6e6a4085e77f21", "listener", domain=2)
    assert listener.token == "@ros2_lv/2/aac3178e146ba6f1fc6e6a4085e77f21/0/0/NN/%/%/listener"
    talker = rmw_zenoh.Node("8b20917502ee955ac4476e0266340d5c", "talker", domain=2)
    for _ in range(9):  # the example's publisher is entity 10 of its node
        talker.subscription("/other", "std_msgs/msg/String")
    publisher = talker.publisher("/chatter", "std_msgs/msg/String", depth=7)
    assert publisher.token == (
        "@ros2_lv/2/8b20917502ee955ac4476e0266340d5c/0/10/MP/%/%/talker/%chatter/"
        f"std_msgs::msg::dds_::String_/{STRING_HASH}/::,7:,:,:,,"
    )
    # a latched topic, as a Jazzy static_transform_publisher announces it
    assert rmw_zenoh.qos_key(depth=1, transient_local=True) == ":1:,1:,:,:,,"
    assert rmw_zenoh.mangle("/fdrio/odom") == "%fdrio%odom" and rmw_zenoh.mangle("") == "%"


def test_attachment_layout_and_gid() -> None:
    endpoint = rmw_zenoh.Node("ab", "n").publisher("/t", "std_msgs/msg/String")
    first, second = endpoint.attachment(1_700_000_000_123_456_789), endpoint.attachment(5)
    assert len(first) == 33 and first[16] == 16  # int64 seq, int64 stamp, gid length, gid
    assert struct.unpack_from("<qq", first) == (1, 1_700_000_000_123_456_789)
    assert rmw_zenoh.decode_attachment(second) == (2, 5, endpoint.gid)
    assert endpoint.gid == xxhash.xxh3_128_intdigest(endpoint.token.encode()).to_bytes(16, "little")
    for bad, reason in ((None, "no attachment"), (first[:-1], "32 bytes"), (first[:16] + b"\x08" + first[17:], "8-byte GID")):
        with pytest.raises(rmw_zenoh.AttachmentError, match=reason):
            rmw_zenoh.decode_attachment(bad)


# --- the real bridge against a ROS 2 node played over zenoh ----------------------------


class RosNode:
    """What a Jazzy node over rmw_zenoh does on the wire, from the design document."""

    def __init__(self, port: int) -> None:
        self.session = zenoh.open(zenoh_config(loopback(port, hub=False)))
        self.zid = str(self.session.zid())
        self.tokens: set[str] = set()
        self.samples: dict[str, list[tuple[bytes, bytes | None]]] = {ODOM_KEY: [], TF_STATIC_KEY: []}
        self._declared = [self.session.liveliness().declare_subscriber("@ros2_lv/0/**", self._on_token, history=True)]
        self._declared.append(self.session.liveliness().declare_token(f"@ros2_lv/0/{self.zid}/0/0/NN/%/%/tester"))
        odom_type, odom_hash = "nav_msgs::msg::dds_::Odometry_", PUBLISHED_HASHES["nav_msgs/msg/Odometry"]
        self._declared.append(self.session.liveliness().declare_token(
            f"@ros2_lv/0/{self.zid}/0/1/MS/%/%/tester/%fdrio%odom/{odom_type}/{odom_hash}/::,10:,:,:,,"))
        for key in self.samples:
            self._declared.append(self.session.declare_subscriber(key, self._sink(key)))
        self.imu = self.session.declare_publisher(IMU_KEY)
        self.imu_gid = bytes(range(16))

    def _on_token(self, sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.PUT:
            self.tokens.add(str(sample.key_expr))

    def _sink(self, key: str):
        def on_sample(sample: zenoh.Sample) -> None:
            attachment = sample.attachment.to_bytes() if sample.attachment is not None else None
            self.samples[key].append((sample.payload.to_bytes(), attachment))
        return on_sample

    def publish_imu(self, seq: int, t: float, wz: float, ax: float, ay: float, frame: str = "base_link", attach: bool = True) -> None:
        T = STORE.types
        stamp = T["builtin_interfaces/msg/Time"](sec=int(t), nanosec=round((t - int(t)) * 1e9))
        msg = T["sensor_msgs/msg/Imu"](
            header=T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame),
            orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0), orientation_covariance=np.zeros(9),
            angular_velocity=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=wz), angular_velocity_covariance=np.zeros(9),
            linear_acceleration=T["geometry_msgs/msg/Vector3"](x=ax, y=ay, z=9.8), linear_acceleration_covariance=np.zeros(9),
        )
        attachment = struct.pack("<qqB", seq, time.time_ns(), 16) + self.imu_gid if attach else None
        self.imu.put(bytes(STORE.serialize_cdr(msg, "sensor_msgs/msg/Imu")), attachment=attachment)

    def close(self) -> None:
        for entity in reversed(self._declared):
            entity.undeclare()
        self.session.close()


def _until(condition, timeout: float = 20.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition() and time.monotonic() < deadline:
        time.sleep(0.02)
    assert condition(), "timed out"


def _tokens(node: RosNode, part: str) -> list[str]:
    """The liveliness tokens the node has seen that contain ``part``."""
    return [t for t in node.tokens if part in t]


@pytest.fixture()
def bridge() -> Iterator[tuple[Bus, RosNode]]:
    port = free_port()
    hub = Bus(loopback(port, hub=True), "test", "tester")
    config = FdrioConfig()
    config.stream.vehicle = "test"
    stop = threading.Event()
    thread = threading.Thread(target=ros2_bridge.run, args=(config, loopback(port, hub=False)),
                              kwargs={"stop": stop, "static_period": 0.2}, daemon=True)
    thread.start()
    node = RosNode(port)
    try:
        hub.wait_for(["ros2_bridge"], timeout=30)
        yield hub, node
    finally:
        stop.set()
        thread.join(30)
        node.close()
        hub.close(linger=0)
    assert not thread.is_alive()


def test_the_bridge_is_a_ros2_node_publishing_odometry_and_tf(bridge: tuple[Bus, RosNode]) -> None:
    hub, node = bridge
    prefix = "@ros2_lv/0/"
    odom, imu = "/MP/%/%/fdrio_bridge/%fdrio%odom/", "/MS/%/%/fdrio_bridge/%imu/sensor_msgs::msg::dds_::Imu_/"
    # the node's token and its entities' tokens arrive one by one: wait for all three
    _until(lambda: _tokens(node, "/NN/%/%/fdrio_bridge") and _tokens(node, odom) and _tokens(node, imu))
    (odom_token,) = _tokens(node, odom)
    assert odom_token.startswith(prefix) and odom_token.endswith(
        f"/nav_msgs::msg::dds_::Odometry_/{PUBLISHED_HASHES['nav_msgs/msg/Odometry']}/::,10:,:,:,,")

    init = hub.publisher(hub.keys.init, control=True)
    init.put(m.Init(0, 1000.0, *ORIGIN, "seq", "boreas", 0.5, 1, 1))
    _until(lambda: node.samples[TF_STATIC_KEY])  # repeated every static period: the route is up
    state, pose = hub.publisher(hub.keys.state), hub.publisher(hub.keys.pose)
    truth = [(ORIGIN[0] + 2.0 * i, ORIGIN[1] - 1.0 * i, ORIGIN[2] + 0.01 * i) for i in range(20)]
    for i, (x, y, yaw) in enumerate(truth):
        t = 1000.0 + 0.01 * (i + 1)
        state.put(m.State(i, t, np.array([5.0, 0.0, 0.1, 0.0, 0.0]), "imu", np.eye(5) * 0.01, 0.004))
        pose.put(m.Pose(i, t, x, y, yaw, "imu"))
    _until(lambda: len(node.samples[ODOM_KEY]) == len(truth))

    static = STORE.deserialize_cdr(node.samples[TF_STATIC_KEY][0][0], "tf2_msgs/msg/TFMessage")
    (to_odom,) = [tr.transform for tr in static.transforms if (tr.header.frame_id, tr.child_frame_id) == ("map", "odom")]
    ox, oy, oyaw = to_odom.translation.x, to_odom.translation.y, 2 * np.arctan2(to_odom.rotation.z, to_odom.rotation.w)
    assert (ox, oy, oyaw) == pytest.approx(ORIGIN)
    sequence = []
    for (payload, attachment), (x, y, yaw) in zip(node.samples[ODOM_KEY], truth):
        odometry = STORE.deserialize_cdr(payload, "nav_msgs/msg/Odometry")
        p = odometry.pose.pose.position
        world = (ox + np.cos(oyaw) * p.x - np.sin(oyaw) * p.y, oy + np.sin(oyaw) * p.x + np.cos(oyaw) * p.y)
        assert world == pytest.approx((x, y), abs=1e-6)
        assert odometry.twist.twist.linear.x == 5.0 and odometry.twist.covariance[0] == 0.01
        seq, stamp_ns, size = struct.unpack_from("<qqB", attachment)
        assert size == 16 and attachment[17:] == xxhash.xxh3_128_intdigest(odom_token.encode()).to_bytes(16, "little")
        assert abs(stamp_ns - time.time_ns()) < 60e9
        sequence.append(seq)
    assert sequence == list(range(1, len(truth) + 1))


def test_a_ros2_imu_driver_feeds_fdrio(bridge: tuple[Bus, RosNode]) -> None:
    hub, node = bridge
    box = hub.inbox(hub.keys.imu)
    _until(lambda: any("/MS/%/%/fdrio_bridge/%imu/" in t for t in node.tokens))
    time.sleep(0.5)  # the bridge's subscription reaches this session
    node.publish_imu(1, 50.0, 9.0, 9.0, 9.0, attach=False)  # no attachment: not rmw_zenoh's
    node.publish_imu(2, 50.0, 9.0, 9.0, 9.0, frame="imu_link")  # fdrio cannot rotate it
    samples = [(50.0 + 0.005 * i, 0.01 * i, 0.1 * i, -0.1 * i) for i in range(10)]
    for i, sample in enumerate(samples):
        node.publish_imu(3 + i, *sample)
    got = []
    deadline = time.monotonic() + 20
    while len(got) < len(samples) and time.monotonic() < deadline:
        item = box.get(0.1)
        if item is not None:
            got.append(m.decode(item[1]))
    assert [g.seq for g in got] == list(range(len(samples)))
    np.testing.assert_allclose([[g.t, g.wz, g.ax, g.ay] for g in got], samples, rtol=0, atol=1e-9)
    assert {g.radar_before for g in got} == {0}  # no scan seen on the bus
