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
"""

from __future__ import annotations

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
from ..radar.deskewed_yaw import DeskewedYaw
from ..radar.odometry import PreparedScan, RadarMeasurement, RadarOdometry
from .pairing import HEADING_BLOCK, HeldScan, ScanPairer
from ..supervise import default_sigterm, exit_with_parent

#: scans per run handed to a worker: the seam's duplicate decode costs 1/RUN_LENGTH
#: (whole heading blocks, so that a run starts its own chain of headings)
RUN_LENGTH = 4 * HEADING_BLOCK
#: how far back (in selected scans) a scan looks for a readable partner
MAX_LOOKBACK = 4
#: runs each worker may be given ahead of the caller (their outcomes are a
#: few numbers per scan, so the bound is for a caller that stops early)
AHEAD_RUNS_PER_WORKER = 16

#: a worker's task: its (index, path) scans, and the scans just before them
#: where its first scan's partner may be (newest last)
Run = tuple[list[tuple[int, Path]], list[tuple[int, Path]]]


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

    def __init__(self, reader: SequenceReader, config: FdrioConfig, resolution: float, gyro: GyroIntegral | None) -> None:
        self.reader = reader
        self.odometry = RadarOdometry(config.radar, resolution)
        self.gyro = gyro
        #: the rotation parts are made per scan only where a pair may need them
        self.pairer = ScanPairer(self.odometry.front_end, rotation=not (config.radar.gyro_prior and gyro is not None))
        self.own_yaw = DeskewedYaw(self.odometry.front_end)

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

    def register_run(
        self, run: list[tuple[int, Path]], lookback: list[tuple[int, Path]], keep: int | None, own_yaw_until: float | None = None
    ) -> list[ScanOutcome]:
        """Outcomes of the scans of ``run``; ``lookback`` are the scans just
        before it (newest last), where its first scan's partner may be.
        Gyro-turned pairs ending at or before ``own_yaw_until`` (s) also get
        the radar's own de-skewed yaw where it is asked for
        (:meth:`fdrio.radar.deskewed_yaw.DeskewedYaw.measure`)."""
        partner: HeldScan | None = None
        for index, path in reversed(lookback):
            partner, _ = self._first(index, path)
            if partner is not None:
                break
        outcomes = []
        for index, path in run:
            start = time.perf_counter()
            if partner is None or index - partner.seq > MAX_LOOKBACK:
                held, error = self._first(index, path)
                outcomes.append(ScanOutcome(index, held.scan.timestamp if held else None, None, error, time.perf_counter() - start, 0.0))
                partner = held or partner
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
                if turn is not None and own_yaw_until is not None and later.timestamp <= own_yaw_until:
                    measurement = self.own_yaw.measure(measurement, partner.scan, scan, turn, index)
            except ValueError as err:  # e.g. a stamp that does not come after its partner's
                outcomes.append(ScanOutcome(index, None, None, str(err), load, time.perf_counter() - start - load))
                continue
            kept = (earlier, later) if index == keep else None
            outcomes.append(ScanOutcome(index, later.timestamp, measurement, "", load, time.perf_counter() - start - load, kept))
            partner = HeldScan(index, scan, later)
        return outcomes


_worker: _Worker | None = None


def _init_worker(reader: SequenceReader, config: FdrioConfig, resolution: float, gyro: GyroIntegral | None) -> None:
    global _worker
    exit_with_parent()  # a worker never outlives its run, even one killed with SIGKILL
    default_sigterm()
    _worker = _Worker(reader, config, resolution, gyro)


def _register_run(run: list[tuple[int, Path]], lookback: list[tuple[int, Path]], keep: int | None,
                  own_yaw_until: float | None) -> list[ScanOutcome]:
    assert _worker is not None, "worker not initialised"
    return _worker.register_run(run, lookback, keep, own_yaw_until)


def register_sequence(
    reader: SequenceReader,
    config: FdrioConfig,
    resolution: float,
    paths: list[Path],
    gyro: GyroIntegral | None,
    *,
    workers: int = 1,
    keep: int | None = None,
    own_yaw_until: float | None = None,
) -> Iterator[ScanOutcome]:
    """Outcomes of the selected scans ``paths`` (in order), registered in
    ``workers`` processes (1: in this one). ``keep`` names the scan index
    whose prepared pair is kept (the registration figure);
    ``own_yaw_until``: the pairs up to that time also measure the radar's own
    de-skewed yaw.

    With several workers they start at once, before the first outcome is
    asked for, and work up to ``AHEAD_RUNS_PER_WORKER`` runs ahead: the
    caller can meanwhile set itself up (``fdrio run``'s fusion imports
    filterpy and numba, about a second of one core that the workers would
    otherwise wait out). Close the iterator when done with it (it stops
    the workers)."""
    indexed = list(enumerate(paths))
    runs = [(indexed[s : s + RUN_LENGTH], indexed[max(0, s - MAX_LOOKBACK) : s]) for s in range(0, len(indexed), RUN_LENGTH)]
    if workers <= 1:
        return _registered_here(_Worker(reader, config, resolution, gyro), runs, keep, own_yaw_until)
    started = _registered_in_pool(reader, config, resolution, gyro, runs, workers, keep, own_yaw_until)
    next(started)  # past its start marker: the pool is up and the first runs are submitted
    return cast(Iterator[ScanOutcome], started)


def _registered_here(worker: _Worker, runs: list[Run], keep: int | None, own_yaw_until: float | None) -> Iterator[ScanOutcome]:
    for run, lookback in runs:
        yield from worker.register_run(run, lookback, keep, own_yaw_until)


def _registered_in_pool(
    reader: SequenceReader,
    config: FdrioConfig,
    resolution: float,
    gyro: GyroIntegral | None,
    runs: list[Run],
    workers: int,
    keep: int | None,
    own_yaw_until: float | None,
) -> Iterator[ScanOutcome | None]:
    """Yields None once the pool has its first runs, then the outcomes in order."""
    load_decoder_before_fork()
    pool = ProcessPoolExecutor(
        workers, mp_context=multiprocessing.get_context("fork"), initializer=_init_worker, initargs=(reader, config, resolution, gyro)
    )
    try:
        pending: deque[Future] = deque()
        queued = iter(runs)
        for run, lookback in queued:
            pending.append(pool.submit(_register_run, run, lookback, keep, own_yaw_until))
            if len(pending) >= AHEAD_RUNS_PER_WORKER * workers:
                break
        yield None
        while pending:
            outcomes = pending.popleft().result()
            for run, lookback in queued:
                pending.append(pool.submit(_register_run, run, lookback, keep, own_yaw_until))
                break
            yield from outcomes
    finally:
        pool.shutdown(cancel_futures=True)
