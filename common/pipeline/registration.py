"""Radar registration of a whole sequence, split into runs of scans for worker processes.

Why runs of scans: a pair needs only its two scans and the gyro's turn
between them (:class:`fdrio.radar.odometry.RadarOdometry` keeps no other
state), so the pairs are independent until the filter. Each worker takes a
contiguous run of scans, decodes and prepares each once, and registers the
pairs inside it; the pair that straddles the seam with the previous run costs
one scan decoded twice. Only the small measurements come back to the main
process, which does nothing but fuse: both cores do radar work, and no image
is ever pickled.

One rule decides every pair, whoever registers it: a scan is registered
against the newest readable scan among the ``MAX_LOOKBACK`` before it
(unreadable scans are skipped and reported); with none there, it starts a new
chain (no measurement, as the first scan). The serial run (one worker) is the
same function over the same runs, so both give the same measurements.

A drive that starts moving also wants the radar's own de-skewed yaw on some
pairs until its first stop has taught the gyro bias
(``KalmanConfig.radar_yaw_until_stop``). The workers measure it while they
hold the pair's two scans, up to an :class:`OwnYawHorizon` that the fusion
closes when the bias is learned; a drive whose first pair stands still
closes it at once (it learns its bias before it moves). Workers run ahead
of the fusion, so they may measure a few pairs past the horizon: the
caller drops those (:func:`own_yaw_useful`), and measures any pair before
it that they missed (:func:`measure_own_yaw`). A measurement reaches back
``radar.own_yaw_span`` scans (:func:`fdrio.radar.deskewed_yaw.span_start`):
the worker keeps that many of its run's scans, and decodes again the few
before its run that its first measurements reach (two a run for the
default's span of eight and every fourth pair), only before the horizon.
"""

from __future__ import annotations

import functools
import math
import multiprocessing
import time
from collections import deque
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator, cast

from ..config import FdrioConfig
from ..datasets.base import DatasetError, RadarScan, SequenceReader
from ..datasets.png import load_decoder_before_fork
from ..fusion.gyro import GyroIntegral
from ..radar.deskewed_yaw import DeskewedYaw, own_yaw_wanted
from ..radar.odometry import PreparedScan, RadarMeasurement, RadarOdometry
from .pairing import HEADING_BLOCK, HeldScan, ScanPairer
from .span_scans import RecentScans, span_first_scan
from ..supervise import default_sigterm, exit_with_parent

#: scans per run handed to a worker: the seam's duplicate decode costs 1/RUN_LENGTH
#: (whole heading blocks, so that a run starts its own chain of headings)
RUN_LENGTH = 4 * HEADING_BLOCK
#: how far back (in selected scans) a scan looks for a readable partner
MAX_LOOKBACK = 4
#: runs each worker may be given ahead of the caller (their outcomes are a
#: few numbers per scan, so the bound is for a caller that stops early)
AHEAD_RUNS_PER_WORKER = 16

#: the longest a worker waits for the drive's first pair (:class:`OwnYawHorizon`),
#: seconds: that worker decodes and registers two scans first, tens of ms
FIRST_PAIR_WAIT_S = 5.0

#: pairs per task of the own-yaw pass (each decodes its two scans)
OWN_YAW_CHUNK = 8

#: a pair of the own-yaw pass: the later scan's index, the files of the scan
#: its own yaw is measured from (its partner, or its span's first:
#: ``radar.own_yaw_span``) and of the later scan, and the pair's gyro-turned measurement
OwnYawJob = tuple[int, Path, Path, RadarMeasurement]

#: a worker's task: its (index, path) scans, and the scans just before them
#: where its first scan's partner may be (newest last)
Run = tuple[list[tuple[int, Path]], list[tuple[int, Path]]]


def own_yaw_useful(config: FdrioConfig, measurement: RadarMeasurement, index: int) -> bool:
    """Whether the pair of ``measurement`` (ending at scan ``index``) measures
    the radar's own yaw (:func:`~fdrio.radar.deskewed_yaw.own_yaw_wanted`)
    and moves: the filter fuses it only on a moving pair."""
    if not own_yaw_wanted(config.radar, measurement, index):
        return False
    return math.hypot(measurement.vx, measurement.vy) >= config.kalman.stationary_speed


class OwnYawHorizon:
    """The time after which the workers stop measuring the radar's own yaw
    while they register: shared memory, made before the workers fork, so
    the fusion in the main process can close it while they run.

    Whether the drive's first pair stands still is known only to the worker
    that registers it, and the others start at the same time on later runs:
    they wait for that verdict (:meth:`wait_for_the_first_pair`) before
    their first measurement, or a parked drive's other workers could measure
    pairs it never wanted, as fast as that worker is slow."""

    def __init__(self) -> None:
        context = multiprocessing.get_context("fork")
        self._until = context.RawValue("d", math.inf)
        self._first_pair_seen = context.RawValue("b", 0)

    @property
    def until(self) -> float:
        """Pairs ending after this time (s) do not measure it."""
        return float(self._until.value)

    def close_at(self, t: float) -> None:
        """No pair after ``t`` needs it (it only ever moves earlier)."""
        if t < self._until.value:
            self._until.value = t

    def first_pair_seen(self) -> None:
        """The worker of the drive's first run has seen its first pair (and
        closed the horizon there if it stood still), or ended its run with none."""
        self._first_pair_seen.value = 1

    def wait_for_the_first_pair(self, timeout: float = FIRST_PAIR_WAIT_S) -> bool:
        """Until :meth:`first_pair_seen`, at most ``timeout`` seconds (a
        first run that is slow to decode must not stall the others for
        long); whether it was seen."""
        deadline = time.monotonic() + timeout
        while not self._first_pair_seen.value and time.monotonic() < deadline:
            time.sleep(0.001)
        return bool(self._first_pair_seen.value)


@dataclass(frozen=True)
class ScanOutcome:
    """What registration made of one selected scan."""

    index: int
    #: the decoded scan's timestamp, or None when it could not be read
    timestamp: float | None
    #: the pair ending at this scan (None: first of a chain, or unreadable)
    measurement: RadarMeasurement | None
    #: why the scan could not be read ("" when it could)
    error: str
    #: seconds spent decoding and preparing this scan, and registering its pair
    load_seconds: float
    register_seconds: float
    #: the prepared pair ending here, when this was the pair asked to be kept
    kept_pair: tuple[PreparedScan, PreparedScan] | None = field(default=None, compare=False)


class _Worker:
    """A reader and a radar odometry of one process (FFTW plans are per process)."""

    def __init__(self, reader: SequenceReader, config: FdrioConfig, resolution: float, gyro: GyroIntegral | None,
                 horizon: OwnYawHorizon | None = None) -> None:
        self.reader = reader
        self.config = config
        self.odometry = RadarOdometry(config.radar, resolution)
        self.gyro = gyro
        #: with one, pairs up to it also measure the radar's own yaw
        self.horizon = horizon
        #: this process knows the verdict on the drive's first pair (see :class:`OwnYawHorizon`)
        self._first_pair_known = False
        #: the rotation parts are made per scan only where a pair may need them
        self.pairer = ScanPairer(self.odometry.front_end, rotation=not (config.radar.gyro_prior and gyro is not None))
        #: the current run's decoded scans (the last ``radar.own_yaw_span``,
        #: where the own yaw is measured), and the files of the scans before
        #: it: where a span's first scan comes from
        self._held: RecentScans[RadarScan] = RecentScans(1)
        self._before: dict[int, Path] = {}

    @functools.cached_property
    def own_yaw(self) -> DeskewedYaw:
        """Made on first use: only the own-yaw pass needs it (its de-skewer's
        pixel grids are three image-sized arrays)."""
        return DeskewedYaw(self.odometry.front_end)

    def decode(self, path: Path) -> tuple[RadarScan | None, str]:
        try:
            return self.reader.read_scan(path, self.odometry.front_end.reach), ""
        except DatasetError as err:
            return None, str(err)

    def turn(self, earlier: HeldScan, later: RadarScan) -> float | None:
        return self.gyro.turn(earlier.scan.timestamp, later.timestamp) if self.gyro is not None else None

    def _first(self, index: int, path: Path) -> tuple[HeldScan | None, str]:
        """The scan at ``path`` prepared with no partner (None and why, when it cannot be used)."""
        scan, error = self.decode(path)
        if scan is None:
            return None, error
        try:
            return self.pairer.first(index, scan), ""
        except ValueError as err:  # decoded, but not a usable sweep (too few azimuths, ...)
            return None, f"{path}: {err}"

    def register_run(self, run: list[tuple[int, Path]], lookback: list[tuple[int, Path]], keep: int | None) -> list[ScanOutcome]:
        """Outcomes of the scans of ``run``; ``lookback`` are the scans just
        before it (newest last), where its first scan's partner may be
        (the last ``MAX_LOOKBACK``) and its first pairs' own-yaw spans start."""
        partner: HeldScan | None = None
        self._held = RecentScans(self.config.radar.own_yaw_span if self.horizon is not None else 1)
        self._before = dict(lookback)
        for index, path in reversed(lookback[-MAX_LOOKBACK:]):
            partner, _ = self._first(index, path)
            if partner is not None:
                self._held.keep(partner.seq, partner.scan)
                break
        outcomes = []
        for index, path in run:
            start = time.perf_counter()
            if partner is None or index - partner.seq > MAX_LOOKBACK:
                held, error = self._first(index, path)
                outcomes.append(ScanOutcome(index, held.scan.timestamp if held else None, None, error, time.perf_counter() - start, 0.0))
                partner = held or partner
                if held is not None:
                    self._held.keep(index, held.scan)
                continue
            scan, error = self.decode(path)
            if scan is None:
                outcomes.append(ScanOutcome(index, None, None, error, time.perf_counter() - start, 0.0))
                continue
            turn = self.turn(partner, scan)
            try:
                earlier, later = self.pairer.pair(partner, index, scan, turn)
            except ValueError as err:  # decoded, but not a usable sweep (too few azimuths, ...)
                outcomes.append(ScanOutcome(index, None, None, f"{path}: {err}", time.perf_counter() - start, 0.0))
                continue
            load = time.perf_counter() - start
            try:
                measurement = self.odometry.register(earlier, later, turn)
            except ValueError as err:  # e.g. a stamp that does not come after its partner's
                outcomes.append(ScanOutcome(index, None, None, str(err), load, time.perf_counter() - start - load))
                continue
            if self.horizon is not None:
                measurement = self._with_own_yaw(measurement, partner, scan, index, first=not lookback and not any(o.measurement for o in outcomes))
            kept = (earlier, later) if index == keep else None
            outcomes.append(ScanOutcome(index, later.timestamp, measurement, "", load, time.perf_counter() - start - load, kept))
            partner = HeldScan(index, scan, later)
            self._held.keep(index, scan)
        if self.horizon is not None and not lookback:
            self.horizon.first_pair_seen()  # the drive's first run, even one with no pair
        return outcomes

    def _before_the_run(self, index: int) -> RadarScan | None:
        """Scan ``index`` of the files before the run, decoded (None: not there, or unreadable)."""
        return self.decode(self._before[index])[0] if index in self._before else None

    def _with_own_yaw(self, measurement: RadarMeasurement, partner: HeldScan, later: RadarScan, index: int, first: bool) -> RadarMeasurement:
        """The gyro-turned ``measurement`` with the radar's own yaw beside it
        when it is useful and before the horizon; the drive's ``first`` pair,
        standing still, closes the horizon (a parked start learns its bias
        before it moves: see the module's docstring)."""
        assert self.horizon is not None
        if first:
            if measurement.accepted and math.hypot(measurement.vx, measurement.vy) < self.config.kalman.stationary_speed:
                self.horizon.close_at(measurement.t_prev)
            self.horizon.first_pair_seen()
            self._first_pair_known = True
        if not own_yaw_useful(self.config, measurement, index):
            return measurement
        if not self._first_pair_known:
            self.horizon.wait_for_the_first_pair()
            self._first_pair_known = True
        if measurement.t > self.horizon.until:
            return measurement
        earlier = span_first_scan(self.config.radar, index, partner, self._held, self._before_the_run)
        return measurement if earlier is None else self._own_yaw_measured(measurement, earlier, later, index)

    def _own_yaw_measured(self, measurement: RadarMeasurement, earlier: RadarScan, later: RadarScan, index: int) -> RadarMeasurement:
        """``measurement`` with the radar's own yaw from ``earlier`` (the
        pair's first scan, or its span's: ``radar.own_yaw_span``) to ``later``."""
        try:
            return self.own_yaw.measure(measurement, earlier, later, index, self.gyro)
        except ValueError:  # a sweep without usable timing: the gyro-turned pair stands
            return measurement

    def measure_own_yaw(self, jobs: list[OwnYawJob]) -> list[tuple[int, RadarMeasurement]]:
        """Each job's measurement with the radar's own de-skewed yaw beside it
        (:meth:`fdrio.radar.deskewed_yaw.DeskewedYaw.measure`); a scan that no
        longer decodes leaves its measurement as it was."""
        out = []
        for index, earlier_path, later_path, measurement in jobs:
            (earlier, _), (later, _) = self.decode(earlier_path), self.decode(later_path)
            if earlier is not None and later is not None:
                measurement = self._own_yaw_measured(measurement, earlier, later, index)
            out.append((index, measurement))
        return out


_worker: _Worker | None = None


def _init_worker(reader: SequenceReader, config: FdrioConfig, resolution: float, gyro: GyroIntegral | None,
                 horizon: OwnYawHorizon | None) -> None:
    global _worker
    exit_with_parent()  # a worker never outlives its run, even one killed with SIGKILL
    default_sigterm()
    _worker = _Worker(reader, config, resolution, gyro, horizon)


def _register_run(run: list[tuple[int, Path]], lookback: list[tuple[int, Path]], keep: int | None) -> list[ScanOutcome]:
    assert _worker is not None, "worker not initialised"
    return _worker.register_run(run, lookback, keep)


def _measure_own_yaw(jobs: list[OwnYawJob]) -> list[tuple[int, RadarMeasurement]]:
    assert _worker is not None, "worker not initialised"
    return _worker.measure_own_yaw(jobs)


def measure_own_yaw(
    reader: SequenceReader, config: FdrioConfig, resolution: float, jobs: list[OwnYawJob], gyro: GyroIntegral | None, *, workers: int = 1
) -> Iterator[list[tuple[int, RadarMeasurement]]]:
    """``fdrio run``'s second pass over a drive that started moving: the
    radar's own de-skewed yaw beside each job's gyro-turned measurement, for
    the pairs before the first stop that the registration's workers did not
    measure (they closed the horizon at a still first pair whose standstill
    taught the filter nothing: see :mod:`fdrio.pipeline.offline`),
    in ``workers`` processes (1: this one), a chunk of results at a time, in
    order (for a progress bar). Why from the first pass's measurements: the
    pair's translation and turn are already known, so only its two scans are
    decoded again, and only for the pairs measured."""
    chunks = [jobs[s : s + OWN_YAW_CHUNK] for s in range(0, len(jobs), OWN_YAW_CHUNK)]
    if workers <= 1 or len(chunks) <= 1:
        worker = _Worker(reader, config, resolution, gyro)
        yield from (worker.measure_own_yaw(chunk) for chunk in chunks)
        return
    load_decoder_before_fork()
    with ProcessPoolExecutor(
        workers, mp_context=multiprocessing.get_context("fork"), initializer=_init_worker, initargs=(reader, config, resolution, gyro, None)
    ) as pool:
        yield from pool.map(_measure_own_yaw, chunks)


def register_sequence(
    reader: SequenceReader,
    config: FdrioConfig,
    resolution: float,
    paths: list[Path],
    gyro: GyroIntegral | None,
    *,
    workers: int = 1,
    keep: int | None = None,
    horizon: OwnYawHorizon | None = None,
) -> Iterator[ScanOutcome]:
    """Outcomes of the selected scans ``paths`` (in order), registered in
    ``workers`` processes (1: in this one). ``keep`` names the scan index
    whose prepared pair is kept (the registration figure); with a
    ``horizon``, the useful pairs before it also measure the radar's own yaw.

    With several workers they start at once, before the first outcome is
    asked for, and work up to ``AHEAD_RUNS_PER_WORKER`` runs ahead: the
    caller can meanwhile set itself up (``fdrio run``'s fusion imports
    filterpy and numba, about a second of one core that the workers would
    otherwise wait out). Close the iterator when done with it (it stops
    the workers)."""
    indexed = list(enumerate(paths))
    back = max(MAX_LOOKBACK, config.radar.own_yaw_span if horizon is not None else 0)
    runs = [(indexed[s : s + RUN_LENGTH], indexed[max(0, s - back) : s]) for s in range(0, len(indexed), RUN_LENGTH)]
    if workers <= 1:
        return _registered_here(_Worker(reader, config, resolution, gyro, horizon), runs, keep)
    started = _registered_in_pool((reader, config, resolution, gyro, horizon), runs, workers, keep)
    next(started)  # past its start marker: the pool is up and the first runs are submitted
    return cast(Iterator[ScanOutcome], started)


def _registered_here(worker: _Worker, runs: list[Run], keep: int | None) -> Iterator[ScanOutcome]:
    for run, lookback in runs:
        yield from worker.register_run(run, lookback, keep)


def _registered_in_pool(worker_args: tuple, runs: list[Run], workers: int, keep: int | None) -> Iterator[ScanOutcome | None]:
    """Yields None once the pool has its first runs, then the outcomes in
    order; each process makes its own worker of ``worker_args`` (those of
    :func:`_init_worker`: its FFTW plans are its own)."""
    load_decoder_before_fork()
    pool = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("fork"), initializer=_init_worker, initargs=worker_args)
    try:
        pending: deque[Future] = deque()
        queued = iter(runs)
        for run, lookback in queued:
            pending.append(pool.submit(_register_run, run, lookback, keep))
            if len(pending) >= AHEAD_RUNS_PER_WORKER * workers:
                break
        yield None
        while pending:
            outcomes = pending.popleft().result()
            for run, lookback in queued:
                pending.append(pool.submit(_register_run, run, lookback, keep))
                break
            yield from outcomes
    finally:
        pool.shutdown(cancel_futures=True)
