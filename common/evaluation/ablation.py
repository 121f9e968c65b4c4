"""The paper's ablation (Table IV) on one sequence.

Rows, as the paper numbers them:

1. Radar only: the raw registrations chained, no filter, no IMU;
2. IMU + KF: the filter on IMU samples alone;
3. Radar + KF: the filter on radar measurements alone;
4. IMU, radar and KF, without the high-pass filter and without gyro bias;
5. #4 with the gyro bias;
6. #4 with the high-pass filter;
7. #4 with both (FD-RIO);

and two yardsticks of no filter at all, scored the same way
(:mod:`fdrio.baselines`):

8. gyro heading + radar translation, the gyro bias from the standstill the
   radar sees at the start (no ground truth);
9. IMU dead reckoning, calibrated on that standstill.

Rows 1-3 use the paper's radar pipeline (high-pass filter on). The radar
front end runs once per distinct radar configuration (with and without the
high-pass filter, and, for a base with the gyro's turn, without it for the
rows that use no IMU: radar only must mean the radar's own rotation); the
filter variants re-fuse those outputs.

The "gyro bias" of rows 5 and 7 is, in the paper, a hand-tuned constant. Here
it is the value given, or else :func:`static_gyro_bias`: the mean gyro reading
while the ground truth stands still, which is what tuning against ground truth
converges to.
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..config import FdrioConfig
from ..datasets.base import ImuSeries, PoseSeries, SequenceReader
from ..pipeline.offline import refuse, run_offline
from .kitti import EvaluationError, Metrics, evaluate_trajectory


@dataclass(frozen=True)
class AblationRow:
    """One line of the table."""

    number: int
    name: str
    metrics: Metrics | None
    error: str = ""


def static_gyro_bias(imu: ImuSeries, gt: PoseSeries, max_speed: float = 0.05) -> float:
    """Mean yaw-rate reading while the ground truth stands still (speed below
    ``max_speed`` m/s); raises ValueError when it never does."""
    dt = np.diff(gt.t)
    speed = np.hypot(np.diff(gt.x), np.diff(gt.y)) / np.where(dt > 0, dt, np.inf)
    still = np.interp(imu.t, gt.t[1:], (speed < max_speed).astype(float)) > 0.99
    if still.sum() < 10:
        raise ValueError("the ground truth never stands still long enough to calibrate the gyro bias; pass --gyro-bias")
    return float(np.mean(imu.wz[still]))


def _kalman(**changes: object) -> Callable[[FdrioConfig], None]:
    def apply(config: FdrioConfig) -> None:
        config.kalman = dataclasses.replace(config.kalman, **changes)

    return apply


def _rows(gyro_bias: float) -> list[tuple[int, str, bool, Callable[[FdrioConfig], None]]]:
    """(number, name, high-pass filter, Kalman changes) of the paper's rows."""
    return [
        (1, "Radar only", True, _kalman(enabled=False)),
        (2, "IMU + KF", True, _kalman(use_radar=False, gyro_bias=0.0)),
        (3, "Radar + KF", True, _kalman(use_imu=False)),
        (4, "IMU, radar and KF", False, _kalman(gyro_bias=0.0)),
        (5, "#4 & gyro bias", False, _kalman(gyro_bias=gyro_bias)),
        (6, "#4 & HPF", True, _kalman(gyro_bias=0.0)),
        (7, "#4 & HPF & gyro bias (FD-RIO)", True, _kalman(gyro_bias=gyro_bias)),
    ]


class RadarPasses:
    """The radar front end run once per distinct radar configuration on one
    sequence; each filter variant re-fuses those outputs (no second pass of
    phase correlation for a change of the filter alone)."""

    def __init__(self, reader: SequenceReader, workers: int | None, progress: bool) -> None:
        self.reader, self.workers, self.progress = reader, workers, progress
        self._outputs: dict[tuple[str, bool], list] = {}

    def fused(self, config: FdrioConfig) -> PoseSeries:
        """The trajectory of ``config`` (its radar pass made on first use;
        the pass depends on the radar settings and, where they take the
        gyro's turn, on whether the IMU is read, and on whether the pairs
        before the first stop also measure the radar's own yaw)."""
        k = config.kalman
        key = (repr(config.radar), config.radar.gyro_prior and k.use_imu, k.radar_yaw_until_stop and k.estimate_gyro_bias)
        if key not in self._outputs:
            self._outputs[key] = run_offline(self.reader, config, workers=self.workers, progress=self.progress).radar_outputs
        return refuse(self.reader, config, self._outputs[key]).trajectory()


def scored_row(number: int, name: str, gt: PoseSeries, trajectory: PoseSeries, step: int) -> AblationRow:
    """One row: the KITTI drift of ``trajectory``, or why there is none."""
    try:
        return AblationRow(number, name, evaluate_trajectory(gt, trajectory, step=step, name=name))
    except EvaluationError as err:
        return AblationRow(number, name, None, str(err))


def run_ablation(
    reader: SequenceReader,
    base: FdrioConfig,
    *,
    step: int,
    gyro_bias: float | None = None,
    workers: int | None = None,
    progress: bool = True,
) -> tuple[list[AblationRow], float]:
    """The seven rows on one sequence, and the gyro bias used."""
    gt = reader.ground_truth()
    if gt is None:
        raise ValueError(f"{reader.root}: the ablation needs ground truth")
    if gyro_bias is None:
        imu = reader.imu()
        if imu is None:
            raise ValueError(f"{reader.root}: the ablation needs an IMU")
        gyro_bias = static_gyro_bias(imu, gt)
    passes = RadarPasses(reader, workers, progress)
    rows: list[AblationRow] = []
    for number, name, high_pass, change in _rows(gyro_bias):
        config = copy.deepcopy(base)
        config.radar.high_pass = high_pass
        change(config)
        # a row without the IMU must not take its rotations from the gyro either
        with_imu = config.kalman.enabled and config.kalman.use_imu
        config.radar.gyro_prior = base.radar.gyro_prior and with_imu
        rows.append(scored_row(number, name, gt, passes.fused(config), step))
    rows += _yardstick_rows(reader, gt, step, workers, progress, first_number=len(rows) + 1)
    return rows, gyro_bias


def _yardstick_rows(
    reader: SequenceReader, gt: PoseSeries, step: int, workers: int | None, progress: bool, first_number: int
) -> list[AblationRow]:
    """Rows 8 and 9 (see the module docstring), numbered on from the paper's."""
    from ..baselines.comparison import run_methods, yardsticks

    compared = run_methods(yardsticks(reader, workers=workers, progress=progress), gt, step)
    return [AblationRow(first_number + i, row.name, row.metrics, row.error) for i, row in enumerate(compared)]


def ablation_markdown(rows: list[AblationRow], sequence: str) -> str:
    """The table as the paper prints it: t% / deg per 100 m."""
    lines = [f"| Test | {sequence} (t% / deg/100m) |", "|---|---|"]
    for row in rows:
        cell = (
            f"{row.metrics.translation_error_percent:.2f} / {row.metrics.rotation_error_deg_per_100m:.2f}"
            if row.metrics is not None
            else f"n/a ({row.error})"
        )
        lines.append(f"| (#{row.number}) {row.name} | {cell} |")
    return "\n".join(lines)
