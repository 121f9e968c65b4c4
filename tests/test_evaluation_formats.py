"""KITTI / TUM / Boreas-benchmark files: round trips and the official layouts."""

from __future__ import annotations

import numpy as np
import pytest

from fdrio.datasets.base import PoseSeries
from fdrio.datasets.boreas import BoreasReader
from fdrio.evaluation import formats
from fdrio.evaluation.formats import TrajectoryFormatError, read_trajectory


@pytest.fixture
def poses() -> PoseSeries:
    t = 1628170000.0 + np.arange(6) * 0.25
    yaw = np.array([0.3, 1.2, 3.1, -3.1, -0.5, 0.0])
    stamps = (t * 1e6).round().astype(np.int64)
    return PoseSeries(t, np.linspace(-5.0, 620000.5, 6), np.linspace(3.0, -7.0, 6), yaw, stamps)


def assert_same_poses(a: PoseSeries, b: PoseSeries, atol: float = 1e-9) -> None:
    assert a.t == pytest.approx(b.t, abs=1e-6)
    assert a.x == pytest.approx(b.x, abs=atol)
    assert a.y == pytest.approx(b.y, abs=atol)
    assert np.angle(np.exp(1j * (a.yaw - b.yaw))) == pytest.approx(np.zeros(len(a)), abs=1e-9)


def relative_to_first(p: PoseSeries) -> PoseSeries:
    c, s = np.cos(p.yaw[0]), np.sin(p.yaw[0])
    dx, dy = p.x - p.x[0], p.y - p.y[0]
    return PoseSeries(p.t, c * dx + s * dy, -s * dx + c * dy, p.yaw - p.yaw[0], p.stamps)


def test_kitti_layout_and_round_trip(tmp_path, poses):
    path = formats.write_kitti(tmp_path / "poses_kitti.txt", poses)
    rows = np.loadtxt(path)
    assert rows.shape == (6, 12)
    m = rows[1].reshape(3, 4)
    assert m[:, :3] @ m[:, :3].T == pytest.approx(np.eye(3))
    assert (m[0, 3], m[1, 3], m[2, 3]) == pytest.approx((poses.x[1], poses.y[1], 0.0))
    assert np.arctan2(m[1, 0], m[0, 0]) == pytest.approx(poses.yaw[1])
    assert_same_poses(formats.read_kitti(path, times=poses.t), poses)
    assert_same_poses(read_trajectory(path, reference_times=poses.t), poses)


def test_kitti_times_from_a_sibling_file_or_refused(tmp_path, poses):
    path = formats.write_kitti(tmp_path / "00.txt", poses)
    with pytest.raises(TrajectoryFormatError, match=r"00\.txt: a KITTI file has no times and 6 poses.*has 3 poses"):
        read_trajectory(path, reference_times=poses.t[:3])
    np.savetxt(tmp_path / "times.txt", poses.t, fmt="%.6f")
    assert_same_poses(read_trajectory(path), poses)


def test_tum_layout_and_round_trip(tmp_path, poses):
    path = formats.write_tum(tmp_path / "poses_tum.txt", poses)
    rows = np.loadtxt(path)
    assert rows.shape == (6, 8)
    assert rows[:, 0] == pytest.approx(poses.t, abs=1e-6)  # seconds first, microseconds kept
    assert np.linalg.norm(rows[:, 4:8], axis=1) == pytest.approx(np.ones(6))  # qx qy qz qw, qw last
    assert rows[0, 7] == pytest.approx(np.cos(0.15))
    assert_same_poses(read_trajectory(path), poses)
    assert_same_poses(read_trajectory(tmp_path), poses)  # a run directory


def test_tum_comments_and_tilted_quaternion(tmp_path):
    # a pose yawed 0.4 rad then pitched 0.1 rad: yaw is still 0.4
    half_yaw, half_pitch = 0.2, 0.05
    q = (  # q_yaw * q_pitch
        -np.sin(half_yaw) * np.sin(half_pitch), np.cos(half_yaw) * np.sin(half_pitch),
        np.sin(half_yaw) * np.cos(half_pitch), np.cos(half_yaw) * np.cos(half_pitch),
    )
    (tmp_path / "t.txt").write_text("# t x y z qx qy qz qw\n1.0 2 3 4 " + " ".join(map(str, q)) + "\n")
    p = read_trajectory(tmp_path / "t.txt")
    assert p.yaw[0] == pytest.approx(0.4)


def test_boreas_layout_radar_frame_and_round_trip(tmp_path):
    # forward 1 m and left 1 m, turned 90 degrees left: in the devkit's radar
    # frame (y right, z down) the position is (1, -1, 0) and the yaw -90 degrees
    p = PoseSeries(np.array([10.0, 11.0]), np.array([0.0, 1.0]), np.array([0.0, 1.0]),
                   np.array([0.0, np.pi / 2]), np.array([10_000_000, 11_000_000]))
    path = formats.write_boreas(tmp_path / "boreas-2021-08-05-13-34.txt", p)
    lines = path.read_text().splitlines()
    first = lines[0].split()
    assert first[0] == "10000000" and [float(v) for v in first[1:]] == [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0]
    t_rk_r0 = np.vstack([np.array(lines[1].split()[1:], float).reshape(3, 4), [0, 0, 0, 1]])
    t_r0_rk = np.linalg.inv(t_rk_r0)
    assert t_r0_rk[:3, 3] == pytest.approx([1.0, -1.0, 0.0])
    assert np.arctan2(t_r0_rk[1, 0], t_r0_rk[0, 0]) == pytest.approx(-np.pi / 2)
    back = read_trajectory(path)
    assert back.stamps.tolist() == [10_000_000, 11_000_000]
    assert_same_poses(back, p)


def test_boreas_round_trip_of_the_real_ground_truth(tmp_path, boreas_gt):
    gt = BoreasReader(boreas_gt).ground_truth()
    assert gt is not None and len(gt) > 1000
    back = read_trajectory(formats.write_boreas(tmp_path / f"{boreas_gt.name}.txt", gt))
    assert back.stamps.tolist() == gt.stamps.tolist()
    assert_same_poses(back, relative_to_first(gt), atol=1e-6)


def test_boreas_needs_stamps(tmp_path, poses):
    bare = PoseSeries(poses.t, poses.x, poses.y, poses.yaw)
    with pytest.raises(TrajectoryFormatError, match="one radar_poses.csv stamp per pose"):
        formats.write_boreas(tmp_path / "seq.txt", bare)


@pytest.mark.parametrize(
    "text, message",
    [
        ("1 2 3\n", r"line 1: 3 columns; expected 12 \(KITTI\), 8 \(TUM\) or 13"),
        ("1 0 0 0 0 0 0 1\n1 0 0 0 0 0 1\n", r"line 2: expected 8 values"),
        ("# header\n1 0 0 0 0 0 0 1\n2 0 x 0 0 0 0 1\n", r"line 3: not a number"),
        ("", r"no poses in the file"),
        ("1.5 " + "1 0 0 0 0 1 0 0 0 0 1 0\n", r"line 1: the stamp '1.5' is not an integer"),
    ],
)
def test_bad_files_name_the_file_and_line(tmp_path, text, message):
    path = tmp_path / "bad.txt"
    path.write_text(text)
    with pytest.raises(TrajectoryFormatError, match=rf"bad\.txt: {message}"):
        read_trajectory(path)


def test_missing_inputs_are_explained(tmp_path):
    with pytest.raises(TrajectoryFormatError, match="trajectory file not found"):
        read_trajectory(tmp_path / "nope.txt")
    with pytest.raises(TrajectoryFormatError, match="must contain poses_tum.txt"):
        read_trajectory(tmp_path)
