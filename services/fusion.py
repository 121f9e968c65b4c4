"""The fusion service: IMU samples and radar outputs into the Kalman filter.

It drives :class:`fdrio.pipeline.Fusion`, the object ``fdrio run`` drives, in
the offline event order, and publishes the filter state and the pose after
every event (``state`` and ``pose`` at IMU rate, plus the poses at the scan
times, ``source = "radar"``).

Why an order buffer: the radar branch answers a scan hundreds of milliseconds
after the IMU samples that follow it have arrived. Every IMU message carries
how many scans precede it (``radar_before``) and every radar output how many
IMU samples precede its scan (``imu_before``), so an item may be applied once
the other stream has got that far; held items go out in their merged-stream
order. In lossless mode that reproduces the offline order exactly. In live mode
a lost item never arrives: the other stream's highest sequence number marks
everything below it as resolved, and an item held longer than
``stream.live_hold_s`` goes on without what it waits for (counted).
"""

from __future__ import annotations

import heapq
import threading
import time
from dataclasses import dataclass, field

from fdrio.bus import Bus, BusSettings, ServiceStats, stop_on_signals
from fdrio.config import FdrioConfig
from fdrio.messages import Eos, Imu, Init, MessageError, OdomRadar, Pose, State, decode
from fdrio.pipeline import FusedState, Fusion, ImuEvent
from fdrio.radar.odometry import RadarMeasurement, Registration


@dataclass(order=True)
class _Held:
    index: int
    arrived: float = field(compare=False)
    message: Imu | OdomRadar = field(compare=False)


class EventOrder:
    """Restores the merged event order of two streams that arrive with
    different latencies (see the module docstring)."""

    def __init__(self, hold_s: float | None) -> None:
        self.hold_s = hold_s
        self._held: list[_Held] = []
        self._imu_mark = -1
        self._radar_mark = -1
        self.forced = 0

    def add(self, message: Imu | OdomRadar) -> None:
        if isinstance(message, Imu):
            index = message.seq + message.radar_before
            self._imu_mark = max(self._imu_mark, message.seq)
        else:
            index = message.seq + message.imu_before
            self._radar_mark = max(self._radar_mark, message.seq)
        heapq.heappush(self._held, _Held(index, time.monotonic(), message))

    def _ready(self, message: Imu | OdomRadar) -> bool:
        if isinstance(message, Imu):
            return self._radar_mark >= message.radar_before - 1
        return self._imu_mark >= message.imu_before - 1

    def ready(self, flush: bool = False) -> list[tuple[Imu | OdomRadar, float]]:
        """Items that may be applied now, in order (``flush``: all of them),
        each with the seconds it was held."""
        out = []
        now = time.monotonic()
        while self._held:
            head = self._held[0]
            if not (flush or self._ready(head.message)):
                if self.hold_s is None or now - head.arrived < self.hold_s:
                    break
                self.forced += 1
            heapq.heappop(self._held)
            out.append((head.message, now - head.arrived))
        return out

    def __len__(self) -> int:
        return len(self._held)


def measurement_from(message: OdomRadar) -> RadarMeasurement | None:
    """The RadarMeasurement an ``odom/radar`` message carries (None for "none")."""
    if message.kind == "none":
        return None
    registration = Registration(message.dx, message.dy, message.dyaw, message.registration_quality)
    return RadarMeasurement(
        t=message.t, t_prev=message.t_prev, vx=message.vx, vy=message.vy, wz=message.wz,
        quality=message.quality, registration=registration, accepted=message.accepted,
    )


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
