"""Restoring the offline event order from two streams with different latencies.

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
import time
from dataclasses import dataclass, field

from ..messages import Imu, OdomRadar
from ..radar.odometry import RadarMeasurement, Registration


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
    registration = Registration(
        message.dx, message.dy, message.dyaw, message.registration_quality, rotation_source=message.rotation_source
    )
    return RadarMeasurement(
        t=message.t, t_prev=message.t_prev, vx=message.vx, vy=message.vy, wz=message.wz,
        quality=message.quality, registration=registration, accepted=message.accepted,
        own_wz=message.own_wz if message.own_yaw else None,
    )
