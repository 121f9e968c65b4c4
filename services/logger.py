"""The logger service: every bus message of a vehicle into one MCAP run log.

It subscribes to ``fdrio/<vehicle>/**`` and writes each payload as it
travelled (msgpack, on a channel named by its key; a batch of IMU-rate
messages is one record, at its newest message's time), the ROS 2 view of the run
(:class:`fdrio.ros2.view.RosView`: ``/tf_static``, ``/tf``, ``/fdrio/odom``,
``/imu``), the poses in ``odom`` to the Foxglove trajectory and trail, the
filter states to ``/fdrio/state``, and every N-th radar scan as a cartesian
preview image. The fused events reach the viewer channels (``/tf``,
``/fdrio/odom``, ``/fdrio/pose``, ``/fdrio/state``) at every radar update and
at most ``stream.view_hz`` times a second between (:class:`ViewRate`); the raw
channels hold every message. The logger also holds the run's memory (the
newest message of every key, :class:`fdrio.bus.LatestValues`) for restarted
services to recall, fed as the messages arrive (not as they are written: a
logger that lags behind would answer with an old state). The file is finished
on the final end-of-stream marker (then the process exits 0, which tells the
launcher it is done) and on SIGINT/SIGTERM. After the final marker it keeps
recording for ``--drain-s`` (the services publish their final status just
after their end of stream).

Run: ``fdrio service logger --out logs/run.mcap [--vehicle demo]`` (or
``python -m fdrio.services.logger ...``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections import deque
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from fdrio import __version__
from fdrio.bus import Bus, Inbox, ServiceStats, add_bus_arguments, settings_from_args, stop_on_signals
from fdrio.config import load_config
from fdrio.datasets import constants
from fdrio.datasets.png_fast import compile_decoder
from fdrio.mcaplog import FILTER_STATE_FIELDS, RunLogWriter, unused_path
from fdrio.messages import Eos, Init, Message, MessageError, Pose, Scan, State, Status, decode_all, is_final_eos
from fdrio.pipeline.scan_messages import radar_scan_of
from fdrio.radar.polar import PolarToCartesian
from fdrio.ros2.view import RosView

#: messages whose ``t`` is the wall clock, not sensor time
_WALL_CLOCK = (Status, Eos)
#: the pose trail holds the poses at the last TRAIL_SCANS scans (100 s at 4 Hz) and is
#: logged at every TRAIL_EVERY-th scan: bounded messages, about one a second
TRAIL_SCANS = 400
TRAIL_EVERY = 4
#: live mode: raw scans waiting to be written at most (about 1.4 MB each)
LIVE_SCANS_QUEUED = 16
#: live mode: IMU samples, states, poses or radar outputs waiting at most, each
#: key (a few hundred bytes each; 5 s of IMU-rate messages at 20 x real time)
LIVE_MESSAGES_QUEUED = 20_000
#: the status counters are brought up to date whenever the inbox is empty and
#: at least every COUNTS_EVERY messages (not after every one: the logger's hot path)
COUNTS_EVERY = 512
#: slack of the view period: float sensor times of ~1.6e9 s carry ~0.2 us steps
VIEW_TOLERANCE_S = 1e-6


class ViewRate:
    """Which fused events go to the viewer channels: every radar update, and
    IMU-rate events at most ``hz`` times a second of sensor time (0: all).

    Why: at 200 Hz the ROS 2 and Foxglove views of each IMU sample were half
    of the logger's work (four channels per sample, each serialized and
    written) and no viewer draws 200 poses a second; the raw state and pose
    channels keep every event for evaluation. The state and the pose of one
    event share its time, so both are let through or neither.
    """

    def __init__(self, hz: float) -> None:
        if not (hz >= 0 and math.isfinite(hz)):
            raise ValueError(f"view rate must be >= 0 Hz, got {hz!r}")
        self._period = 1.0 / hz if hz > 0 else 0.0
        self._last = -math.inf

    def due(self, t: float, source: str) -> bool:
        if t == self._last:  # the pose of the state just let through
            return True
        if source == "radar" or t - self._last >= self._period - VIEW_TOLERANCE_S:
            self._last = t
            return True
        return False


class LogRecorder:
    """Routes bus payloads into a run log (no transport here: the tests feed it directly).

    Why a sensor clock: MCAP viewers play a file by log time, so every message
    is logged at sensor time and the file spans the drive. Service messages
    (status, end of stream) carry the wall clock; they are logged at the
    latest sensor time seen, and those that come before any sensor message are
    held until the first one (or the end) so the timeline never starts in 1970
    or years after the drive.
    """

    def __init__(
        self,
        log: RunLogWriter,
        *,
        preview_every: int = 10,
        preview_size: int = 320,
        image_size: int = 640,
        view_hz: float = 0.0,
    ) -> None:
        """``view_hz``: see :class:`ViewRate`."""
        if preview_every < 0 or preview_size < 16:
            raise ValueError(f"preview_every must be >= 0 and preview_size >= 16, got {preview_every}, {preview_size}")
        self.log = log
        self.preview_every = preview_every
        self.preview_size = preview_size
        self._image_size = image_size
        self._polar: PolarToCartesian | None = None
        self._resolution = self._cover(constants.BOREAS_OLD.cart_resolution)
        self._clock_ns: int | None = None
        self._held: list[tuple[str, bytes, str, int]] = []
        self.ros = RosView()
        #: one rate per fused type: a batch of states comes before its poses,
        #: and the same times give both the same choice
        self.views = {State: ViewRate(view_hz), Pose: ViewRate(view_hz)}
        self._trail: deque[tuple[float, float, float]] = deque(maxlen=TRAIL_SCANS)
        self.received = 0
        self.poses = 0
        self.radar_poses = 0
        self.bad_poses = 0
        self.scans = 0
        #: the newest scan logged (its sequence number): the replay's credit
        self.scan_seq = -1
        self.rejected = 0
        self.previews = 0
        self.preview_errors = 0

    def record(self, key: str, payload: bytes, received_ns: int | None = None) -> bool:
        """Log one payload (``received_ns``: when it arrived, wall clock; default
        now); True once the run's final end-of-stream marker arrived."""
        self.received += 1
        messages: list[Message] = []
        try:
            messages = decode_all(payload, key)
            for message in messages:
                if not isinstance(message, _WALL_CLOCK) and not (math.isfinite(message.t) and message.t >= 0):
                    raise MessageError(f"{message.SCHEMA}: sensor time {message.t!r} is not a time")
        except MessageError:
            messages = []  # logged raw anyway: a foreign message is evidence
            self.rejected += 1
        newest = messages[-1] if messages else None
        # a batch is one record, on the channel of its messages' type, at its newest message's time
        schema = newest.SCHEMA if newest is not None else ""
        received_ns = time.time_ns() if received_ns is None else received_ns
        if newest is None or isinstance(newest, _WALL_CLOCK):
            self._log_on_sensor_clock(key, payload, schema, received_ns)
        else:
            time_ns = int(round(max(m.t for m in messages) * 1e9))
            self._advance_clock(time_ns)
            self.log.raw(key, payload, time_ns, schema, received_ns)
            for message in messages:
                self._route(message)
        return newest is not None and is_final_eos(newest)

    def close(self) -> None:
        """Write what is still held (a run that never produced sensor data), then finish the file."""
        self._release(0)
        self.log.close()

    def _log_on_sensor_clock(self, key: str, payload: bytes, schema: str, received_ns: int) -> None:
        if self._clock_ns is None:
            self._held.append((key, payload, schema, received_ns))
        else:
            self.log.raw(key, payload, self._clock_ns, schema, received_ns)

    def _advance_clock(self, time_ns: int) -> None:
        if self._clock_ns is None:
            self._release(time_ns)
        self._clock_ns = time_ns if self._clock_ns is None else max(self._clock_ns, time_ns)

    def _release(self, time_ns: int) -> None:
        for key, payload, schema, received_ns in self._held:
            self.log.raw(key, payload, time_ns, schema, received_ns)
        self._held.clear()

    def _route(self, message: Message) -> None:
        view = self.views.get(type(message))
        viewed = view is None or view.due(message.t, message.source)  # a State or a Pose: it has a source
        if viewed:
            for out in self.ros.feed(message):
                self.log.ros2(out.topic, out.typename, out.data, out.t)
        if isinstance(message, Pose):
            self._log_pose(message, viewed)
        elif isinstance(message, State):
            if viewed:
                self._log_state(message)
        elif isinstance(message, Init):
            self._resolution = self._cover(message.resolution)
            self._polar = None
        elif isinstance(message, Scan):
            self.scan_seq = max(self.scan_seq, message.seq)
            if not message.error:
                if self.preview_every and self.scans % self.preview_every == 0:
                    self._log_preview(message)
                self.scans += 1

    def _log_pose(self, message: Pose, viewed: bool) -> None:
        pose = self.ros.odom_pose(message)
        if pose is None:  # a diverged filter: the raw message shows it, the trajectory channel stays valid JSON
            self.bad_poses += 1
            return
        self.poses += 1
        if viewed:
            self.log.pose(message.t, *pose)
        if message.source == "radar":  # one trail point per scan
            self._trail.append(pose)
            self.radar_poses += 1
            if self.radar_poses % TRAIL_EVERY == 0:
                self.log.trail(message.t, self._trail)

    def _log_state(self, message: State) -> None:
        values = dict(zip(FILTER_STATE_FIELDS, (*message.state, message.gyro_bias)))
        if all(math.isfinite(v) for v in values.values()):
            self.log.filter_state(message.t, values)

    def _cover(self, odometry_resolution: float) -> float:
        """Preview m/px that covers the same area as the odometry's image."""
        return odometry_resolution * self._image_size / self.preview_size

    def _log_preview(self, message: Scan) -> None:
        try:
            image = self._preview(message)
        except ValueError:  # stored bytes that do not decode (DatasetError), azimuths the polar
            # warp cannot use: the scan is logged as it came, with no preview
            self.preview_errors += 1
            return
        self.log.radar_preview(message.t, image)
        self.previews += 1

    def _preview(self, message: Scan) -> NDArray[np.uint8]:
        if self._polar is None:
            self._polar = PolarToCartesian(self.preview_size, self._resolution)
        return np.clip(self._polar(radar_scan_of(message, self._polar.reach)) * 255.0 + 0.5, 0, 255).astype(np.uint8)


def _report(stats: ServiceStats, recorder: LogRecorder, inbox: Inbox, log: RunLogWriter, scan_key: str) -> None:
    """The counters the logger's status carries (the replay's credit reads ``scan_seq``)."""
    stats.set("durable", log.durable_messages)  # acknowledged: in the file
    for name in ("received", "rejected", "poses", "bad_poses", "previews", "preview_errors", "scan_seq"):
        stats.set(name, getattr(recorder, name))
    stats.set("queued", inbox.waiting)
    scans_not_logged = inbox.dropped_by_key.get(scan_key, 0)
    stats.set("scans_not_logged", scans_not_logged)
    stats.set("messages_not_logged", inbox.dropped - scans_not_logged)


def run(args: argparse.Namespace) -> int:
    """Subscribe, record until the final end of stream or a signal, finish the file."""
    config = load_config(args.config)
    stop = stop_on_signals()
    # a restart never overwrites: the previous life's file is evidence
    log = RunLogWriter(unused_path(args.out), compression=config.stream.log_compression)
    vehicle = args.vehicle or config.stream.vehicle
    log.metadata("fdrio.run", {"vehicle": vehicle, "version": __version__, "config": json.dumps(config.to_dict())})
    recorder = LogRecorder(
        log, preview_every=args.preview_every, preview_size=args.preview_size,
        image_size=config.radar.image_size, view_hz=config.stream.view_hz,
    )
    end: float | None = None
    try:
        bus = Bus(settings_from_args(args), vehicle, "logger", config.stream.mode)
        try:
            # live: at most LIVE_SCANS_QUEUED scans and LIVE_MESSAGES_QUEUED of each
            # IMU-rate key wait to be written, newer ones are counted (scans_not_logged,
            # messages_not_logged) and left out; lossless: the replay waits for us
            keys = bus.keys
            live = config.stream.mode == "live"
            bounds = {keys.scan: LIVE_SCANS_QUEUED, **dict.fromkeys((keys.imu, keys.state, keys.pose, keys.odom_radar), LIVE_MESSAGES_QUEUED)}
            # the memory (what a restarted service recalls) is fed from the inbox's subscription
            memory = bus.serve_latest(keys.all, subscribe=False)
            inbox = bus.inbox(keys.all, bounds=bounds if live else None, memory=memory)
            if recorder.preview_every:
                compile_decoder()  # now, not at the first preview (about 1 s, while messages queue)
            bus.announce()
            bus.start_status()
            bus.stats.state = "running"
            sync_every = config.stream.fsync_seconds
            next_sync = time.monotonic() + sync_every
            while not stop.is_set() and (end is None or time.monotonic() < end):
                item = inbox.get_stamped(timeout=0.1)
                if sync_every and time.monotonic() >= next_sync:
                    log.sync()
                    next_sync = time.monotonic() + sync_every
                if item is not None and recorder.record(*item) and end is None:
                    end = time.monotonic() + args.drain_s  # the services' final status follows their end of stream
                if item is None or inbox.waiting == 0 or recorder.received % COUNTS_EVERY == 0:
                    _report(bus.stats, recorder, inbox, log, keys.scan)
        finally:
            bus.stats.state = "stopped" if end is None else "done"
            bus.close()
    finally:
        recorder.close()
    print(f"logger: wrote {log.path} ({'stopped' if end is None else 'end of stream'})", file=sys.stderr)
    return 0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The logger's options, for its own parser and for ``fdrio service logger``."""
    parser.add_argument("--out", type=Path, required=True, help="MCAP file to write")
    parser.add_argument("--config", type=Path, default=None, help="fdrio TOML configuration")
    parser.add_argument("--vehicle", default=None, help="namespace (default: stream.vehicle of the config)")
    add_bus_arguments(parser)
    parser.add_argument("--preview-every", type=int, default=10, help="radar preview image every N-th scan (0: none)")
    parser.add_argument("--preview-size", type=int, default=320, help="preview image side, pixels")
    parser.add_argument("--drain-s", type=float, default=0.5, help="keep recording this long after the final end of stream")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="fdrio-logger", description=__doc__.split("\n\n")[0])
    add_arguments(parser)
    return parser


def main(argv: list[str] | None = None) -> int:
    return run(build_parser().parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
