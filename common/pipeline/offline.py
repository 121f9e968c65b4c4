"""``fdrio run``: the same objects, in the same order, as the services.

Scans are decoded, transformed and registered in worker processes, runs of
scans at a time (:mod:`fdrio.pipeline.registration`): loading is the largest
part of the per-scan cost (paper, Section IV-D) and the pairs are independent
until the filter. The fusion stays in this process, in event order.
"""

from __future__ import annotations

import dataclasses
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

from tqdm import tqdm

from ..config import FdrioConfig
from ..datasets.base import DatasetError, InputReport, PoseSeries, SequenceReader
from ..datasets.constants import RadarGeometry
from ..datasets import constants
from ..fusion.gyro import GyroIntegral
from ..geometry import interpolate_poses
from ..radar.deskewed_yaw import OwnYawSpan, span_start, span_turn
from ..radar.odometry import PreparedScan, RadarMeasurement
from .estimator import Fusion
from .events import ImuEvent, ScanEvent, clipped_imu, sensor_events
from .registration import OwnYawHorizon, measure_own_yaw, own_yaw_useful, register_sequence

_DEFAULT_GEOMETRY: dict[str, RadarGeometry] = {
    "boreas": constants.BOREAS_OLD,
    "mulran": constants.MULRAN,
    "oxford": constants.OXFORD,
}


def cart_resolution(config: FdrioConfig, format_name: str) -> float:
    """m/px of the cartesian image: the configured value, else the dataset's default."""
    if config.radar.resolution is not None:
        return config.radar.resolution
    geometry = _DEFAULT_GEOMETRY.get(format_name)
    return geometry.cart_resolution if geometry else constants.BOREAS_OLD.cart_resolution


def initial_pose(gt: PoseSeries | None, t0: float) -> tuple[float, float, float]:
    """The first pose from ground truth (as the paper evaluates), else the origin."""
    if gt is None or len(gt) == 0:
        return (0.0, 0.0, 0.0)
    x, y, yaw = interpolate_poses(gt.t, gt.x, gt.y, gt.yaw, [t0])
    return (float(x[0]), float(y[0]), float(yaw[0]))


@dataclass
class StageTimes:
    """Seconds spent per stage, summed over the run (for the runtime table);
    the stages the workers run (loading, registration) are summed over them,
    so with several workers they can add up to more than ``wall``."""

    load_and_prepare: float = 0.0
    register: float = 0.0
    fusion: float = 0.0
    wall: float = 0.0


@dataclass
class RunResult:
    """Everything a run produced, for the writers, the metrics and the plots."""

    sequence: str
    format_name: str
    trajectory: PoseSeries
    scan_poses: PoseSeries
    ground_truth: PoseSeries | None
    measurements: list[RadarMeasurement]
    #: per used scan, in order: (the time the fusion got, the radar output or None)
    radar_outputs: list[tuple[float, RadarMeasurement | None]]
    n_scans: int
    n_imu: int
    times: StageTimes
    report: InputReport
    prepared_pair: tuple[PreparedScan, PreparedScan] | None = None
    extra: dict[str, float] = field(default_factory=dict)

    @property
    def radar_hz(self) -> float:
        """Scans per second of wall time, loading included."""
        return self.n_scans / self.times.wall if self.times.wall > 0 else 0.0


def gyro_integral(reader: SequenceReader, config: FdrioConfig, scan_events: list[ScanEvent]) -> GyroIntegral | None:
    """The gyro's integral over the radar span, when pairs take their
    rotation from it (``radar.gyro_prior``) and the sequence has an IMU."""
    if not config.radar.gyro_prior:
        return None
    imu = clipped_imu(reader, config, scan_events[0].time, scan_events[-1].time)
    return GyroIntegral.of(imu.t, imu.wz) if imu is not None and len(imu) else None


def run_offline(
    reader: SequenceReader,
    config: FdrioConfig,
    *,
    workers: int | None = None,
    progress: bool = True,
    keep_pair: int | None = None,
) -> RunResult:
    """Run the whole method on one sequence.

    The scans are registered in ``workers`` processes (default: the CPU
    count; 1 registers in this process), which hand back only measurements
    (see :mod:`fdrio.pipeline.registration`); this process fuses them with the
    IMU in event order. ``keep_pair`` keeps the prepared scans of the pair
    ending at that scan index, for the registration figure.
    """
    started = time.perf_counter()
    resolution = cart_resolution(config, reader.format_name)
    events = list(sensor_events(reader, config))
    scan_events = [e for e in events if isinstance(e, ScanEvent)]
    if len(scan_events) < 2:
        raise DatasetError(f"{reader.root}: needs at least two readable radar scans, found {len(scan_events)}")
    gt = reader.ground_truth()
    t0 = scan_events[0].time
    times = StageTimes()
    radar_outputs: list[tuple[float, RadarMeasurement | None]] = []
    paths = [e.path for e in scan_events]
    gyro = gyro_integral(reader, config, scan_events)
    workers = workers or os.cpu_count() or 1
    horizon = OwnYawHorizon() if gyro is not None and config.kalman.radar_yaw_until_stop and config.kalman.estimate_gyro_bias else None
    outcomes = register_sequence(reader, config, resolution, paths, gyro, workers=workers, keep=keep_pair, horizon=horizon)
    pair = None
    n_imu = 0
    bar = tqdm(total=len(scan_events), unit="scan", desc=reader.name, disable=not progress, leave=False)
    try:
        # built once the workers have started: its imports then overlap their first scans
        fusion = Fusion(config, t0, initial_pose(gt, t0))
        for event in events:
            if isinstance(event, ImuEvent):
                tick = time.perf_counter()
                fusion.on_imu(event)
                times.fusion += time.perf_counter() - tick
                n_imu += 1
                continue
            outcome = next(outcomes)
            times.load_and_prepare += outcome.load_seconds
            times.register += outcome.register_seconds
            if outcome.error:
                reader.report.problem(outcome.error)
            pair = outcome.kept_pair or pair
            radar_outputs.append((outcome.timestamp if outcome.timestamp is not None else event.time, outcome.measurement))
            tick = time.perf_counter()
            fusion.on_radar(*radar_outputs[-1])
            if horizon is not None and fusion.filter is not None and not fusion.filter.wants_radar_yaw:
                horizon.close_at(fusion.filter.time)  # the bias is learned: the workers stop measuring the radar's yaw
            times.fusion += time.perf_counter() - tick
            bar.update(1)
    finally:
        bar.close()
        outcomes.close()
    if horizon is not None and fusion.filter is not None:
        until = fusion.filter.radar_yaw_until
        _drop_own_yaw_after(radar_outputs, until)
        tick = time.perf_counter()
        measured = until is not None and _with_own_yaw(reader, config, resolution, paths, radar_outputs, until, gyro, workers=workers, progress=progress)
        times.register += time.perf_counter() - tick
        if measured:
            tick = time.perf_counter()
            fusion = _fused(config, events, radar_outputs, t0, gt)
            times.fusion += time.perf_counter() - tick
    times.wall = time.perf_counter() - started
    return RunResult(
        sequence=reader.name,
        format_name=reader.format_name,
        trajectory=fusion.trajectory(),
        scan_poses=fusion.scan_poses(),
        ground_truth=gt,
        measurements=[m for _, m in radar_outputs if m is not None],
        radar_outputs=radar_outputs,
        n_scans=len(scan_events),
        n_imu=n_imu,
        times=times,
        report=reader.report,
        prepared_pair=pair,
    )


def _drop_own_yaw_after(radar_outputs: list[tuple[float, RadarMeasurement | None]], until: float | None) -> None:
    """Forget, in place, the radar's own yaw the workers measured after
    ``until`` (None: on every pair), where the filter does not use it: what
    a run hands on is then the same whatever the workers' timing (the
    ablation and the filter sweeps fuse these outputs again)."""
    for i, (t, m) in enumerate(radar_outputs):
        if m is not None and m.own_wz is not None and (until is None or t > until):
            radar_outputs[i] = (t, dataclasses.replace(m, own_wz=None))


def _with_own_yaw(
    reader: SequenceReader,
    config: FdrioConfig,
    resolution: float,
    paths: list[Path],
    radar_outputs: list[tuple[float, RadarMeasurement | None]],
    until: float,
    gyro: GyroIntegral | None,
    *,
    workers: int,
    progress: bool,
) -> bool:
    """The drive started moving (``KalmanConfig.radar_yaw_until_stop``): its
    useful pairs up to ``until``, the first stop that taught the bias
    (:func:`fdrio.pipeline.registration.own_yaw_useful`), that the workers
    did not measure the radar's own yaw on get it beside them, in place in
    ``radar_outputs``; True when there were any (the caller then fuses the
    drive again). Why the workers may have missed some: they close the
    horizon at a drive's still first pair by their own rule, taking it for
    a parked start that teaches the bias before the car moves; a filter
    that learns nothing there (``stationary_hold_at_start`` off and a
    standstill shorter than ``stationary_hold_after_s``) still wants the
    radar's yaw, and only it knows (see :class:`OwnYawHorizon`)."""
    index_at = {t: i for i, (t, _) in enumerate(radar_outputs)}  # a pair's t_prev is its partner's time
    jobs = []
    for i, (t, m) in enumerate(radar_outputs):
        if m is None or m.own_wz is not None or t > until or m.t_prev not in index_at or not own_yaw_useful(config, m, i):
            continue
        start = span_start(config.radar, i, index_at[m.t_prev])  # its partner, or its span's first scan
        if start is not None and (start == index_at[m.t_prev] or span_turn(config.radar, m, radar_outputs[start][0], gyro) is not None):
            jobs.append((i, paths[start], paths[i], m))
    if not jobs:
        return False
    with tqdm(total=len(jobs), unit="pair", desc=f"{reader.name}: radar yaw before the first stop", disable=not progress, leave=False) as bar:
        for results in measure_own_yaw(reader, config, resolution, jobs, gyro, workers=workers):
            for i, measurement in results:
                radar_outputs[i] = (radar_outputs[i][0], measurement)
            bar.update(len(results))
    return True


def own_yaw_throughout(reader: SequenceReader, config: FdrioConfig, run: RunResult, *, workers: int | None = None,
                       progress: bool = True) -> list[OwnYawSpan]:
    """Every pair of ``run`` (made with ``config`` on ``reader``) that
    measures the radar's own yaw by ``config``'s rules, after a stop too,
    with its span: what ``fdrio noise`` measures that yaw's error on. Why
    after the stops as well: a drive that starts parked measures it nowhere,
    and the error of the yaw a drive that never stops leans on is a
    property of the radar, not of where the stops fall."""
    scan_events = [e for e in sensor_events(reader, config) if isinstance(e, ScanEvent)]
    gyro = gyro_integral(reader, config, scan_events)
    if gyro is None:
        return []
    outputs = list(run.radar_outputs)
    paths = [e.path for e in scan_events]
    _with_own_yaw(reader, config, cart_resolution(config, reader.format_name), paths, outputs, float("inf"), gyro,
                  workers=workers or os.cpu_count() or 1, progress=progress)
    index_at = {t: i for i, (t, _) in enumerate(outputs)}
    spans = []
    for i, (_, m) in enumerate(outputs):
        if m is None or m.own_wz is None or m.t_prev not in index_at:
            continue
        start = span_start(config.radar, i, index_at[m.t_prev])
        turn = gyro.turn(outputs[start][0], m.t) if start is not None else None
        if turn is not None:
            spans.append((outputs[start][0], turn, m))
    return spans


def _fused(config: FdrioConfig, events: list[ImuEvent | ScanEvent], radar_outputs: list[tuple[float, RadarMeasurement | None]],
           t0: float, gt: PoseSeries | None) -> Fusion:
    """A fusion fed ``events`` in order, each scan with its radar output."""
    fusion = Fusion(config, t0, initial_pose(gt, t0))
    for event in events:
        if isinstance(event, ImuEvent):
            fusion.on_imu(event)
        else:
            fusion.on_radar(*radar_outputs[event.seq])
    return fusion


def refuse(reader: SequenceReader, config: FdrioConfig, radar_outputs: list[tuple[float, RadarMeasurement | None]]) -> Fusion:
    """Run only the fusion again over a run's radar outputs, with another
    Kalman configuration (same radar configuration and skip): the ablation's
    filter variants cost no second pass of phase correlation."""
    events = list(sensor_events(reader, config))
    scan_events = [e for e in events if isinstance(e, ScanEvent)]
    if len(scan_events) != len(radar_outputs):
        raise ValueError(f"{reader.root}: {len(radar_outputs)} radar outputs for {len(scan_events)} scans: not the same scan selection")
    return _fused(config, events, radar_outputs, scan_events[0].time, reader.ground_truth())
