"""Faults survived, one at a time, by real service processes over zenoh on
loopback: a service killed with SIGKILL leaves no process behind; a killed
logger's file holds what it acknowledged and its restart writes a new file;
a dead upstream is reported and a lossless run then ends cleanly; a broken
router link heals by itself and the gap is counted."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from fdrio import messages as m
from fdrio.bus import Bus, BusSettings, free_port, loopback
from fdrio.datasets.constants import BOREAS_OLD
from fdrio.mcaplog import RunLogReader
from fdrio.supervise import descendants
from reliability_helpers import (
    T0, StatusBoard, alive_pids, hub_on_free_port, patched_zenoh_config, raw_messages, start_router, start_services, wait_until,
    write_config, write_drive,
)
from scan_helpers import make_scan


@pytest.fixture()
def hub():
    """The test's own bus, which the services connect to."""
    yield from hub_on_free_port("t", "tester")


def _scan_message(seq: int, imu_before: int = 0) -> m.Scan:
    scan = make_scan(int(T0 * 1e6) + 250_000 * seq, BOREAS_OLD, seed=seq)
    return m.Scan(seq, scan.timestamp, scan.timestamp, imu_before, scan.power, scan.azimuths, scan.azimuth_times,
                  scan.range_resolution, scan.range_offset)


def test_a_service_killed_with_sigkill_leaves_no_process_behind(hub, tmp_path: Path) -> None:
    port, bus = hub
    answers = bus.inbox(bus.keys.odom_radar)
    services = start_services(["radar_odometry"], write_config(tmp_path / "c.toml", "t"), loopback(port, hub=False), tmp_path)
    try:
        bus.wait_for(["radar_odometry"], timeout=60)
        bus.publisher(bus.keys.init, control=True).put(m.Init(0, T0, 0.0, 0.0, 0.0, "s", "boreas", 0.5, 4, 0))
        scans = bus.publisher(bus.keys.scan)
        for seq in range(4):
            scans.put(_scan_message(seq))
        for _ in range(4):  # the pool has done work: its workers exist
            wait_until(lambda: answers.get(0.1), 60, "the odometry's answers")
        pid = services.children["radar_odometry"].process.pid
        below = descendants(pid)
        assert len(below) >= 2, below  # two pool workers (and the spawn context's resource tracker)
        os.kill(pid, signal.SIGKILL)
        services.children["radar_odometry"].process.wait()
        wait_until(lambda: not alive_pids(below), 10, f"the killed service's children {below} to end")
    finally:
        services.stop(0.0)


def test_a_killed_logger_keeps_what_it_acknowledged_and_its_restart_writes_a_new_file(hub, tmp_path: Path) -> None:
    port, bus = hub
    board = StatusBoard(bus)
    config = write_config(tmp_path / "c.toml", "t", fsync_seconds=0.5)
    first = start_services(["logger"], config, loopback(port, hub=False), tmp_path)
    imu = bus.publisher(bus.keys.imu)

    def publish(seqs: range) -> None:  # 1 ms of sensor time apart: no chunk closes by itself
        for seq in seqs:
            imu.put(m.Imu(seq, T0 + 0.001 * seq, 0.0, 0.0, 0.0, 0))
            time.sleep(0.005)

    try:
        bus.wait_for(["logger"], timeout=60)
        publish(range(0, 300))
        time.sleep(2.0)  # more than fsync_seconds, plus a status period for the acknowledgement
        acknowledged = board.count("logger", "durable")  # messages of any key the logger says are in its file
        pid = first.children["logger"].process.pid
        os.kill(pid, signal.SIGSTOP)  # frozen as by a power cut: what is in the file now is what survives
        in_file = list(RunLogReader(tmp_path / "run.mcap").messages())
        frozen = {msg.seq for msg in raw_messages(tmp_path / "run.mcap", bus.keys.imu)}
        os.kill(pid, signal.SIGKILL)
        first.children["logger"].process.wait()
    finally:
        first.stop(0.0)
    assert RunLogReader(tmp_path / "run.mcap").complete is False  # killed: no summary, chunks recovered
    assert len(in_file) >= acknowledged > 300  # the IMU samples and the status messages
    assert frozen == set(range(300))  # every sample older than fsync_seconds survived

    # the killed logger's token must be gone first, or the wait below would see it
    wait_until(lambda: "logger" not in bus.alive().names(), 30, "the killed logger's token withdrawn")
    second = start_services(["logger"], config, loopback(port, hub=False), tmp_path)
    try:
        wait_until(lambda: "logger" in bus.alive().names(), 60, "the restarted logger")
        time.sleep(0.5)  # its subscription reaches this peer
        publish(range(300, 400))
        assert _end_run(bus, second.children["logger"].process) == 0
    finally:
        second.stop(0.0)
    after = raw_messages(tmp_path / "run.1.mcap", bus.keys.imu)
    assert RunLogReader(tmp_path / "run.1.mcap").complete
    assert {msg.seq for msg in after} == set(range(300, 400))
    assert {msg.seq for msg in raw_messages(tmp_path / "run.mcap", bus.keys.imu)} == set(range(300))  # not overwritten


def test_a_dead_upstream_is_reported_and_the_lossless_run_then_ends_cleanly(hub, tmp_path: Path) -> None:
    port, bus = hub
    board = StatusBoard(bus)
    drive = write_drive(tmp_path / "boreas-2021-08-05-13-34", seed=1, speed=5.0, yaw_rate=0.1, n_scans=40)
    config = write_config(tmp_path / "c.toml", "t", rate=1.0, peer_timeout_s=3.0)
    names = ["logger", "fusion", "radar_odometry", "replay"]
    services = start_services(names, config, loopback(port, hub=False), tmp_path / "out", sequence=drive)
    try:
        wait_until(lambda: board.count("replay", "scan_out") >= 8, 120, "the replay to be two seconds in")
        os.kill(services.children["replay"].process.pid, signal.SIGKILL)
        killed = time.monotonic()
        wait_until(lambda: board.latest["fusion"].state == "waiting for replay", 20, "the fusion to report the replay gone")
        detected = time.monotonic() - killed
        for name in ("fusion", "radar_odometry", "logger"):  # each ends by itself, cleanly
            assert services.children[name].process.wait(60) == 0, name
        ended = time.monotonic() - killed
    finally:
        services.stop(0.0)
    print(f"dead replay reported after {detected:.2f} s (status period 1 s); the run ended {ended:.1f} s after the kill")
    assert board.eos["fusion"].counts["peers_lost"] == 1
    assert "ending" in (tmp_path / "out" / "radar_odometry.log").read_text()
    assert 3.0 < ended  # it waited peer_timeout_s for the replay to come back
    logged = raw_messages(tmp_path / "out" / "run.mcap", bus.keys.eos)
    assert {e.source for e in logged} >= {"radar_odometry", "fusion"}  # the log was finished on the fusion's end of stream
    assert RunLogReader(tmp_path / "out" / "run.mcap").complete


def test_a_logger_stalled_longer_than_zenohs_default_block_wait_holds_the_lossless_run_back_and_loses_nothing(
    hub, tmp_path: Path
) -> None:
    """Frozen for 8 s, beyond zenoh's default 5 s ``wait_before_close``
    (under its 10 s lease): with that default the replay's blocked put
    took the logger's session down, the logger never came back and the run
    failed (measured on a 30 s drive); with fdrio's 30 s the replay waits."""
    port, bus = hub
    board = StatusBoard(bus)
    drive = write_drive(tmp_path / "boreas-2021-08-05-13-34", seed=2, speed=5.0, yaw_rate=0.1, n_scans=40)
    names = ["logger", "fusion", "radar_odometry", "replay"]
    services = start_services(names, write_config(tmp_path / "c.toml", "t"), loopback(port, hub=False), tmp_path / "out", sequence=drive)
    try:
        wait_until(lambda: "replay" in board.latest, 120, "the replay to start")
        logger = services.children["logger"].process.pid
        os.kill(logger, signal.SIGSTOP)
        time.sleep(8.0)
        os.kill(logger, signal.SIGCONT)
        for name in names:
            assert services.children[name].process.wait(120) == 0, name
    finally:
        services.stop(0.0)
    sent = board.eos["replay"].counts
    logged = {key: len(raw_messages(tmp_path / "out" / "run.mcap", key)) for key in (bus.keys.scan, bus.keys.imu)}
    assert sent["scan"] == 40 and logged == {bus.keys.scan: sent["scan"], bus.keys.imu: sent["imu"]}
    assert len([p for p in raw_messages(tmp_path / "out" / "run.mcap", bus.keys.pose) if p.source == "radar"]) == 40


def test_a_broken_router_link_heals_by_itself_and_the_gap_is_counted(tmp_path: Path) -> None:
    port = free_port()
    router_config = patched_zenoh_config("router.json5", port, tmp_path)
    client = BusSettings(zenoh_config=patched_zenoh_config("client.json5", port, tmp_path))
    router = start_router(router_config, tmp_path / "router.log")
    services = start_services(["fusion"], write_config(tmp_path / "c.toml", "t"), client, tmp_path / "out")
    tester = Bus(client, "t", "replay")  # the test plays the replay, through the router like the fusion
    try:
        board = StatusBoard(tester)
        imu = tester.publisher(tester.keys.imu)
        tester.announce()
        tester.wait_for(["fusion"], timeout=60)
        tester.publisher(tester.keys.init, control=True).put(m.Init(0, T0, 0.0, 0.0, 0.0, "s", "boreas", 0.5, 0, 0))
        sent = 0

        def publish(seconds: float) -> None:
            nonlocal sent
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                imu.put(m.Imu(sent, T0 + 0.01 * (sent + 1), 0.01, 0.1, 0.0, 0))
                sent += 1
                time.sleep(0.01)

        publish(1.0)
        router.kill()
        router.wait()
        before = sent
        publish(1.5)  # into the void: the link is down
        into_the_void = sent - before
        router = start_router(router_config, tmp_path / "router.log")
        wait_until(lambda: "fusion" in tester.alive().names(), 60, "the fusion to reconnect")
        time.sleep(0.5)
        publish(1.0)
        eos = tester.publisher(tester.keys.eos, control=True)
        for source in ("replay", "radar_odometry"):
            eos.put(m.Eos(0, time.time(), source, {}))
        wait_until(lambda: "fusion" in board.eos, 60, "the fusion's end of stream")
        assert services.children["fusion"].process.wait(30) == 0
    finally:
        services.stop(0.0)
        tester.close(linger=0)
        router.kill()
        router.wait()
    counts = board.eos["fusion"].counts
    print(f"link loss: {sent} IMU samples sent, {counts['state']} fused, {counts['imu_lost']} counted lost")
    assert counts["imu_lost"] >= into_the_void > 0
    assert counts["state"] + counts["imu_lost"] == sent  # every sample fused or counted lost
    assert counts["peers_lost"] >= 1


HOSTILE_PER_KEY = 10_000
ROUNDS = 10
#: the keys each consumer reads (the logger reads them all)
READS = {
    "fusion": ("init", "imu", "odom/radar", "eos"),
    "radar_odometry": ("init", "eos", "radar/scan"),
    "logger": ("radar/scan", "imu", "odom/radar", "init", "eos", "state", "pose"),
}


@pytest.mark.slow
def test_hostile_payloads_on_every_key_are_rejected_and_counted_and_change_nothing(hub, tmp_path: Path) -> None:
    from fdrio.config import load_config
    from fdrio.pipeline import Fusion, ImuEvent
    from fdrio.pipeline.ordering import measurement_from
    from fdrio.supervise import tree_rss_bytes
    from reliability_helpers import hostile_payloads

    port, bus = hub
    board = StatusBoard(bus)
    config_path = write_config(tmp_path / "c.toml", "t")
    services = start_services(["logger", "fusion", "radar_odometry"], config_path, loopback(port, hub=False), tmp_path)
    n_scans, imu_per_scan = 8, 25
    init = m.Init(0, T0, 0.0, 0.0, 0.0, "s", "boreas", 0.5, n_scans, n_scans * imu_per_scan)
    rng = np.random.default_rng(8)
    publishers = {kind: bus.publisher(f"{bus.keys.root}/{kind}") for kind in READS["logger"]}

    def rejected(name: str) -> int:
        return board.count(name, "rejected") + (board.count(name, "bad_poses") if name == "logger" else 0)

    try:
        bus.wait_for(READS, timeout=120)
        publishers["init"].put(init)
        rss = []
        for round_ in range(1, ROUNDS + 1):
            for kind, publisher in publishers.items():
                for payload in hostile_payloads(kind, HOSTILE_PER_KEY // ROUNDS, rng):
                    publisher.put_bytes(payload)
            expected = {name: round_ * len(kinds) * HOSTILE_PER_KEY // ROUNDS for name, kinds in READS.items()}
            wait_until(lambda: all(rejected(n) == expected[n] for n in READS), 120, f"round {round_} to be counted")
            rss.append({name: tree_rss_bytes(c.process.pid) for name, c in services.children.items()})
        # then a valid stream: every scan answered, every sample fused, as if nothing had happened
        for k in range(n_scans):
            publishers["radar/scan"].put(_scan_message(k, imu_before=k * imu_per_scan))
            for i in range(imu_per_scan):
                j = k * imu_per_scan + i
                publishers["imu"].put(m.Imu(j, T0 + 0.25 * k + 0.0099 * (i + 1), 0.05, 0.3, 0.0, k + 1))
        publishers["eos"].put(m.Eos(0, time.time(), "replay", {"scan": n_scans, "imu": n_scans * imu_per_scan}))
        for name in READS:
            assert services.children[name].process.wait(120) == 0, name
    finally:
        services.stop(0.0)
    growth = {name: (rss[-1][name] - rss[1][name]) / 1e6 for name in READS}
    print(f"hostile payloads: RSS growth from round 2 to round {ROUNDS} (MB): {growth}")
    assert all(g < 8.0 for g in growth.values()), growth  # flat: a leak would grow with every round
    eos = board.eos
    assert eos["radar_odometry"].counts["odom"] == n_scans and eos["radar_odometry"].counts["rejected"] == 3 * HOSTILE_PER_KEY
    assert eos["fusion"].counts["rejected"] == 4 * HOSTILE_PER_KEY and eos["fusion"].counts["state"] == n_scans * (imu_per_scan + 1)
    # the fusion's poses are those of a filter fed only the valid messages
    log = tmp_path / "run.mcap"
    odom = raw_messages(log, bus.keys.odom_radar)
    reference = Fusion(load_config(config_path), init.t, (init.x, init.y, init.yaw))
    expected_poses = []
    for k, output in enumerate(odom):
        expected_poses.append(reference.on_radar(output.t, measurement_from(output)).pose)
        for i in range(imu_per_scan):
            j = k * imu_per_scan + i
            expected_poses.append(reference.on_imu(ImuEvent(j, T0 + 0.25 * k + 0.0099 * (i + 1), 0.05, 0.3, 0.0, k + 1)).pose)
    logged = [(p.x, p.y, p.yaw) for p in raw_messages(log, bus.keys.pose) if np.isfinite([p.t, p.x, p.y, p.yaw]).all()]
    np.testing.assert_allclose(logged, expected_poses, rtol=0, atol=1e-9)


def _end_run(bus: Bus, logger: subprocess.Popen, timeout: float = 60.0) -> int | None:
    """Send the final end of stream until the logger exits (its exit status):
    on a loaded machine its subscription may reach this peer only after the
    first marker went out, and the marker is idempotent for it."""
    eos = bus.publisher(bus.keys.eos, control=True)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        eos.put(m.Eos(0, time.time(), m.FINAL_EOS_SOURCE, {}))
        try:
            return logger.wait(2.0)
        except subprocess.TimeoutExpired:
            continue
    return logger.poll()
