"""REP-105 frames (map -> odom -> base_link -> radar) and the ROS 2 view of a run, without a network."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fdrio import messages as m
from fdrio.ros2.frames import OdomFrame, matrix_quaternion, radar_mount
from fdrio.ros2.typesupport import TF_MESSAGE, deserialize
from fdrio.ros2.view import RosView

UTM = (620_000.25, 4_840_000.75, 2.5)  # a dataset world origin far from zero, heading 143 deg


def _matrix(q: tuple[float, float, float, float]) -> np.ndarray:
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def test_odom_starts_at_the_origin_and_maps_back_to_the_world() -> None:
    frame = OdomFrame(UTM)
    assert frame.to_odom(UTM) == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)
    ahead = (UTM[0] + 10 * math.cos(UTM[2]), UTM[1] + 10 * math.sin(UTM[2]), UTM[2] + 0.1)
    assert frame.to_odom(ahead) == pytest.approx((10.0, 0.0, 0.1), abs=1e-8)  # 10 m forward of the start
    rng = np.random.default_rng(0)
    odom = rng.normal(0, 500, (50, 3))
    x, y, yaw = frame.to_map_arrays(odom[:, 0], odom[:, 1], odom[:, 2])
    for i in range(50):
        back = frame.to_odom((x[i], y[i], yaw[i]))
        assert back[:2] == pytest.approx(tuple(odom[i, :2]), abs=1e-8)
        assert math.remainder(back[2] - odom[i, 2], 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
    tf = frame.transform
    assert (tf.parent, tf.child, tf.translation[:2]) == ("map", "odom", UTM[:2])


@pytest.mark.parametrize("seed", range(5))
def test_matrix_quaternion_gives_back_the_rotation(seed: int) -> None:
    q = np.random.default_rng(seed).normal(size=4)
    rotation = _matrix(tuple(q / np.linalg.norm(q)))
    np.testing.assert_allclose(_matrix(matrix_quaternion(rotation)), rotation, atol=1e-12)


def test_radar_mount_per_dataset() -> None:
    boreas = radar_mount("boreas")
    assert (boreas.parent, boreas.child) == ("base_link", "radar")
    np.testing.assert_allclose(_matrix(boreas.rotation), np.diag([1.0, -1.0, -1.0]), atol=1e-15)  # x fwd, y right, z down
    assert radar_mount("oxford") == boreas
    assert radar_mount("mulran").rotation == (0.0, 0.0, 0.0, 1.0)  # MulRan's radar frame is the body frame
    assert radar_mount("unknown") is None


def _transforms(data: bytes) -> dict[tuple[str, str], object]:
    return {(tr.header.frame_id, tr.child_frame_id): tr for tr in deserialize(data, TF_MESSAGE).transforms}


def test_the_view_sends_the_static_frames_once_then_odom_poses() -> None:
    view = RosView()
    (static,) = view.feed(m.Init(0, 100.0, *UTM, "seq", "boreas", 0.5, 10, 100))
    assert static.topic == "/tf_static" and set(_transforms(static.data)) == {("map", "odom"), ("base_link", "radar")}
    state = m.State(0, 100.01, np.array([5.0, 0.1, 0.02, 0.0, 0.0]), "imu", np.diag([1.0, 2.0, 3.0, 4.0, 5.0]), 0.004)
    assert view.feed(state) == []
    out = view.feed(m.Pose(0, 100.01, UTM[0], UTM[1], UTM[2], "imu"))
    assert [o.topic for o in out] == ["/tf", "/fdrio/odom"]
    (tf,) = _transforms(out[0].data).values()
    assert (tf.transform.translation.x, tf.transform.translation.y) == pytest.approx((0.0, 0.0), abs=1e-9)
    # a pose without the state of its event gets /tf but no Odometry; a diverged one gets nothing
    assert [o.topic for o in view.feed(m.Pose(1, 100.02, UTM[0], UTM[1], UTM[2], "imu"))] == ["/tf"]
    assert view.unpaired == 1
    assert view.feed(m.Pose(2, 100.03, float("nan"), 0.0, 0.0, "imu")) == []
    (imu,) = view.feed(m.Imu(0, 100.04, 0.1, 0.2, 0.3, 0))
    assert imu.topic == "/imu"
    assert RosView(imu_topic=None).feed(m.Imu(0, 100.04, 0.1, 0.2, 0.3, 0)) == []


def test_without_an_initial_pose_the_first_pose_fixes_odom() -> None:
    view = RosView()
    static, tf = view.feed(m.Pose(0, 5.0, *UTM, "imu"))
    assert set(_transforms(static.data)) == {("map", "odom")}  # no dataset: no radar mount
    assert view.odom_pose(m.Pose(1, 5.1, *UTM, "imu")) == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)


def test_a_version_1_state_still_decodes_with_no_covariance() -> None:
    import msgpack

    payload = msgpack.unpackb(m.encode(m.State(3, 1.0, np.zeros(5), "imu")), raw=False)
    del payload["covariance"], payload["gyro_bias"]
    payload["version"] = 1
    old = m.decode(msgpack.packb(payload, use_bin_type=True))
    assert old.covariance.shape == (0, 0) and old.gyro_bias == 0.0
    payload["version"] = 2
    with pytest.raises(m.MessageError, match="missing field 'covariance'"):
        m.decode(msgpack.packb(payload, use_bin_type=True))
