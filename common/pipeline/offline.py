"""``fdrio run`` in one process: the same objects, in the same order, as the services.

Scans are decoded and transformed (polar -> cartesian, FFTs) in a pool of
worker processes ahead of the filter, because loading is the largest part of
the per-scan cost (paper, Section IV-D); registration and fusion stay in this
process, in event order.
"""

from __future__ import annotations

import multiprocessing
import os
import time
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

from tqdm import tqdm

from ..config import FdrioConfig
from ..datasets.base import DatasetError, InputReport, PoseSeries, SequenceReader
from ..datasets.constants import RadarGeometry
from ..datasets import constants
from ..geometry import interpolate_poses
from ..radar.odometry import PreparedScan, RadarFrontEnd, RadarMeasurement, RadarOdometry
from .estimator import Fusion
from .events import ImuEvent, ScanEvent, sensor_events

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
    """Seconds spent per stage, summed over the run (for the runtime table)."""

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


# --- worker side: one reader and one front end per process -----------------
_worker: tuple[SequenceReader, RadarFrontEnd] | None = None


def _init_worker(reader: SequenceReader, config: FdrioConfig, resolution: float) -> None:
    global _worker
    _worker = (reader, RadarFrontEnd(config.radar, resolution))


def _load_and_prepare(path: Path) -> tuple[PreparedScan | None, str, float]:
    """Decode and transform one scan; errors come back as text, not exceptions,
    so one bad file never stops the pool."""
    assert _worker is not None
    reader, front_end = _worker
    start = time.perf_counter()
    try:
        prepared = front_end.prepare(reader.read_scan(path))
    except DatasetError as err:
        return None, str(err), time.perf_counter() - start
    return prepared, "", time.perf_counter() - start


def _submit_ahead(pool: ProcessPoolExecutor | None, paths: list[Path], depth: int):
    """Yield the prepared scans in order, keeping ``depth`` of them in flight."""
    if pool is None:
        for path in paths:
            yield _load_and_prepare(path)
        return
    pending: list[Future] = []
    for path in paths:
        pending.append(pool.submit(_load_and_prepare, path))
        if len(pending) > depth:
            yield pending.pop(0).result()
    for future in pending:
        yield future.result()


def run_offline(
    reader: SequenceReader,
    config: FdrioConfig,
    *,
    workers: int | None = None,
    progress: bool = True,
    keep_pair: int | None = None,
) -> RunResult:
    """Run the whole method on one sequence.

    ``workers`` scan-preparation processes (default: the CPU count; 1 runs
    everything in this process). ``keep_pair`` keeps the prepared scans of the
    pair ending at that scan index, for the registration figure.
    """
    started = time.perf_counter()
    resolution = cart_resolution(config, reader.format_name)
    events = list(sensor_events(reader, config))
    scan_events = [e for e in events if isinstance(e, ScanEvent)]
    if len(scan_events) < 2:
        raise DatasetError(f"{reader.root}: needs at least two readable radar scans, found {len(scan_events)}")
    gt = reader.ground_truth()
    t0 = scan_events[0].time
    fusion = Fusion(config, t0, initial_pose(gt, t0))
    times = StageTimes()
    measurements: list[RadarMeasurement] = []
    radar_outputs: list[tuple[float, RadarMeasurement | None]] = []
    n_workers = workers or os.cpu_count() or 1
    pool = None
    if n_workers > 1:
        pool = ProcessPoolExecutor(
            n_workers,
            mp_context=multiprocessing.get_context("fork"),
            initializer=_init_worker,
            initargs=(reader, config, resolution),
        )
    else:
        _init_worker(reader, config, resolution)
    # created after the fork, so no FFTW plan is shared with the workers
    odometry = RadarOdometry(config.radar, resolution)
    prepared_stream = _submit_ahead(pool, [e.path for e in scan_events], depth=2 * n_workers)
    previous: PreparedScan | None = None
    pair = None
    n_imu = 0
    bar = tqdm(total=len(scan_events), unit="scan", desc=reader.name, disable=not progress, leave=False)
    try:
        for event in events:
            if isinstance(event, ImuEvent):
                tick = time.perf_counter()
                fusion.on_imu(event)
                times.fusion += time.perf_counter() - tick
                n_imu += 1
                continue
            prepared, error, seconds = next(prepared_stream)
            times.load_and_prepare += seconds
            measurement = None
            if prepared is None:
                reader.report.problem(error)
            else:
                tick = time.perf_counter()
                measurement = odometry.push(prepared)
                times.register += time.perf_counter() - tick
                if measurement is not None:
                    measurements.append(measurement)
                if keep_pair is not None and event.seq == keep_pair and previous is not None:
                    pair = (previous, prepared)
                previous = prepared
            radar_outputs.append((prepared.timestamp if prepared is not None else event.time, measurement))
            tick = time.perf_counter()
            fusion.on_radar(*radar_outputs[-1])
            times.fusion += time.perf_counter() - tick
            bar.update(1)
    finally:
        bar.close()
        if pool is not None:
            pool.shutdown(cancel_futures=True)
    times.wall = time.perf_counter() - started
    return RunResult(
        sequence=reader.name,
        format_name=reader.format_name,
        trajectory=fusion.trajectory(),
        scan_poses=fusion.scan_poses(),
        ground_truth=gt,
        measurements=measurements,
        radar_outputs=radar_outputs,
        n_scans=len(scan_events),
        n_imu=n_imu,
        times=times,
        report=reader.report,
        prepared_pair=pair,
    )


def refuse(reader: SequenceReader, config: FdrioConfig, radar_outputs: list[tuple[float, RadarMeasurement | None]]) -> Fusion:
    """Run only the fusion again over a run's radar outputs, with another
    Kalman configuration (same radar configuration and skip): the ablation's
    filter variants cost no second pass of phase correlation."""
    events = list(sensor_events(reader, config))
    scan_events = [e for e in events if isinstance(e, ScanEvent)]
    if len(scan_events) != len(radar_outputs):
        raise ValueError(f"{reader.root}: {len(radar_outputs)} radar outputs for {len(scan_events)} scans: not the same scan selection")
    fusion = Fusion(config, scan_events[0].time, initial_pose(reader.ground_truth(), scan_events[0].time))
    for event in events:
        if isinstance(event, ImuEvent):
            fusion.on_imu(event)
        else:
            fusion.on_radar(*radar_outputs[event.seq])
    return fusion
