"""Registration of a scan stream in worker processes, runs of scans per worker.

The streaming counterpart of :mod:`fdrio.pipeline.registration`, for the
radar odometry service: scans arrive one by one as messages, and each worker
process owns runs of ``run_length`` consecutive sequence numbers (whole
heading blocks, whatever scans were lost before: a restarted service or a
live stream that dropped scans renders each block as offline does, from the
block's first scan it has on). A worker decodes (a
replayed scan travels as its file stores it) and prepares each of its scans
once and registers it against the previous one it holds; when a run starts
on another worker, the scan before it is sent there too, as the partner of
the run's first pair (one scan prepared twice per run). A pair that
measures the radar's own yaw over ``radar.own_yaw_span`` scans reaches
back to a scan that another worker may have had: its message then goes
along with the pair's (:attr:`StreamTask.span_payload`), and the gyro
samples cover the span. Only the small measurements come back. Why not prepare in the workers
and register in the service: that hands every prepared image and spectrum
(3 MB) back through a pipe and leaves the registration on one core.

The pair rule is the offline one (:data:`~fdrio.pipeline.registration.MAX_LOOKBACK`
by scan sequence number, the newest readable partner), and each pair's gyro
turn is integrated from the same samples by the same
:class:`~fdrio.fusion.gyro.GyroIntegral`, so a lossless stream gives the
offline measurements.

Results are handed back in dispatch order, whatever order the workers finish in.
"""

from __future__ import annotations

import fcntl
import multiprocessing
import queue
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..config import RadarConfig
from ..datasets.base import DatasetError, RadarScan
from ..fusion.gyro import GyroIntegral
from ..messages import MessageError, Scan, decode
from ..radar.deskewed_yaw import DeskewedYaw
from ..radar.odometry import RadarMeasurement, RadarOdometry
from ..supervise import exit_with_parent
from .pairing import HEADING_BLOCK, HeldScan, ScanPairer
from .registration import MAX_LOOKBACK
from .span_scans import RecentScans, span_first_scan
from .scan_messages import radar_scan_of

#: scans per run in a stream: short, because a run's results wait for the
#: runs before it (the replay's credit window must hold workers x run_length);
#: a heading block, so that each run starts its own chain of headings
STREAM_RUN_LENGTH = HEADING_BLOCK


def credit_window(workers: int, runs: int, run_length: int = STREAM_RUN_LENGTH) -> int:
    """Unanswered scans a lossless sender should allow: ``runs`` runs per
    worker (one registering, the others queued behind it; ``stream.credit_runs``).

    Why the default is four and not the two that keep every worker fed in a
    steady state: on a small computer the services and the workers share the
    cores, and a worker the scheduler leaves out for a while holds the results
    of the other worker's runs back (they are handed back in order). With two
    runs each, the replay then waited, the fusion and the logger ran dry and a
    core idled: ``fdrio up --rate 0`` on the 2-core machine kept 1.71 to 1.77
    of its cores busy with two, 1.88 to 1.93 with four (five alternating
    pairs; the scans per second in README's Speed). The price is memory: up
    to the window's stored scans (about 1 MB each) queued at the odometry."""
    return max(1, runs) * max(1, workers) * run_length


@dataclass(frozen=True)
class StreamTask:
    """One scan message for a worker."""

    dispatch: int
    payload: bytes
    #: cartesian resolution of the run (from its init message)
    resolution: float
    #: gyro samples around the pair, (t, wz); empty: no gyro prior
    imu_t: NDArray[np.float64]
    imu_wz: NDArray[np.float64]
    #: True: only becomes the worker's previous scan (a run's seam partner)
    partner_only: bool = False
    #: a gyro-turned pair also measures the radar's own de-skewed yaw
    #: (:mod:`fdrio.radar.deskewed_yaw`): the fusion has not learned its bias yet
    own_yaw: bool = False
    #: with ``radar.own_yaw_span`` above 1, the message of the scan its span
    #: starts at, where another worker had it (empty: this worker holds it,
    #: or there is none); the gyro samples then cover the span
    span_payload: bytes = b""


@dataclass(frozen=True)
class WarmUp:
    """Build the front end for a run's resolution now (its init came), not at its first scan."""

    resolution: float


@dataclass(frozen=True)
class StreamResult:
    """What the worker made of one task (partner-only tasks give none)."""

    dispatch: int
    #: (seq, event time, imu_before) of the message; None when it was not a scan
    header: tuple[int, float, int] | None
    #: the decoded scan's timestamp (None when it could not be used)
    timestamp: float | None
    measurement: RadarMeasurement | None
    error: str


class _WorkerState:
    """One worker's radar odometry (per resolution) and the scan it holds."""

    def __init__(self, config: RadarConfig) -> None:
        self.config = config
        self._odometry: dict[float, RadarOdometry] = {}
        self._own_yaw: dict[float, DeskewedYaw] = {}
        self.previous: HeldScan | None = None
        #: the scans decoded lately by sequence number, where an own-yaw span may start
        self._held: RecentScans[RadarScan] = RecentScans(config.own_yaw_span)

    def odometry(self, resolution: float) -> RadarOdometry:
        if resolution not in self._odometry:
            self._odometry[resolution] = RadarOdometry(self.config, resolution)
        return self._odometry[resolution]

    def own_yaw(self, resolution: float) -> DeskewedYaw:
        if resolution not in self._own_yaw:
            self._own_yaw[resolution] = DeskewedYaw(self.odometry(resolution).front_end)
        return self._own_yaw[resolution]

    def handle(self, task: StreamTask) -> StreamResult | None:
        try:
            message = decode(task.payload)
        except MessageError as err:
            return StreamResult(task.dispatch, None, None, None, str(err))
        if not isinstance(message, Scan):
            return StreamResult(task.dispatch, None, None, None, f"expected a {Scan.SCHEMA} message, got {message.SCHEMA}")
        header = (message.seq, message.time, message.imu_before)
        if message.error:
            return None if task.partner_only else StreamResult(task.dispatch, header, None, None, message.error)
        odometry = self.odometry(task.resolution)
        gyro = GyroIntegral.of(task.imu_t, task.imu_wz) if task.imu_t.size else None
        pairer = ScanPairer(odometry.front_end, rotation=not (self.config.gyro_prior and gyro is not None))
        try:
            scan = radar_scan_of(message, odometry.front_end.reach)
        except DatasetError as err:  # stored bytes that do not decode
            return None if task.partner_only else StreamResult(task.dispatch, header, None, None, str(err))
        previous = self.previous
        paired = not task.partner_only and previous is not None and 0 < message.seq - previous.seq <= MAX_LOOKBACK
        turn = gyro.turn(previous.scan.timestamp, scan.timestamp) if paired and gyro is not None else None
        try:
            if paired:
                earlier, later = pairer.pair(previous, message.seq, scan, turn)
            else:
                self.previous = pairer.first(message.seq, scan)
        except ValueError as err:  # a well-formed message the front end cannot use
            return None if task.partner_only else StreamResult(task.dispatch, header, None, None, f"{Scan.SCHEMA} {message.seq}: {err}")
        self._held.keep(message.seq, scan)
        if task.partner_only:
            return None
        if not paired:
            return StreamResult(task.dispatch, header, scan.timestamp, None, "")
        try:
            measurement = odometry.register(earlier, later, turn)
        except ValueError as err:
            return StreamResult(task.dispatch, header, None, None, str(err))
        span_from = None
        if task.own_yaw and turn is not None:
            span_from = span_first_scan(self.config, message.seq, previous, self._held, lambda start: self._brought(task, start))
        if span_from is not None:
            try:
                measurement = self.own_yaw(task.resolution).measure(measurement, span_from, scan, message.seq, gyro)
            except ValueError:  # a sweep without usable timing: the gyro-turned pair stands (as offline)
                pass
        self.previous = HeldScan(message.seq, scan, later)
        return StreamResult(task.dispatch, header, later.timestamp, measurement, "")


    def _brought(self, task: StreamTask, seq: int) -> RadarScan | None:
        """Scan ``seq`` from the message the task brings (:attr:`StreamTask.span_payload`;
        None: none, another scan's, or one that does not decode: the pair stands without it)."""
        if not task.span_payload:
            return None
        try:
            message = decode(task.span_payload)
            if isinstance(message, Scan) and message.seq == seq:
                return radar_scan_of(message, self.odometry(task.resolution).front_end.reach)
        except (MessageError, DatasetError):
            pass
        return None


#: cartesian resolution a worker warms its front end at before the run's own is
#: known (the FFT plans depend on the image size only, so they carry over)
WARM_UP_RESOLUTION = 0.25
#: seconds to wait for the workers to start (spawned: each imports numpy,
#: OpenCV and FFTW first, seconds on a loaded machine)
WORKER_START_TIMEOUT_S = 60.0


def _serve(config: RadarConfig, tasks: Any, results: Any, ready: Any) -> None:
    """A worker process: warm up, say ``ready``, then tasks in, results out, until a ``None`` task."""
    exit_with_parent()
    state = _WorkerState(config)
    RadarOdometry(config, WARM_UP_RESOLUTION)  # imports, FFT plans (FFTW keeps them), then dropped: the run's own comes with its init
    ready.set()
    while (task := tasks.get()) is not None:
        if isinstance(task, WarmUp):
            state.odometry(task.resolution)
            continue
        result = state.handle(task)
        if result is not None:
            results.put(result)


#: the pipe buffer a scan's task queue asks for (Linux caps it at
#: /proc/sys/fs/pipe-max-size, 1 MiB by default): about one stored scan
TASK_PIPE_BYTES = 1 << 20


def widen_pipe(tasks: Any, size: int = TASK_PIPE_BYTES) -> bool:
    """Give a multiprocessing queue's pipe a buffer of ``size`` bytes (False
    where the system refuses or has no such call: the queue works as it is).

    Why: a scan is about 1 MB and a pipe holds 64 KiB by default, so every
    scan crossed in 16 rounds of write, wake-up and read. Measured here, 300
    MB through a spawn Queue: 2.4 ms of the sender's CPU and 3.3 of the
    receiver's per MB, against 1.4 and 1.9 with a 1 MiB pipe. The queue's
    pipe is its private ``_writer`` (CPython's since 2.6); without it nothing changes."""
    writer = getattr(tasks, "_writer", None)
    if writer is None or not hasattr(fcntl, "F_SETPIPE_SZ"):
        return False
    try:
        fcntl.fcntl(writer.fileno(), fcntl.F_SETPIPE_SZ, size)
    except OSError:  # above pipe-max-size for an unprivileged process, or not a pipe
        return False
    return True


class StreamRegistrar:
    """Dispatches scan messages to worker processes in runs and hands the
    results back in dispatch order."""

    def __init__(self, config: RadarConfig, workers: int, run_length: int = STREAM_RUN_LENGTH) -> None:
        if workers < 1 or run_length < 1:
            raise ValueError(f"need at least one worker and a run of one scan, got {workers}, {run_length}")
        self.config = config
        self.run_length = run_length
        # spawned, not forked: the service's zenoh threads must not be copied
        context = multiprocessing.get_context("spawn")
        self._results: Any = context.Queue()
        self._tasks = [context.Queue() for _ in range(workers)]
        for tasks in self._tasks:
            widen_pipe(tasks)
        self._ready = [context.Event() for _ in range(workers)]
        self._processes = [
            context.Process(target=_serve, args=(config, q, self._results, ready), daemon=True)
            for q, ready in zip(self._tasks, self._ready)
        ]
        for process in self._processes:
            process.start()
        self._dispatched = 0
        self._last_worker: int | None = None
        #: the newest dispatched scan without an error: (seq, payload, its gyro samples)
        self._partner: tuple[int, bytes, NDArray[np.float64], NDArray[np.float64]] | None = None
        #: with ``radar.own_yaw_span`` above 1, the newest scans without an
        #: error, where a span may start: seq -> (payload, time, the worker that had it)
        self._recent: RecentScans[tuple[bytes, float, int]] = RecentScans(config.own_yaw_span)
        self._done: dict[int, StreamResult] = {}
        self._next = 0

    def wait_ready(self, timeout: float = WORKER_START_TIMEOUT_S) -> bool:
        """Block until every worker has started and warmed up (False: not
        within ``timeout``). Why: a service that says it is alive before its
        workers can register makes the first scans of a live run wait a
        second or more for Python to start, or drops them."""
        deadline = time.monotonic() + timeout
        return all(ready.wait(max(0.0, deadline - time.monotonic())) for ready in self._ready)

    def warm_up(self, resolution: float) -> None:
        """Have every worker build its front end for ``resolution`` before the
        first scan arrives (tens of ms each: the first scan of a live run
        would wait for it)."""
        for tasks in self._tasks:
            tasks.put(WarmUp(resolution))

    @property
    def in_flight(self) -> int:
        """Scans dispatched and not yet handed back."""
        return self._dispatched - self._next

    def dispatch(self, seq: int, payload: bytes, resolution: float, gyro: GyroIntegral | None, span: tuple[float, float] | None,
                 usable: bool = True, own_yaw: bool = False) -> None:
        """Send one scan message (sequence number ``seq``) to its worker, with
        the gyro samples over ``span`` (its partner's and its own time) when
        there is a gyro; ``usable`` False for a message that carries an error;
        ``own_yaw``: its pair also measures the radar's own de-skewed yaw
        (over ``radar.own_yaw_span`` scans: the samples then go back to the
        span's first scan, and its message goes along where another worker had it)."""
        worker = (seq // self.run_length) % len(self._tasks)
        empty = np.zeros(0)
        start = self._recent.get(seq - self.config.own_yaw_span) if own_yaw else None  # none kept for a span of one
        span_payload = b"" if start is None or start[2] == worker else start[0]
        if start is not None and span is not None:
            span = (min(span[0], start[1]), span[1])
        imu_t, imu_wz = gyro.samples(*span) if gyro is not None and span is not None else (empty, empty)
        partner = self._partner
        if worker != self._last_worker and partner is not None and 0 < seq - partner[0] <= MAX_LOOKBACK:
            self._tasks[worker].put(StreamTask(-1, partner[1], resolution, partner[2], partner[3], partner_only=True))
        self._tasks[worker].put(StreamTask(self._dispatched, payload, resolution, imu_t, imu_wz, own_yaw=own_yaw, span_payload=span_payload))
        if usable:
            self._partner = (seq, payload, imu_t, imu_wz)
            if span is not None:  # where an own-yaw span may start (kept only for spans above one)
                self._recent.keep(seq, (payload, span[1], worker))
        self._last_worker = worker
        self._dispatched += 1

    @property
    def gyro_needed_from(self) -> float:
        """The earliest time (s) an own-yaw span may still need gyro samples from (inf: none)."""
        return min((t for _, t, _ in self._recent.values()), default=float("inf"))

    def ready(self, timeout: float = 0.0) -> list[StreamResult]:
        """The results that are next in dispatch order (waiting up to
        ``timeout`` for the first one)."""
        try:
            while True:
                result = self._results.get(timeout=timeout) if timeout > 0 and self._next not in self._done else self._results.get_nowait()
                self._done[result.dispatch] = result
                timeout = 0.0
        except queue.Empty:
            pass
        out = []
        while self._next in self._done:
            out.append(self._done.pop(self._next))
            self._next += 1
        return out

    def close(self) -> None:
        """Stop the workers (they also end by themselves if this process dies)."""
        for tasks in self._tasks:
            tasks.put(None)
        for process in self._processes:
            process.join(timeout=5.0)
            if process.is_alive():
                process.kill()
        for tasks in self._tasks:
            # what a killed worker never read must not hold this process at exit
            # (the queue's feeder thread would wait on its pipe for ever)
            tasks.cancel_join_thread()
