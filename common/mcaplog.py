"""Run logs as MCAP files that Foxglove opens, and reading them back.

Why MCAP: one self-describing, indexed file holds every bus message of a run
(replayable, evaluable) *and* channels a viewer understands, so a user drops
the log into Foxglove and sees the car drive. Next to the raw messages go
JSON channels with the ``foxglove.*`` JSON schemas: the trajectory
(``foxglove.PoseInFrame`` on ``/fdrio/pose``, in REP-105's ``odom`` frame:
see :mod:`fdrio.ros2.frames`), a trail of the recent poses
(``foxglove.PosesInFrame`` on ``/fdrio/trail``), a cartesian radar preview
(``foxglove.CompressedImage``, PNG), and the filter state with its gyro bias
(``fdrio.FilterState`` on ``/fdrio/state``, for plots). ROS 2 channels
(schema encoding ``ros2msg``, message encoding ``cdr``) carry what
:class:`fdrio.ros2.view.RosView` makes: ``/tf``, ``/tf_static``,
``/fdrio/odom`` and ``/imu``, which ROS 2 tools and Foxglove read as such.

Why the care about crashes: a vehicle loses power, a container is killed. The
file is chunked and every finished chunk goes straight to the kernel (no
user-space buffer), so a crash loses at most the chunk being filled; a chunk
is closed when it reaches ``chunk_size`` bytes or spans ``max_chunk_s`` of log
time, which bounds the loss for slow streams too. The reader here recovers
every whole chunk of an unfinished file (CRCs validated). ``close()`` writes
the summary and footer, is idempotent, and is safe from a signal handler.
Chunks are zstd-compressed by default (decoded Navtech power to about a
third; a replayed scan arrives as its PNG, which zstd leaves as it is and
passes through in well under a millisecond); ``zstandard`` and ``lz4`` are
dependencies of ``mcap`` itself, so no package is added for it.

Poses are in the library's convention (x forward, y left, z up; yaw
counter-clockwise about z), which is also Foxglove's (FLU, right-handed), so
the orientation is the z-axis quaternion ``(0, 0, sin(yaw/2), cos(yaw/2))``.
"""

from __future__ import annotations

import base64
import io
import json
import math
import os
import struct
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Iterator

import numpy as np
from mcap.exceptions import EndOfFile, McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Message, Schema
from mcap.stream_reader import CRCValidationError, StreamReader, breakup_chunk
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType, Writer
from numpy.typing import NDArray

from .datasets.base import DatasetError, PoseSeries
from .datasets.png import encode_gray_png
from .geometry import wrap_angle
from .messages import MessageError, Pose, decode_all
from .ros2.frames import BASE_LINK, MAP, ODOM, OdomFrame, quaternion_yaw
from .ros2.messages import time_parts
from .ros2.typesupport import TF_MESSAGE, deserialize, message_definition
from .ros2.view import TF_STATIC_TOPIC

POSE_TOPIC = "/fdrio/pose"
TRAIL_TOPIC = "/fdrio/trail"
STATE_TOPIC = "/fdrio/state"
PREVIEW_TOPIC = "/fdrio/radar/preview"
BODY_FRAME = BASE_LINK
#: schema name of the raw pose messages (fdrio.messages.Pose)
RAW_POSE_SCHEMA = Pose.SCHEMA
#: message encoding of the raw bus messages (fdrio.messages' codec)
RAW_ENCODING = MessageEncoding.MessagePack

_MAGIC = b"\x89MCAP0\r\n"
_RECORD_HEADER = struct.Struct("<BQ")
_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}


class RunLogError(DatasetError):
    """A run log is not MCAP, is corrupt, or lacks what was asked for (names the file)."""


# --- Foxglove JSON schemas (field names exactly as foxglove/schemas) ---------


def _time_schema(description: str) -> dict[str, Any]:
    return {
        "type": "object",
        "title": "time",
        "properties": {
            "sec": {"type": "integer", "minimum": 0},
            "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999},
        },
        "description": description,
    }


def _xyz_schema(title: str, description: str, names: str) -> dict[str, Any]:
    return {
        "title": title,
        "description": description,
        "type": "object",
        "properties": {name: {"type": "number"} for name in names},
    }


def _vector3(description: str) -> dict[str, Any]:
    return _xyz_schema("foxglove.Vector3", description, "xyz")


def _quaternion(description: str) -> dict[str, Any]:
    return _xyz_schema("foxglove.Quaternion", description, "xyzw")


def _object_schema(title: str, description: str, properties: dict[str, Any]) -> dict[str, Any]:
    return {"title": title, "description": description, "type": "object", "properties": properties}


def _pose_schema() -> dict[str, Any]:
    return _object_schema(
        "foxglove.Pose",
        "Pose in 3D space",
        {
            "position": _vector3("Point denoting position in 3D space"),
            "orientation": _quaternion("Quaternion denoting orientation in 3D space"),
        },
    )


_FRAME_ID = {"type": "string", "description": "Frame of reference for pose position and orientation"}

#: the Foxglove schemas this module writes, by schema name
FOXGLOVE_SCHEMAS: dict[str, dict[str, Any]] = {
    "foxglove.PoseInFrame": _object_schema(
        "foxglove.PoseInFrame",
        "A timestamped pose for an object or reference frame in 3D space",
        {"timestamp": _time_schema("Timestamp of pose"), "frame_id": _FRAME_ID, "pose": _pose_schema()},
    ),
    "foxglove.PosesInFrame": _object_schema(
        "foxglove.PosesInFrame",
        "An array of timestamped poses for an object or reference frame in 3D space",
        {
            "timestamp": _time_schema("Timestamp of pose"),
            "frame_id": _FRAME_ID,
            "poses": {"type": "array", "items": _pose_schema(), "description": "Poses in 3D space"},
        },
    ),
    "foxglove.CompressedImage": _object_schema(
        "foxglove.CompressedImage",
        "A compressed image",
        {
            "timestamp": _time_schema("Timestamp of image"),
            "frame_id": {"type": "string", "description": "Frame of reference for the image"},
            "data": {"type": "string", "contentEncoding": "base64", "description": "Compressed image data"},
            "format": {"type": "string", "description": "Image format"},
        },
    ),
}
#: fdrio's own JSON schema: the filter state after each event, for Foxglove's Plot panel
FILTER_STATE_FIELDS = ("vx", "vy", "wz", "ax", "ay", "gyro_bias")
FILTER_STATE_SCHEMA: dict[str, Any] = _object_schema(
    "fdrio.FilterState",
    "The Kalman filter state [vx, vy, wz, ax, ay] (body frame, m/s, rad/s, m/s^2) and the gyro bias it removes (rad/s)",
    {"timestamp": _time_schema("Time of the event"), **{name: {"type": "number"} for name in FILTER_STATE_FIELDS}},
)
_SCHEMA_BYTES = {
    name: json.dumps(schema).encode()
    for name, schema in {**FOXGLOVE_SCHEMAS, "fdrio.FilterState": FILTER_STATE_SCHEMA}.items()
}
#: ROS 2 channels in an MCAP (as rosbag2 writes them)
ROS2_SCHEMA_ENCODING = "ros2msg"
ROS2_MESSAGE_ENCODING = "cdr"


def _foxglove_time(t: float) -> dict[str, int]:
    """Float seconds -> ``{"sec", "nsec"}``, exact back to the float (:func:`fdrio.ros2.messages.time_parts`)."""
    sec, nsec = time_parts(t)
    return {"sec": sec, "nsec": nsec}


def _pose_json(x: float, y: float, yaw: float) -> dict[str, Any]:
    return {
        "position": {"x": float(x), "y": float(y), "z": 0.0},
        "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2.0), "w": math.cos(yaw / 2.0)},
    }


def _time_ns(stamp: dict[str, int]) -> int:
    return stamp["sec"] * 1_000_000_000 + stamp["nsec"]


# --- writing -------------------------------------------------------------------


class _KernelFile:
    """A write-only file with no user-space buffer.

    Why: ``mcap.writer.Writer`` hands each finished chunk to ``write`` in one
    call; passing it straight to ``os.write`` means a chunk is in the kernel
    (and survives SIGKILL) the moment it is finished. A plain ``open()`` would
    keep up to a buffer's worth in the dying process. (The Writer wraps raw
    ``io`` files in a buffer, so this is deliberately not an ``io.RawIOBase``.)
    """

    def __init__(self, path: Path) -> None:
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self._position = 0

    def write(self, data: bytes) -> int:
        view = memoryview(data)
        while view:
            written = os.write(self._fd, view)
            view = view[written:]
        self._position += len(data)
        return len(data)

    def tell(self) -> int:
        return self._position

    def flush(self) -> None:
        """Nothing is buffered here; durability against power loss is :meth:`sync`'s job."""

    def sync(self) -> None:
        os.fsync(self._fd)

    def close(self) -> None:
        os.fsync(self._fd)
        os.close(self._fd)


def unused_path(path: str | Path) -> Path:
    """``path``, or where a file is there ``<stem>.1<suffix>``, ``<stem>.2<suffix>``, ...:
    a restarted logger opens a new log and never overwrites its previous life's."""
    path = Path(path)
    candidate, n = path, 0
    while candidate.exists():
        n += 1
        candidate = path.with_name(f"{path.stem}.{n}{path.suffix}")
    return candidate


class RunLogWriter:
    """Writes one run log; thread-safe (the bus delivers on its own threads).

    Every write returns ``False`` instead of writing once the log is closed, so
    a message that races a shutdown is counted (``late_messages``), not a crash.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        chunk_size: int = 1 << 20,
        max_chunk_s: float = 1.0,
        compression: str = "zstd",
        preview_frame: str = BODY_FRAME,
    ) -> None:
        if compression not in _COMPRESSION:
            raise ValueError(f"compression must be one of {', '.join(_COMPRESSION)}, got {compression!r}")
        if chunk_size <= 0 or max_chunk_s <= 0:
            raise ValueError("chunk_size and max_chunk_s must be positive")
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = _KernelFile(self.path)
        self._writer = Writer(
            self._file,  # type: ignore[arg-type]  # duck-typed stream, see _KernelFile
            chunk_size=chunk_size,
            compression=_COMPRESSION[compression],
            enable_data_crcs=True,
        )
        self._writer.start(profile="", library="fdrio")
        self._max_chunk_ns = int(max_chunk_s * 1e9)
        self._preview_frame = preview_frame
        self._schemas: dict[tuple[str, str], int] = {}
        self._channels: dict[str, int] = {}
        self._chunk_start_ns: int | None = None
        self._pending = 0
        #: messages in chunks that are already in the file (survive a crash)
        self.durable_messages = 0
        #: messages refused because they arrived after ``close()``
        self.late_messages = 0
        # Re-entrant: a signal handler may call close() on the thread that is writing.
        self._lock = threading.RLock()
        self._busy = False
        self._close_requested = False
        self._closed = False

    # -- public API --

    @property
    def closed(self) -> bool:
        return self._closed

    def raw(self, topic: str, payload: bytes, log_time_ns: int, schema_name: str, received_ns: int | None = None) -> bool:
        """Log one bus message as it travelled (msgpack), on a channel named by
        its key. ``log_time_ns`` is the sensor time (Foxglove plays a run on
        it); ``received_ns``, the wall-clock time the logger received it, goes
        in the record's publish time (``fdrio bench --stream`` times the
        pipeline with it), else the sensor time does."""
        return self._write(topic, schema_name, SchemaEncoding.SelfDescribing, b"", RAW_ENCODING, payload, log_time_ns, received_ns)

    def pose(self, t: float, x: float, y: float, yaw: float, frame_id: str = ODOM) -> bool:
        """Log a base_link pose on the pose channel (in ``odom`` unless told otherwise).

        Where the log has no ``map -> odom`` on ``/tf_static``, map and odom
        coincide for :func:`read_poses`."""
        stamp = _foxglove_time(t)
        message = {"timestamp": stamp, "frame_id": frame_id, "pose": _pose_json(x, y, yaw)}
        return self._write_json(POSE_TOPIC, "foxglove.PoseInFrame", message, _time_ns(stamp))

    def trail(self, t: float, poses: Iterable[tuple[float, float, float]], frame_id: str = ODOM) -> bool:
        """Log recent poses as one ``foxglove.PosesInFrame`` (the 3D panel draws it as a line)."""
        stamp = _foxglove_time(t)
        message = {"timestamp": stamp, "frame_id": frame_id, "poses": [_pose_json(*p) for p in poses]}
        return self._write_json(TRAIL_TOPIC, "foxglove.PosesInFrame", message, _time_ns(stamp))

    def filter_state(self, t: float, values: dict[str, float]) -> bool:
        """Log the filter state (``FILTER_STATE_FIELDS``) on the state channel."""
        stamp = _foxglove_time(t)
        message = {"timestamp": stamp, **{name: float(values[name]) for name in FILTER_STATE_FIELDS}}
        return self._write_json(STATE_TOPIC, "fdrio.FilterState", message, _time_ns(stamp))

    def ros2(self, topic: str, typename: str, data: bytes, t: float) -> bool:
        """Log one CDR-serialized ROS 2 message (``pkg/msg/Name``) on a ROS 2 channel at sensor time ``t``."""
        schema = message_definition(typename).encode()
        time_ns = _time_ns(_foxglove_time(t))
        return self._write(topic, typename, ROS2_SCHEMA_ENCODING, schema, ROS2_MESSAGE_ENCODING, data, time_ns)

    def radar_preview(self, t: float, image_u8: NDArray[np.uint8]) -> bool:
        """Log a grayscale preview image (PNG inside ``foxglove.CompressedImage``)."""
        stamp = _foxglove_time(t)
        message = {
            "timestamp": stamp,
            "frame_id": self._preview_frame,
            "data": base64.b64encode(encode_gray_png(image_u8)).decode("ascii"),
            "format": "png",
        }
        return self._write_json(PREVIEW_TOPIC, "foxglove.CompressedImage", message, _time_ns(stamp))

    def sync(self) -> bool:
        """Close the open chunk and fsync the file, so everything logged so
        far survives a crash or a power cut (the logger calls it every
        ``stream.fsync_seconds``); False when closed or inside a write."""
        with self._lock:
            if self._closed or self._busy:
                return False
            if self._pending:
                self._writer.flush()
                self._chunk_closed()
            self._file.sync()
            return True

    def metadata(self, name: str, values: dict[str, str]) -> bool:
        """Record key-value facts about the run (configuration, sequence) as an MCAP metadata record."""
        with self._lock:
            if self._closed or self._busy:  # never inside another record (a signal handler's call)
                return False
            self._writer.add_metadata(name, {str(k): str(v) for k, v in values.items()})
            return True

    def close(self) -> None:
        """Finish the file (last chunk, summary, footer). Idempotent; safe from a signal handler.

        If the handler interrupts a write on the same thread, the close is
        deferred to the end of that write, so the file is never finished
        in the middle of a record.
        """
        with self._lock:
            if self._closed:
                return
            if self._busy:
                self._close_requested = True
                return
            self._finish()

    def __enter__(self) -> "RunLogWriter":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- internals --

    def _write_json(self, topic: str, schema_name: str, message: dict[str, Any], time_ns: int) -> bool:
        schema = _SCHEMA_BYTES[schema_name]
        try:
            data = json.dumps(message, separators=(",", ":"), allow_nan=False).encode()
        except ValueError:  # NaN/inf would make invalid JSON that viewers refuse
            raise ValueError(f"{topic}: a {schema_name} with a non-finite number cannot be logged") from None
        return self._write(topic, schema_name, SchemaEncoding.JSONSchema, schema, MessageEncoding.JSON, data, time_ns)

    def _write(
        self,
        topic: str,
        schema_name: str,
        schema_encoding: str,
        schema_data: bytes,
        message_encoding: str,
        data: bytes,
        log_time_ns: int,
        publish_time_ns: int | None = None,
    ) -> bool:
        with self._lock:
            # Busy before the closed check: a signal handler's close() that
            # lands in between then either finished the file (seen below) or
            # is deferred to the end of this write.
            self._busy = True
            try:
                if self._closed or self._close_requested:
                    self.late_messages += 1
                    return False
                before = self._file.tell()
                channel = self._channel(topic, schema_name, schema_encoding, schema_data, message_encoding)
                self._note_chunks(before)  # registering can close a full chunk
                self._add(channel, data, int(log_time_ns), publish_time_ns)
                return True
            finally:
                self._busy = False
                if self._close_requested and not self._closed:
                    self._finish()

    def _channel(self, topic: str, schema_name: str, schema_encoding: str, schema_data: bytes, encoding: str) -> int:
        """Channel id of a topic; one channel per topic (a topic has one message type)."""
        channel = self._channels.get(topic)
        if channel is None:
            schema = self._schemas.get((schema_name, schema_encoding))
            if schema is None:
                schema = self._writer.register_schema(schema_name, schema_encoding, schema_data)
                self._schemas[(schema_name, schema_encoding)] = schema
            channel = self._writer.register_channel(topic, encoding, schema)
            self._channels[topic] = channel
        return channel

    def _add(self, channel: int, data: bytes, log_time_ns: int, publish_time_ns: int | None = None) -> None:
        before = self._file.tell()
        publish = log_time_ns if publish_time_ns is None else int(publish_time_ns)
        self._writer.add_message(channel, log_time=log_time_ns, data=data, publish_time=publish)
        self._pending += 1
        if self._note_chunks(before):
            return
        if self._chunk_start_ns is None:
            self._chunk_start_ns = log_time_ns
        elif log_time_ns - self._chunk_start_ns >= self._max_chunk_ns:
            self._writer.flush()  # close the chunk by age
            self._chunk_closed()

    def _note_chunks(self, before: int) -> bool:
        """The Writer closes chunks by size on its own; the file growing is the sign."""
        if self._file.tell() == before:
            return False
        self._chunk_closed()
        return True

    def _chunk_closed(self) -> None:
        self.durable_messages += self._pending
        self._pending = 0
        self._chunk_start_ns = None

    def _finish(self) -> None:
        self._closed = True
        try:
            self._writer.finish()
            self._chunk_closed()
        finally:
            self._file.close()


# --- reading -------------------------------------------------------------------


@dataclass(frozen=True)
class LoggedMessage:
    """One message read back from a run log."""

    topic: str
    schema_name: str
    message_encoding: str
    log_time_ns: int
    data: bytes
    #: the record's publish time (a raw bus message: when the logger received it, wall clock)
    publish_time_ns: int = 0


class _BoundedFile(io.RawIOBase):
    """Read-only view of the first ``limit`` bytes of a file (the whole records)."""

    def __init__(self, path: Path, limit: int) -> None:
        self._f = open(path, "rb")
        self._left = limit

    def readable(self) -> bool:
        return True

    def readinto(self, buffer: Any) -> int:
        view = memoryview(buffer)[: self._left]
        n = self._f.readinto(view)
        self._left -= n
        return n

    def close(self) -> None:
        self._f.close()
        super().close()


class RunLogReader:
    """Reads a run log, finished or not.

    A finished file is read to its footer. An unfinished one (the writer was
    killed) is read up to the last whole record, so every chunk that reached
    the file is recovered; ``complete`` says which it was. Chunk and data
    section CRCs are validated; a mismatch raises :class:`RunLogError`.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        try:
            self.size = self.path.stat().st_size
            self.readable_bytes, self.complete = self._scan()
        except FileNotFoundError:
            raise RunLogError(f"{self.path}: run log not found") from None
        #: chunks decoded so far by :meth:`messages`
        self.chunks_read = 0

    def _scan(self) -> tuple[int, bool]:
        """Walk the record headers: (bytes of whole records, whether the footer is there)."""
        with open(self.path, "rb") as f:
            if f.read(len(_MAGIC)) != _MAGIC:
                raise RunLogError(f"{self.path}: not an MCAP file (bad magic)")
            position = len(_MAGIC)
            while True:
                header = f.read(_RECORD_HEADER.size)
                if len(header) < _RECORD_HEADER.size:
                    return position, False
                opcode, length = _RECORD_HEADER.unpack(header)
                end = position + _RECORD_HEADER.size + length
                if end > self.size:
                    return position, False
                if opcode == Opcode.FOOTER:
                    f.seek(end)
                    if f.read(len(_MAGIC)) == _MAGIC:
                        return end + len(_MAGIC), True
                    return position, False
                f.seek(end)
                position = end

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[LoggedMessage]:
        """Every message in file order (the order it was written), optionally of some topics only."""
        wanted = None if topics is None else set(topics)
        schemas: dict[int, Schema] = {}
        channels: dict[int, Channel] = {}
        source = _BoundedFile(self.path, self.readable_bytes)
        reader = StreamReader(source, emit_chunks=True, validate_crcs=True)
        try:
            for record in self._records(reader):
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message):
                    channel = channels.get(record.channel_id)
                    if channel is None:
                        raise RunLogError(f"{self.path}: message on unknown channel {record.channel_id}")
                    if wanted is not None and channel.topic not in wanted:
                        continue
                    schema = schemas.get(channel.schema_id)
                    yield LoggedMessage(
                        channel.topic,
                        schema.name if schema else "",
                        channel.message_encoding,
                        record.log_time,
                        record.data,
                        record.publish_time,
                    )
        finally:
            source.close()

    def _records(self, reader: StreamReader) -> Iterator[Any]:
        records = reader.records
        while True:
            try:
                record = next(records)
            except StopIteration:
                return
            except EndOfFile:
                if self.complete:
                    raise RunLogError(f"{self.path}: ends before its footer") from None
                return  # an unfinished log ends after its last whole record
            except CRCValidationError as err:
                raise RunLogError(f"{self.path}: corrupt data section: {err}") from None
            except (McapError, struct.error) as err:
                raise RunLogError(f"{self.path}: not a readable MCAP file: {err}") from None
            if isinstance(record, Chunk):
                self.chunks_read += 1
                yield from self._unpack(record)
            else:
                yield record

    def _unpack(self, chunk: Chunk) -> list[Any]:
        try:
            return breakup_chunk(chunk, validate_crc=True)
        except CRCValidationError as err:
            raise RunLogError(f"{self.path}: chunk {self.chunks_read} is corrupt: {err}") from None
        except Exception as err:  # each codec (zstd, lz4) has its own error type
            raise RunLogError(f"{self.path}: chunk {self.chunks_read} cannot be decoded: {err!r}") from None


def read_poses(path: str | Path) -> PoseSeries:
    """The trajectory of a run log in the dataset's world (``map``), yaw wrapped to [-pi, pi).

    The raw pose messages (``fdrio.Pose``, exactly as the fusion sent them),
    where the log has them: the finite ones, in file order (a diverged pose
    or a foreign payload on the pose key is left out, as the logger leaves it
    out of the pose channel). A log without
    them (written with :meth:`RunLogWriter.pose` alone) gives its pose
    channel composed with the ``map -> odom`` transform on ``/tf_static``
    (none: the two frames coincide). Works on an unfinished log too (every
    whole chunk). ``stamps`` is left empty: a log has no dataset stamps.
    """
    reader = RunLogReader(path)
    raw = _raw_poses(reader)
    if raw is not None:
        return raw
    t, x, y, yaw = [], [], [], []
    for index, message in enumerate(reader.messages([POSE_TOPIC])):
        try:
            pose = json.loads(message.data)
            stamp, position, q = pose["timestamp"], pose["pose"]["position"], pose["pose"]["orientation"]
            t.append(stamp["sec"] + stamp["nsec"] * 1e-9)
            x.append(float(position["x"]))
            y.append(float(position["y"]))
            yaw.append(2.0 * math.atan2(float(q["z"]), float(q["w"])))
        except (ValueError, KeyError, TypeError) as err:
            raise RunLogError(f"{reader.path}: {POSE_TOPIC} message {index}: not a foxglove.PoseInFrame: {err!r}") from None
    if not t:
        raise RunLogError(f"{reader.path}: no poses on {POSE_TOPIC} and no raw {RAW_POSE_SCHEMA} messages")
    frame = _odom_frame(reader)
    if frame is None:
        return PoseSeries(np.array(t), np.array(x), np.array(y), wrap_angle(np.array(yaw)))
    return PoseSeries(np.array(t), *frame.to_map_arrays(x, y, yaw))


def _raw_poses(reader: RunLogReader) -> PoseSeries | None:
    """The finite raw ``fdrio.Pose`` messages, or ``None`` where the log has none."""
    rows: list[tuple[float, float, float, float]] = []
    for message in reader.messages():
        if message.schema_name != RAW_POSE_SCHEMA:
            continue
        try:
            poses = decode_all(message.data)  # one pose, or a batch of them
        except MessageError:
            continue  # a foreign payload the logger kept as evidence (it shares the key's channel)
        rows.extend(
            (pose.t, pose.x, pose.y, pose.yaw) for pose in poses
            if isinstance(pose, Pose) and all(math.isfinite(v) for v in (pose.t, pose.x, pose.y, pose.yaw))
        )
    if not rows:
        return None
    t, x, y, yaw = (np.array(column) for column in zip(*rows))
    return PoseSeries(t, x, y, wrap_angle(yaw))


def _odom_frame(reader: RunLogReader) -> OdomFrame | None:
    """The log's ``map -> odom`` (the first on ``/tf_static``), ``None`` where it has none."""
    for message in reader.messages([TF_STATIC_TOPIC]):
        try:
            transforms = deserialize(message.data, TF_MESSAGE).transforms
        except ValueError as err:
            raise RunLogError(f"{reader.path}: {TF_STATIC_TOPIC}: {err}") from None
        for tr in transforms:
            if (tr.header.frame_id, tr.child_frame_id) == (MAP, ODOM):
                q = tr.transform.rotation
                return OdomFrame((tr.transform.translation.x, tr.transform.translation.y, float(quaternion_yaw(q.z, q.w))))
    return None


def summarize(path: str | Path) -> dict[str, Any]:
    """Channels (schema, encoding, count), message total, time span, chunks, and whether the file is finished."""
    reader = RunLogReader(path)
    channels: dict[str, dict[str, Any]] = {}
    start = end = None
    for message in reader.messages():
        entry = channels.setdefault(
            message.topic, {"schema": message.schema_name, "encoding": message.message_encoding, "count": 0}
        )
        entry["count"] += 1
        start = message.log_time_ns if start is None else min(start, message.log_time_ns)
        end = message.log_time_ns if end is None else max(end, message.log_time_ns)
    return {
        "path": str(reader.path),
        "complete": reader.complete,
        "bytes": reader.size,
        "lost_bytes": reader.size - reader.readable_bytes,
        "chunks": reader.chunks_read,
        "messages": sum(c["count"] for c in channels.values()),
        "channels": channels,
        "start_s": None if start is None else start * 1e-9,
        "end_s": None if end is None else end * 1e-9,
    }
