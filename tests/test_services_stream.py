"""The streaming system end to end: real service processes over zenoh on loopback.

A tiny Boreas-layout sequence (10 scans of point reflectors, 100 Hz IMU) is
written with the dataset writer, and four seconds of the simulator's drive
(marked slow); the services' poses must equal ``run_offline``'s, every sequence number must be accounted for, live mode under
an overloaded odometry must drop, count and finish, and malformed messages
must be counted, not crash a service.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

from fdrio import messages as m
from fdrio.bus import Bus, Inbox, Publisher, free_port, loopback
from fdrio.config import load_config
from fdrio.datasets.base import ImuSeries, PoseSeries, RadarScan
from fdrio.datasets.registry import open_sequence, writer_for
from fdrio.pipeline import run_offline
from fdrio.presets import DEFAULT_PRESET
from fdrio.cli.service import SERVICES
from fdrio.mcaplog import read_poses, summarize
from fdrio.services import fusion, radar_odometry
from fdrio.services.launcher import launch
from mcap import reader as mcap_reader  # a dependency, not optional: a failed import must fail the tests

T0 = 1628170440.0  # old Boreas firmware: 0.0596 m bins
N_SCANS, N_AZ, N_BINS = 10, 400, 3360
SPEED, YAW_RATE = 5.0, 0.1
CONFIG_TOML = """
preset = "{preset}"
[radar]
image_size = 128
[stream]
vehicle = "test"
workers = 2
"""


def _pose(t: float) -> tuple[float, float, float]:
    """Constant speed and yaw rate from the origin at T0 (an arc)."""
    dt = t - T0
    yaw = YAW_RATE * dt
    return SPEED / YAW_RATE * np.sin(yaw), SPEED / YAW_RATE * (1 - np.cos(yaw)), yaw


def _scan(k: int, reflectors: np.ndarray, rng: np.random.Generator, res: float, offset: float) -> RadarScan:
    start = T0 + 0.25 * k
    times = start + np.arange(N_AZ) * (0.25 / N_AZ)
    azimuths = np.arange(N_AZ) * (2 * np.pi / N_AZ)
    power = rng.integers(0, 30, (N_AZ, N_BINS), dtype=np.uint8)
    x, y, yaw = _pose(times[N_AZ // 2 - 1])
    c, s = np.cos(yaw), np.sin(yaw)
    bx = c * (reflectors[:, 0] - x) + s * (reflectors[:, 1] - y)
    by = -s * (reflectors[:, 0] - x) + c * (reflectors[:, 1] - y)
    az = np.mod(-np.arctan2(by, bx), 2 * np.pi)  # clockwise from forward
    rows = np.rint(az / (2 * np.pi) * N_AZ).astype(int) % N_AZ
    bins = np.rint((np.hypot(bx, by) - offset) / res).astype(int)
    for r, b in zip(rows, bins):
        if 2 <= b < N_BINS - 2:
            power[[(r - 1) % N_AZ, r, (r + 1) % N_AZ], b - 2 : b + 3] = 255
    return RadarScan(float(times[N_AZ // 2 - 1]), times, azimuths, power, res, offset)


@pytest.fixture(scope="module")
def sequence(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from fdrio.datasets.constants import BOREAS_OLD

    root = tmp_path_factory.mktemp("seq") / "boreas-test"
    rng = np.random.default_rng(7)
    reflectors = rng.uniform(-25, 25, (60, 2))
    writer = writer_for("boreas", root)
    for k in range(N_SCANS):
        writer.write_scan(_scan(k, reflectors, rng, BOREAS_OLD.range_resolution, BOREAS_OLD.range_offset))
    t = T0 + np.arange(0, 0.25 * N_SCANS, 0.01)
    noise = rng.normal(0, 0.01, (3, len(t)))
    writer.write_imu(ImuSeries(t, YAW_RATE + noise[0], noise[1], SPEED * YAW_RATE + noise[2]))
    poses = np.array([_pose(ti) for ti in t])
    writer.write_ground_truth(PoseSeries(t, poses[:, 0], poses[:, 1], poses[:, 2]))
    writer.finish()
    return root


@pytest.fixture(scope="module")
def simulated(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Four seconds of the simulator's drive (its own scene, IMU noise and bias)."""
    from fdrio.sim.config import RouteConfig, SimConfig
    from fdrio.sim.sequence import simulate_sequence

    config = SimConfig(seed=3, seconds=4.0, workers=1, route_config=RouteConfig(initial_rest=0.5))
    return simulate_sequence(config, tmp_path_factory.mktemp("sim"), "boreas", progress=False)


@pytest.fixture(scope="module")
def moving(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Six seconds of the simulator's drive with no standstill at the start:
    the default measures the radar's own yaw until a stop (there is none)."""
    from fdrio.sim.config import RouteConfig, SimConfig
    from fdrio.sim.sequence import simulate_sequence

    config = SimConfig(seed=3, seconds=6.0, workers=1, route_config=RouteConfig(initial_rest=0.0))
    return simulate_sequence(config, tmp_path_factory.mktemp("moving"), "boreas", progress=False)


def _config_file(folder: Path, preset: str) -> Path:
    path = folder / f"{preset}.toml"
    path.write_text(CONFIG_TOML.format(preset=preset))
    return path


@pytest.fixture(scope="module")
def config_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The default preset (what every command runs), small images for speed."""
    return _config_file(tmp_path_factory.mktemp("cfg"), DEFAULT_PRESET)


def _raw_messages(mcap: Path, *keys: str) -> list[m.Message]:
    with open(mcap, "rb") as f:
        reader = mcap_reader.make_reader(f, validate_crcs=True)
        return [one for _, channel, msg in reader.iter_messages(topics=list(keys)) for one in m.decode_all(msg.data)]


def _launch(sequence: Path, tmp_path: Path, config_path: Path, **stream):
    config = load_config(config_path)
    for key, value in stream.items():
        setattr(config.stream, key, value)
    result = launch(sequence, tmp_path / "out", config, config_path=config_path, timeout=float(os.environ.get("FDRIO_TEST_LAUNCH_TIMEOUT", 120)))
    logs = {n: p.read_text()[-2000:] for n, p in result.logs.items() if p.exists()}
    assert result.ok, f"{result.failure}\n{logs}"
    return config, result


@pytest.mark.parametrize(
    ("which", "preset"),
    [("sequence", DEFAULT_PRESET), ("sequence", "paper"), pytest.param("simulated", DEFAULT_PRESET, marks=pytest.mark.slow),
     pytest.param("moving", DEFAULT_PRESET, marks=pytest.mark.slow)],
)
def test_streamed_run_equals_the_offline_run(
    which: str, preset: str, request: pytest.FixtureRequest, tmp_path: Path
) -> None:
    sequence = request.getfixturevalue(which)
    config, result = _launch(sequence, tmp_path, _config_file(tmp_path, preset))
    keys = m.Keys("test")
    offline = run_offline(open_sequence(sequence), config, workers=1, progress=False)
    imu = _raw_messages(result.mcap, keys.imu)
    odom = _raw_messages(result.mcap, keys.odom_radar)
    poses = _raw_messages(result.mcap, keys.pose)
    # every sequence number of every stream, once, in order
    n_scans = offline.n_scans
    assert n_scans >= 10 and [s.seq for s in odom] == list(range(n_scans))
    assert [s.seq for s in imu] == list(range(offline.n_imu))
    assert [p.seq for p in poses] == list(range(offline.n_scans + offline.n_imu))
    # as fast as the consumers take it, the IMU-rate streams travel in batches
    records = {topic: c["count"] for topic, c in summarize(result.mcap)["channels"].items()}
    assert records[keys.imu] <= n_scans + 1 + offline.n_imu // 64 < len(imu)  # one before each scan, at most 64 samples each
    assert records[keys.pose] < len(poses) / 4 and records[keys.state] == records[keys.pose]
    assert sum(o.kind == "measurement" for o in odom) == len(offline.measurements) == n_scans - 1
    # the default preset turns the pairs by the gyro, the first and the last
    # pair too (the IMU is clipped to the radar span: the rate is held there)
    expected = "gyro" if config.radar.gyro_prior else "radar"
    assert [o.rotation_source for o in odom if o.kind == "measurement"] == [expected] * (n_scans - 1)
    # until a stop teaches the fusion the gyro bias, the default's pairs also
    # measure the radar's own yaw: the stream on every pair the offline run
    # does (and a few more: it stops when the fusion says so)
    offline_own = [m.own_wz is not None for m in offline.measurements]
    streamed_own = [o.own_yaw for o in odom if o.kind == "measurement"]
    assert all(s or not o for s, o in zip(streamed_own, offline_own))
    if which == "sequence":  # a steady 0.1 rad/s turn: a curve, where the radar's own yaw is not measured
        assert not any(streamed_own)
    if which == "moving":  # the simulator's drive from its first scan, straight at first
        assert any(offline_own)
    # the same poses: at the scan times, and at every event
    radar_poses = [p for p in poses if p.source == "radar"]
    scan = offline.scan_poses
    np.testing.assert_allclose([p.t for p in radar_poses], scan.t, rtol=0, atol=1e-9)
    np.testing.assert_allclose([[p.x, p.y, p.yaw] for p in radar_poses], np.c_[scan.x, scan.y, scan.yaw], rtol=0, atol=1e-9)
    traj = offline.trajectory  # a pose at every event time (an event at an earlier one's time adds none)
    t = np.array([p.t for p in poses])
    nearest = np.abs(t[:, None] - traj.t[None, :]).argmin(axis=1)
    np.testing.assert_allclose(traj.t[nearest], t, rtol=0, atol=1e-6)
    np.testing.assert_allclose(
        [[p.x, p.y, p.yaw] for p in poses], np.c_[traj.x, traj.y, traj.yaw][nearest], rtol=0, atol=1e-9
    )
    # the Foxglove pose channel carries the same poses
    logged = read_poses(result.mcap)
    np.testing.assert_allclose(np.c_[logged.x, logged.y, logged.yaw], [[p.x, p.y, p.yaw] for p in poses], rtol=0, atol=1e-9)
    # every service reported its status; those upstream of the logger's end ended done
    status = {s.service: s for s in _raw_messages(result.mcap, *(keys.status(n) for n in SERVICES))}
    assert set(status) == set(SERVICES)
    upstream = ("replay", "radar_odometry", "fusion")
    assert {n: status[n].state for n in upstream} == dict.fromkeys(upstream, "done")
    assert status["radar_odometry"].counts["out"] == n_scans
    # the lossless run at the fastest rate dropped nothing
    eos = {e.source: e.counts for e in _raw_messages(result.mcap, keys.eos)}
    assert {k: eos["replay"][k] for k in ("scan", "imu")} == {"scan": n_scans, "imu": offline.n_imu}
    assert eos["radar_odometry"]["dropped"] == 0 and eos["radar_odometry"]["odom"] == n_scans
    assert eos["fusion"]["forced"] == 0 and eos["fusion"]["late"] == 0


def test_live_mode_with_an_overloaded_odometry_drops_counts_and_finishes(
    sequence: Path, tmp_path: Path, config_path: Path
) -> None:
    slow = tmp_path / "slow.toml"
    slow.write_text(config_path.read_text().replace("[stream]", "[stream]\ndebug_delay_s = 0.4"))
    config, result = _launch(sequence, tmp_path, slow, mode="live", rate=4.0)
    keys = m.Keys("test")
    odom = _raw_messages(result.mcap, keys.odom_radar)
    eos = {e.source: e.counts for e in _raw_messages(result.mcap, keys.eos)}
    dropped = eos["radar_odometry"]["dropped"]
    assert dropped > 0
    assert len(odom) + dropped == N_SCANS
    seqs = [o.seq for o in odom]
    assert seqs == sorted(set(seqs))  # newest scan wins, never out of order
    # the status the radar branch published last counts the same drops
    status = _raw_messages(result.mcap, keys.status("radar_odometry"))
    assert status[-1].counts["dropped"] == dropped and status[-1].counts["out"] == len(odom)
    # the fusion accounts for every input: a pose each, or counted late
    poses = _raw_messages(result.mcap, keys.pose)
    assert eos["fusion"]["pose"] == len(poses) > 0
    assert len(poses) + eos["fusion"]["late"] == len(odom) + eos["replay"]["imu"]
    # the poses: finite, in time order, the heading on the arc. The gyro is
    # fused at every sample whatever the radar does, so the yaw follows the
    # truth (measured within 0.12 deg). The position cannot: the overloaded
    # radar's outputs mostly arrive after live_hold_s and are counted late, so
    # the speed is barely observed; it must not run away (measured: it lags
    # by the distance driven, never more)
    t = np.array([p.t for p in poses])
    estimate = np.array([[p.x, p.y, p.yaw] for p in poses])
    assert np.isfinite(estimate).all() and np.all(np.diff(t) >= 0)
    truth = np.array([_pose(ti) for ti in t])
    yaw_error = np.abs(np.angle(np.exp(1j * (estimate[:, 2] - truth[:, 2]))))
    assert np.degrees(yaw_error).max() < 0.5
    position_error = np.hypot(*(estimate[:, :2] - truth[:, :2]).T)
    assert position_error[0] < 0.1  # the initial pose is the ground truth's
    assert np.all(position_error <= SPEED * (t - t[0]) + 2.0)
    # paced at 4 x real time: never faster than the sequence span allows
    imu = _raw_messages(result.mcap, keys.imu)
    assert eos["replay"]["elapsed_ms"] >= 1000 * (imu[-1].t - imu[0].t) / 4.0


@pytest.fixture()
def hub() -> Iterator[tuple[int, Bus]]:
    port = free_port()
    bus = Bus(loopback(port, hub=True), "test", "tester")
    yield port, bus
    bus.close(linger=0)


def _serve(target, config, port: int) -> tuple[threading.Thread, threading.Event, list[int]]:
    stop, code = threading.Event(), []
    thread = threading.Thread(target=lambda: code.append(target(config, loopback(port, hub=False), stop=stop)), daemon=True)
    thread.start()
    return thread, stop, code


def _eos_of(box, source: str, timeout: float = 30.0) -> m.Eos:
    import time

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        item = box.get(0.1)
        if item is not None:
            message = m.decode(item[1])
            if isinstance(message, m.Eos) and message.source == source:
                return message
    raise AssertionError(f"no end of stream from {source}")


def test_fusion_counts_a_malformed_message_and_carries_on(hub, config_path: Path) -> None:
    port, bus = hub
    box = bus.inbox(bus.keys.eos, bus.keys.state)
    thread, stop, code = _serve(fusion.run, load_config(config_path), port)
    try:
        bus.wait_for(["fusion"], timeout=30)
        control = bus.publisher(bus.keys.init, control=True)
        imu = bus.publisher(bus.keys.imu)
        eos = bus.publisher(bus.keys.eos, control=True)
        control.put(m.Init(0, 10.0, 0.0, 0.0, 0.0, "s", "boreas", 0.2384, 0, 2))
        imu.put_bytes(b"\x93not-a-message")
        imu.put(m.Imu(0, 10.01, 0.1, 0.0, 0.0, 0))
        imu.put(m.Imu(1, 10.02, 0.1, 0.0, 0.0, 0))
        eos.put(m.Eos(0, 0.0, "replay", {"scan": 0, "imu": 2}))
        eos.put(m.Eos(0, 0.0, "radar_odometry", {"odom": 0}))
        done = _eos_of(box, "fusion")
        assert done.counts["rejected"] == 1 and done.counts["state"] == 2  # the two good samples fused
    finally:
        stop.set()
        thread.join(30)
    assert code == [0]


def _scan_message(k: int, rng: np.random.Generator) -> m.Scan:
    """Scan ``k`` of the arc, as the replay sends a decoded sweep."""
    scan = _scan(k, rng.uniform(-20, 20, (30, 2)), rng, 0.0596, -0.31)
    return m.Scan(
        k, scan.timestamp, scan.timestamp, 0, scan.power, scan.azimuths, scan.azimuth_times,
        scan.range_resolution, scan.range_offset,
    )


@contextmanager
def _odometry_serving(hub, config_path: Path, n_scans: int) -> Iterator[tuple[Bus, Inbox, Publisher]]:
    """A radar odometry service (one worker) in a thread on the test's bus,
    given a run's init of ``n_scans`` scans: the bus, an inbox of its answers
    and end of stream, and the scan publisher. It is stopped at the end and
    must have exited cleanly."""
    port, bus = hub
    box = bus.inbox(bus.keys.eos, bus.keys.odom_radar)
    config = load_config(config_path)
    config.stream.workers = 1
    thread, stop, code = _serve(radar_odometry.run, config, port)
    try:
        bus.wait_for(["radar_odometry"], timeout=30)
        bus.publisher(bus.keys.init, control=True).put(m.Init(0, T0, 0.0, 0.0, 0.0, "s", "boreas", 0.5, n_scans, 0))
        yield bus, box, bus.publisher(bus.keys.scan)
    finally:
        stop.set()
        thread.join(30)
    assert code == [0]


def test_radar_odometry_skips_scans_a_restarted_replay_resends_and_pairs_the_next_with_its_true_predecessor(hub, config_path: Path) -> None:
    # a restarted replay resumes after the newest scan the bus's memory has,
    # which may lag what the odometry took in: scans 1 and 2 come again
    with _odometry_serving(hub, config_path, 5) as (bus, box, scans):
        rng = np.random.default_rng(0)
        sent = {k: _scan_message(k, rng) for k in range(5)}
        for k in (0, 1, 2, 3, 1, 2, 4):
            scans.put(sent[k])
        bus.publisher(bus.keys.eos, control=True).put(m.Eos(0, 0.0, "replay", {"scan": 5, "imu": 0}))
        answers, done = [], None
        while done is None and (item := box.get(60)) is not None:
            message = m.decode(item[1])
            if isinstance(message, m.OdomRadar):
                answers.append(message)
            elif isinstance(message, m.Eos) and message.source == "radar_odometry":
                done = message
        assert done is not None, f"no end of stream from the odometry; answers {[a.seq for a in answers]}"
    assert [a.seq for a in answers] == [0, 1, 2, 3, 4]  # each answered once
    # scan 4 was registered against scan 3, not against the resent scan 2
    assert answers[4].kind == "measurement" and answers[4].t_prev == sent[3].t


def test_radar_odometry_counts_a_malformed_scan_and_answers_the_rest(hub, config_path: Path) -> None:
    with _odometry_serving(hub, config_path, 2) as (bus, box, scans):
        rng = np.random.default_rng(0)
        for k in range(2):
            if k == 1:
                scans.put_bytes(b"\x81\xa6schema\xa9fdrio.Bad")
            scans.put(_scan_message(k, rng))
        bus.publisher(bus.keys.eos, control=True).put(m.Eos(0, 0.0, "replay", {"scan": 2, "imu": 0}))
        done = _eos_of(box, "radar_odometry", timeout=60)
        assert done.counts == {"odom": 2, "dropped": 0, "rejected": 1}


def test_lossless_replay_fails_cleanly_when_its_consumer_goes_away(hub, sequence: Path, config_path: Path, monkeypatch) -> None:
    from fdrio.bus import BusError
    from fdrio.services import replay

    port, _ = hub
    # a window of 2 scans, well inside the 10-scan sequence, so the replay must block on it
    monkeypatch.setattr(replay, "credit_window", lambda workers, runs: 2)
    consumer = Bus(loopback(port, hub=False), "test", "radar_odometry")
    received: list[str] = []
    consumer.subscribe(consumer.keys.scan, lambda key, payload: received.append(key))
    consumer.announce()  # alive, but never answers a scan
    errors: list[BaseException] = []

    def run_replay() -> None:
        try:
            settings = loopback(port, hub=False)
            config = load_config(config_path)
            config.stream.peer_timeout_s = 1.0  # how long the replay waits for a consumer to come back
            replay.run(config, settings, sequence, wait_for=("radar_odometry",), stop=threading.Event())
        except BusError as err:
            errors.append(err)

    thread = threading.Thread(target=run_replay, daemon=True)
    thread.start()
    deadline = time.monotonic() + 60
    while not received and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(1.0)
    assert thread.is_alive() and 0 < len(received) < N_SCANS  # blocked on the credit window
    consumer.close(linger=0)
    thread.join(30)
    assert not thread.is_alive() and "radar_odometry went away" in str(errors[0])
