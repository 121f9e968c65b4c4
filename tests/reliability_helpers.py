"""What the reliability tests share: small drives, service processes on a
test's own bus, a zenoh router process, and reading what a run logged."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable, Iterator

import numpy as np

from fdrio import messages as m
from fdrio.bus import Bus, BusSettings, free_port, loopback, settings_to_args
from fdrio.config import load_config
from fdrio.datasets.base import ImuSeries, PoseSeries
from fdrio.datasets.constants import BOREAS_OLD
from fdrio.datasets.registry import writer_for
from fdrio.mcaplog import RunLogReader
from fdrio.services.launcher import service_command
from fdrio.supervise import RestartPolicy, Supervisor, descendants, service_name
from scan_helpers import make_scan

DEPLOY_ZENOH = Path(__file__).resolve().parents[1] / "deploy" / "zenoh"
T0 = 1628170440.0  # old Boreas firmware: 0.0596 m bins


def write_drive(root: Path, *, seed: int, speed: float, yaw_rate: float, n_scans: int = 10) -> Path:
    """A short Boreas-layout drive: random scans on the sensor's grids at 4 Hz
    and a 100 Hz IMU along an arc of ``speed`` and ``yaw_rate`` (different
    values make drives that no message may mix up; the registrations are
    noise, which is all a test of the plumbing needs)."""
    writer = writer_for("boreas", root)
    start_us = int(T0 * 1e6)
    for k in range(n_scans):
        writer.write_scan(make_scan(start_us + 250_000 * k, BOREAS_OLD, seed=seed * 1000 + k))
    t = T0 + np.arange(0, 0.25 * n_scans, 0.01)
    noise = np.random.default_rng(seed).normal(0, 0.01, (3, len(t)))
    writer.write_imu(ImuSeries(t, yaw_rate + noise[0], noise[1], speed * yaw_rate + noise[2]))
    yaw = yaw_rate * (t - T0)
    writer.write_ground_truth(PoseSeries(t, speed / yaw_rate * np.sin(yaw), speed / yaw_rate * (1 - np.cos(yaw)), yaw))
    writer.finish()
    return root


def hub_on_free_port(vehicle: str, service: str) -> Iterator[tuple[int, Bus]]:
    """A test's own bus (for a fixture to yield from): a hub on a free loopback
    port that the services connect to, as ``service`` of ``vehicle``."""
    port = free_port()
    bus = Bus(loopback(port, hub=True), vehicle, service)
    yield port, bus
    bus.close(linger=0)


def write_config(path: Path, vehicle: str, image_size: int = 128, **stream: object) -> Path:
    """A small, fast configuration (128 px images) for ``vehicle``, with stream overrides."""
    lines = ["[radar]", f"image_size = {image_size}", "[stream]", f'vehicle = "{vehicle}"', "workers = 2"]
    lines += [f"{key} = {json.dumps(value)}" for key, value in stream.items()]
    path.write_text("\n".join(lines) + "\n")
    return path


def start_services(
    names: list[str], config_path: Path, bus: BusSettings, out: Path, *, sequence: Path | None = None
) -> Supervisor:
    """``fdrio service NAME`` processes on ``bus``, not restarted (a test
    decides what dies); the logger writes ``out/run.mcap``."""
    out.mkdir(parents=True, exist_ok=True)
    config = load_config(config_path)
    supervisor = Supervisor(RestartPolicy(max_restarts=0), dict(os.environ, PYTHONUNBUFFERED="1"))
    for name in names:
        argv = service_command(name, config_path, config, settings_to_args(bus), sequence or Path("."), out / "run.mcap")
        supervisor.start(name, argv, out / f"{name}.log")
    return supervisor


def service_pids(root: int) -> dict[str, int]:
    """The ``fdrio service`` processes below ``root``, by service name."""
    return {name: pid for pid in descendants(root) if (name := service_name(pid)) is not None}


def patched_zenoh_config(source: str, port: int, out: Path) -> Path:
    """A shipped deploy/zenoh file with its port 7447 replaced (and on loopback)."""
    text = (DEPLOY_ZENOH / source).read_text().replace("0.0.0.0:7447", "127.0.0.1:7447")
    path = out / f"{port}-{source}"
    path.write_text(re.sub(r"127\.0\.0\.1:7447", f"127.0.0.1:{port}", text))
    return path


def start_router(config: Path, log: Path) -> subprocess.Popen:
    """``fdrio router`` on a json5 file, as a process a test can kill."""
    program = "import sys; from fdrio.cli import main; sys.exit(main())"
    with open(log, "a") as sink:
        return subprocess.Popen([sys.executable, "-c", program, "router", "--zenoh-config", str(config)], stdout=sink, stderr=subprocess.STDOUT)


def raw_messages(mcaps: list[Path] | Path, *keys: str) -> list[m.Message]:
    """The valid raw bus messages of those keys in one or more run logs,
    decoded (the logger logs malformed ones too: evidence, skipped here)."""
    out = []
    for path in [mcaps] if isinstance(mcaps, Path) else mcaps:
        for logged in RunLogReader(path).messages(keys):
            try:
                out.extend(m.decode_all(logged.data, logged.topic))
            except m.MessageError:
                continue
    return out


def wait_until(condition: Callable[[], object], timeout: float, what: str, poll: float = 0.05) -> object:
    """Poll until ``condition()`` is truthy (returned); fail naming ``what``."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if value := condition():
            return value
        time.sleep(poll)
    raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")


class StatusBoard:
    """The newest status of every service, as the test's bus hears them."""

    def __init__(self, bus: Bus) -> None:
        self.latest: dict[str, m.Status] = {}
        self.eos: dict[str, m.Eos] = {}
        bus.subscribe(bus.keys.status_all, self._on)
        bus.subscribe(bus.keys.eos, self._on)

    def _on(self, key: str, payload: bytes) -> None:
        message = m.decode(payload, key)
        if isinstance(message, m.Status):
            self.latest[message.service] = message
        elif isinstance(message, m.Eos):
            self.eos[message.source] = message

    def count(self, service: str, name: str) -> int:
        status = self.latest.get(service)
        return status.counts.get(name, 0) if status else 0


class MessageCounter:
    """How many messages each key has carried (a batch counts its members),
    counted as they arrive. Why not the status counts: those come once a
    second, and a fast machine runs a short drive's stage within that second;
    a kill that must land mid-stage needs the news now."""

    def __init__(self, bus: Bus, *keys: str) -> None:
        self.counts = dict.fromkeys(keys, 0)
        for key in keys:
            bus.subscribe(key, self._on)

    def _on(self, key: str, payload: bytes) -> None:
        self.counts[key] = self.counts.get(key, 0) + len(m.decode_all(payload, key))


def alive_pids(pids: list[int]) -> list[int]:
    """Those pids that are running (not gone, not zombies)."""
    alive = []
    for pid in pids:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if state != "Z":
            alive.append(pid)
    return alive


# --- hostile payloads --------------------------------------------------------------


def _template(kind: str) -> m.Message:
    """A small valid message of the type a key carries."""
    power = np.full((8, 16), 7, np.uint8)
    az = np.linspace(0, 2 * np.pi, 8, endpoint=False)
    return {
        "radar/scan": m.Scan(1, T0, T0, 0, power, az, T0 + np.arange(8) * 1e-3, 0.0596, 0.0),
        "imu": m.Imu(1, T0, 0.1, 0.2, 0.0, 0),
        "odom/radar": m.OdomRadar(1, T0, "measurement", 0, T0 - 0.25, 5.0, 0.0, 0.1, 0.8, True, 1.25, 0.0, 0.025, 0.8),
        "init": m.Init(0, T0, 0.0, 0.0, 0.0, "s", "boreas", 0.5, 10, 100),
        "eos": m.Eos(0, 0.0, "replay", {"scan": 1}),
        "state": m.State(1, T0, np.zeros(5)),
        "pose": m.Pose(1, T0, 1.0, 2.0, 0.1, "imu"),
    }[kind]


def _as_map(message: m.Message) -> dict:
    import msgpack

    return msgpack.unpackb(m.encode(message), raw=False)


def hostile_payloads(kind: str, n: int, rng: np.random.Generator) -> list[bytes]:
    """``n`` payloads for the key ``fdrio/<v>/<kind>`` that no consumer may
    accept: random bytes, truncated messages, a wrong schema, version, field
    type or field set, negative sequence numbers, huge, negative or
    inconsistent array shapes, non-finite numbers, a message of another key.
    (A NaN pose is well-formed, a diverged filter's evidence: the logger
    counts it as a bad pose.) Seeded: the same ``rng`` gives the same bytes."""
    import msgpack

    template = _template(kind)
    raw = _as_map(template)
    floats = [k for k, v in raw.items() if isinstance(v, float) and k != "t"] + ["t"]
    arrays = [k for k, v in raw.items() if isinstance(v, dict) and "shape" in v]
    others = [k for k in ("radar/scan", "imu", "odom/radar", "init", "eos", "state", "pose") if k != kind]
    # a wall-clock Eos may carry any float; state is only ever logged
    finite_matters = template.FINITE or kind == "pose"

    def pick(options: list) -> object:
        return options[int(rng.integers(0, len(options)))]

    def mutated(**changes: object) -> bytes:
        return msgpack.packb({**raw, **changes}, use_bin_type=True)

    def wrong_type(value: object) -> object:
        if isinstance(value, str):
            return 7
        if isinstance(value, bool) or isinstance(value, (dict, list)):
            return "yes"
        return 1.5 if isinstance(value, int) else "x"

    fields = [k for k in raw if k not in ("schema", "version")]
    makers = [
        lambda: rng.bytes(int(rng.integers(0, 200))),
        lambda: (lambda b: b[: int(rng.integers(0, len(b)))])(m.encode(template)),
        lambda: mutated(schema=pick(["fdrio.Lidar", "", "fdrio.imu", 7, None])),
        lambda: mutated(version=pick([0, -1, 99, "3", None, True, 3.0])),
        lambda: (lambda name: mutated(**{name: wrong_type(raw[name])}))(pick(fields)),
        lambda: (lambda name: msgpack.packb({k: v for k, v in raw.items() if k != name}, use_bin_type=True))(pick(fields)),
        lambda: mutated(colour=1),
        lambda: mutated(seq=-int(rng.integers(1, 2**31))),
        lambda: m.encode(_template(pick(others))),
    ]
    if finite_matters:
        makers.append(lambda: mutated(**{pick(floats): pick([float("nan"), float("inf"), -float("inf")])}))
    if arrays:
        def bad_array() -> bytes:
            name = pick(arrays)
            good = raw[name]
            choice = int(rng.integers(0, 3))
            if choice == 0:
                return mutated(**{name: {**good, "shape": pick([[2**32, 2**32], [-1, 16], [2**40], [1e3], ["a"], [], [8, 16, 1]])}})
            if choice == 1:
                return mutated(**{name: {**good, "data": good["data"] + b"\0"}})
            return mutated(**{name: {**good, "dtype": pick(["<f4", "|b1", "no-such", "<c16"])}})
        makers.append(bad_array)
    return [makers[int(rng.integers(0, len(makers)))]() for _ in range(n)]
