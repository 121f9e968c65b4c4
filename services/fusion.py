"""The fusion service: IMU samples and radar outputs into the Kalman filter.

It drives :class:`fdrio.pipeline.Fusion`, the object ``fdrio run`` drives, in
the offline event order, and publishes the filter state and the pose after
every event (``state`` and ``pose`` at IMU rate, plus the poses at the scan
times, ``source = "radar"``).

The order buffer (:class:`fdrio.pipeline.ordering.EventOrder`) restores the
offline event order after the radar branch's latency; see that module.
"""

from __future__ import annotations

import threading
import time

from fdrio.bus import Bus, BusSettings, ServiceStats, stop_on_signals
from fdrio.config import FdrioConfig
from fdrio.messages import Eos, Imu, Init, MessageError, OdomRadar, Pose, State, decode
from fdrio.pipeline import FusedState, Fusion, ImuEvent
from fdrio.pipeline.ordering import EventOrder, measurement_from


class _Publisher:
    """State and pose messages for each fused state."""

    def __init__(self, bus: Bus) -> None:
        self.state = bus.publisher(bus.keys.state)
        self.pose = bus.publisher(bus.keys.pose)

    def put(self, fused: FusedState | None) -> None:
        if fused is None:
            return
        self.state.put(State(self.state.sent, fused.t, fused.state, fused.source))
        self.pose.put(Pose(self.pose.sent, fused.t, *fused.pose, fused.source))


#: the services whose end-of-stream markers end the fusion's input
UPSTREAM = frozenset({"replay", "radar_odometry"})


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

    @property
    def done(self) -> bool:
        return UPSTREAM <= self.ended

    def receive(self, payload: bytes) -> None:
        try:
            message = decode(payload)
        except MessageError:
            self.stats.add("rejected")
            return
        self.stats.add("in")
        if isinstance(message, Init) and self.fusion is None:
            self.fusion = Fusion(self.config, message.t, (message.x, message.y, message.yaw))
            self.stats.state = "running"
        elif isinstance(message, (Imu, OdomRadar)):
            self.early.append(message)
        elif isinstance(message, Eos):
            self.ended.add(message.source)

    def apply_ready(self) -> None:
        """Fuse whatever the order allows (everything once both streams ended)."""
        if self.fusion is None:
            return  # nothing is fused before the initial pose
        for message in self.early:
            self.order.add(message)
        self.early.clear()
        for message, held_s in self.order.ready(flush=self.done):
            self.stats.latency(held_s)
            if message.t < self.last_t:  # live mode: came after a later event went on without it
                self.stats.add("late")
                continue
            self.last_t = message.t
            if isinstance(message, Imu):
                event = ImuEvent(message.seq, message.t, message.wz, message.ax, message.ay, message.radar_before)
                self.out.put(self.fusion.on_imu(event))
            else:
                self.out.put(self.fusion.on_radar(message.t, measurement_from(message)))
        self.stats.set("out", self.out.pose.sent)
        self.stats.set("forced", self.order.forced)

    def counts(self) -> dict[str, int]:
        counts = {"state": self.out.state.sent, "pose": self.out.pose.sent, "forced": self.order.forced}
        counts.update({name: self.stats.counts.get(name, 0) for name in ("rejected", "late")})
        return counts


def run(config: FdrioConfig, settings: BusSettings, *, stop: threading.Event | None = None) -> int:
    """Fuse until both upstream services ended their streams, or a signal."""
    stop = stop or stop_on_signals()
    bus = Bus(settings, config.stream.vehicle, "fusion", config.stream.mode)
    try:
        inbox = bus.inbox(bus.keys.init, bus.keys.imu, bus.keys.odom_radar, bus.keys.eos)
        fuser = _Fuser(config, _Publisher(bus), bus.stats)
        eos_pub = bus.publisher(bus.keys.eos, control=True)
        bus.announce()
        bus.start_status()
        while not stop.is_set() and not fuser.done:
            item = inbox.get(0.1)
            if item is not None:
                fuser.receive(item[1])
            fuser.apply_ready()
        interrupted = stop.is_set()
        eos_pub.put(Eos(0, time.time(), "fusion", fuser.counts()))
        bus.stats.state = "stopped" if interrupted else "done"
    finally:
        bus.close()
    return 130 if interrupted else 0
