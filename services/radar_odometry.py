"""The radar odometry service: scans (and the gyro) in, one radar measurement per scan out.

Registration runs in worker processes, each owning runs of consecutive scans
(:class:`fdrio.pipeline.stream_registration.StreamRegistrar`): both cores do
radar work and only the measurements come back. With the gyro prior
(``radar.gyro_prior``) the service also listens to the IMU, and each pair is
turned by the gyro's turn between its scans, integrated from the samples
around it: a scan waits for the first IMU sample after it (in lossless mode
the one numbered ``imu_before``; in live mode at most ``GYRO_WAIT_S``), then
goes out with the samples its pair needs; without them the radar measures
the rotation itself. Until the fusion says a stop has taught it the gyro bias
(its status's ``bias_learned``, with ``kalman.radar_yaw_until_stop``), the
gyro-turned pairs ``radar.own_yaw_every`` and ``radar.own_yaw_max_rate``
choose also measure the radar's own de-skewed yaw, which the fusion wants
meanwhile (:mod:`fdrio.radar.deskewed_yaw`), from the scan
``radar.own_yaw_span`` back (the gyro samples are kept back to it); the fusion says so only after
fusing every pair before, so none it wants goes without. Every scan gets an
``odom/radar`` message: a measurement,
or an explicit "none" (first scan, unreadable scan), so the fusion service
and the replay's credit window account for every sequence number.

Lossless mode reads every scan in order; live mode keeps only the newest scan
waiting (a ring of one) and counts the sequence numbers it never saw. A
restarted service recalls the run's init and its last answer from the bus.
"""

from __future__ import annotations

import sys
import threading
import time
from collections import deque
from dataclasses import dataclass

from fdrio.bus import Bus, BusSettings, Inbox, Latest, PeerWatch, peer_limit, stop_on_signals
from fdrio.config import FdrioConfig
from fdrio.fusion.gyro import GyroIntegral
from fdrio.messages import Eos, Imu, Init, MessageError, OdomRadar, Scan, Status, decode_all
from fdrio.pipeline.stream_registration import StreamRegistrar, StreamResult

#: live mode: longest wait (s) of a scan for the IMU sample after it
GYRO_WAIT_S = 0.1
#: gyro samples kept before the newest scan's partner, seconds (and back to
#: the first scan of any own-yaw span that may still be measured)
GYRO_KEEP_S = 2.0
#: live mode: scans held or registering at once (one registering, the next
#: waiting for its gyro samples); newer scans replace each other until there is room
LIVE_IN_FLIGHT = 2


@dataclass
class _Waiting:
    """A scan message held until the gyro covers its pair."""

    seq: int
    t: float
    imu_before: int
    payload: bytes
    usable: bool
    arrived: float


def _output(result: StreamResult, latency: float) -> OdomRadar:
    """The message for one scan, stamped as ``fdrio run`` stamps its fusion step."""
    seq, event_time, imu_before = result.header
    measurement = result.measurement
    if measurement is None:
        t = result.timestamp if result.timestamp is not None else event_time
        return OdomRadar(seq, t, "none", imu_before, latency=latency, error=result.error)
    r = measurement.registration
    return OdomRadar(
        seq, measurement.t, "measurement", imu_before, measurement.t_prev,
        measurement.vx, measurement.vy, measurement.wz, measurement.quality, measurement.accepted,
        r.dx, r.dy, r.dyaw, r.quality, latency, rotation_source=r.rotation_source,
        own_yaw=measurement.own_wz is not None, own_wz=measurement.own_wz or 0.0,
    )


class BiasWatch:
    """Whether the fusion has said that a stop taught it the gyro bias (its
    status counts ``bias_learned``); while it has not, pairs measure the
    radar's own yaw. Why the status and not the state: the state comes at the
    IMU's rate, and decoding it all in this service cost about 0.4 ms a batch
    of 64; the status comes once a second, and a second's more pairs
    measured only cost time."""

    def __init__(self, config: FdrioConfig) -> None:
        k = config.kalman
        #: the configuration wants the radar's own yaw before the first stop at all
        self.wanted = k.enabled and k.estimate_gyro_bias and k.radar_yaw_until_stop and config.radar.gyro_prior
        self._learned = threading.Event()

    @property
    def own_yaw(self) -> bool:
        """Whether the next pairs should measure the radar's own yaw (where
        ``radar.own_yaw_every`` and ``radar.own_yaw_max_rate`` ask for it)."""
        return self.wanted and not self._learned.is_set()

    def on_status(self, key: str, payload: bytes) -> None:
        """The fusion's ``status`` payload (zenoh's thread); a malformed one is
        ignored: the pairs then go on measuring, which costs time, not accuracy."""
        if self._learned.is_set():
            return
        try:
            message = decode_all(payload, key)[-1]
        except MessageError:
            return
        if isinstance(message, Status) and message.counts.get("bias_learned"):
            self._learned.set()


def run(config: FdrioConfig, settings: BusSettings, *, stop: threading.Event | None = None) -> int:
    """Serve until the replay's end of stream (then publish ours) or a signal."""
    stop = stop or stop_on_signals()
    stream = config.stream
    registrar = StreamRegistrar(config.radar, max(1, stream.workers))
    try:
        bus = Bus(settings, stream.vehicle, "radar_odometry", stream.mode)
        try:
            keys = (bus.keys.init, bus.keys.eos, bus.keys.imu) if config.radar.gyro_prior else (bus.keys.init, bus.keys.eos)
            control = bus.inbox(*keys)
            # lossless: scans queue behind init (and the IMU) in the same FIFO,
            # in order; live: only the newest scan waits
            scans: Inbox | Latest = control if stream.mode == "lossless" else Latest()
            bus.subscribe(bus.keys.scan, scans.push)
            bias = BiasWatch(config)
            if bias.wanted:
                bus.subscribe(bus.keys.status("fusion"), bias.on_status)
            out = bus.publisher(bus.keys.odom_radar)
            eos_pub = bus.publisher(bus.keys.eos, control=True)
            if not registrar.wait_ready():
                print("radar_odometry: the registration workers did not start in time; going on without waiting", file=sys.stderr)
            bus.announce()  # only now: the replay waits for this token, so no scan waits for a worker to start
            bus.start_status()
            loop = _Loop(config, bus, registrar, out, bias)
            bus.wait_for_memory()
            loop.resume()
            loop.serve(control, scans, stop, bus.watch(["replay"], peer_limit(stream)))
            interrupted = stop.is_set()
            eos_pub.put(Eos(0, time.time(), "radar_odometry", {"odom": out.sent, "dropped": loop.dropped, "rejected": loop.rejected}))
            bus.stats.state = "stopped" if interrupted else "done"
            bus.hand_over(stop)
        finally:
            bus.close()
    finally:
        registrar.close()
    return 130 if interrupted else 0


class _Loop:
    """The service loop's state: the init, the gyro, the held scans, the counters."""

    def __init__(self, config: FdrioConfig, bus: Bus, registrar: StreamRegistrar, out, bias: BiasWatch) -> None:
        self.config, self.bus, self.registrar, self.out, self.bias = config, bus, registrar, out, bias
        self.live = config.stream.mode == "live"
        self.init: Init | None = None
        self.gyro = GyroIntegral() if config.radar.gyro_prior else None
        #: gyro samples received and not yet in ``gyro`` (see :meth:`_gyro_up_to_date`)
        self.gyro_pending: tuple[list[float], list[float]] = ([], [])
        self.imu_seen = -1
        self.waiting: deque[_Waiting] = deque()
        self.arrivals: dict[int, float] = {}
        #: time of the newest dispatched usable scan: the next pair's partner
        self.partner_t: float | None = None
        #: the last scan answered
        self.last_seq = -1
        #: the newest scan taken in (answered, registering or waiting): one
        #: at or before it is a resend, see :meth:`_take_scan`
        self.newest_seq = -1
        self.dropped = 0
        self.rejected = 0
        self.eos = False
        self.sent_by_replay: int | None = None
        self.retry_at = time.monotonic() + 2.0

    def resume(self) -> None:
        """A restart mid-run: the run's init and the last scan answered, from the bus's memory."""
        if (init := self.bus.recall(self.bus.keys.init)) is not None:
            self._take((self.bus.keys.init, init))
        if (answered := self.bus.recall_message(self.bus.keys.odom_radar)) is not None:
            self.last_seq = answered.seq  # scans up to it were answered by the previous life
            self.newest_seq = max(self.newest_seq, answered.seq)
            self.bus.stats.set("in", answered.seq + 1)
        for eos in self.bus.recall_all(self.bus.keys.eos) if self.init is not None else ():
            self._take((self.bus.keys.eos, eos))  # the replay may have ended meanwhile

    def serve(self, control: Inbox, scans: Inbox | Latest, stop: threading.Event, upstream: PeerWatch) -> None:
        while not stop.is_set():
            if self.eos:
                upstream.names = frozenset()
            if (reason := upstream.check()) is not None:
                print(f"radar_odometry: ending: {reason}", file=sys.stderr)
                break
            if self.init is None and self.waiting and time.monotonic() >= self.retry_at:
                self.resume()  # scans but no init: the bus's memory did not answer in time at the start
                self.retry_at = time.monotonic() + 2.0
            busy = self.registrar.in_flight > 0 or bool(self.waiting)
            taken = self._drain(control, 0.0 if busy else 0.02)
            if self.live and self.registrar.in_flight + len(self.waiting) < LIVE_IN_FLIGHT:
                # the newest scan, once the one before is on its way: an overloaded
                # service drops the scans it could not start (Latest keeps only the newest)
                taken = self._take(scans.get(0.0 if busy or self.eos else 0.02)) or taken
            self._dispatch_covered()
            self._finish(self.registrar.ready(0.0 if taken else 0.005))
            if self.eos and not taken and not self.waiting and self.registrar.in_flight == 0:
                break
        if self.sent_by_replay is not None:
            # scans lost after the last one this service saw are drops too
            self.dropped = max(self.dropped, self.sent_by_replay - self.bus.stats.counts.get("in", 0))
            self.bus.stats.set("dropped", self.dropped)

    def _drain(self, inbox: Inbox, timeout: float, most: int = 512) -> bool:
        """Handle what the inbox holds (IMU samples come hundreds a second),
        waiting up to ``timeout`` for the first; False when nothing came."""
        taken = False
        for _ in range(most):
            if not self._take(inbox.get(0.0 if taken else timeout)):
                break
            taken = True
        return taken

    def _take(self, item: tuple[str, bytes] | None) -> bool:
        """Handle one received payload; False when there was none."""
        if item is None:
            return False
        key, payload = item
        try:
            messages = decode_all(payload, key)
        except MessageError:
            self._reject()
            return True
        message = messages[-1]
        if isinstance(message, Imu):  # a batch holds one type
            if self.gyro is not None:
                samples = [m for m in messages if isinstance(m, Imu)]  # all of them
                self.gyro_pending[0].extend(m.t for m in samples)
                self.gyro_pending[1].extend(m.wz for m in samples)
            self.imu_seen = max(self.imu_seen, message.seq)
        elif isinstance(message, Scan):
            self._take_scan(message, payload)
        elif isinstance(message, Init) and self.init is None:
            self.init = message
            self.registrar.warm_up(message.resolution)
            self.bus.stats.state = "running"
        elif isinstance(message, Eos) and message.source == "replay":
            self.eos = True
            self.sent_by_replay = message.counts.get("scan")
        return True

    def _take_scan(self, message: Scan, payload: bytes) -> None:
        """Hold a new scan for dispatch; skip one resent by a restarted replay
        (it resumes after the newest scan the bus's memory has, which may lag
        what this service took in). Why before dispatch, not when its answer
        comes: registered again, a resent scan would become its worker's
        previous scan, rendered unturned, and the next pair would no longer
        measure what offline measures (:mod:`fdrio.pipeline.pairing`)."""
        if message.seq <= self.newest_seq:
            self.bus.stats.add("duplicate")
            return
        self.newest_seq = message.seq
        self.bus.stats.add("in")
        self.waiting.append(_Waiting(message.seq, message.t, message.imu_before, payload, not message.error, time.monotonic()))

    def _covered(self, scan: _Waiting) -> bool:
        """Whether the gyro samples the scan's pair needs are in (or never will be)."""
        if self.gyro is None or self.eos or self.gyro.last_time > scan.t:
            return True
        assert self.init is not None
        if self.live:
            return time.monotonic() - scan.arrived > GYRO_WAIT_S
        return self.imu_seen >= scan.imu_before or scan.imu_before >= self.init.n_imu

    def _gyro_up_to_date(self) -> None:
        """Put the samples received since into the gyro integral, in one go.
        Why batched: they come 50 per scan, and extending the integral costs
        the same for one sample as for fifty (measured 1 ms per scan one by one)."""
        t, wz = self.gyro_pending
        if self.gyro is not None and t:
            self.gyro.extend(t, wz)
            self.gyro_pending = ([], [])

    def _dispatch_covered(self) -> None:
        """Send the held scans whose gyro samples are in, in order (none before init)."""
        self._gyro_up_to_date()
        while self.waiting and self.init is not None and self._covered(self.waiting[0]):
            scan = self.waiting.popleft()
            span = (self.partner_t if self.partner_t is not None else scan.t, scan.t)
            self.registrar.dispatch(scan.seq, scan.payload, self.init.resolution, self.gyro, span, scan.usable, self.bias.own_yaw)
            self.arrivals[scan.seq] = scan.arrived
            if scan.usable:
                self.partner_t = scan.t
                if self.gyro is not None:
                    self.gyro.forget_before(min(scan.t - GYRO_KEEP_S, self.registrar.gyro_needed_from))

    def _reject(self) -> None:
        self.rejected += 1
        self.bus.stats.set("rejected", self.rejected)

    def _finish(self, results: list[StreamResult]) -> None:
        for result in results:
            if result.header is None:
                self._reject()
                continue
            seq = result.header[0]
            arrived = self.arrivals.pop(seq, time.monotonic())
            if seq <= self.last_seq:  # answered by the previous life (the bus's memory answered after this scan came)
                self.bus.stats.add("duplicate")
                continue
            if seq > self.last_seq + 1:
                self.dropped += seq - self.last_seq - 1
                self.bus.stats.set("dropped", self.dropped)
            self.last_seq = max(self.last_seq, seq)
            if self.config.stream.debug_delay_s > 0:
                time.sleep(self.config.stream.debug_delay_s)
            latency = time.monotonic() - arrived
            self.out.put(_output(result, latency))
            self.bus.stats.latency(latency)
            self.bus.stats.set("out", self.out.sent)
