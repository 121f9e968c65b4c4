"""The Zenoh transport, and the small runtime every service shares.

Why the only module that imports zenoh: the algorithms, the offline runner and
the tests of the method never need a network stack, and a change of zenoh's
API touches one file. Services see :class:`Bus` (a session of one service with
its liveliness token and status reporting), publishers that take
:class:`fdrio.messages.Message` objects, and receivers that hand raw payloads
to the service thread (decoding, and counting rejected payloads, is the
service's job, so a bad message never breaks zenoh's callback thread).

Delivery modes (``StreamConfig.mode``):

* ``lossless``: reliable, ``CongestionControl.BLOCK``; the sender waits for its
  consumers' liveliness tokens before the first put (readiness handshake) and
  ends with an end-of-stream marker, so nothing is lost at either end;
* ``live``: data publishers drop on congestion and the odometry input keeps only
  the newest scan (:class:`Latest`); every overwritten scan is counted.

Control messages (init, end of stream, status) are always reliable and
blocking, so a run's start and end are never dropped in either mode.
"""

from __future__ import annotations

import argparse
import json
import os
import queue
import re
import signal
import socket
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

import zenoh

from .config import StreamConfig
from .messages import Eos, Keys, Message, MessageError, Status, decode_all, encode, encode_batch

#: the port a service connects to when nothing else is configured (zenoh's own default)
DEFAULT_PORT = 7447
#: seconds a (re)starting service waits for the logger, the bus's memory, to be reachable
MEMORY_WAIT_S = 3.0
#: longest wait for the answers to a recall (zenoh ends it as soon as every holder
#: answered, at once when there is none; a holder starved of CPU can take seconds)
RECALL_TIMEOUT_S = 10.0
#: payloads of one key a memory holds unchecked between two queries (the newest
#: valid ones are kept; more than one so that a malformed newest leaves good ones;
#: for the scans, about 1.4 MB each, up to 11 MB held)
UNCHECKED_DEPTH = 8
#: valid payloads of one key a memory holds and answers (see :class:`LatestValues`)
HELD_DEPTH = 2


class BusError(RuntimeError):
    """The session could not be opened or a peer did not appear in time."""


@dataclass(frozen=True)
class BusSettings:
    """Where a session listens and connects.

    Default: peer mode on loopback with explicit endpoints and multicast
    scouting off, so a test or a laptop run never talks to anything else. A
    zenoh json5 file (``zenoh_config``) replaces these defaults entirely: that
    is how a deployment picks client/router mode, TLS or other interfaces.
    """

    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = (f"tcp/127.0.0.1:{DEFAULT_PORT}",)
    zenoh_config: Path | None = None


def add_bus_arguments(parser: argparse.ArgumentParser) -> None:
    """The transport options every service command takes."""
    endpoint = {"action": "append", "default": [], "metavar": "ENDPOINT"}
    parser.add_argument("--listen", **endpoint, help="zenoh endpoint to listen on (repeatable)")
    parser.add_argument(
        "--connect", **endpoint, help=f"zenoh endpoint to connect to (repeatable; default tcp/127.0.0.1:{DEFAULT_PORT})"
    )
    parser.add_argument(
        "--zenoh-config", type=Path, default=None, metavar="FILE", help="zenoh json5 file (replaces --listen/--connect)"
    )


def settings_from_args(args: argparse.Namespace) -> BusSettings:
    """BusSettings from :func:`add_bus_arguments`' options (defaults where none given)."""
    defaults = BusSettings()
    return BusSettings(
        listen=tuple(args.listen) or defaults.listen,
        connect=tuple(args.connect) or defaults.connect,
        zenoh_config=args.zenoh_config,
    )


def settings_to_args(settings: BusSettings) -> list[str]:
    """The command-line options that give a child process these settings."""
    if settings.zenoh_config is not None:
        return ["--zenoh-config", str(settings.zenoh_config)]
    args = [a for ep in settings.listen for a in ("--listen", ep)]
    return args + [a for ep in settings.connect for a in ("--connect", ep)]


def free_port() -> int:
    """A TCP port on loopback that nothing listens on right now (for ``fdrio up``
    and tests, which must never collide with a real deployment's 7447)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def loopback(port: int, *, hub: bool) -> BusSettings:
    """Settings for one process of a loopback run: the hub listens on ``port``,
    every other process connects to it (and zenoh's gossip then links the
    peers directly)."""
    endpoint = f"tcp/127.0.0.1:{port}"
    if hub:
        return BusSettings(listen=(endpoint,), connect=())
    return BusSettings(listen=("tcp/127.0.0.1:0",), connect=(endpoint,))


#: ``${NAME}`` or ``${NAME:-default}`` in a zenoh json5 file
_ENV_REFERENCE = re.compile(r"\$\{([A-Za-z_][A-Za-z0-9_]*)(?::-([^}]*))?\}")


def expand_environment(text: str, environ: Mapping[str, str]) -> str:
    """Replace ``${NAME}`` and ``${NAME:-default}`` with environment values.

    Why: zenoh reads its file verbatim, but one secure configuration
    (deploy/zenoh/secure-*.json5) serves every service, each with its own
    certificate, on loopback and in containers; what differs comes from the
    environment, as in docker compose and systemd. The default applies when
    the variable is unset or empty; a reference without one to an unset
    variable raises ``KeyError(NAME)``. Values are escaped as JSON string
    content: a reference belongs inside a string (comments are expanded too).
    """

    def value(match: re.Match[str]) -> str:
        name, default = match.group(1), match.group(2)
        found = environ.get(name, "")
        if not found and default is not None:
            return default
        if name not in environ:
            raise KeyError(name)
        return json.dumps(found)[1:-1]

    return _ENV_REFERENCE.sub(value, text)


#: seconds a lossless service waits at its end for the logger to finish (:meth:`Bus.hand_over`)
HAND_OVER_S = 60.0
#: how long a blocking (lossless) put may wait for room before zenoh takes the
#: transport down; zenoh's default is 5 s, under its 10 s lease
BLOCK_WAIT_KEY = "transport/link/tx/queue/congestion_control/block/wait_before_close"
#: 30 s, beyond the lease: a consumer that stalls (a slow disk, a starved
#: CPU) holds the lossless stream back instead of having its session closed
#: under it, which lost messages and the consumer (measured: a logger
#: stopped for 8 s never came back and the run failed); one that stops
#: answering for good still goes when its lease runs out
BLOCK_WAIT_US = 30_000_000


def _hold_blocked_puts(config: zenoh.Config) -> zenoh.Config:
    """``config`` with :data:`BLOCK_WAIT_US` (every session and router of
    the pipeline; a configuration file that sets ``wait_before_close``
    itself keeps its own value)."""
    config.insert_json5(BLOCK_WAIT_KEY, str(BLOCK_WAIT_US))
    return config


def zenoh_config(settings: BusSettings) -> zenoh.Config:
    """The zenoh configuration for these settings (a file's ``${NAME}``
    references expanded from the environment: :func:`expand_environment`)."""
    if settings.zenoh_config is not None:
        path = Path(settings.zenoh_config)
        if not path.is_file():
            raise BusError(f"{path}: zenoh configuration file not found")
        try:
            text = expand_environment(path.read_text(), os.environ)
        except KeyError as err:
            raise BusError(f"{path}: environment variable {err.args[0]} is not set (the file uses it)") from None
        try:
            config = zenoh.Config.from_json5(text)
        except Exception as err:  # zenoh raises ZError for syntax and schema problems
            raise BusError(f"{path}: not a valid zenoh configuration: {err}") from None
        return config if "wait_before_close" in text else _hold_blocked_puts(config)
    config = _hold_blocked_puts(zenoh.Config())
    config.insert_json5("mode", json.dumps("peer"))
    config.insert_json5("scouting/multicast/enabled", "false")
    config.insert_json5("listen/endpoints", json.dumps(list(settings.listen)))
    config.insert_json5("connect/endpoints", json.dumps(list(settings.connect)))
    return config


def open_session(settings: BusSettings) -> zenoh.Session:
    try:
        return zenoh.open(zenoh_config(settings))
    except BusError:
        raise
    except Exception as err:
        where = settings.zenoh_config or f"listen {settings.listen}, connect {settings.connect}"
        raise BusError(f"cannot open a zenoh session ({where}): {err}") from None


class Publisher:
    """Puts messages on one key; counts what it sent."""

    def __init__(self, publisher: Any) -> None:
        self._publisher = publisher
        self.sent = 0

    def put(self, message: Message) -> None:
        self.put_bytes(encode(message))

    def put_batch(self, messages: Sequence[Message]) -> None:
        """Several messages of an IMU-rate key in one payload
        (:func:`fdrio.messages.encode_batch`); ``sent`` counts messages."""
        if messages:
            self.put_bytes(encode_batch(messages), len(messages))

    def put_bytes(self, payload: bytes, messages: int = 1) -> None:
        """An already encoded payload of ``messages`` messages (a message
        relayed from a log as it travelled, or a test's deliberately malformed one)."""
        self._publisher.put(payload)
        self.sent += messages


#: messages in one batch at most: bounded payloads (a third of a second at 200 Hz)
BATCH_MOST = 64


class Batcher:
    """Messages of an IMU-rate key held until :meth:`flush`, then published
    as one payload (:meth:`Publisher.put_batch`), at most ``most`` each.

    Why: a sender that has many messages at once (a replay at full speed,
    a fusion releasing a backlog) pays the per-message cost of every process
    downstream once per batch; the sender flushes whenever it would wait, so
    at real time each message still leaves alone, when it is made.
    """

    def __init__(self, publisher: Publisher, most: int = BATCH_MOST) -> None:
        self.publisher, self.most = publisher, most
        self._pending: list[Message] = []

    @property
    def next_seq(self) -> int:
        """The sequence number of the next message: those published and those held."""
        return self.publisher.sent + len(self._pending)

    def add(self, message: Message) -> None:
        self._pending.append(message)
        if len(self._pending) >= self.most:
            self.flush()

    def flush(self) -> None:
        self.publisher.put_batch(self._pending)
        self._pending = []


class ForeignPublisher:
    """Puts another protocol's samples (payload plus attachment) on one key.

    Why apart from :class:`Publisher`: ROS 2 over rmw_zenoh carries CDR, not
    fdrio messages, and an attachment on every sample (the ROS 2 bridge)."""

    def __init__(self, publisher: Any) -> None:
        self._publisher = publisher
        self.sent = 0

    def put(self, payload: bytes, attachment: bytes) -> None:
        self._publisher.put(payload, attachment=attachment)
        self.sent += 1


class Inbox:
    """FIFO of (key, payload) from any number of subscriptions, in arrival order
    (zenoh keeps one sender's order on one link, and :meth:`Bus.subscribe`
    enqueues on zenoh's own thread, so a service sees each sender's messages,
    across keys, in the order they were put)."""

    def __init__(self, bounds: Mapping[str, int] | None = None) -> None:
        """``bounds``: for each key named, at most that many of its messages
        wait at once; a newer one arriving beyond it is dropped and counted
        (``dropped``, per key in ``dropped_by_key``); keys not named are never
        dropped. Why: in live mode nothing slows the sender down, so a
        consumer slower than its input (a logger at 20 x real time) would
        otherwise queue every 1.4 MB scan, and every IMU sample, state and
        pose, in memory."""
        self._queue: queue.SimpleQueue[tuple[str, bytes, int]] = queue.SimpleQueue()
        self._bounds = dict(bounds or {})
        self._waiting = dict.fromkeys(self._bounds, 0)
        self._lock = threading.Lock()
        self.dropped_by_key = dict.fromkeys(self._bounds, 0)

    @property
    def dropped(self) -> int:
        return sum(self.dropped_by_key.values())

    @property
    def waiting(self) -> int:
        """Messages received and not yet taken: how far the consumer is behind."""
        return self._queue.qsize()

    def push(self, key: str, payload: bytes) -> None:
        bound = self._bounds.get(key)
        if bound is not None:
            with self._lock:
                if self._waiting[key] >= bound:
                    self.dropped_by_key[key] += 1
                    return
                self._waiting[key] += 1
        self._queue.put((key, payload, time.time_ns()))

    def get(self, timeout: float) -> tuple[str, bytes] | None:
        item = self.get_stamped(timeout)
        return None if item is None else item[:2]

    def get_stamped(self, timeout: float) -> tuple[str, bytes, int] | None:
        """As :meth:`get`, with the wall-clock time (ns) the message arrived:
        the logger records it, so its own backlog never counts as the
        pipeline's latency."""
        try:
            item = self._queue.get(timeout=timeout)
        except queue.Empty:
            return None
        if item[0] in self._waiting:
            with self._lock:
                self._waiting[item[0]] -= 1
        return item


class Latest:
    """A ring of one: the newest payload wins, each overwritten one is counted.

    This is zenoh's ``RingChannel(1)`` semantics, kept on the Python side so the
    service can wait with a timeout (and stop promptly) and knows exactly how
    many scans it dropped.
    """

    def __init__(self) -> None:
        self._item: tuple[str, bytes] | None = None
        self._cond = threading.Condition()
        self.dropped = 0

    def push(self, key: str, payload: bytes) -> None:
        with self._cond:
            if self._item is not None:
                self.dropped += 1
            self._item = (key, payload)
            self._cond.notify()

    def get(self, timeout: float) -> tuple[str, bytes] | None:
        with self._cond:
            if self._item is None:
                self._cond.wait(timeout)
            item, self._item = self._item, None
            return item


class AliveSet:
    """The services whose liveliness tokens are currently present, and since
    when each one seen before has been gone."""

    def __init__(self, prefix: str) -> None:
        self._prefix = prefix
        self._names: set[str] = set()
        self._gone_since: dict[str, float] = {}
        self._cond = threading.Condition()

    def on_sample(self, sample: Any) -> None:
        name = str(sample.key_expr)[len(self._prefix):]
        with self._cond:
            if sample.kind == zenoh.SampleKind.PUT:
                self._names.add(name)
                self._gone_since.pop(name, None)
            elif name in self._names:
                self._names.discard(name)
                self._gone_since[name] = time.monotonic()
            self._cond.notify_all()

    def names(self) -> set[str]:
        with self._cond:
            return set(self._names)

    def seen(self, name: str) -> bool:
        """Whether that service has been alive at some time (it may be gone now)."""
        with self._cond:
            return name in self._names or name in self._gone_since

    def gone(self, names: Iterable[str]) -> dict[str, float]:
        """Those of ``names`` that were alive once and are not now, with the
        seconds since their token went away."""
        now = time.monotonic()
        with self._cond:
            return {n: now - self._gone_since[n] for n in names if n in self._gone_since}

    def _wait(self, done: Callable[[], bool], timeout: float, stop: threading.Event | None) -> None:
        """Block until ``done()`` (checked under the lock), ``timeout`` or ``stop``."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while not done() and time.monotonic() < deadline and not (stop and stop.is_set()):
                self._cond.wait(min(0.1, max(0.0, deadline - time.monotonic())))

    def wait_gone(self, name: str, timeout: float, stop: threading.Event | None = None) -> bool:
        """Wait until that service's token is gone; False if it is still there after ``timeout``."""
        self._wait(lambda: name not in self._names, timeout, stop)
        with self._cond:
            return name not in self._names

    def wait_for(self, names: Iterable[str], timeout: float, stop: threading.Event | None = None) -> set[str]:
        """Wait until every name is alive; returns the ones still missing."""
        wanted = set(names)
        self._wait(lambda: wanted <= self._names, timeout, stop)
        with self._cond:
            return wanted - self._names


@dataclass
class ServiceStats:
    """Counters a service reports in its status messages."""

    counts: dict[str, int] = field(default_factory=dict)
    state: str = "starting"
    _latency_sum: float = 0.0
    _latency_n: int = 0
    _lock: threading.Lock = field(default_factory=threading.Lock)

    def add(self, name: str, n: int = 1) -> None:
        with self._lock:
            self.counts[name] = self.counts.get(name, 0) + n

    def set(self, name: str, value: int) -> None:
        with self._lock:
            self.counts[name] = value

    def latency(self, seconds: float) -> None:
        with self._lock:
            self._latency_sum += seconds
            self._latency_n += 1

    def snapshot(self) -> tuple[dict[str, int], float]:
        """Counts so far and the mean latency since the previous snapshot."""
        with self._lock:
            mean = self._latency_sum / self._latency_n if self._latency_n else 0.0
            self._latency_sum, self._latency_n = 0.0, 0
            return dict(self.counts), mean


class PeerWatch:
    """The services one service depends on: which are gone, for how long, and
    whether to give up on them.

    Zenoh withdraws a service's liveliness token when its session ends: at
    once when the process dies on this host (the kernel closes its sockets),
    within the transport lease (zenoh's default: 10 s) when a link goes
    silent. Only services seen alive before count as gone, so a service that
    starts before the others simply waits for them, as before.

    While one is gone the status ``state`` says "waiting for NAME" and each
    disappearance adds one to the ``peers_lost`` count; ``timeout_s`` (None:
    wait for ever) bounds the wait, after which :meth:`check` gives the reason
    to end.
    """

    def __init__(self, alive: AliveSet, names: Iterable[str], stats: ServiceStats, timeout_s: float | None) -> None:
        self.alive, self.names, self.stats, self.timeout_s = alive, frozenset(names), stats, timeout_s
        self._waiting: set[str] = set()
        self._state_before = ""

    def gone(self) -> dict[str, float]:
        return self.alive.gone(self.names)

    def check(self) -> str | None:
        """Update the status; a reason to end when a peer stayed away too long."""
        gone = self.gone()
        for name in set(gone) - self._waiting:
            self.stats.add("peers_lost")
        if gone and not self._waiting:
            self._state_before = self.stats.state
        if gone:
            self.stats.state = "waiting for " + ", ".join(sorted(gone))
        elif self._waiting and self.stats.state.startswith("waiting for "):
            self.stats.state = self._state_before
        self._waiting = set(gone)
        if self.timeout_s is not None and gone:
            name, seconds = max(gone.items(), key=lambda item: item[1])
            if seconds > self.timeout_s:
                return f"{name} went away {seconds:.0f} s ago and has not come back (limit {self.timeout_s:.0f} s)"
        return None


def peer_limit(stream: StreamConfig) -> float | None:
    """How long a service of this ``StreamConfig`` waits for a peer that went
    away: ``peer_timeout_s`` in lossless mode (0: for ever), for ever in live
    mode (a sensor may come back at any time)."""
    if stream.mode != "lossless" or stream.peer_timeout_s <= 0:
        return None
    return float(stream.peer_timeout_s)


class LatestValues:
    """The newest payloads of every key under a key expression, answered to
    queries: a zenoh storage of depth :data:`HELD_DEPTH`.

    Why: a service restarted in the middle of a run needs what was said once
    at its start (the ``init`` message) and where the others have got to (the
    last state, scan, IMU sample, radar output, and which streams have
    ended). The logger hosts one for the whole namespace (it hears everything
    anyway) and the replay one for its ``init``, so a restarted service can
    :meth:`Bus.recall` them under ``fdrio up``, docker compose and systemd
    alike. End-of-stream markers share one key, so the newest of each
    service is held. Why two of the others: an event's state and pose leave
    in two batches, so a fusion killed between them has published a newest
    state batch whose poses never left; the batch before is the newest
    event that both hold (:func:`fdrio.services.fusion.matched_event`).

    Payloads are held as they arrive and checked only when asked for: the
    store must be as new as the bus (a logger that lags behind what it writes
    once answered a restarted fusion with a state seconds old, and the IMU
    samples between were lost), and decoding every message on arrival would
    cost the logger a second decode of each (a batch of 50 states: 0.7 ms).
    A malformed payload never displaces a good one.
    """

    def __init__(self) -> None:
        self._values: dict[tuple[str, str], deque[bytes]] = {}
        self._unchecked: dict[str, deque[bytes]] = {}
        self._lock = threading.Lock()

    def push(self, key: str, payload: bytes) -> None:
        """Hold ``payload``, unchecked until the next query."""
        with self._lock:
            if (waiting := self._unchecked.get(key)) is None:
                waiting = self._unchecked[key] = deque(maxlen=UNCHECKED_DEPTH)
            waiting.append(payload)

    def held(self) -> dict[tuple[str, str], list[bytes]]:
        """What a query is answered from: (key, slot) -> payloads, oldest
        first; the slot is the source of an end-of-stream marker (one held
        each) and '' otherwise (:data:`HELD_DEPTH` held)."""
        with self._lock:
            waiting, self._unchecked = self._unchecked, {}
            for key, payloads in waiting.items():
                for payload in payloads:  # oldest first: the newest valid ones stay
                    try:
                        message = decode_all(payload, key)[-1]
                    except MessageError:
                        continue
                    slot = message.source if isinstance(message, Eos) else ""
                    if (kept := self._values.get((key, slot))) is None:
                        kept = self._values[(key, slot)] = deque(maxlen=1 if slot else HELD_DEPTH)
                    kept.append(payload)
            return {slot: list(payloads) for slot, payloads in self._values.items()}

    def on_query(self, query: Any) -> None:
        wanted = query.key_expr
        for (key, _), payloads in self.held().items():
            if wanted.intersects(zenoh.KeyExpr(key)):
                for payload in payloads:
                    query.reply(key, payload)


class Bus:
    """One service's zenoh session: its publishers, subscriptions, liveliness
    token and ~1 Hz status messages."""

    def __init__(self, settings: BusSettings, vehicle: str, service: str, mode: str = "lossless") -> None:
        if mode not in ("lossless", "live"):
            raise ValueError(f"delivery mode must be 'lossless' or 'live', got {mode!r}")
        self.keys = Keys(vehicle)
        self.service = service
        self.mode = mode
        self.stats = ServiceStats()
        self._session = open_session(settings)
        self._declared: list[Any] = []
        self._status_seq = 0
        self._status_pub: Publisher | None = None
        self._status_stop = threading.Event()
        self._status_thread: threading.Thread | None = None
        self._alive: AliveSet | None = None

    # --- publishing ----------------------------------------------------------
    def publisher(self, key: str, *, control: bool = False) -> Publisher:
        """A publisher with the delivery mode's QoS (``control``: always lossless)."""
        lossless = control or self.mode == "lossless"
        publisher = self._session.declare_publisher(
            key,
            congestion_control=zenoh.CongestionControl.BLOCK if lossless else zenoh.CongestionControl.DROP,
            reliability=zenoh.Reliability.RELIABLE if lossless else zenoh.Reliability.BEST_EFFORT,
        )
        self._declared.append(publisher)
        return Publisher(publisher)

    # --- receiving -----------------------------------------------------------
    def subscribe(self, key: str, sink: Callable[[str, bytes], None]) -> None:
        """Deliver every sample on ``key`` to ``sink(key, payload)`` (zenoh's thread)."""

        def on_sample(sample: Any) -> None:
            sink(str(sample.key_expr), sample.payload.to_bytes())

        # Run directly on zenoh's receiving thread (the sinks only enqueue): the
        # default runs each subscriber's callback on a Python thread of its own,
        # which reorders messages across keys (an end-of-stream marker would
        # overtake the last data).
        handler = zenoh.handlers.Callback(on_sample, indirect=False)
        self._declared.append(self._session.declare_subscriber(key, handler))

    def subscribe_foreign(self, key: str, sink: Callable[[str, bytes, bytes | None], None]) -> None:
        """Deliver every sample on ``key`` to ``sink(key, payload, attachment)`` (another
        protocol's samples, whose attachment matters; zenoh's thread, as :meth:`subscribe`)."""

        def on_sample(sample: Any) -> None:
            attachment = sample.attachment.to_bytes() if sample.attachment is not None else None
            sink(str(sample.key_expr), sample.payload.to_bytes(), attachment)

        handler = zenoh.handlers.Callback(on_sample, indirect=False)
        self._declared.append(self._session.declare_subscriber(key, handler))

    def inbox(self, *keys: str, bounds: Mapping[str, int] | None = None, memory: LatestValues | None = None) -> Inbox:
        """One FIFO for ``keys`` (see :class:`Inbox` for the bounds); each
        payload also goes to ``memory`` as it arrives (see :meth:`serve_latest`)."""
        box = Inbox(bounds)

        def both(key: str, payload: bytes) -> None:
            assert memory is not None
            memory.push(key, payload)
            box.push(key, payload)

        for key in keys:
            self.subscribe(key, box.push if memory is None else both)
        return box

    # --- liveliness ----------------------------------------------------------
    def announce(self) -> None:
        """Declare this service alive: call it after every subscription is
        declared, so a peer that sees the token can publish to it."""
        self._declared.append(self._session.liveliness().declare_token(self.keys.alive(self.service)))

    # --- another protocol on the same session (the ROS 2 bridge) -----------------
    @property
    def session_id(self) -> str:
        """This session's zenoh id as zenoh prints it (rmw_zenoh names it in its tokens)."""
        return str(self._session.zid())

    def foreign_publisher(self, key: str) -> ForeignPublisher:
        """A publisher on any key with rmw_zenoh's QoS for a reliable keep-last
        topic: reliable, dropping (not blocking) when congested."""
        publisher = self._session.declare_publisher(
            key, congestion_control=zenoh.CongestionControl.DROP, reliability=zenoh.Reliability.RELIABLE
        )
        self._declared.append(publisher)
        return ForeignPublisher(publisher)

    def declare_token(self, key: str) -> None:
        """A liveliness token on any key (another protocol's discovery, e.g. ``@ros2_lv/...``);
        it goes when the session closes."""
        self._declared.append(self._session.liveliness().declare_token(key))

    def alive(self) -> AliveSet:
        """The set of live services in this namespace, kept up to date."""
        if self._alive is None:
            self._alive = AliveSet(self.keys.alive(""))
            self._declared.append(
                self._session.liveliness().declare_subscriber(self.keys.alive_all, self._alive.on_sample, history=True)
            )
        return self._alive

    def wait_for(self, services: Iterable[str], timeout: float, stop: threading.Event | None = None) -> None:
        """The readiness handshake: block until those services are alive."""
        missing = self.alive().wait_for(services, timeout, stop)
        if missing and not (stop and stop.is_set()):
            raise BusError(f"{self.service}: no liveliness token from {sorted(missing)} within {timeout:.0f} s")

    def watch(self, services: Iterable[str], timeout_s: float | None) -> PeerWatch:
        """Watch the services this one depends on (see :class:`PeerWatch`)."""
        return PeerWatch(self.alive(), services, self.stats, timeout_s)

    # --- memory of the bus -----------------------------------------------------
    def serve_latest(self, key_expr: str, *, subscribe: bool = True) -> LatestValues:
        """Hold the newest payload of every key under ``key_expr``, as it
        arrives, and answer :meth:`recall` queries with it (see :class:`LatestValues`);
        ``subscribe=False``: the caller feeds it (:meth:`LatestValues.push`)
        from a subscription it has anyway, so no payload is copied twice."""
        store = LatestValues()
        if subscribe:
            self.subscribe(key_expr, store.push)
        self._declared.append(self._session.declare_queryable(key_expr, store.on_query, complete=False))
        return store

    def wait_for_memory(self, holder: str = "logger", wait_s: float = MEMORY_WAIT_S) -> bool:
        """Wait (up to ``wait_s``) until the service that holds the bus's
        memory is reachable, so that :meth:`recall` asks it rather than a bus
        whose links are still being set up; False when it did not appear (a
        pipeline without a logger: recall then finds what others hold)."""
        alive = self.alive()
        deadline = time.monotonic() + wait_s
        while holder not in alive.names() and time.monotonic() < deadline:
            time.sleep(0.05)
        return holder in alive.names()

    def recall_all(self, key: str, timeout: float = RECALL_TIMEOUT_S) -> list[bytes]:
        """Every payload held for ``key``, each holder's oldest first (the
        end-of-stream markers: one per service). Declare the subscriptions
        first, so nothing published meanwhile falls between the answer and
        them, and call :meth:`wait_for_memory` once before."""
        # no consolidation: zenoh would otherwise keep one reply per key
        replies = self._session.get(key, timeout=timeout, consolidation=zenoh.ConsolidationMode.NONE)
        return [reply.ok.payload.to_bytes() for reply in replies if reply.ok is not None]

    def recall(self, key: str, timeout: float = RECALL_TIMEOUT_S) -> bytes | None:
        """The newest payload on ``key`` that a :meth:`serve_latest` holds
        (``None``: nobody holds one); see :meth:`recall_all`."""
        held = self.recall_all(key, timeout)
        return held[-1] if held else None

    def recall_messages(self, key: str, timeout: float = RECALL_TIMEOUT_S) -> list[Message]:
        """:meth:`recall_all`, decoded: the messages of every payload held, in
        order (a batch gives all of its own; a payload that is not a valid
        message for that key, a foreign store's, gives none)."""
        messages: list[Message] = []
        for payload in self.recall_all(key, timeout):
            try:
                messages.extend(decode_all(payload, key))
            except MessageError:
                continue
        return messages

    def recall_message(self, key: str, timeout: float = RECALL_TIMEOUT_S) -> Message | None:
        """The newest message :meth:`recall_messages` finds, or None."""
        messages = self.recall_messages(key, timeout)
        return messages[-1] if messages else None

    # --- status --------------------------------------------------------------
    def start_status(self, period: float = 1.0) -> None:
        """Publish this service's status now, then every ``period`` seconds (and
        at close). Why now too: a run shorter than ``period`` (a short drive on
        a fast machine) would otherwise end before the logger's first status,
        whose last one at close comes after its file is finished."""
        self._status_pub = self.publisher(self.keys.status(self.service), control=True)
        self.publish_status()
        self._status_thread = threading.Thread(target=self._status_loop, args=(period,), daemon=True)
        self._status_thread.start()

    def publish_status(self) -> None:
        if self._status_pub is None:
            return
        counts, latency = self.stats.snapshot()
        self._status_pub.put(Status(self._status_seq, time.time(), self.service, counts, latency, self.stats.state))
        self._status_seq += 1

    def _status_loop(self, period: float) -> None:
        while not self._status_stop.wait(period):
            self.publish_status()

    def hand_over(self, stop: threading.Event, timeout: float = HAND_OVER_S, holder: str = "logger") -> bool:
        """Lossless mode, after this service's end of stream: publish the
        final status, then keep the session open until ``holder`` (the
        logger) has finished its file and gone, at most ``timeout``; False
        when it was still there. Why: closing a session drops what zenoh
        still queues for a consumer, so a logger that stalled (a slow disk,
        a starved CPU) while the run ended lost the run's tail (measured: a
        logger stopped for 8 s at the end never got the fusion's end of
        stream). Nothing to wait for in live mode, after a signal, or when
        no logger ever came."""
        if self.mode != "lossless" or stop.is_set() or not self.alive().seen(holder):
            return True
        self.publish_status()  # the logger records for a moment after the final end of stream: this is in it
        return self.alive().wait_gone(holder, timeout, stop)

    def close(self, linger: float = 0.2) -> None:
        """Final status, then undeclare everything and close the session.

        ``linger`` leaves zenoh time to flush what was put last (the
        end-of-stream marker) before the links go down."""
        self._status_stop.set()
        if self._status_thread is not None:
            self._status_thread.join()
            self.publish_status()
        time.sleep(linger)
        for entity in reversed(self._declared):
            entity.undeclare()
        self._declared.clear()
        self._session.close()


def run_router(settings: BusSettings, stop: threading.Event) -> None:
    """Be a zenoh router until ``stop``: the hub of a site whose vehicles' services
    run as clients (``deploy/zenoh/router.json5``); no separate zenohd needed.
    Default settings: a router listening on ``settings.listen``."""
    if settings.zenoh_config is not None:
        config = zenoh_config(settings)
    else:
        config = _hold_blocked_puts(zenoh.Config())
        config.insert_json5("mode", json.dumps("router"))
        config.insert_json5("scouting/multicast/enabled", "false")
        config.insert_json5("listen/endpoints", json.dumps(list(settings.listen)))
    try:
        session = zenoh.open(config)
    except Exception as err:
        raise BusError(f"cannot start a zenoh router ({settings.zenoh_config or settings.listen}): {err}") from None
    try:
        while not stop.wait(0.5):
            pass
    finally:
        session.close()


def stop_on_signals() -> threading.Event:
    """An event set by SIGINT or SIGTERM, so a service loop ends cleanly
    (final status, end of stream, session closed) instead of dying mid-put."""
    stop = threading.Event()

    def handler(signum: int, frame: Any) -> None:
        stop.set()

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)
    return stop
