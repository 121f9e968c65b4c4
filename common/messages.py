"""Every key expression and every message the services exchange, and their codec.

Why one module: the replay, odometry, fusion and logger processes (and the
MCAP log read back months later) must agree on names, fields, dtypes and shapes.
Keeping them here, with one schema version, means a field is added in one
place and an old or foreign message is recognised as such instead of being
misread.

Wire format: a msgpack map ``{"schema": <name>, "version": <int>, <fields>}``;
numpy arrays travel as ``{"dtype": str, "shape": [..], "data": raw bytes}``
(C order, little endian). :func:`decode` checks the schema, the version, every
field's type and every array's dtype and shape, and raises
:class:`MessageError` otherwise: the services count that as a rejected
message and carry on.

Batches: the IMU-rate keys (``imu``, ``state``, ``pose``) may carry several
messages of their type in one payload, ``{"schema": "fdrio.Batch", "version":
<int>, "items": [<message map>, ...]}`` (:func:`encode_batch`,
:func:`decode_all`). Why: at 200 Hz a message each cost more in the
bindings of zenoh, msgpack and MCAP, once per message in every process it
passes, than the filter's work on it; a sender batches only what it has at
once (a replay at full speed, a fusion that had a backlog), so at real time
a batch is one message and adds no latency.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import msgpack
import numpy as np
from numpy.typing import NDArray

#: bumped whenever a field changes meaning, is added or removed
#: (version 3 added ``State.imu_seq``, ``State.radar_seq``, ``State.radar_t``;
#: version 4 ``OdomRadar.rotation_source``; version 5 ``Scan.encoded``, ``Scan.encoding``;
#: version 6 the batch, :data:`BATCH_SCHEMA`; version 7 ``State.gyro_bias_variance``;
#: version 8 ``OdomRadar.own_yaw``, ``OdomRadar.own_wz``, ``State.bias_learned``;
#: version 9 ``Scan.doppler_beta``; version 10 ``State.imu_lost``,
#: ``State.scans_lost``, ``State.radar_gap_ms``)
SCHEMA_VERSION = 10
#: the oldest version this build still reads: version 2 only added fields
#: (``State.covariance``, ``State.gyro_bias``), which a version-1 message lacks
#: and gets as their defaults, so run logs written before still read back
OLDEST_READABLE_VERSION = 1

#: the service whose end-of-stream marker ends a run (the last in the chain
#: replay -> radar_odometry -> fusion); the logger finishes its file on it
FINAL_EOS_SOURCE = "fusion"


class MessageError(ValueError):
    """A payload is not a message this version understands (the reason says why)."""


class Keys:
    """The key expressions of one vehicle's namespace ``fdrio/<vehicle>/``."""

    def __init__(self, vehicle: str) -> None:
        if not vehicle or any(c in vehicle for c in "/*$?#"):
            raise ValueError(f"vehicle name {vehicle!r} must be a non-empty key-expression chunk (no / * $ ? #)")
        self.root = f"fdrio/{vehicle}"
        self.scan = f"{self.root}/radar/scan"
        self.imu = f"{self.root}/imu"
        self.odom_radar = f"{self.root}/odom/radar"
        self.state = f"{self.root}/state"
        self.pose = f"{self.root}/pose"
        self.init = f"{self.root}/init"
        self.eos = f"{self.root}/eos"
        #: every data and status key (what the logger records)
        self.all = f"{self.root}/**"
        self.status_all = f"{self.root}/status/*"
        #: liveliness tokens (zenoh keeps them apart from data: ``all`` never sees them)
        self.alive_all = f"{self.root}/alive/*"

    def status(self, service: str) -> str:
        return f"{self.root}/status/{service}"

    def alive(self, service: str) -> str:
        return f"{self.root}/alive/{service}"


def _array(dtype: str, ndim: int, *, since: int = 1) -> Any:
    """Field marker: a numpy array of this dtype and number of dimensions; ``since``
    > 1 marks a field added in that version, empty when an older message lacks it."""
    metadata = {"dtype": np.dtype(dtype), "ndim": ndim, "since": since}
    if since == 1:
        return field(metadata=metadata)
    return field(default_factory=lambda: np.zeros((0,) * ndim, dtype), metadata=metadata)


@dataclass(frozen=True)
class Message:
    """Base of every message: ``seq`` counts per stream, ``t`` is the sensor
    time (float seconds, UNIX epoch) or, for service messages, the wall clock."""

    SCHEMA: ClassVar[str] = ""
    #: every float (scalar or array) must be finite: the message feeds the
    #: filter or the odometry, where one NaN would poison every later state
    #: (the fusion's own outputs may carry NaN: a diverged filter is evidence)
    FINITE: ClassVar[bool] = False
    seq: int
    t: float

    def check(self) -> None:
        """Cross-field shape rules beyond each field's own type (override)."""


@dataclass(frozen=True)
class Init(Message):
    """Start of a replay: the initial pose (ground truth at the first scan) and
    what the consumers need before the first scan."""

    SCHEMA: ClassVar[str] = "fdrio.Init"
    FINITE: ClassVar[bool] = True
    x: float
    y: float
    yaw: float
    sequence: str
    format_name: str
    #: cartesian image resolution the odometry must use, m/px
    resolution: float
    n_scans: int
    n_imu: int


@dataclass(frozen=True)
class Scan(Message):
    """One radar sweep (``t`` = RadarScan.timestamp, the middle azimuth),
    decoded (``power`` and the azimuth arrays) or as its file stores it
    (``encoded``, the file's bytes, with ``encoding`` the dataset format that
    decodes them and ``source`` the file's name; the arrays empty).

    Why both: a replay forwards the dataset's PNG as stored, so the decoding
    runs in the odometry's worker processes, not in the replay, and the
    logger records the file without compressing 1.3 MB of raw power again
    (measured: 7 ms of zstd per scan); a driver on a vehicle sends decoded
    sweeps.

    ``error`` non-empty means the replay could not read the file: the arrays are
    empty and the odometry answers with an explicit "none" measurement, as the
    offline run does, so every scan sequence number is accounted for.
    """

    SCHEMA: ClassVar[str] = "fdrio.RadarScan"
    FINITE: ClassVar[bool] = True
    #: ordering key of the merged event stream (ScanEvent.time)
    time: float
    #: number of IMU events before this scan in the merged stream
    imu_before: int
    power: NDArray[np.uint8] = _array("uint8", 2)
    azimuths: NDArray[np.float64] = _array("float64", 1)
    azimuth_times: NDArray[np.float64] = _array("float64", 1)
    range_resolution: float = 0.0
    range_offset: float = 0.0
    source: str = ""
    error: str = ""
    encoded: bytes = field(default=b"", metadata={"since": 5})
    encoding: str = field(default="", metadata={"since": 5})
    #: the sensor's Doppler constant (``RadarScan.doppler_beta``, s) of a
    #: decoded sweep; an encoded one gets its format's from the decoder
    doppler_beta: float = field(default=0.0, metadata={"since": 9})

    def check(self) -> None:
        n_az = self.power.shape[0]
        if self.azimuths.shape != (n_az,) or self.azimuth_times.shape != (n_az,):
            raise MessageError(
                f"{self.SCHEMA}: power has {n_az} azimuth rows but azimuths {self.azimuths.shape} "
                f"and azimuth_times {self.azimuth_times.shape}"
            )
        if self.encoded and (n_az or not self.encoding or not self.source):
            raise MessageError(f"{self.SCHEMA}: an encoded scan needs its encoding and source and no decoded power")
        if not self.error and not n_az and not self.encoded:
            raise MessageError(f"{self.SCHEMA}: empty scan without an error")


@dataclass(frozen=True)
class Imu(Message):
    """One IMU sample in the body frame (FLU, yaw CCW)."""

    SCHEMA: ClassVar[str] = "fdrio.Imu"
    FINITE: ClassVar[bool] = True
    wz: float
    ax: float
    ay: float
    #: number of scan events before this sample in the merged stream
    radar_before: int


@dataclass(frozen=True)
class OdomRadar(Message):
    """The radar branch's output for one scan (``seq`` = the scan's seq).

    ``kind`` is "measurement" (the fields below hold a RadarMeasurement) or
    "none" (first scan, unreadable or unregistrable scan: the filter only
    integrates up to ``t``). ``t`` is the time the fusion step is stamped with.
    """

    SCHEMA: ClassVar[str] = "fdrio.OdomRadar"
    FINITE: ClassVar[bool] = True
    kind: str
    imu_before: int
    t_prev: float = 0.0
    vx: float = 0.0
    vy: float = 0.0
    wz: float = 0.0
    quality: float = 0.0
    accepted: bool = False
    dx: float = 0.0
    dy: float = 0.0
    dyaw: float = 0.0
    registration_quality: float = 0.0
    #: seconds from the scan's arrival at the service to this output
    latency: float = 0.0
    error: str = ""
    #: "radar" (the radar measured the rotation) or "gyro" (the pair was
    #: turned by the gyro's turn: ``wz`` is not a radar measurement)
    rotation_source: str = field(default="radar", metadata={"since": 4})
    #: a gyro-turned pair that also measured the radar's own de-skewed yaw
    #: rate, ``own_wz`` rad/s (``RadarMeasurement.own_wz``; the fusion wants it
    #: until a stop has taught the gyro bias)
    own_yaw: bool = field(default=False, metadata={"since": 8})
    own_wz: float = field(default=0.0, metadata={"since": 8})

    def check(self) -> None:
        if self.kind not in ("measurement", "none"):
            raise MessageError(f"{self.SCHEMA}: kind must be 'measurement' or 'none', got {self.kind!r}")
        if self.rotation_source not in ("radar", "gyro"):
            raise MessageError(f"{self.SCHEMA}: rotation_source must be 'radar' or 'gyro', got {self.rotation_source!r}")


@dataclass(frozen=True)
class State(Message):
    """The filter state [vx, vy, wz, ax, ay] right after one event."""

    SCHEMA: ClassVar[str] = "fdrio.State"
    state: NDArray[np.float64] = _array("float64", 1)
    #: "imu" or "radar": the event that produced it
    source: str = ""
    #: 5x5 covariance of ``state``; empty (0x0) where no filter runs (radar only) or
    #: in a version-1 message (the ROS 2 Odometry's twist covariance comes from it)
    covariance: NDArray[np.float64] = _array("float64", 2, since=2)
    #: the gyro bias the filter removes (estimated, or the configured one)
    gyro_bias: float = field(default=0.0, metadata={"since": 2})
    #: sequence numbers of the last IMU sample and radar output fused (-1:
    #: none yet) and the time of that radar output: where a restarted fusion
    #: resumes, and how it counts what it lost meanwhile
    imu_seq: int = field(default=-1, metadata={"since": 3})
    radar_seq: int = field(default=-1, metadata={"since": 3})
    radar_t: float = field(default=0.0, metadata={"since": 3})
    #: the variance of ``gyro_bias`` (0: not estimated, or a message older than
    #: version 7). Why: a fusion restarted with the initial variance read
    #: part of every turn as bias until its next stop (the end point of a
    #: simulated drive resumed mid-run: 4.26 m off against 2.28 uninterrupted)
    gyro_bias_variance: float = field(default=0.0, metadata={"since": 7})
    #: a stop has taught the gyro bias (``FusionFilter.bias_learned``): a
    #: restarted fusion goes on without wanting the radar's own yaw (the
    #: odometry reads the same from the fusion's status, ``bias_learned``)
    bias_learned: bool = field(default=False, metadata={"since": 8})
    #: what the fusion had counted lost by this event (its status's counts
    #: of the same names; -1: a message older than version 10). Why here and
    #: not only in the status, which comes once a second: a fusion killed
    #: after counting a gap and before its next status came back with the
    #: older status's counts (a kill test run: 50 IMU samples neither fused
    #: nor counted lost); resumed from the state, the counts are those of
    #: the event it goes on from
    imu_lost: int = field(default=-1, metadata={"since": 10})
    scans_lost: int = field(default=-1, metadata={"since": 10})
    radar_gap_ms: int = field(default=-1, metadata={"since": 10})

    def check(self) -> None:
        if self.state.shape != (5,):
            raise MessageError(f"{self.SCHEMA}: state must have shape (5,), got {self.state.shape}")
        if self.covariance.shape not in ((5, 5), (0, 0)):
            raise MessageError(f"{self.SCHEMA}: covariance must have shape (5, 5) or (0, 0), got {self.covariance.shape}")


@dataclass(frozen=True)
class Pose(Message):
    """The integrated planar pose of the body in the world frame."""

    SCHEMA: ClassVar[str] = "fdrio.Pose"
    x: float
    y: float
    yaw: float
    #: "imu" or "radar" (the radar ones are the poses at the scan timestamps)
    source: str


@dataclass(frozen=True)
class Eos(Message):
    """End of stream from one service, with what it sent (``t`` wall clock)."""

    SCHEMA: ClassVar[str] = "fdrio.Eos"
    source: str
    counts: dict[str, int]


@dataclass(frozen=True)
class Status(Message):
    """About once a second from each service (``t`` wall clock)."""

    SCHEMA: ClassVar[str] = "fdrio.Status"
    service: str
    #: messages in / out, drops, rejected messages, ... by name
    counts: dict[str, int]
    #: mean processing latency over the last period, seconds (0 when idle)
    latency: float
    state: str


MESSAGE_TYPES: dict[str, type[Message]] = {
    cls.SCHEMA: cls for cls in (Init, Scan, Imu, OdomRadar, State, Pose, Eos, Status)
}
#: schema name of a batch of messages of one IMU-rate type (see the module's docstring)
BATCH_SCHEMA = "fdrio.Batch"
#: the types a batch may hold: one event's messages at IMU rate
BATCHABLE: tuple[type[Message], ...] = (Imu, State, Pose)


def _key_types() -> dict[str, type[Message]]:
    keys = Keys("any")
    by_key = {
        keys.scan: Scan, keys.imu: Imu, keys.odom_radar: OdomRadar, keys.state: State, keys.pose: Pose,
        keys.init: Init, keys.eos: Eos, keys.status("any"): Status,
    }
    return {_suffix(key): cls for key, cls in by_key.items()}


def is_final_eos(message: Message) -> bool:
    """True for the marker after which a run has produced everything."""
    return isinstance(message, Eos) and message.source == FINAL_EOS_SOURCE


# --- codec -------------------------------------------------------------------


#: the wire's own scalar types, passed through as they are (checked first: the hot path)
_PLAIN = frozenset({float, int, str, bool, bytes})


def _pack_value(value: Any) -> Any:
    if type(value) in _PLAIN:
        return value
    if isinstance(value, np.ndarray):
        array = np.ascontiguousarray(value)
        little = array.dtype.newbyteorder("<") if array.dtype.byteorder == ">" else array.dtype
        return {"dtype": little.str, "shape": list(array.shape), "data": array.astype(little, copy=False).tobytes()}
    if isinstance(value, np.generic):
        return value.item()
    return value


def _message_map(message: Message) -> dict[str, Any]:
    """A message's wire map (validated first, so a bad one never leaves)."""
    message.check()
    payload: dict[str, Any] = {"schema": message.SCHEMA, "version": SCHEMA_VERSION}
    for name, *_ in _fields_of(type(message))[1]:
        payload[name] = _pack_value(getattr(message, name))
    return payload


def encode(message: Message) -> bytes:
    """Serialise a message (validated first, so a bad one never leaves)."""
    return msgpack.packb(_message_map(message), use_bin_type=True)


def encode_batch(messages: Sequence[Message]) -> bytes:
    """Serialise messages of one :data:`BATCHABLE` type, in increasing
    ``seq``, as one payload; one message is sent as itself (what a consumer
    at real time receives is the plain message)."""
    if not messages:
        raise ValueError("a batch needs at least one message")
    if len(messages) == 1:
        return encode(messages[0])
    if (problem := _batch_problem(messages)) is not None:
        raise ValueError(problem)
    items = [_message_map(m) for m in messages]
    return msgpack.packb({"schema": BATCH_SCHEMA, "version": SCHEMA_VERSION, "items": items}, use_bin_type=True)


@functools.lru_cache(maxsize=256)
def _wire_dtype(text: str, dtype: np.dtype) -> tuple[np.dtype, bool]:
    """The dtype a wire array names, and whether it is ``dtype`` in either
    byte order; cached: parsing a dtype string costs more than the rest of a
    small array's checks. Raises TypeError for what names no dtype (an
    unhashable value too)."""
    got = np.dtype(text)
    return got, got.newbyteorder("=") == dtype.newbyteorder("=")


def _unpack_array(schema: str, name: str, raw: Any, dtype: np.dtype, ndim: int, finite: bool) -> NDArray[Any]:
    if not isinstance(raw, dict) or set(raw) != {"dtype", "shape", "data"}:
        raise MessageError(f"{schema}.{name}: expected an array map with dtype, shape and data")
    try:
        got, expected = _wire_dtype(raw["dtype"], dtype)
    except TypeError:
        raise MessageError(f"{schema}.{name}: unknown dtype {raw['dtype']!r}") from None
    if not expected:
        raise MessageError(f"{schema}.{name}: dtype {got} where {dtype} is expected")
    shape = raw["shape"]
    if not isinstance(shape, list) or len(shape) != ndim or not all(isinstance(s, int) and s >= 0 for s in shape):
        raise MessageError(f"{schema}.{name}: shape {shape!r} is not a {ndim}-d shape")
    data = raw["data"]
    # math.prod of Python ints: np.prod would wrap a huge shape round to a small size
    if not isinstance(data, bytes) or len(data) != got.itemsize * math.prod(shape):
        raise MessageError(f"{schema}.{name}: {len(data) if isinstance(data, bytes) else 'no'} data bytes for shape {shape} of {got}")
    array = np.frombuffer(data, dtype=got).reshape(shape).astype(dtype, copy=False)
    if finite and array.dtype.kind == "f" and not np.isfinite(array).all():
        raise MessageError(f"{schema}.{name}: non-finite values")
    return array


def _check_scalar(schema: str, name: str, value: Any, kind: Any, finite: bool) -> Any:
    if type(value) is kind:  # the hot path: a bool is never an int here, nor an int a float
        if finite and kind is float and not math.isfinite(value):
            raise MessageError(f"{schema}.{name}: {value!r} is not a finite number")
        return value
    if kind is float and isinstance(value, (int, float)) and not isinstance(value, bool):
        if finite and not math.isfinite(value):
            raise MessageError(f"{schema}.{name}: {value!r} is not a finite number")
        return float(value)
    if kind is int and isinstance(value, int) and not isinstance(value, bool):
        return value
    if kind is bool and isinstance(value, bool):
        return value
    if kind is str and isinstance(value, str):
        return value
    if kind is bytes and isinstance(value, bytes):
        return value
    if kind == dict[str, int] and isinstance(value, dict) and all(
        isinstance(k, str) and isinstance(v, int) and not isinstance(v, bool) for k, v in value.items()
    ):
        return value
    raise MessageError(f"{schema}.{name}: expected {getattr(kind, '__name__', kind)}, got {type(value).__name__}")


_SCALAR_TYPES = {"float": float, "int": int, "bool": bool, "str": str, "bytes": bytes, "dict[str, int]": dict[str, int]}


def _suffix(key: str) -> str:
    """The part of ``fdrio/<vehicle>/...`` after the vehicle (status keys: ``status``)."""
    parts = key.split("/", 2)
    suffix = parts[2] if len(parts) == 3 else ""
    return "status" if suffix.startswith("status/") else suffix


#: the message type each key of a namespace carries, by the part after ``fdrio/<vehicle>/``
KEY_TYPES = _key_types()


@functools.cache
def _fields_of(cls: type[Message]) -> tuple[frozenset[str], tuple[tuple[str, int, tuple[np.dtype, int] | None, Any], ...]]:
    """A message type's wire fields, read off its dataclass once (every
    service decodes hundreds of messages per scan): the names allowed in a
    payload, and per field (name, version it came in, (dtype, ndim) of an
    array or None, the scalar type)."""
    fields = tuple(
        (
            f.name,
            f.metadata.get("since", 1),
            (f.metadata["dtype"], f.metadata["ndim"]) if "dtype" in f.metadata else None,
            None if "dtype" in f.metadata else _SCALAR_TYPES[str(f.type)],
        )
        for f in dataclasses.fields(cls)
    )
    return frozenset(name for name, *_ in fields) | {"schema", "version"}, fields


def _unpacked_map(payload: bytes) -> dict[Any, Any]:
    try:
        raw = msgpack.unpackb(payload, raw=False)
    except Exception as err:  # msgpack raises several unrelated types
        raise MessageError(f"not a msgpack payload: {err}") from None
    if not isinstance(raw, dict):
        raise MessageError("payload is not a msgpack map")
    return raw


def _check_version(schema: str, version: Any) -> int:
    if isinstance(version, bool) or not (isinstance(version, int) and OLDEST_READABLE_VERSION <= version <= SCHEMA_VERSION):
        raise MessageError(
            f"{schema}: version {version!r}, this build reads versions {OLDEST_READABLE_VERSION} to {SCHEMA_VERSION}"
        )
    return version


def decode(payload: bytes, key: str | None = None) -> Message:
    """Parse and validate one payload; :class:`MessageError` says what is wrong.

    ``key``: the key it arrived on; a message of another type than the key
    carries (an end of stream on the IMU key, say) is rejected too. A batch
    is refused here (it is not one message): read IMU-rate keys with
    :func:`decode_all`."""
    raw = _unpacked_map(payload)
    if raw.get("schema") == BATCH_SCHEMA:
        raise MessageError(f"{BATCH_SCHEMA}: several messages in one payload (read them with decode_all)")
    return _message_of(raw, key)


def decode_all(payload: bytes, key: str | None = None) -> list[Message]:
    """The messages of one payload, in order: a batch's items, or the one
    message; every item checked as :func:`decode` checks a message, and the
    batch itself (one :data:`BATCHABLE` type, increasing ``seq``)."""
    raw = _unpacked_map(payload)
    if raw.get("schema") != BATCH_SCHEMA:
        return [_message_of(raw, key)]
    _check_version(BATCH_SCHEMA, raw.get("version"))
    if set(raw) != {"schema", "version", "items"}:
        raise MessageError(f"{BATCH_SCHEMA}: expected the fields schema, version and items, got {sorted(map(str, raw))}")
    items = raw["items"]
    if not isinstance(items, list) or len(items) < 2 or not all(isinstance(item, dict) for item in items):
        raise MessageError(f"{BATCH_SCHEMA}: items must be a list of two or more message maps")
    messages = [_message_of(item, key) for item in items]
    if (problem := _batch_problem(messages)) is not None:
        raise MessageError(problem)
    return messages


def _batch_problem(messages: Sequence[Message]) -> str | None:
    """What makes these messages no batch (None: they are one), for the
    sender (:func:`encode_batch`) and the receiver (:func:`decode_all`) alike."""
    kinds = {type(m) for m in messages}
    if len(kinds) != 1 or not kinds <= set(BATCHABLE):
        return (f"{BATCH_SCHEMA}: holds messages of one IMU-rate type ({', '.join(c.SCHEMA for c in BATCHABLE)}), "
                f"got {sorted({m.SCHEMA for m in messages})}")
    if any(b.seq <= a.seq for a, b in zip(messages, messages[1:])):
        return f"{BATCH_SCHEMA}: {messages[0].SCHEMA} sequence numbers do not increase"
    return None


def _message_of(raw: dict[Any, Any], key: str | None) -> Message:
    """The message a wire map holds (see :func:`decode`)."""
    schema = raw.get("schema")
    cls = MESSAGE_TYPES.get(schema) if isinstance(schema, str) else None
    if cls is None:
        raise MessageError(f"unknown schema {schema!r}")
    version = _check_version(schema, raw.get("version"))
    names, fields = _fields_of(cls)
    extra = raw.keys() - names
    if extra:
        raise MessageError(f"{schema}: unknown field(s) {sorted(extra)}")
    values: dict[str, Any] = {}
    for name, since, array, kind in fields:
        if name not in raw:
            if since > version:
                continue  # added after the sender's version: the default
            raise MessageError(f"{schema}: missing field '{name}'")
        if array is not None:
            values[name] = _unpack_array(schema, name, raw[name], array[0], array[1], cls.FINITE)
        else:
            values[name] = _check_scalar(schema, name, raw[name], kind, cls.FINITE)
    if values["seq"] < 0:
        raise MessageError(f"{schema}: negative sequence number {values['seq']}")
    message = cls(**values)
    message.check()
    if key is not None and not isinstance(message, KEY_TYPES.get(_suffix(key), Message)):
        raise MessageError(f"{schema}: not a message for key {key!r}")
    return message
