"""Run logs as MCAP files that Foxglove opens, and reading them back.

Why MCAP: one self-describing, indexed file holds every bus message of a run
(replayable, evaluable) *and* channels a viewer understands, so a user drops
the log into Foxglove and sees the car drive. Three Foxglove channels are
written next to the raw messages, all JSON with the ``foxglove.*`` JSON
schemas: the trajectory (``foxglove.PoseInFrame`` on ``/fdrio/pose``), the
same pose as a transform ``world -> base_link`` on ``/tf`` (so the 3D panel
follows the car), and a cartesian radar preview (``foxglove.CompressedImage``,
PNG).

Why the care about crashes: a vehicle loses power, a container is killed. The
file is chunked and every finished chunk goes straight to the kernel (no
user-space buffer), so a crash loses at most the chunk being filled; a chunk
is closed when it reaches ``chunk_size`` bytes or spans ``max_chunk_s`` of log
time, which bounds the loss for slow streams too. The reader here recovers
every whole chunk of an unfinished file (CRCs validated). ``close()`` writes
the summary and footer, is idempotent, and is safe from a signal handler.
Chunks are zstd-compressed by default (about 30 % of the raw size on real
Navtech scans); ``zstandard`` and ``lz4`` are dependencies of ``mcap`` itself,
so no package is added for it.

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

POSE_TOPIC = "/fdrio/pose"
TF_TOPIC = "/tf"
PREVIEW_TOPIC = "/fdrio/radar/preview"
WORLD_FRAME = "world"
BODY_FRAME = "base_link"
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


#: the three Foxglove schemas this module writes, by schema name
FOXGLOVE_SCHEMAS: dict[str, dict[str, Any]] = {
    "foxglove.PoseInFrame": _object_schema(
        "foxglove.PoseInFrame",
        "A timestamped pose for an object or reference frame in 3D space",
        {
            "timestamp": _time_schema("Timestamp of pose"),
            "frame_id": {"type": "string", "description": "Frame of reference for pose position and orientation"},
            "pose": _object_schema(
                "foxglove.Pose",
                "Pose in 3D space",
                {
                    "position": _vector3("Point denoting position in 3D space"),
                    "orientation": _quaternion("Quaternion denoting orientation in 3D space"),
                },
            ),
        },
    ),
    "foxglove.FrameTransform": _object_schema(
        "foxglove.FrameTransform",
        "A transform between two reference frames in 3D space",
        {
            "timestamp": _time_schema("Timestamp of transform"),
            "parent_frame_id": {"type": "string", "description": "Name of the parent frame"},
            "child_frame_id": {"type": "string", "description": "Name of the child frame"},
            "translation": _vector3("Translation component of the transform"),
            "rotation": _quaternion("Rotation component of the transform"),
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
_SCHEMA_BYTES = {name: json.dumps(schema).encode() for name, schema in FOXGLOVE_SCHEMAS.items()}


def _foxglove_time(t: float) -> dict[str, int]:
    """Float seconds -> ``{"sec", "nsec"}``; exact back to the float for epoch times.

    ``t - floor(t)`` is exact in floating point, and a nanosecond is far below
    the spacing of float seconds near 1.6e9, so ``sec + nsec * 1e-9`` gives the
    same float back.
    """
    if not math.isfinite(t) or t < 0:
        raise ValueError(f"timestamp must be a finite, non-negative number of seconds, got {t!r}")
    sec = math.floor(t)
    nsec = round((t - sec) * 1e9)
    if nsec == 1_000_000_000:
        sec, nsec = sec + 1, 0
    return {"sec": int(sec), "nsec": int(nsec)}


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
        """Nothing is buffered here; durability against power loss is ``fsync``'s job in ``close``."""

    def close(self) -> None:
        os.fsync(self._fd)
        os.close(self._fd)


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

    def raw(self, topic: str, payload: bytes, log_time_ns: int, schema_name: str) -> bool:
        """Log one bus message as it travelled (msgpack), on a channel named by its key."""
        return self._write(topic, schema_name, SchemaEncoding.SelfDescribing, b"", RAW_ENCODING, payload, log_time_ns)

    def pose(self, t: float, x: float, y: float, yaw: float) -> bool:
        """Log a body pose in the world frame on the pose channel and on ``/tf``."""
        stamp = _foxglove_time(t)
        position = {"x": float(x), "y": float(y), "z": 0.0}
        orientation = {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2.0), "w": math.cos(yaw / 2.0)}
        pose_msg = {"timestamp": stamp, "frame_id": WORLD_FRAME, "pose": {"position": position, "orientation": orientation}}
        tf_msg = {
            "timestamp": stamp,
            "parent_frame_id": WORLD_FRAME,
            "child_frame_id": BODY_FRAME,
            "translation": position,
            "rotation": orientation,
        }
        time_ns = _time_ns(stamp)
        return self._write_json(POSE_TOPIC, "foxglove.PoseInFrame", pose_msg, time_ns) and self._write_json(
            TF_TOPIC, "foxglove.FrameTransform", tf_msg, time_ns
        )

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
                self._add(channel, data, int(log_time_ns))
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

    def _add(self, channel: int, data: bytes, log_time_ns: int) -> None:
        before = self._file.tell()
        self._writer.add_message(channel, log_time=log_time_ns, data=data, publish_time=log_time_ns)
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
    """The trajectory of a run log: the pose channel, in file order, yaw wrapped to [-pi, pi).

    Works on an unfinished log too (every whole chunk). ``stamps`` is left
    empty: a log has no dataset stamps of its own.
    """
    reader = RunLogReader(path)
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
        raise RunLogError(f"{reader.path}: no poses on {POSE_TOPIC}")
    return PoseSeries(np.array(t), np.array(x), np.array(y), wrap_angle(np.array(yaw)))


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
