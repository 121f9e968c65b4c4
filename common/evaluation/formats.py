"""Trajectory files: KITTI, TUM and the Boreas odometry benchmark.

Layouts (as the public tools read them):

* KITTI (devkit, kitti-odom-eval): one pose per line, the 12 values of the top
  3x4 of the world-from-body matrix, row-major; no times. Times come from, in
  order: the ``times`` argument; a ``times.txt`` beside the file (one float
  second per line, KITTI's own sequence layout); ``reference_times`` when the
  row counts are equal (KITTI's convention: one pose per ground-truth frame,
  which is how ``fdrio evaluate`` reads a KITTI estimate). Otherwise reading
  fails and says so.
* TUM (TUM RGB-D tools, evo): ``t x y z qx qy qz qw``, seconds, world-from-body,
  ``#`` comment lines allowed.
* Boreas benchmark (pyboreas ``write_traj_file``/``read_traj_file``): file
  ``<sequence>.txt``, one row per ``radar_poses.csv`` row: the integer
  ``GPSTime`` stamp, then the 12 row-major values of ``T_rk_r0`` (the map from
  the first radar frame into radar frame k; first row identity), in the
  devkit's radar frame x forward, y right, z down. Our body frame is
  x forward, y left, z up: ``C = diag(1, -1, -1)`` turns one into the other,
  ``T_r0_rk = C inv(P0) Pk C``.

Everything here is planar: z, roll and pitch are written as zero and dropped
on reading.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..datasets.base import DatasetError, PoseSeries
from ..datasets.boreas import stamps_to_seconds
from ..geometry import wrap_angle
from .kitti import poses_to_matrices

FloatArray = NDArray[np.float64]

#: the run directory's file that ``read_trajectory`` reads for a directory
RUN_DIR_TRAJECTORY = "poses_tum.txt"
#: KITTI's per-sequence times file, looked for beside a KITTI pose file
KITTI_TIMES = "times.txt"
#: devkit radar frame (x fwd, y right, z down) from our body frame (x fwd, y left, z up)
_FLU_TO_FRD = np.diag([1.0, -1.0, -1.0, 1.0])


class TrajectoryFormatError(DatasetError):
    """A trajectory file is malformed or cannot be read as asked; names the file and line."""


# -- writing --------------------------------------------------------------
def _write_rows(path: Path, rows: list[str]) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("".join(row + "\n" for row in rows))
    return path


def _num(v: float) -> str:
    return repr(float(v))  # shortest text that reads back to the same double


def write_kitti(path: str | Path, poses: PoseSeries) -> Path:
    """KITTI pose file (12 values of the 3x4 world-from-body matrix per line)."""
    m = poses_to_matrices(poses)
    return _write_rows(Path(path), [" ".join(_num(v) for v in row[:3].reshape(12)) for row in m])


def write_tum(path: str | Path, poses: PoseSeries) -> Path:
    """TUM file ``t x y z qx qy qz qw``."""
    rows = [
        " ".join(_num(v) for v in (t, x, y, 0.0, 0.0, 0.0, np.sin(yaw / 2.0), np.cos(yaw / 2.0)))
        for t, x, y, yaw in zip(poses.t, poses.x, poses.y, poses.yaw)
    ]
    return _write_rows(Path(path), rows)


def write_boreas(path: str | Path, poses: PoseSeries) -> Path:
    """Boreas benchmark file: ``stamp`` + ``T_rk_r0`` (radar frame) per row.

    ``poses`` must carry the ``radar_poses.csv`` stamps (one per pose), e.g.
    the estimate resampled at the ground truth by
    :func:`fdrio.evaluation.kitti.match_to_ground_truth`.
    """
    if len(poses.stamps) != len(poses):
        raise TrajectoryFormatError(
            f"{path}: the Boreas benchmark file needs one radar_poses.csv stamp per pose "
            f"({len(poses)} poses, {len(poses.stamps)} stamps): resample the estimate at the ground truth first"
        )
    m = poses_to_matrices(poses)
    rel = np.linalg.inv(m[0]) @ m  # T_b0_bk
    t_r0_rk = _FLU_TO_FRD @ rel @ _FLU_TO_FRD
    t_rk_r0 = np.linalg.inv(t_r0_rk)
    rows = [
        f"{int(stamp)} " + " ".join(_num(v) for v in t[:3].reshape(12)) for stamp, t in zip(poses.stamps, t_rk_r0)
    ]
    return _write_rows(Path(path), rows)


# -- reading --------------------------------------------------------------
def _data_lines(path: Path) -> list[tuple[int, list[str]]]:
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise TrajectoryFormatError(f"{path}: trajectory file not found") from None
    except UnicodeDecodeError:
        raise TrajectoryFormatError(f"{path}: not a text trajectory file") from None
    lines = [(i + 1, line.split()) for i, line in enumerate(text.splitlines())]
    lines = [(n, fields) for n, fields in lines if fields and not fields[0].startswith("#")]
    if not lines:
        raise TrajectoryFormatError(f"{path}: no poses in the file")
    return lines


def _table(path: Path, columns: int, what: str) -> tuple[FloatArray, list[int], list[list[str]]]:
    lines = _data_lines(path)
    values = np.empty((len(lines), columns))
    for row, (n, fields) in enumerate(lines):
        if len(fields) != columns:
            raise TrajectoryFormatError(f"{path}: line {n}: expected {columns} values ({what}), got {len(fields)}")
        try:
            values[row] = [float(f) for f in fields]
        except ValueError:
            raise TrajectoryFormatError(f"{path}: line {n}: not a number in {' '.join(fields)!r}") from None
        if not np.all(np.isfinite(values[row])):
            raise TrajectoryFormatError(f"{path}: line {n}: non-finite value")
    return values, [n for n, _ in lines], [fields for _, fields in lines]


def _planar(matrices: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    return matrices[:, 0, 3].copy(), matrices[:, 1, 3].copy(), np.arctan2(matrices[:, 1, 0], matrices[:, 0, 0])


def _matrices(values12: FloatArray) -> FloatArray:
    m = np.tile(np.eye(4), (values12.shape[0], 1, 1))
    m[:, :3, :] = values12.reshape(-1, 3, 4)
    return m


def _kitti_times(path: Path, n: int, times: ArrayLike | None, reference_times: ArrayLike | None) -> FloatArray:
    if times is not None:
        t = np.asarray(times, dtype=np.float64).reshape(-1)
        source = "the times given"
    elif (path.parent / KITTI_TIMES).exists():
        source = str(path.parent / KITTI_TIMES)
        t = _table(path.parent / KITTI_TIMES, 1, "seconds")[0][:, 0]
    elif reference_times is not None and len(np.asarray(reference_times)) == n:
        return np.asarray(reference_times, dtype=np.float64).copy()
    else:
        ref = "" if reference_times is None else f" (the ground truth has {len(np.asarray(reference_times))} poses)"
        raise TrajectoryFormatError(
            f"{path}: a KITTI file has no times and {n} poses{ref}: put a {KITTI_TIMES} beside it "
            "(one time in seconds per pose) or give one pose per ground-truth pose"
        )
    if len(t) != n:
        raise TrajectoryFormatError(f"{path}: {n} poses but {len(t)} times in {source}")
    return t


def read_kitti(path: str | Path, times: ArrayLike | None = None, reference_times: ArrayLike | None = None) -> PoseSeries:
    """Read a KITTI pose file (see the module docstring for where times come from)."""
    path = Path(path)
    values, _, _ = _table(path, 12, "a row-major 3x4 pose")
    x, y, yaw = _planar(_matrices(values))
    return PoseSeries(_kitti_times(path, len(x), times, reference_times), x, y, yaw)


def read_tum(path: str | Path) -> PoseSeries:
    """Read a TUM file; yaw from the full quaternion."""
    path = Path(path)
    values, lines, _ = _table(path, 8, "t x y z qx qy qz qw")
    qx, qy, qz, qw = values[:, 4:8].T
    norm = np.sqrt(qx**2 + qy**2 + qz**2 + qw**2)
    if np.any(norm < 1e-9):
        raise TrajectoryFormatError(f"{path}: line {lines[int(np.argmin(norm))]}: zero quaternion")
    yaw = np.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy**2 + qz**2))
    return PoseSeries(values[:, 0].copy(), values[:, 1].copy(), values[:, 2].copy(), wrap_angle(yaw))


def read_boreas(path: str | Path) -> PoseSeries:
    """Read a Boreas benchmark file: poses relative to the first, in our body
    frame (x forward, y left), times from the stamps (micro- or nanoseconds)."""
    path = Path(path)
    values, lines, fields = _table(path, 13, "stamp + 12 values of T_rk_r0")
    try:
        stamps = np.array([int(f[0]) for f in fields], dtype=np.int64)
    except ValueError:
        bad = next(i for i, f in enumerate(fields) if not f[0].lstrip("-").isdigit())
        raise TrajectoryFormatError(f"{path}: line {lines[bad]}: the stamp {fields[bad][0]!r} is not an integer") from None
    t_r0_rk = np.linalg.inv(_matrices(values[:, 1:]))
    x, y, yaw = _planar(_FLU_TO_FRD @ t_r0_rk @ _FLU_TO_FRD)
    t, _ = stamps_to_seconds(stamps)
    return PoseSeries(t, x, y, yaw, stamps)


def detect_format(path: str | Path) -> str:
    """``"kitti"``, ``"tum"`` or ``"boreas"`` from the first data line's column count."""
    path = Path(path)
    n, fields = _data_lines(path)[0]
    formats = {12: "kitti", 8: "tum", 13: "boreas"}
    if len(fields) not in formats:
        raise TrajectoryFormatError(
            f"{path}: line {n}: {len(fields)} columns; expected 12 (KITTI), 8 (TUM) or 13 (Boreas benchmark)"
        )
    return formats[len(fields)]


def read_trajectory(path: str | Path, reference_times: ArrayLike | None = None) -> PoseSeries:
    """Read any trajectory: a KITTI/TUM/Boreas file (detected from its
    columns), a run directory (its ``poses_tum.txt``) or an MCAP run log
    (through :func:`fdrio.mcaplog.read_poses`). ``reference_times`` only
    serves a KITTI file without times."""
    path = Path(path)
    if path.is_dir():
        inner = path / RUN_DIR_TRAJECTORY
        if not inner.exists():
            raise TrajectoryFormatError(f"{path}: a run directory must contain {RUN_DIR_TRAJECTORY}")
        return read_tum(inner)
    if path.suffix == ".mcap":
        from .. import mcaplog  # lazily: only MCAP inputs need the MCAP stack

        return mcaplog.read_poses(path)
    readers: dict[str, Callable[[Path], PoseSeries]] = {
        "kitti": lambda p: read_kitti(p, reference_times=reference_times),
        "tum": read_tum,
        "boreas": read_boreas,
    }
    return readers[detect_format(path)](path)
