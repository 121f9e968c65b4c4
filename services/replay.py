"""The replay service: a recorded sequence onto the bus, in the offline order.

It iterates :func:`fdrio.pipeline.sensor_events` (the same merge ``fdrio run``
uses), reads each scan file a few ahead, in threads (:class:`ScanSource`:
forwarded as stored in lossless mode, decoded in live mode), and publishes
the initial pose, the scans and the IMU samples (those due at once in one
message: :class:`fdrio.bus.Batcher`), then an end-of-stream marker with the counts.
Pacing (:class:`Pacing`): real time (``stream.rate = 1``), k x real
time, or as fast as the consumers take it (``0``). In lossless mode it first waits for its consumers' liveliness tokens,
and keeps at most a window of scans ahead of the odometry's outputs (the
odometry's messages are the acknowledgements), so memory stays bounded however
fast the disk is.

Faults (lossless mode). While a consumer's liveliness token is gone the
replay pauses, up to ``stream.peer_timeout_s``, then fails (exit 1). When the
radar odometry comes back (restarted), the scans its previous life had in
flight are written off: they will never be answered, and its consumers count
them as lost. A restarted replay resumes: it recalls the run's init and the
last scan and IMU sample the bus has seen (:meth:`fdrio.bus.Bus.recall`, the
logger holds them) and goes on after them without a second init; pacing
starts again from there. The replay also holds its init for any restarted
service to recall.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from fdrio.bus import Batcher, Bus, BusError, BusSettings, PeerWatch, ServiceStats, peer_limit, stop_on_signals
from fdrio.config import FdrioConfig
from fdrio.datasets.base import DatasetError, RadarScan, SequenceReader
from fdrio.datasets.png_fast import compile_decoder
from fdrio.datasets.registry import open_sequence
from fdrio.messages import Eos, Imu, Init, MessageError, Scan, Status, decode, encode
from fdrio.pipeline import ImuEvent, ScanEvent, cart_resolution, initial_pose, sensor_events
from fdrio.pipeline.scan_messages import decoded_scan_message, stored_scan_message
from fdrio.pipeline.stream_registration import credit_window

#: the services a replay waits for in lossless mode
CONSUMERS = ("radar_odometry", "fusion", "logger")


#: consumers that acknowledge scans in their status (``scan_seq``: the newest
#: scan they have handled), and how many scans more than the odometry's window
#: they may lag (their status comes once a second)
STATUS_ACKNOWLEDGED = ("fusion", "logger")
STATUS_SLACK = 64


class Credit:
    """Scans published minus scans each consumer has acknowledged: the radar
    odometry by its answers, the fusion and the logger by their status.

    Why all of them: the odometry's answers alone bound only its own queue; a
    logger (or fusion) slower than the odometry would queue every scan it has
    not written yet, without bound (measured: 8 GB in 29 minutes). So in
    lossless mode the replay goes at the pace of the slowest consumer.
    """

    def __init__(self, window: int, stats: ServiceStats, acknowledging: tuple[str, ...] = ()) -> None:
        self.stats = stats
        self.limits = {"radar_odometry": window, **{name: window + STATUS_SLACK for name in acknowledging}}
        self._acked = dict.fromkeys(self.limits, -1)
        self._cond = threading.Condition()

    def on_payload(self, key: str, payload: bytes) -> None:
        """An ``odom/radar`` message: the odometry answered that scan."""
        try:
            message = decode(payload, key)
        except MessageError:
            self.stats.add("rejected")
            return
        self.acknowledge("radar_odometry", message.seq)

    def on_status(self, key: str, payload: bytes) -> None:
        """A status message: how far its service has got (``scan_seq``)."""
        try:
            message = decode(payload, key)
        except MessageError:
            self.stats.add("rejected")
            return
        if isinstance(message, Status) and message.service in self._acked and "scan_seq" in message.counts:
            self.acknowledge(message.service, message.counts["scan_seq"])

    def acknowledge(self, consumer: str, seq: int) -> None:
        """``consumer`` needs no scan up to ``seq`` any more (handled, or written off)."""
        with self._cond:
            self._acked[consumer] = max(self._acked[consumer], seq)
            self._cond.notify_all()

    def wait(self, seq: int, stop: threading.Event, gone: Callable[[], dict[str, float]]) -> bool:
        """Block until scan ``seq`` may go out (no consumer more than its limit
        behind); False when a consumer went away meanwhile (its
        acknowledgements may never come: the caller deals with it, then waits again)."""
        with self._cond:
            while any(seq - self._acked[n] > limit for n, limit in self.limits.items()) and not stop.is_set():
                if gone():
                    return False
                self._cond.wait(0.1)
            return True


class Consumers:
    """Lossless mode: the replay's consumers, and what to do when one goes away."""

    def __init__(self, watch: PeerWatch, credit: Credit) -> None:
        self.watch, self.credit = watch, credit

    def hold(self, stop: threading.Event, last_scan: int) -> None:
        """Pause while a consumer is gone (:class:`BusError` once one stays
        away too long); a consumer that came back (restarted) lost the scans
        up to ``last_scan`` that it had not acknowledged."""
        gone = set(self.watch.gone())
        if not gone:
            return
        while self.watch.gone() and not stop.is_set():
            if (reason := self.watch.check()) is not None:
                raise BusError(f"replay: {reason}")
            gone |= set(self.watch.gone())
            stop.wait(0.05)
        self.watch.check()
        for consumer in gone & set(self.credit.limits):
            self.credit.acknowledge(consumer, last_scan)


def _time_of(event: ImuEvent | ScanEvent) -> float:
    """The sensor time an event is paced by (a scan's: its place in the merged order)."""
    return event.t if isinstance(event, ImuEvent) else event.time


class Pacing:
    """When each event is due: ``rate`` x real time from the first event
    asked about (a restarted replay paces from where it goes on); 0: at once."""

    def __init__(self, rate: float) -> None:
        self.rate = rate
        self._start: tuple[float, float] | None = None  # (wall clock, sensor time) of the first event

    def delay(self, t: float) -> float:
        """Seconds until the event at sensor time ``t`` is due (<= 0: due)."""
        if self.rate <= 0:
            return 0.0
        if self._start is None:
            self._start = (time.monotonic(), t)
        return self._start[0] + (t - self._start[1]) / self.rate - time.monotonic()


def _resume_after(bus: Bus, reader: SequenceReader, t0: float, n_scans: int) -> tuple[Init, int, int, int] | None:
    """Where a restarted replay goes on: (the run's init, the last scan and
    IMU sample the bus has seen, the last scan answered), or None for a
    first start (no init of this very sequence remembered)."""
    bus.wait_for_memory()
    init = bus.recall_message(bus.keys.init)
    if not (isinstance(init, Init) and (init.sequence, init.n_scans, init.t) == (reader.name, n_scans, t0)):
        return None
    seqs = [getattr(bus.recall_message(key), "seq", -1) for key in (bus.keys.scan, bus.keys.imu, bus.keys.odom_radar)]
    return init, seqs[0], seqs[1], seqs[2]


class ScanSource:
    """The scan messages of a replay, read (and decoded) ``depth`` ahead in threads.

    Lossless mode forwards each file as stored (checked whole, not decoded):
    the odometry's two worker processes decode it, and the logger records the
    PNG instead of compressing 1.3 MB of raw power again. Live mode decodes
    here, ahead of each scan's time, and sends the sweep as a radar driver on
    a vehicle would: there is no PNG on a vehicle, so decoding one must not
    count in the scan-to-pose latency (measured with stored files at 1x:
    p99 88 to 125 ms against 72 to 92 decoded).
    """

    def __init__(self, reader: SequenceReader, stored: bool, depth: int = 2) -> None:
        self.reader, self.stored, self.depth = reader, stored, depth

    def _read(self, path: Path) -> bytes | RadarScan | str:
        """One scan file's bytes (stored) or its decoded sweep, or the reason it could not be read."""
        try:
            return self.reader.read_scan_file(path) if self.stored else self.reader.read_scan(path)
        except DatasetError as err:
            return str(err)

    def reads(self, scans: list[ScanEvent]) -> Iterator[bytes | RadarScan | str]:
        """What :meth:`message` takes for each scan, in order, read ``depth`` ahead."""
        with ThreadPoolExecutor(max(1, self.depth)) as pool:
            pending = deque(pool.submit(self._read, e.path) for e in scans[: self.depth])
            for i in range(len(scans)):
                data = pending.popleft().result()
                if i + self.depth < len(scans):
                    pending.append(pool.submit(self._read, scans[i + self.depth].path))
                yield data

    def message(self, event: ScanEvent, data: bytes | RadarScan | str, imu_before: int) -> Scan:
        """The scan's message from what :meth:`reads` gave for it."""
        if isinstance(data, RadarScan):
            return decoded_scan_message(event, data, imu_before)
        return stored_scan_message(event, data, imu_before, self.reader.format_name)


def run(
    config: FdrioConfig,
    settings: BusSettings,
    sequence: Path,
    *,
    wait_for: tuple[str, ...] = CONSUMERS,
    ready_timeout: float = 60.0,
    stop: threading.Event | None = None,
) -> int:
    """Replay ``sequence``; returns the exit status."""
    stop = stop or stop_on_signals()
    stream = config.stream
    reader = open_sequence(sequence)
    events = list(sensor_events(reader, config))
    scans = [e for e in events if isinstance(e, ScanEvent)]
    if not scans:
        raise DatasetError(f"{sequence}: no radar scan to replay")
    t0 = scans[0].time
    x, y, yaw = initial_pose(reader.ground_truth(), t0)
    bus = Bus(settings, stream.vehicle, "replay", stream.mode)
    try:
        acknowledging = tuple(n for n in STATUS_ACKNOWLEDGED if n in wait_for)
        credit = Credit(credit_window(stream.workers, stream.credit_runs), bus.stats, acknowledging)
        bus.subscribe(bus.keys.odom_radar, credit.on_payload)
        bus.subscribe(bus.keys.status_all, credit.on_status)
        scan_pub, imu_pub = bus.publisher(bus.keys.scan), bus.publisher(bus.keys.imu)
        init_pub, eos_pub = bus.publisher(bus.keys.init, control=True), bus.publisher(bus.keys.eos, control=True)
        held_init = bus.serve_latest(bus.keys.init)
        resolution = cart_resolution(config, reader.format_name)
        n_imu_total = len(events) - len(scans)
        init = Init(0, t0, x, y, yaw, reader.name, reader.format_name, resolution, len(scans), n_imu_total)
        resumed = _resume_after(bus, reader, t0, len(scans))
        last_scan, last_imu = -1, -1
        if resumed is not None:
            init, last_scan, last_imu, answered = resumed
            held_init.push(bus.keys.init, encode(init))
            credit.acknowledge("radar_odometry", answered)
            scan_pub.sent, imu_pub.sent = last_scan + 1, last_imu + 1  # the run's totals go on
            bus.stats.add("resumed")
        if stream.mode == "live":
            compile_decoder()  # now, not in the first scan's latency (about 1 s: numba's import and loop)
        bus.announce()
        bus.start_status()
        bus.wait_for(wait_for, ready_timeout, stop)
        consumers = Consumers(bus.watch(wait_for, peer_limit(stream)), credit)
        bus.stats.state = "running"
        if resumed is None:
            init_pub.put(init)
        started, n_imu = time.monotonic(), 0
        pacing = Pacing(stream.rate)
        source = ScanSource(reader, stored=stream.mode == "lossless")
        reads = source.reads([e for e in scans if e.seq > last_scan])
        imu = Batcher(imu_pub)  # flushed before every wait and every scan: only what is due at once
        for i, event in enumerate(events):
            if stop.is_set():
                break
            is_imu = isinstance(event, ImuEvent)
            if event.seq <= (last_imu if is_imu else last_scan):  # the previous life published it
                n_imu += is_imu
                continue
            if (delay := pacing.delay(_time_of(event))) > 0:
                imu.flush()  # nothing due waits while the replay sleeps
                stop.wait(delay)
            if stream.mode == "lossless":
                consumers.hold(stop, scan_pub.sent - 1)
            if is_imu:
                imu.add(Imu(event.seq, event.t, event.wz, event.ax, event.ay, event.radar_before))
                n_imu += 1
                if i + 1 < len(events) and pacing.delay(_time_of(events[i + 1])) > 0:
                    imu.flush()  # the next event is not due yet: this sample goes now, not when the replay wakes
                continue
            imu.flush()  # the samples before a scan go before it
            while stream.mode == "lossless" and not credit.wait(event.seq, stop, consumers.watch.gone):
                consumers.hold(stop, scan_pub.sent - 1)
            message = source.message(event, next(reads), n_imu)
            bus.stats.add("unreadable", int(bool(message.error)))
            scan_pub.put(message)
            bus.stats.set("scan_out", scan_pub.sent)
            bus.stats.set("imu_out", imu_pub.sent)
        imu.flush()
        reads.close()
        interrupted = stop.is_set()
        elapsed_ms = int(1000 * (time.monotonic() - started))
        eos_pub.put(Eos(0, time.time(), "replay", {"scan": scan_pub.sent, "imu": imu_pub.sent, "elapsed_ms": elapsed_ms}))
        bus.stats.state = "stopped" if interrupted else "done"
        bus.hand_over(stop)
    finally:
        bus.close()
    return 130 if interrupted else 0
