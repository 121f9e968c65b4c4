"""The fusion service: IMU samples and radar outputs into the Kalman filter.

It drives :class:`fdrio.pipeline.Fusion`, the object ``fdrio run`` drives, in
the offline event order, and publishes the filter state and the pose after
every event (``state`` and ``pose`` at IMU rate, plus the poses at the scan
times, ``source = "radar"``); the events one input lets it fuse leave as one
batch per key (:func:`fdrio.messages.encode_batch`).

The order buffer (:class:`fdrio.pipeline.ordering.EventOrder`) restores the
offline event order after the radar branch's latency; see that module.

Faults. Each stream's sequence numbers show what never arrived
(:class:`fdrio.pipeline.gaps.SequenceGaps`): the status counts ``scans_lost``,
``imu_lost`` and ``radar_gap_ms`` (sensor time run on the IMU alone across
those gaps; ``radar_gap_max_ms`` the longest), and duplicates are skipped. A
restarted fusion recalls its previous life's last state, pose and status from
the bus (:meth:`fdrio.bus.Bus.recall`; the logger holds them) and goes on from
there instead of from the initial pose. In lossless mode, an upstream service
whose liveliness token stays away longer than ``stream.peer_timeout_s`` ends
the run cleanly (end of stream sent, exit 0); live mode waits for it.
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Sequence

import numpy as np

from fdrio.bus import Batcher, Bus, BusSettings, ServiceStats, peer_limit, stop_on_signals
from fdrio.config import FdrioConfig
from fdrio.fusion.kf import FusionFilter, warm_up
from fdrio.messages import Eos, Imu, Init, MessageError, OdomRadar, Pose, State, Status, decode_all
from fdrio.pipeline import FusedState, Fusion, ImuEvent
from fdrio.pipeline.gaps import Gap, SequenceGaps
from fdrio.pipeline.ordering import EventOrder, measurement_from


class _Publisher:
    """State and pose messages for each fused state, sent at :meth:`flush`:
    the events fused in one go leave as one batch per key (one message
    each when they came one by one, at real time)."""

    def __init__(self, bus: Bus) -> None:
        self.state = bus.publisher(bus.keys.state)
        self.pose = bus.publisher(bus.keys.pose)
        # added in step, so both flush at the same events
        self._states, self._poses = Batcher(self.state), Batcher(self.pose)

    def put(self, fused: FusedState | None, kf: FusionFilter | None, imu: SequenceGaps, radar: SequenceGaps, counts: dict[str, int]) -> None:
        """``kf``: the filter right after the event, for the state's covariance and gyro bias;
        ``imu``, ``radar``: how far each stream has been fused, and ``counts``
        the service's counters, with what it lost so far (for a restart)."""
        if fused is None:
            return
        covariance, bias, variance = (kf.covariance, kf.gyro_bias, kf.gyro_bias_variance) if kf is not None else (np.zeros((0, 0)), 0.0, 0.0)
        self._states.add(State(
            self._states.next_seq, fused.t, fused.state, fused.source, covariance, bias,
            imu.last_seq, radar.last_seq, radar.last_t or 0.0, variance, kf is not None and kf.bias_learned,
            *(counts.get(name, 0) for name in LOSS_COUNTS),
        ))
        self._poses.add(Pose(self._poses.next_seq, fused.t, *fused.pose, fused.source))

    def flush(self) -> None:
        self._states.flush()
        self._poses.flush()


#: the counters a state carries (:class:`fdrio.messages.State`'s fields of these names, in this order)
LOSS_COUNTS = ("imu_lost", "scans_lost", "radar_gap_ms")
#: the services whose end-of-stream markers end the fusion's input
UPSTREAM = frozenset({"replay", "radar_odometry"})
#: seconds between two tries to join a run whose data arrive without an init
CATCH_UP_RETRY_S = 2.0


class _Fuser:
    """The filter, the order buffer and the counters: one call per payload."""

    def __init__(self, config: FdrioConfig, out: _Publisher, stats: ServiceStats) -> None:
        self.config, self.out, self.stats = config, out, stats
        stream = config.stream
        self.order = EventOrder(None if stream.mode == "lossless" else stream.live_hold_s)
        self.fusion: Fusion | None = None
        self.ended: set[str] = set()
        self.early: list[Imu | OdomRadar] = []
        self.last_t = float("-inf")
        self.imu = SequenceGaps("imu")
        self.radar = SequenceGaps("radar")
        #: what the replay says it sent (its end of stream), for the losses at the end
        self.sent: dict[str, int] = {}

    @property
    def done(self) -> bool:
        return UPSTREAM <= self.ended

    def receive(self, key: str, payload: bytes) -> None:
        try:
            messages = decode_all(payload, key)
        except MessageError:
            self.stats.add("rejected")
            return
        self.stats.add("in", len(messages))
        if isinstance(messages[0], (Imu, OdomRadar)):  # a batch holds one type
            self.early.extend(m for m in messages if isinstance(m, (Imu, OdomRadar)))
            return
        message = messages[0]
        if isinstance(message, Init) and self.fusion is None:
            self.fusion = Fusion(self.config, message.t, (message.x, message.y, message.yaw), history=False)
            self.imu, self.radar = SequenceGaps("imu", -1, message.t), SequenceGaps("radar", -1, message.t)
            self.stats.state = "running"
        elif isinstance(message, Eos):
            self.ended.add(message.source)
            if message.source == "replay":
                self.sent = message.counts

    def resume(self, init: Init, state: State, pose: Pose, next_seq: int, status: Status | None) -> None:
        """Go on where this service's previous life stopped: from the state
        and pose it published for one event (:func:`matched_event`; the pose's
        time, should they differ), numbering on from ``next_seq``, with its
        counters (those of losses as the state has them)."""
        for name, value in (status.counts if status is not None else {}).items():
            self.stats.set(name, value)
        for name in LOSS_COUNTS:
            if (value := getattr(state, name)) >= 0:  # the state's, newer than the status's
                self.stats.set(name, value)
        self.fusion = Fusion(self.config, init.t, (init.x, init.y, init.yaw), history=False)
        covariance = state.covariance if state.covariance.shape == (5, 5) else None
        self.fusion.resume(pose.t, (pose.x, pose.y, pose.yaw), state.state, covariance, state.gyro_bias, state.gyro_bias_variance,
                           state.bias_learned, after_imu=state.source == "imu")
        self.last_t = pose.t
        self.imu = SequenceGaps("imu", state.imu_seq, pose.t)
        self.radar = SequenceGaps("radar", state.radar_seq, state.radar_t)
        self.out.state.sent = self.out.pose.sent = next_seq
        self.stats.add("resumed")
        self.stats.state = "running"

    def _count(self, gap: Gap | None) -> None:
        if gap is None:
            return
        if gap.stream == "imu":
            self.stats.add("imu_lost", gap.lost)
            return
        milliseconds = round(1000.0 * gap.seconds)
        self.stats.add("scans_lost", gap.lost)
        self.stats.add("radar_gap_ms", milliseconds)
        self.stats.set("radar_gap_max_ms", max(milliseconds, self.stats.counts.get("radar_gap_max_ms", 0)))

    def count_tail(self) -> None:
        """At the end: the scans and samples after the last ones fused never
        came (lost while this service restarted, say): count them too."""
        for stream, total in ((self.imu, self.sent.get("imu")), (self.radar, self.sent.get("scan"))):
            if total is not None and total > stream.last_seq + 1:
                self._count(Gap(stream.stream, stream.last_seq + 1, total - stream.last_seq - 1,
                                stream.last_t or self.last_t, max(self.last_t, stream.last_t or self.last_t)))

    def apply_ready(self, flush: bool = False) -> None:
        """Fuse whatever the order allows (everything once both streams
        ended, or when ``flush``: an upstream is gone for good)."""
        if self.fusion is None:
            return  # nothing is fused before the initial pose
        for message in self.early:
            self.order.add(message)
        self.early.clear()
        for message, held_s in self.order.ready(flush=flush or self.done):
            self.stats.latency(held_s)
            stream = self.imu if isinstance(message, Imu) else self.radar
            if stream.is_duplicate(message.seq):  # resent by a restarted replay
                self.stats.add("duplicate")
                continue
            if message.t < self.last_t:  # live mode: came after a later event went on without it
                self.stats.add("late")
                continue
            self._count(stream.use(message.seq, message.t))
            self.last_t = message.t
            if isinstance(message, Imu):
                event = ImuEvent(message.seq, message.t, message.wz, message.ax, message.ay, message.radar_before)
                fused = self.fusion.on_imu(event)
            else:
                fused = self.fusion.on_radar(message.t, measurement_from(message))
            self.out.put(fused, self.fusion.filter, self.imu, self.radar, self.stats.counts)
        self.out.flush()
        self.stats.set("out", self.out.pose.sent)
        self.stats.set("forced", self.order.forced)
        self.stats.set("scan_seq", self.radar.last_seq)  # the replay's credit: how far the fusion has got
        if self.fusion.filter is not None and self.fusion.filter.bias_learned:
            self.stats.set("bias_learned", 1)  # the odometry stops measuring the radar's own yaw

    def counts(self) -> dict[str, int]:
        counts = {"state": self.out.state.sent, "pose": self.out.pose.sent, "forced": self.order.forced}
        names = ("rejected", "late", "duplicate", "scans_lost", "imu_lost", "radar_gap_ms", "resumed", "peers_lost")
        counts.update({name: self.stats.counts.get(name, 0) for name in names})
        return counts


def matched_event(states: Sequence[State], poses: Sequence[Pose]) -> tuple[State, Pose]:
    """The state and the pose of one event: the newest event both batches hold
    (else the newest of each).

    Why: an event's state and pose leave in two messages (a batch of states,
    then one of poses), so a kill between them leaves the newest state a
    batch ahead of the newest pose. Resuming from that state counted the
    events between as fused although no pose was published for them (kill
    test runs: 1 or 2 of their 80 scans neither in a pose nor counted lost);
    from the matched event they are counted lost. The bus's memory holds the
    two newest batches of each key (:class:`fdrio.bus.LatestValues`), so the
    batch before the cut is there to match."""
    by_seq = {pose.seq: pose for pose in poses}
    for state in reversed(states):
        if state.seq in by_seq:
            return state, by_seq[state.seq]
    return states[-1], poses[-1]


def _resume_point(bus: Bus) -> tuple[Init, State, Pose, int, Status | None] | None:
    """What a restarted fusion goes on from: the run's init, this service's
    last state and pose of one event (finite ones), the next sequence number
    (after every one published), and its last status."""
    init = bus.recall_message(bus.keys.init)
    states = [s for s in bus.recall_messages(bus.keys.state) if isinstance(s, State)]
    poses = [p for p in bus.recall_messages(bus.keys.pose) if isinstance(p, Pose)]
    if not (isinstance(init, Init) and states and poses):
        return None
    state, pose = matched_event(states, poses)
    if not (np.isfinite(state.state).all() and np.isfinite([pose.t, pose.x, pose.y, pose.yaw]).all()):
        return None
    status = bus.recall_message(bus.keys.status("fusion"))
    return init, state, pose, max(states[-1].seq, poses[-1].seq) + 1, status if isinstance(status, Status) else None


def _catch_up(bus: Bus, fuser: _Fuser) -> None:
    """Join a run in progress from the bus's memory: go on from this
    service's last state (a restart), else start from the run's init (it
    came before this service); and take the end-of-stream markers already
    sent. Nothing when no run is under way."""
    if (point := _resume_point(bus)) is not None:
        fuser.resume(*point)
    elif (init := bus.recall(bus.keys.init)) is not None:
        fuser.receive(bus.keys.init, init)
    if fuser.fusion is not None:
        for eos in bus.recall_all(bus.keys.eos):
            fuser.receive(bus.keys.eos, eos)


def run(config: FdrioConfig, settings: BusSettings, *, stop: threading.Event | None = None) -> int:
    """Fuse until both upstream services ended their streams, or a signal."""
    stop = stop or stop_on_signals()
    stream = config.stream
    bus = Bus(settings, stream.vehicle, "fusion", stream.mode)
    try:
        # filterpy's import and the compiled step now, not in the first event's
        # latency; after the session opens, so that its links to the other
        # peers form meanwhile. Measured: with the warm-up before the session,
        # a logger stopped for 8 s just after the run began lost the fusion's
        # first 313 poses (tests/test_reliability_faults.py, under load, 2 runs
        # of 2); with it here, none (3 of 3)
        warm_up()
        inbox = bus.inbox(bus.keys.init, bus.keys.imu, bus.keys.odom_radar, bus.keys.eos)
        fuser = _Fuser(config, _Publisher(bus), bus.stats)
        eos_pub = bus.publisher(bus.keys.eos, control=True)
        bus.wait_for_memory()
        _catch_up(bus, fuser)
        upstream = bus.watch(UPSTREAM, peer_limit(stream))
        bus.announce()
        bus.start_status()
        given_up = None
        retry_at = time.monotonic() + CATCH_UP_RETRY_S
        while not stop.is_set() and not fuser.done and given_up is None:
            item = inbox.get(0.1)
            if item is not None:
                fuser.receive(*item)
            if fuser.fusion is None and fuser.early and time.monotonic() >= retry_at:
                _catch_up(bus, fuser)  # data but no init: the memory did not answer in time at the start
                retry_at = time.monotonic() + CATCH_UP_RETRY_S
            fuser.apply_ready()
            upstream.names -= fuser.ended  # a service that ended its stream may leave
            given_up = upstream.check()
        interrupted = stop.is_set()
        if given_up is not None:
            print(f"fusion: ending the run: {given_up}", file=sys.stderr)
            fuser.apply_ready(flush=True)
        fuser.count_tail()
        eos_pub.put(Eos(0, time.time(), "fusion", fuser.counts()))
        bus.stats.state = "stopped" if interrupted else "done" if given_up is None else f"ended: {given_up}"
        bus.hand_over(stop)
    finally:
        bus.close()
    return 130 if interrupted else 0
