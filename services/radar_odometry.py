"""The radar odometry service: scans in, one radar measurement per scan out.

Decoding the message and the per-scan transform (polar -> cartesian, FFTs:
:meth:`RadarFrontEnd.prepare`) run in a pool of worker processes, so both cores
work; the results are taken back in scan order and registered
(:meth:`RadarOdometry.push`, stateful) in this process, exactly as
``fdrio run`` does. Every scan gets an ``odom/radar`` message: a measurement,
or an explicit "none" (first scan, unreadable scan), so the fusion service
and the replay's credit window account for every sequence number.

Lossless mode reads every scan in order; live mode keeps only the newest scan
waiting (a ring of one) and counts the sequence numbers it never saw.
"""

from __future__ import annotations

import multiprocessing
import sys
import threading
import time
from collections import deque
from concurrent.futures import Future, ProcessPoolExecutor

from fdrio.bus import Bus, BusSettings, Inbox, Latest, PeerWatch, peer_limit, stop_on_signals
from fdrio.config import FdrioConfig, RadarConfig
from fdrio.datasets.base import RadarScan
from fdrio.messages import Eos, Init, MessageError, OdomRadar, Scan, decode
from fdrio.radar.odometry import PreparedScan, RadarFrontEnd, RadarMeasurement, RadarOdometry
from fdrio.supervise import exit_with_parent

# --- worker side ---------------------------------------------------------------
_front_ends: dict[float, RadarFrontEnd] = {}


def _prepare(payload: bytes, config: RadarConfig, resolution: float) -> tuple[tuple[int, float, int] | None, PreparedScan | None, str]:
    """Decode one scan message and transform it; problems come back as text,
    so one bad message never stops the pool.

    Returns ((seq, time, imu_before) or None if rejected, the prepared scan or
    None, the error)."""
    try:
        message = decode(payload)
    except MessageError as err:
        return None, None, str(err)
    if not isinstance(message, Scan):
        return None, None, f"expected a {Scan.SCHEMA} message, got {message.SCHEMA}"
    header = (message.seq, message.time, message.imu_before)
    if message.error:
        return header, None, message.error
    if resolution not in _front_ends:
        _front_ends[resolution] = RadarFrontEnd(config, resolution)
    scan = RadarScan(
        message.t, message.azimuth_times, message.azimuths, message.power,
        message.range_resolution, message.range_offset, message.source,
    )
    try:
        return header, _front_ends[resolution].prepare(scan), ""
    except ValueError as err:  # a well-formed message the front end cannot use (too few azimuths, ...)
        return header, None, f"{Scan.SCHEMA} {message.seq}: {err}"


# --- service side ----------------------------------------------------------------
def _output(
    header: tuple[int, float, int], prepared: PreparedScan | None, measurement: RadarMeasurement | None, error: str, latency: float
) -> OdomRadar:
    """The message for one scan, stamped as ``fdrio run`` stamps its fusion step."""
    seq, event_time, imu_before = header
    if measurement is None:
        t = prepared.timestamp if prepared is not None else event_time
        return OdomRadar(seq, t, "none", imu_before, latency=latency, error=error)
    r = measurement.registration
    return OdomRadar(
        seq, measurement.t, "measurement", imu_before, measurement.t_prev,
        measurement.vx, measurement.vy, measurement.wz, measurement.quality, measurement.accepted,
        r.dx, r.dy, r.dyaw, r.quality, latency,
    )


def run(config: FdrioConfig, settings: BusSettings, *, stop: threading.Event | None = None) -> int:
    """Serve until the replay's end of stream (then publish ours) or a signal."""
    stop = stop or stop_on_signals()
    stream = config.stream
    workers = max(1, stream.workers)
    # spawned (not forked): the zenoh session's threads must not be copied
    pool = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"), initializer=exit_with_parent)
    try:
        bus = Bus(settings, stream.vehicle, "radar_odometry", stream.mode)
        try:
            control = bus.inbox(bus.keys.init, bus.keys.eos)
            # lossless: scans queue behind init in the same FIFO, in order;
            # live: only the newest scan waits
            scans: Inbox | Latest = control if stream.mode == "lossless" else Latest()
            bus.subscribe(bus.keys.scan, scans.push)
            out = bus.publisher(bus.keys.odom_radar)
            eos_pub = bus.publisher(bus.keys.eos, control=True)
            bus.announce()
            bus.start_status()
            loop = _Loop(config, bus, pool, out, depth=2 * workers if stream.mode == "lossless" else workers)
            loop.resume()
            loop.serve(control, scans, stop, bus.watch(["replay"], peer_limit(stream)))
            interrupted = stop.is_set()
            eos_pub.put(Eos(0, time.time(), "radar_odometry", {"odom": out.sent, "dropped": loop.dropped, "rejected": loop.rejected}))
            bus.stats.state = "stopped" if interrupted else "done"
        finally:
            bus.close()
    finally:
        pool.shutdown(cancel_futures=True)
    return 130 if interrupted else 0


class _Loop:
    """The service loop's state: the init, the in-order futures, the counters."""

    def __init__(self, config: FdrioConfig, bus: Bus, pool: ProcessPoolExecutor, out, depth: int) -> None:
        self.config, self.bus, self.pool, self.out, self.depth = config, bus, pool, out, depth
        self.resolution: float | None = None
        self.odometry: RadarOdometry | None = None
        self.pending: deque[tuple[Future, float]] = deque()
        self.early: list[bytes] = []
        self.last_seq = -1
        self.dropped = 0
        self.rejected = 0
        self.eos = False
        self.sent_by_replay: int | None = None

    def resume(self) -> None:
        """A restart mid-run: the run's init and the last scan answered, from the bus's memory."""
        if (init := self.bus.recall(self.bus.keys.init)) is not None:
            self._take((self.bus.keys.init, init))
        if (answered := self.bus.recall_message(self.bus.keys.odom_radar)) is not None:
            self.last_seq = answered.seq  # scans up to it were answered by the previous life
            self.bus.stats.set("in", answered.seq + 1)

    def serve(self, control: Inbox, scans: Inbox | Latest, stop: threading.Event, upstream: PeerWatch) -> None:
        live = scans is not control
        while not stop.is_set():
            if self.eos:
                upstream.names = frozenset()
            if (reason := upstream.check()) is not None:
                print(f"radar_odometry: ending: {reason}", file=sys.stderr)
                break
            taken = False
            if len(self.pending) < self.depth:
                if not self.eos:
                    taken = self._take(control.get(0.02))
                if live:  # the newest scan; after the end of stream, the last one left
                    taken = self._take(scans.get(0.0 if self.eos else 0.02)) or taken
            self._finish_ready(block=len(self.pending) >= self.depth or self.eos)
            if self.eos and not self.pending and not taken:
                break
        if self.sent_by_replay is not None:
            # scans lost after the last one this service saw are drops too
            self.dropped = max(self.dropped, self.sent_by_replay - self.bus.stats.counts.get("in", 0))
            self.bus.stats.set("dropped", self.dropped)

    def _take(self, item: tuple[str, bytes] | None) -> bool:
        """Handle one received payload; False when there was none."""
        if item is None:
            return False
        key, payload = item
        if key == self.bus.keys.scan:
            self.bus.stats.add("in")
            if self.resolution is None:
                self.early.append(payload)  # a live scan before init: kept until init
            else:
                self._submit(payload)
            return True
        try:
            message = decode(payload, key)
        except MessageError:
            self._reject()
            return True
        if isinstance(message, Init) and self.resolution is None:
            self.resolution = message.resolution
            self.bus.stats.state = "running"
            self.odometry = RadarOdometry(self.config.radar, message.resolution)
            for early in self.early:
                self._submit(early)
            self.early.clear()
        elif isinstance(message, Eos) and message.source == "replay":
            self.eos = True
            self.sent_by_replay = message.counts.get("scan")
        return True

    def _submit(self, payload: bytes) -> None:
        self.pending.append((self.pool.submit(_prepare, payload, self.config.radar, self.resolution), time.monotonic()))

    def _reject(self) -> None:
        self.rejected += 1
        self.bus.stats.set("rejected", self.rejected)

    def _finish_ready(self, block: bool) -> None:
        while self.pending and (block or self.pending[0][0].done()):
            future, arrived = self.pending.popleft()
            header, prepared, error = future.result()
            block = False
            if header is None:
                self._reject()
                continue
            seq = header[0]
            if seq <= self.last_seq:  # resent by a restarted replay: answered already
                self.bus.stats.add("duplicate")
                continue
            if seq > self.last_seq + 1:
                self.dropped += seq - self.last_seq - 1
                self.bus.stats.set("dropped", self.dropped)
            self.last_seq = max(self.last_seq, seq)
            measurement = self.odometry.push(prepared) if prepared is not None else None
            if self.config.stream.debug_delay_s > 0:
                time.sleep(self.config.stream.debug_delay_s)
            latency = time.monotonic() - arrived
            self.out.put(_output(header, prepared, measurement, error, latency))
            self.bus.stats.latency(latency)
            self.bus.stats.set("out", self.out.sent)
