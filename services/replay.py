"""The replay service: a recorded sequence onto the bus, in the offline order.

It iterates :func:`fdrio.pipeline.sensor_events` (the same merge ``fdrio run``
uses), decodes each scan (a few ahead, in threads), and publishes the initial pose, the scans and the IMU
samples, then an end-of-stream marker with the counts. Pacing: real time
(``stream.rate = 1``), k x real time, or as fast as the consumers take it
(``0``). In lossless mode it first waits for its consumers' liveliness tokens,
and keeps at most a window of scans ahead of the odometry's outputs (the
odometry's messages are the acknowledgements), so memory stays bounded however
fast the disk is.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from fdrio.bus import Bus, BusError, BusSettings, stop_on_signals
from fdrio.config import FdrioConfig
from fdrio.datasets.base import DatasetError, RadarScan, SequenceReader
from fdrio.datasets.registry import open_sequence
from fdrio.messages import Eos, Imu, Init, MessageError, OdomRadar, Scan, decode
from fdrio.pipeline import ImuEvent, ScanEvent, cart_resolution, initial_pose, sensor_events

#: the services a replay waits for in lossless mode
CONSUMERS = ("radar_odometry", "fusion", "logger")


class Credit:
    """Scans published minus scans the odometry has answered for."""

    def __init__(self, window: int) -> None:
        self.window = window
        self._answered = -1
        self._cond = threading.Condition()
        self.rejected = 0

    def on_payload(self, key: str, payload: bytes) -> None:
        try:
            message = decode(payload)
        except MessageError:
            self.rejected += 1
            return
        if isinstance(message, OdomRadar):
            with self._cond:
                self._answered = max(self._answered, message.seq)
                self._cond.notify_all()

    def wait(self, seq: int, stop: threading.Event, gone: Callable[[], set[str]]) -> None:
        """Block until scan ``seq`` may go out (fewer than ``window`` unanswered).

        Raises :class:`BusError` when a consumer's liveliness token disappears
        meanwhile: its answers will never come, and waiting would hang the run."""
        with self._cond:
            while seq - self._answered > self.window and not stop.is_set():
                if missing := gone():
                    raise BusError(f"replay: {', '.join(sorted(missing))} went away in the middle of the run")
                self._cond.wait(0.1)


def _read(reader: SequenceReader, path: Path) -> RadarScan | str:
    """One decoded scan, or the reason it could not be read."""
    try:
        return reader.read_scan(path)
    except DatasetError as err:
        return str(err)


def _read_ahead(reader: SequenceReader, scans: list[ScanEvent], depth: int) -> Iterator[RadarScan | str]:
    """The scans in order, decoded ``depth`` ahead in threads (PNG decoding
    releases the GIL), so the disk and the decoder overlap the publishing."""
    with ThreadPoolExecutor(max(1, depth)) as pool:
        pending = deque(pool.submit(_read, reader, e.path) for e in scans[:depth])
        for event in scans[depth:]:
            yield pending.popleft().result()
            pending.append(pool.submit(_read, reader, event.path))
        while pending:
            yield pending.popleft().result()


def _scan_message(event: ScanEvent, scan: RadarScan | str, imu_before: int) -> Scan:
    if isinstance(scan, str):
        empty = np.zeros(0)
        return Scan(event.seq, event.time, event.time, imu_before, np.zeros((0, 0), np.uint8), empty, empty, error=scan)
    return Scan(
        event.seq, scan.timestamp, event.time, imu_before, scan.power, scan.azimuths, scan.azimuth_times,
        scan.range_resolution, scan.range_offset, scan.source or str(event.path),
    )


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
        credit = Credit(window=2 * max(1, stream.workers) + 2)
        bus.subscribe(bus.keys.odom_radar, credit.on_payload)
        scan_pub, imu_pub = bus.publisher(bus.keys.scan), bus.publisher(bus.keys.imu)
        init_pub, eos_pub = bus.publisher(bus.keys.init, control=True), bus.publisher(bus.keys.eos, control=True)
        bus.announce()
        bus.start_status()
        bus.wait_for(wait_for, ready_timeout, stop)
        alive = bus.alive()
        bus.stats.state = "running"
        resolution = cart_resolution(config, reader.format_name)
        n_imu_total = len(events) - len(scans)
        init_pub.put(Init(0, t0, x, y, yaw, reader.name, reader.format_name, resolution, len(scans), n_imu_total))
        started, n_imu = time.monotonic(), 0
        decoded = _read_ahead(reader, scans, depth=2)
        for event in events:
            if stop.is_set():
                break
            event_time = event.t if isinstance(event, ImuEvent) else event.time
            if stream.rate > 0:
                stop.wait(max(0.0, started + (event_time - t0) / stream.rate - time.monotonic()))
            if isinstance(event, ImuEvent):
                imu_pub.put(Imu(event.seq, event.t, event.wz, event.ax, event.ay, event.radar_before))
                n_imu += 1
                continue
            if stream.mode == "lossless":
                credit.wait(event.seq, stop, lambda: set(wait_for) - alive.names())
            message = _scan_message(event, next(decoded), n_imu)
            bus.stats.add("unreadable", int(bool(message.error)))
            scan_pub.put(message)
            bus.stats.set("scan_out", scan_pub.sent)
            bus.stats.set("imu_out", imu_pub.sent)
        decoded.close()
        interrupted = stop.is_set()
        bus.stats.set("rejected", credit.rejected)
        elapsed_ms = int(1000 * (time.monotonic() - started))
        eos_pub.put(Eos(0, time.time(), "replay", {"scan": scan_pub.sent, "imu": imu_pub.sent, "elapsed_ms": elapsed_ms}))
        bus.stats.state = "stopped" if interrupted else "done"
    finally:
        bus.close()
    return 130 if interrupted else 0
