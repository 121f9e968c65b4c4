"""APE as evo computes it: hand-made trajectories with known answers, then evo
itself (``evo_ape``, ``evo_rpe`` from the test extra) on a real run folder's
``gt_tum.txt`` / ``poses_tum.txt`` and ``gt_kitti.txt`` / ``poses_kitti.txt``."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from fdrio.cli import main
from fdrio.datasets.base import PoseSeries
from fdrio.datasets.registry import open_sequence
from fdrio.evaluation.ape import absolute_pose_error, associate, nearest_time_pairs, position_errors
from fdrio.evaluation.formats import read_kitti, read_tum
from fdrio.evaluation.kitti import EvaluationError, poses_to_matrices
from fdrio.evaluation.report import write_ground_truth_files


def arc(t: np.ndarray, radius: float = 50.0, speed: float = 10.0) -> PoseSeries:
    """A left turn on a circle of ``radius`` through the origin, heading +x at t = 0."""
    angle = speed * t / radius
    return PoseSeries(t, radius * np.sin(angle), radius * (1.0 - np.cos(angle)), angle)


def moved(p: PoseSeries, dx: float = 0.0, dy: float = 0.0, turn: float = 0.0) -> PoseSeries:
    """``p`` turned by ``turn`` about the origin, then shifted by (dx, dy)."""
    c, s = np.cos(turn), np.sin(turn)
    return PoseSeries(p.t, c * p.x - s * p.y + dx, s * p.x + c * p.y + dy, p.yaw + turn)


GT_TIMES = np.arange(0.0, 30.0, 0.25)  # 4 Hz, as radar ground truth


def test_a_constant_offset_is_its_length_and_alignment_removes_it():
    gt = arc(GT_TIMES)
    est = moved(gt, dx=3.0, dy=4.0)
    ape = absolute_pose_error(gt, est)
    assert (ape.rmse, ape.mean, ape.max, ape.std) == pytest.approx((5.0, 5.0, 5.0, 0.0), abs=1e-12)
    assert ape.pairs == len(gt) and ape.sse == pytest.approx(25.0 * len(gt))
    assert absolute_pose_error(gt, est, align=True).rmse == pytest.approx(0.0, abs=1e-9)


def test_a_turn_about_the_start_gives_the_chord_of_each_radius():
    gt = arc(GT_TIMES)
    turn = np.radians(2.0)
    errors = 2.0 * np.hypot(gt.x, gt.y) * np.sin(turn / 2.0)  # each point moves along a chord
    ape = absolute_pose_error(gt, moved(gt, turn=turn))
    assert ape.rmse == pytest.approx(np.sqrt(np.mean(errors**2)), rel=1e-12)
    assert ape.median == pytest.approx(np.median(errors), rel=1e-12)
    assert absolute_pose_error(gt, moved(gt, 7.0, -2.0, turn), align=True).rmse == pytest.approx(0.0, abs=1e-9)


def test_nearest_time_pairs_and_interpolation():
    """Ground truth at 4 Hz, the estimate at 200 Hz 1 ms late, each estimated
    pose exactly on the ground-truth path at its own time: nearest-time pairs
    are 1 ms apart (10 mm at 10 m/s); interpolation at the ground-truth times
    leaves no error. Ground-truth poses beyond the estimate's end by more than
    0.01 s find no partner."""
    gt = PoseSeries(GT_TIMES, 10.0 * GT_TIMES, np.zeros_like(GT_TIMES), np.zeros_like(GT_TIMES))
    t_est = np.arange(-0.004, 30.0, 0.005)  # nearest to each ground-truth time: 1 ms after it
    est = PoseSeries(t_est, 10.0 * t_est, np.zeros_like(t_est), np.zeros_like(t_est))
    nearest = absolute_pose_error(gt, est)
    assert nearest.pairs == len(gt)
    assert (nearest.rmse, nearest.min, nearest.max) == pytest.approx((0.01, 0.01, 0.01), rel=1e-6)
    assert absolute_pose_error(gt, est, interpolate=True).rmse == pytest.approx(0.0, abs=1e-9)
    early = PoseSeries(t_est[:4001], est.x[:4001], est.y[:4001], est.yaw[:4001])  # ends at 19.996 s
    ref_pairs, est_pairs = associate(gt, early)
    assert len(ref_pairs) == np.count_nonzero(GT_TIMES <= 19.996 + 0.01) == 81
    assert np.all(np.abs(ref_pairs.t - est_pairs.t) <= 0.01)


def test_a_tie_in_time_goes_to_the_earlier_pose():
    short = np.array([0.5, 2.0])
    long = np.array([0.4921875, 0.5078125, 1.0])  # 0.5 -/+ 2**-7: an exact tie; 2.0 is out of reach
    i_short, i_long = nearest_time_pairs(short, long, max_diff=0.01)
    assert i_short.tolist() == [0] and i_long.tolist() == [0]


def test_pairs_are_evos_own_on_random_stamps():
    from evo.core import sync  # the test extra installs evo

    rng = np.random.default_rng(4)
    for _ in range(20):
        short = np.sort(rng.uniform(0.0, 10.0, 40))
        long = np.sort(rng.uniform(-0.5, 10.5, 400)).round(3)  # rounded: repeats and ties happen
        ours = nearest_time_pairs(short, long, max_diff=0.02)
        theirs = sync.matching_time_indices(short, long, max_diff=0.02)
        assert ours[0].tolist() == theirs[0] and ours[1].tolist() == theirs[1]


def test_what_cannot_be_computed_says_why():
    gt = PoseSeries(GT_TIMES, 10.0 * GT_TIMES, np.zeros_like(GT_TIMES), np.zeros_like(GT_TIMES))
    with pytest.raises(EvaluationError, match="straight drive"):
        absolute_pose_error(gt, moved(gt, dy=1.0), align=True)
    with pytest.raises(EvaluationError, match="same time base"):
        absolute_pose_error(gt, PoseSeries(gt.t + 1e4, gt.x, gt.y, gt.yaw))
    with pytest.raises(EvaluationError, match="paired poses"):
        position_errors(gt, PoseSeries(gt.t[:3], gt.x[:3], gt.y[:3], gt.yaw[:3]))


def test_ground_truth_files_are_the_ground_truth_and_its_values_at_the_scans(tmp_path):
    gt = arc(GT_TIMES)
    scans = np.arange(0.1, 29.0, 0.25)
    assert write_ground_truth_files(tmp_path, gt, scans) == ""
    tum = read_tum(tmp_path / "gt_tum.txt")
    assert tum.t.tolist() == gt.t.tolist() and tum.x.tolist() == gt.x.tolist()
    kitti = read_kitti(tmp_path / "gt_kitti.txt", times=scans)
    assert kitti.x == pytest.approx(np.interp(scans, gt.t, gt.x), abs=1e-12)
    # a scan after the ground truth ends: no row can be given for it, so no file, and a reason
    why = write_ground_truth_files(tmp_path, gt, np.append(scans, 31.0))
    assert "1 of 117 scan times lie outside" in why and not (tmp_path / "gt_kitti.txt").exists()


# -- evo itself on a run folder --------------------------------------------
def evo(tool: str, args: list[str], folder: Path, home: Path) -> dict[str, float]:
    """Run an evo command in ``folder`` and return the statistics it saved."""
    exe = Path(sys.executable).parent / tool
    assert exe.exists(), f"{exe} is missing: evo is in the test extra (pip install -e '.[test]')"
    results = folder / f"{tool}-{len(list(folder.glob('*.zip')))}.zip"
    env = {**os.environ, "HOME": str(home), "MPLBACKEND": "Agg"}  # evo keeps its settings in ~/.evo
    done = subprocess.run([str(exe), *args, "--save_results", str(results), "--no_warnings"],
                          cwd=folder, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    with zipfile.ZipFile(results) as archive:
        return json.loads(archive.read("stats.json"))


@pytest.fixture(scope="module")
def run_folder(short_drives: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("evo-run")
    assert main(["run", str(short_drives["boreas"]), "--out", str(out), "--no-plots"]) == 0
    return out


@pytest.mark.slow
@pytest.mark.parametrize(
    "evo_options, ours",
    [
        ([], {}),  # the default: nearest-time association, no alignment
        (["-a"], {"align": True}),
        (["--sync_method", "interpolation"], {"interpolate": True}),
    ],
    ids=["plain", "aligned", "interpolated"],
)
def test_evo_ape_on_the_tum_files_is_our_ape(run_folder: Path, tmp_path: Path, evo_options, ours) -> None:
    theirs = evo("evo_ape", ["tum", "gt_tum.txt", "poses_tum.txt", *evo_options], run_folder, tmp_path)
    mine = absolute_pose_error(read_tum(run_folder / "gt_tum.txt"), read_tum(run_folder / "poses_tum.txt"), **ours)
    for key in ("rmse", "mean", "median", "std", "min", "max", "sse"):
        assert theirs[key] == pytest.approx(getattr(mine, key), rel=1e-9, abs=1e-12), key
    if not ours:  # metrics.json carries the same figure
        doc = json.loads((run_folder / "metrics.json").read_text())
        assert doc["ape_translation_m"]["rmse"] == pytest.approx(theirs["rmse"], rel=1e-12)


@pytest.mark.slow
def test_evo_on_the_kitti_files_and_evo_rpe_run(run_folder: Path, short_drives: dict[str, Path], tmp_path: Path) -> None:
    times = np.loadtxt(run_folder / "times.txt")
    gt_rows = read_kitti(run_folder / "gt_kitti.txt", times=times)
    # the simulated Boreas ground truth has a pose at every scan time: gt_kitti.txt is that ground truth
    gt = open_sequence(short_drives["boreas"]).ground_truth()
    assert gt_rows.x == pytest.approx(gt.x, abs=1e-9) and gt_rows.y == pytest.approx(gt.y, abs=1e-9)
    theirs = evo("evo_ape", ["kitti", "gt_kitti.txt", "poses_kitti.txt", "-a"], run_folder, tmp_path)
    errors = position_errors(gt_rows, read_kitti(run_folder / "poses_kitti.txt", times=times), align=True)
    assert theirs["rmse"] == pytest.approx(float(np.sqrt(np.mean(errors**2))), rel=1e-9)
    # evo_rpe's default: the translation of inv(G_i^-1 G_i+1) (P_i^-1 P_i+1) over consecutive associated pairs
    rpe = evo("evo_rpe", ["tum", "gt_tum.txt", "poses_tum.txt"], run_folder, tmp_path)
    ref, est = associate(read_tum(run_folder / "gt_tum.txt"), read_tum(run_folder / "poses_tum.txt"))
    g, p = poses_to_matrices(ref), poses_to_matrices(est)
    steps = np.linalg.inv(np.linalg.inv(g[:-1]) @ g[1:]) @ (np.linalg.inv(p[:-1]) @ p[1:])
    assert rpe["rmse"] == pytest.approx(float(np.sqrt(np.mean(np.sum(steps[:, :2, 3] ** 2, axis=1)))), rel=1e-9)
