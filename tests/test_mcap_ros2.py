"""The MCAP log's ROS 2 channels, read back with an independent ROS 2 decoder (mcap-ros2-support).

A short simulated drive through ``fdrio up`` (the ``demo_run`` fixture): the
ROS 2 channels are ros2msg/cdr, the Odometry poses composed with ``map ->
odom`` from ``/tf_static`` are the poses ``fdrio run`` writes to
``poses_tum.txt``, the trajectory starts at odom's origin, and ``/imu``
carries the IMU samples the replay sent.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from fdrio import messages as m
from fdrio.evaluation.formats import read_trajectory
from fdrio.mcaplog import RunLogReader, read_poses
from fdrio.ros2.frames import OdomFrame
from fdrio.ros2.messages import imu_cdr
from fdrio.ros2.typesupport import message_class, serialize

ROS_TOPICS = {
    "/fdrio/odom": "nav_msgs/msg/Odometry",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/tf_static": "tf2_msgs/msg/TFMessage",
    "/imu": "sensor_msgs/msg/Imu",
}


def _decoded(mcap: Path, topic: str) -> list:
    with open(mcap, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        return [ros for _, _, _, ros in reader.iter_decoded_messages(topics=[topic])]


def _stamp(header) -> float:
    return header.stamp.sec + header.stamp.nanosec * 1e-9


def _yaw(q) -> float:
    return 2.0 * np.arctan2(q.z, q.w)


def test_ros2_channels_are_ros2msg_cdr_with_their_types(demo_run: dict[str, Path]) -> None:
    with open(demo_run["mcap"], "rb") as f:
        summary = make_reader(f).get_summary()
    channels = {c.topic: c for c in summary.channels.values()}
    for topic, typename in ROS_TOPICS.items():
        schema = summary.schemas[channels[topic].schema_id]
        assert (schema.name, schema.encoding, channels[topic].message_encoding) == (typename, "ros2msg", "cdr")
        assert b"MSG: std_msgs/Header" in schema.data  # the dependencies travel with the definition


def _nearest(times: np.ndarray, wanted: np.ndarray) -> np.ndarray:
    """Index of the event in ``times`` (sorted) nearest each of ``wanted``."""
    right = np.clip(np.searchsorted(times, wanted), 1, len(times) - 1)
    return np.where(np.abs(times[right - 1] - wanted) <= np.abs(times[right] - wanted), right - 1, right)


def test_odometry_in_odom_composed_with_map_to_odom_gives_the_offline_poses(demo_run: dict[str, Path]) -> None:
    (static,) = _decoded(demo_run["mcap"], "/tf_static")
    transforms = {(tr.header.frame_id, tr.child_frame_id): tr.transform for tr in static.transforms}
    assert set(transforms) == {("map", "odom"), ("base_link", "radar")}
    radar = transforms[("base_link", "radar")].rotation  # Boreas: radar x forward, y right, z down
    assert (radar.x, radar.y, radar.z, radar.w) == pytest.approx((1.0, 0.0, 0.0, 0.0))
    to_map = transforms[("map", "odom")]
    frame = OdomFrame((to_map.translation.x, to_map.translation.y, _yaw(to_map.rotation)))

    odometry = _decoded(demo_run["mcap"], "/fdrio/odom")
    assert {(o.header.frame_id, o.child_frame_id) for o in odometry} == {("odom", "base_link")}
    t = np.array([_stamp(o.header) for o in odometry])
    odom = np.array([[o.pose.pose.position.x, o.pose.pose.position.y, _yaw(o.pose.pose.orientation)] for o in odometry])
    assert np.hypot(*odom[0, :2]) < 0.5 and abs(odom[0, 2]) < 0.01  # REP-105: odom starts at the origin
    world = np.c_[frame.to_map_arrays(odom[:, 0], odom[:, 1], odom[:, 2])]

    offline = read_trajectory(demo_run["run"] / "poses_tum.txt")
    # the viewer channels carry every radar update and IMU-rate events at stream.view_hz (20 Hz)
    assert len(offline) > len(odometry) > 50 and np.diff(t).max() <= 0.05 + 0.005 + 1e-6
    same = _nearest(offline.t, t)
    np.testing.assert_allclose(t, offline.t[same], rtol=0, atol=1e-6)
    np.testing.assert_allclose(world[:, :2], np.c_[offline.x, offline.y][same], rtol=0, atol=1e-6)
    np.testing.assert_allclose(np.angle(np.exp(1j * (world[:, 2] - offline.yaw[same]))), 0.0, atol=1e-9)
    # fdrio evaluate reads the same trajectory from the log
    logged = read_poses(demo_run["mcap"])
    np.testing.assert_allclose(np.c_[logged.x, logged.y], np.c_[offline.x, offline.y], rtol=0, atol=1e-6)


def test_odometry_twist_is_the_filter_state_with_its_covariance(demo_run: dict[str, Path]) -> None:
    every_state = [s for msg in RunLogReader(demo_run["mcap"]).messages(["fdrio/demo/state"]) for s in m.decode_all(msg.data)]
    odometry = _decoded(demo_run["mcap"], "/fdrio/odom")
    same = _nearest(np.array([s.t for s in every_state]), np.array([_stamp(o.header) for o in odometry]))
    states = [every_state[i] for i in same]
    assert len(every_state) > len(odometry) > 50  # the view rate's subset of the events
    for state, o in zip(states, odometry):
        twist = o.twist.twist
        assert (twist.linear.x, twist.linear.y, twist.angular.z) == tuple(state.state[:3])
        covariance = np.asarray(o.twist.covariance).reshape(6, 6)
        np.testing.assert_array_equal(covariance[np.ix_((0, 1, 5), (0, 1, 5))], state.covariance[:3, :3])
        assert not covariance[[2, 3, 4]].any() and not np.asarray(o.pose.covariance).any()
    assert np.all(np.diag(states[-1].covariance)[:3] > 0)


def test_imu_channel_carries_the_replayed_samples(demo_run: dict[str, Path]) -> None:
    raw = [s for msg in RunLogReader(demo_run["mcap"]).messages(["fdrio/demo/imu"]) for s in m.decode_all(msg.data)]
    imu = _decoded(demo_run["mcap"], "/imu")
    assert len(imu) == len(raw) > 100
    np.testing.assert_allclose([_stamp(i.header) for i in imu], [s.t for s in raw], rtol=0, atol=1e-6)
    np.testing.assert_array_equal([[i.angular_velocity.z, i.linear_acceleration.x, i.linear_acceleration.y] for i in imu],
                                  [[s.wz, s.ax, s.ay] for s in raw])
    assert {i.header.frame_id for i in imu} == {"base_link"} and imu[0].orientation_covariance[0] == -1.0


def _general_imu(t: float, wz: float, ax: float, ay: float, frame: str) -> bytes:
    """The README's Imu of one sample, built and serialized by rosbags."""
    vector, stamp = message_class("geometry_msgs/msg/Vector3"), message_class("builtin_interfaces/msg/Time")
    sec = int(t)
    orientation_covariance = np.zeros(9)
    orientation_covariance[0] = -1.0  # orientation not given
    return serialize(message_class("sensor_msgs/msg/Imu")(
        header=message_class("std_msgs/msg/Header")(stamp=stamp(sec=sec, nanosec=round((t - sec) * 1e9)), frame_id=frame),
        orientation=message_class("geometry_msgs/msg/Quaternion")(x=0.0, y=0.0, z=0.0, w=1.0),
        orientation_covariance=orientation_covariance,
        angular_velocity=vector(x=0.0, y=0.0, z=wz), angular_velocity_covariance=np.zeros(9),
        linear_acceleration=vector(x=ax, y=ay, z=0.0), linear_acceleration_covariance=np.zeros(9),
    ))


@pytest.mark.parametrize("frame", ["base_link", "", "a", "abc", "abcdefg", "abcdefgh", "imu_link_9"])
def test_the_direct_imu_serializer_writes_the_general_serializers_bytes(frame: str) -> None:
    rng = np.random.default_rng(len(frame))
    # whole microseconds: time_parts and this reference then agree on the nanoseconds exactly
    for t, wz, ax, ay in zip(1.6e9 + np.round(rng.uniform(0, 1e6, 20), 6), *rng.uniform(-5, 5, (3, 20))):
        assert imu_cdr(float(t), wz, ax, ay, frame) == _general_imu(float(t), wz, ax, ay, frame)
