"""Faults and load on a simulated drive through ``fdrio up``'s launcher:
radar_odometry, fusion and replay each killed with SIGKILL in one run and
restarted (the run completes, the gaps are counted, the trajectory goes on
and is as good as its gaps allow), and live mode at 20 x real time (every
scan is answered or counted dropped)."""

from __future__ import annotations

import os
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from fdrio import messages as m
from fdrio.bus import Bus, free_port, loopback
from fdrio.config import load_config
from fdrio.datasets.registry import open_sequence
from fdrio.geometry import interpolate_poses
from fdrio.pipeline import Fusion, ImuEvent, ScanEvent, initial_pose, run_offline, sensor_events
from fdrio.pipeline.ordering import measurement_from
from fdrio.pipeline.pairing import HEADING_BLOCK
from fdrio.presets import DEFAULT_PRESET
from fdrio.services.launcher import launch
from fdrio.supervise import command_line, descendants
from reliability_helpers import MessageCounter, StatusBoard, alive_pids, raw_messages, service_pids, wait_until

VEHICLE = "drive"
#: how far the streamed run may end from an offline fusion fed exactly what it got
#: (the stream's answers and gaps), m: what a resume cannot restore (the bias's
#: cross-covariances, a stop in progress). Measured 2026-12-25 over 20 runs: end-point
#: errors at most 1 mm apart; before a resumed fusion knew that its event was an IMU
#: sample, 5 of 22 runs failed (2.8 and 3.2 m off in the two examined): a resume
#: that loses the filter state or the pose costs metres
RESUME_SLACK_M = 0.05


@pytest.fixture(scope="module")
def drive(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """20 s of the simulator's drive (80 scans), moving from the start."""
    from fdrio.sim.config import RouteConfig, SimConfig
    from fdrio.sim.sequence import simulate_sequence

    config = SimConfig(seed=4, seconds=20.0, workers=2, route_config=RouteConfig(initial_rest=0.5))
    return simulate_sequence(config, tmp_path_factory.mktemp("drive"), "boreas", progress=False)


@pytest.fixture(scope="module")
def config_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("cfg") / "fdrio.toml"
    # peer_timeout_s: a restart on a loaded machine can take longer than the default 30 s;
    # credit_runs: with the default 4 (a window of 64 scans) the replay sends 64 of the
    # drive's 80 scans at once
    path.write_text(f'preset = "{DEFAULT_PRESET}"\n[stream]\nvehicle = "{VEHICLE}"\nworkers = 2\npeer_timeout_s = 120.0\ncredit_runs = 2\n')
    return path


def _end_error(t: float, x: float, y: float, gt) -> float:
    gx, gy, _ = interpolate_poses(gt.t, gt.x, gt.y, gt.yaw, np.array([t]))
    return float(np.hypot(x - gx[0], y - gy[0]))


def _kill(name: str) -> list[int]:
    """SIGKILL the service ``name`` (a child of this process's launcher); its children then."""
    pid = service_pids(os.getpid())[name]
    below = descendants(pid)
    os.kill(pid, signal.SIGKILL)
    return below


def _launch_watched(drive: Path, config_path: Path, tmp_path: Path) -> tuple[Bus, StatusBoard, threading.Thread, dict]:
    """A launch of ``drive`` (not started yet: the thread) on a bus this test
    hosts, with a board of every service's status; the result lands in the dict."""
    port = free_port()
    tester = Bus(loopback(port, hub=True), VEHICLE, "tester")
    board = StatusBoard(tester)
    config = load_config(config_path)
    outcome: dict = {}
    runner = threading.Thread(target=lambda: outcome.update(result=launch(
        drive, tmp_path / "out", config, config_path=config_path, timeout=600, bus=loopback(port, hub=False),
    )))
    return tester, board, runner, outcome


#: how far a pair in the heading block of a restarted odometry's first scan may
#: measure from offline, m/s and rad/s: that block's chain of renderings starts
#: at the restart (:mod:`fdrio.pipeline.pairing`); measured 0.004-0.008 m/s, 0 rad/s.
#: The rate's also bounds the radar's own yaw over a span that reaches back to
#: the restart: the restarted service's gyro starts with the samples after its
#: start, so the span's first sweep is de-skewed with fewer (measured 2e-8 rad/s)
RESTART_BLOCK_TOLERANCE = (0.05, 1e-6)


def _assert_answers_are_offline_but_for_the_gaps(odom: dict, offline: list, span: int, restarts: int) -> None:
    """Every streamed answer is the offline measurement of its scan (to 1e-9),
    but for what the odometry could not know after each of its ``restarts``:
    the first scan's pair (its partner is gone), the rendering chain of that
    scan's heading block, and the radar's own yaw over the ``span`` scans
    after it (the span's first scans, or the gyro before them, are gone)."""
    # a restart's first scan: after a gap in the answers (the scans in flight
    # died with the service), or, with none in flight, answered "none" for want of a partner
    firsts = [
        seq for seq, message in odom.items()
        if seq > 0 and (seq - 1 not in odom or (message.kind == "none" and not message.error and offline[seq][1] is not None))
    ]
    assert len(firsts) <= restarts, f"the odometry's answers restart at scans {firsts}, but it was restarted {restarts} times"
    def around(seq: int) -> str:
        return f"; restarts at {firsts}; answers {seq - 3}..{seq + 1}: " + ", ".join(
            f"{s}:{odom[s].kind if s in odom else '-'}/{'measured' if offline[s][1] is not None else 'none'}" for s in range(max(0, seq - 3), seq + 2) if s < len(offline)
        )
    for seq, message in sorted(odom.items()):
        _, expected = offline[seq]
        if seq in firsts:
            continue  # no partner: "none"
        assert (message.kind == "measurement") == (expected is not None), f"scan {seq}: {message.kind} where offline measured {expected}" + around(seq)
        if expected is None:
            continue
        streamed = measurement_from(message)
        in_restart_block = any(first // HEADING_BLOCK == seq // HEADING_BLOCK and seq > first for first in firsts)
        span_from_restart = any(0 < seq - first <= span for first in firsts)
        speed_tol, rate_tol = RESTART_BLOCK_TOLERANCE if in_restart_block else (1e-9, 1e-9)
        assert abs(streamed.vx - expected.vx) <= speed_tol and abs(streamed.vy - expected.vy) <= speed_tol, f"scan {seq}: {streamed} against {expected}" + around(seq)
        assert abs(streamed.wz - expected.wz) <= rate_tol, f"scan {seq}: {streamed} against {expected}" + around(seq)
        if streamed.own_wz is not None and expected.own_wz is not None:
            own_tol = RESTART_BLOCK_TOLERANCE[1] if in_restart_block or span_from_restart else 1e-9
            assert abs(streamed.own_wz - expected.own_wz) <= own_tol, f"scan {seq}: own yaw {streamed.own_wz} against {expected.own_wz}" + around(seq)
        elif expected.own_wz is not None and streamed.own_wz is None:
            assert span_from_restart, f"scan {seq}: offline measured the radar's own yaw, the stream did not, with no gap before it" + around(seq)


@pytest.mark.slow
def test_services_killed_mid_run_come_back_and_the_trajectory_goes_on(drive: Path, config_path: Path, tmp_path: Path) -> None:
    tester, board, runner, outcome = _launch_watched(drive, config_path, tmp_path)
    keys = m.Keys(VEHICLE)
    arrived = MessageCounter(tester, keys.scan, keys.pose, keys.odom_radar)
    orphans: dict[str, list[int]] = {}
    try:
        runner.start()
        # each is killed once it has done work that a restart must not lose or
        # repeat, and before its part of the run is done (a service killed after
        # that is settled, not restarted: the next test), on counts of the
        # messages as they arrive. The replay first: it runs ahead. The odometry
        # last, once the fusion is back (the replay pauses while a consumer is
        # gone, so the odometry still has scans to come): killed right after the
        # odometry's restart, the fusion would lose the IMU it held through the
        # odometry's gap, a gap that neither sensor then bridges.
        progress = (("replay", keys.scan, 10), ("fusion", keys.pose, 1200), ("radar_odometry", keys.odom_radar, 40))
        for name, key, at_least in progress:
            wait_until(lambda: arrived.counts[key] >= at_least, 300, f"{at_least} messages on {key}")
            below = _kill(name)
            assert name not in board.eos, f"{name} had finished its part before the kill: the test proves nothing"
            wait_until(lambda: name not in tester.alive().names(), 30, f"{name}'s token to go")
            wait_until(lambda: name in tester.alive().names(), 120, f"{name} to be restarted")
            deadline = time.monotonic() + 10
            while alive_pids(below) and time.monotonic() < deadline:
                time.sleep(0.1)
            orphans[name] = [(pid, command_line(pid)[-2:]) for pid in alive_pids(below)]
        runner.join(600)
    finally:
        tester.close(linger=0)
    result = outcome["result"]
    assert result.ok, result.failure
    assert result.restarts == {"logger": 0, "fusion": 1, "radar_odometry": 1, "replay": 1}
    assert orphans == {"radar_odometry": [], "fusion": [], "replay": []}  # the workers died with their service

    # the gaps are counted, in the status messages and in the log
    fusion_status = raw_messages(result.mcaps, keys.status("fusion"))[-1].counts
    assert fusion_status["scans_lost"] >= 1 and fusion_status["radar_gap_ms"] > 0 and fusion_status["resumed"] == 1
    assert result.status["fusion"]["scans_lost"] == fusion_status["scans_lost"]
    assert raw_messages(result.mcaps, keys.status("replay"))[-1].counts["resumed"] == 1

    # the trajectory goes on: finite, in time order, no jump
    poses = raw_messages(result.mcaps, keys.pose)
    t = np.array([p.t for p in poses])
    xy = np.array([[p.x, p.y] for p in poses])
    assert np.isfinite(xy).all() and np.all(np.diff(t) >= 0)
    # every scan and IMU sample was fused (a pose at its time) or counted lost
    eos = {e.source: e.counts for e in raw_messages(result.mcaps, keys.eos)}
    sources = [p.source for p in poses]
    assert sources.count("radar") + eos["fusion"]["scans_lost"] == eos["replay"]["scan"]
    assert sources.count("imu") + eos["fusion"]["imu_lost"] == eos["replay"]["imu"]
    steps = np.hypot(*np.diff(xy, axis=0).T)
    assert np.all(steps <= 25.0 * np.maximum(np.diff(t), 0.01) + 0.05)  # never faster than 25 m/s

    reader = open_sequence(drive)
    config = load_config(config_path)
    offline = run_offline(reader, config, workers=1, progress=False)
    odom = {o.seq: o for o in raw_messages(result.mcaps, keys.odom_radar)}
    # the odometry answered as offline did, but for what its restart could not know
    _assert_answers_are_offline_but_for_the_gaps(odom, offline.radar_outputs, config.radar.own_yaw_span, result.restarts["radar_odometry"])

    # and the fusion is as good as the gaps allow: an offline fusion fed exactly
    # what the streamed one got (the stream's answers; none for what it lost)
    gt = reader.ground_truth()
    fused_t = set(np.round(t, 6))
    events = list(sensor_events(reader, config))
    scans = [e for e in events if isinstance(e, ScanEvent)]
    counterfactual = Fusion(config, scans[0].time, initial_pose(gt, scans[0].time))
    for event in events:
        if isinstance(event, ImuEvent):
            if round(event.t, 6) in fused_t:
                counterfactual.on_imu(event)
        elif (streamed := odom.get(event.seq)) is not None and round(streamed.t, 6) in fused_t:
            counterfactual.on_radar(streamed.t, measurement_from(streamed))
    cf = counterfactual.trajectory()
    full = offline.trajectory
    at = int(np.searchsorted(full.t, t[-1]))  # the offline pose at the streamed run's last event
    assert full.t[at] == t[-1]
    errors = {
        "offline": _end_error(full.t[at], full.x[at], full.y[at], gt),
        "offline with the stream's gaps": _end_error(cf.t[-1], cf.x[-1], cf.y[-1], gt),
        "streamed with kills": _end_error(t[-1], xy[-1, 0], xy[-1, 1], gt),
    }
    print(f"end-point errors (m): {errors}; fusion counts: {fusion_status}; its end of stream: {eos['fusion']}")
    # the kills cost what their gaps cost, no more: the streamed fusion ends
    # where an uninterrupted one fed the same answers and gaps ends
    assert cf.t[-1] == t[-1]
    parted = float(np.hypot(xy[-1, 0] - cf.x[-1], xy[-1, 1] - cf.y[-1]))
    assert parted <= RESUME_SLACK_M, f"the streamed run ended {parted:.3f} m from the offline fusion fed its answers and gaps; {errors}"


@pytest.mark.slow
def test_a_service_killed_after_its_part_was_done_is_not_restarted(drive: Path, config_path: Path, tmp_path: Path) -> None:
    tester, board, runner, outcome = _launch_watched(drive, config_path, tmp_path)
    try:
        runner.start()
        # "done": its end of stream is out; it waits for the logger to finish before it exits
        wait_until(lambda: getattr(board.latest.get("radar_odometry"), "state", "") == "done", 300, "radar_odometry to report done")
        _kill("radar_odometry")
        runner.join(600)
    finally:
        tester.close(linger=0)
    result = outcome["result"]
    assert result.ok, result.failure
    assert result.settled == ["radar_odometry"] and result.exit_codes["radar_odometry"] == -signal.SIGKILL
    assert result.restarts == {"logger": 0, "fusion": 0, "radar_odometry": 0, "replay": 0}
    keys = m.Keys(VEHICLE)
    eos = {e.source: e.counts for e in raw_messages(result.mcaps, keys.eos)}
    assert set(eos) == {"replay", "radar_odometry", "fusion"}  # the whole run is in the log
    assert sum(p.source == "radar" for p in raw_messages(result.mcaps, keys.pose)) == eos["replay"]["scan"]


def test_live_mode_at_20x_real_time_counts_every_drop(drive: Path, config_path: Path, tmp_path: Path) -> None:
    config = load_config(config_path)
    config.stream.mode, config.stream.rate = "live", 20.0
    result = launch(drive, tmp_path / "out", config, config_path=config_path, timeout=300)
    assert result.ok, result.failure
    keys = m.Keys(VEHICLE)
    eos = {e.source: e.counts for e in raw_messages(result.mcaps, keys.eos)}
    assert set(eos) == {"replay", "radar_odometry", "fusion"}, (result.exit_codes, result.status)
    odom = raw_messages(result.mcaps, keys.odom_radar)
    assert len(odom) + eos["radar_odometry"]["dropped"] == eos["replay"]["scan"]  # outputs + drops = inputs
    assert [o.seq for o in odom] == sorted({o.seq for o in odom})
    poses = raw_messages(result.mcaps, keys.pose)
    assert eos["fusion"]["pose"] == len(poses) > 0 and all(np.isfinite([p.x, p.y, p.yaw]).all() for p in poses)
    latency = np.array([o.latency for o in odom]) * 1000
    print(f"live 20x: {eos['replay']['scan']} scans, {len(odom)} answered, {eos['radar_odometry']['dropped']} dropped; "
          f"odometry latency p50 {np.percentile(latency, 50):.0f} ms, p99 {np.percentile(latency, 99):.0f} ms")
