"""The pieces the fault handling is built from, each on its own: parent-death
of pool workers, the supervisor's restart policy, gap counting, resuming the
filter, the codec's rejections, the bus's memory and peer watch, the
logger's file-level care (never overwrite, sync)."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import msgpack
import numpy as np
import pytest

from fdrio import messages as m
from fdrio.bus import Bus, loopback
from fdrio.config import FdrioConfig
from fdrio.presets import DEFAULT_PRESET, apply_preset
from fdrio.mcaplog import RunLogReader, RunLogWriter, unused_path
from fdrio.pipeline import Fusion, ImuEvent
from fdrio.pipeline.gaps import SequenceGaps
from fdrio.radar.odometry import RadarMeasurement, Registration
from fdrio.services.fusion import matched_event
from fdrio.services.launcher import log_files
from fdrio.supervise import RestartPolicy, Supervisor, default_sigterm, descendants, fork_pool
from reliability_helpers import hub_on_free_port

POOL_SCRIPT = """
import os, sys, time
from concurrent.futures import ProcessPoolExecutor
import multiprocessing
from fdrio import supervise

def without_prctl():
    supervise._arm_parent_death_signal = lambda sig: False  # only the watcher thread is left
    supervise.exit_with_parent()

def slow_pid():
    time.sleep(0.3)
    return os.getpid()

if __name__ == "__main__":
    init = without_prctl if sys.argv[1] == "watcher" else supervise.exit_with_parent
    pool = ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn"), initializer=init)
    pids = set()
    while len(pids) < 2:
        pids |= {f.result() for f in [pool.submit(slow_pid) for _ in range(4)]}
    print("ready", flush=True)
    time.sleep(60)
"""


def _wait_gone(pids: list[int], timeout: float) -> list[int]:
    deadline = time.monotonic() + timeout
    alive = list(pids)
    while alive and time.monotonic() < deadline:
        time.sleep(0.05)
        alive = [p for p in alive if Path(f"/proc/{p}").exists() and "Z" not in Path(f"/proc/{p}/stat").read_text().split(")")[1][:3]]
    return alive


@pytest.mark.parametrize("how", ["prctl", "watcher"])
def test_pool_workers_end_when_their_parent_is_killed(tmp_path: Path, how: str) -> None:
    script = tmp_path / "pool.py"
    script.write_text(POOL_SCRIPT)
    parent = subprocess.Popen([sys.executable, str(script), how], stdout=subprocess.PIPE, text=True)
    try:
        assert parent.stdout.readline().strip() == "ready"
        children = descendants(parent.pid)
        assert len(children) >= 2  # two workers (and the resource tracker of the spawn context)
        parent.send_signal(signal.SIGKILL)
        parent.wait()
        assert _wait_gone(children, timeout=5.0) == []
    finally:
        if parent.poll() is None:
            parent.kill()


def _exit_with(code: int) -> list[str]:
    return [sys.executable, "-c", f"import sys; sys.exit({code})"]


def _killed_once(marker: Path) -> list[str]:
    """A child killed by SIGKILL the first time it runs, then exiting 0."""
    program = (
        f"import os, pathlib; p = pathlib.Path({str(marker)!r}); first = not p.exists(); p.touch()\n"
        "if first: os.kill(os.getpid(), 9)"
    )
    return [sys.executable, "-c", program]


def _run_until_settled(supervisor: Supervisor, came_up=lambda name: True, timeout: float = 20.0, finished=lambda name: False) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        supervisor.poll(came_up, finished)
        if all(c.done or c.given_up for c in supervisor.children.values()):
            return
        time.sleep(0.02)
    raise AssertionError("the supervisor did not settle")


def test_pool_workers_end_on_sigterm_whatever_handler_their_parent_installed() -> None:
    """A parent whose SIGTERM handler only sets a flag (as a service's, or as
    Ray's driver's raises SystemExit) must not hand it to workers that the
    pool ends with SIGTERM: the pool's exit would wait for ever."""
    flagged: list[int] = []
    previous = signal.signal(signal.SIGTERM, lambda signum, frame: flagged.append(signum))
    try:
        with fork_pool(2) as pool:
            handlers = pool.map(signal.getsignal, [signal.SIGTERM] * 4)
            masks = pool.starmap(signal.pthread_sigmask, [(signal.SIG_BLOCK, [])] * 4)
    finally:
        signal.signal(signal.SIGTERM, previous)
    assert handlers == [signal.SIG_DFL] * 4 and flagged == []
    # the workers forked with SIGTERM blocked (so that one sent before their
    # initializer waits for it) and unblocked it there; the parent has it back
    assert all(signal.SIGTERM not in mask for mask in masks)
    assert signal.SIGTERM not in signal.pthread_sigmask(signal.SIG_BLOCK, [])


def test_a_pool_worker_sent_sigterm_before_its_initializer_still_ends() -> None:
    """A SIGTERM that reaches a fork_pool worker before its initializer has
    run (here: sent to a worker forked with the parent's flag-setting
    handler, while SIGTERM is blocked as fork_pool blocks it) waits for the
    initializer and then ends the worker."""
    flagged: list[int] = []
    previous = signal.signal(signal.SIGTERM, lambda signum, frame: flagged.append(signum))
    blocked = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGTERM})
    try:
        pid = os.fork()
        if pid == 0:  # the worker, before its initializer: the parent's handler, SIGTERM blocked
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.2)  # the signal waits
            default_sigterm()  # the initializer: ends here
            os._exit(3)
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, blocked)
        signal.signal(signal.SIGTERM, previous)
    _, status = os.waitpid(pid, 0)
    assert os.WIFSIGNALED(status) and os.WTERMSIG(status) == signal.SIGTERM and flagged == []


def test_supervisor_restarts_a_failure_and_leaves_a_finished_process_alone(tmp_path: Path) -> None:
    supervisor = Supervisor(RestartPolicy(max_restarts=3, backoff_s=0.05))
    supervisor.start("flaky", _killed_once(tmp_path / "ran"), tmp_path / "flaky.log")
    supervisor.start("fine", _exit_with(0), tmp_path / "fine.log")
    _run_until_settled(supervisor)
    assert supervisor.restarts() == {"flaky": 1, "fine": 0}
    assert supervisor.children["flaky"].done and supervisor.children["flaky"].exits == [-signal.SIGKILL]
    assert "restart 1" in (tmp_path / "flaky.log").read_text()


def test_supervisor_settles_a_process_that_dies_after_its_part_was_done(tmp_path: Path) -> None:
    supervisor = Supervisor(RestartPolicy(backoff_s=0.01))
    supervisor.start("finished", _killed_once(tmp_path / "ran"), tmp_path / "finished.log")
    supervisor.start("failed", _killed_once(tmp_path / "ran2"), tmp_path / "failed.log")
    _run_until_settled(supervisor, finished=lambda name: name == "finished")
    finished, failed = supervisor.children["finished"], supervisor.children["failed"]
    assert finished.settled and finished.done and finished.restarts == 0 and finished.returncode == -signal.SIGKILL
    assert "after its part of the run was done" in (tmp_path / "finished.log").read_text()
    assert not failed.settled and failed.restarts == 1 and failed.returncode == 0  # not done: restarted as before


def test_supervisor_gives_up_after_its_restarts_with_growing_back_off(tmp_path: Path) -> None:
    policy = RestartPolicy(max_restarts=2, backoff_s=0.05, max_backoff_s=0.08)
    assert [policy.delay(n) for n in range(3)] == [0.05, 0.08, 0.08]
    supervisor = Supervisor(policy)
    supervisor.start("broken", _exit_with(3), tmp_path / "broken.log")
    _run_until_settled(supervisor)
    child = supervisor.children["broken"]
    assert child.given_up and child.restarts == 2 and child.exits == [3, 3, 3]
    assert "giving up" in (tmp_path / "broken.log").read_text()


def test_supervisor_does_not_restart_what_never_came_up(tmp_path: Path) -> None:
    supervisor = Supervisor(RestartPolicy(backoff_s=0.01))
    supervisor.start("misconfigured", _exit_with(1), tmp_path / "m.log")
    _run_until_settled(supervisor, came_up=lambda name: False)
    assert supervisor.given_up()[0].restarts == 0
    assert "before it came up" in (tmp_path / "m.log").read_text()


def test_sequence_gaps_count_what_never_arrived_and_flag_duplicates() -> None:
    radar = SequenceGaps("radar")
    assert radar.use(0, 10.0) is None and radar.use(1, 10.25) is None
    gap = radar.use(5, 11.25)
    assert (gap.first_seq, gap.lost, gap.seconds) == (2, 3, pytest.approx(1.0))
    assert radar.is_duplicate(5) and radar.is_duplicate(3) and not radar.is_duplicate(6)
    resumed = SequenceGaps("radar", last_seq=5, last_t=11.25)  # a restarted consumer
    assert resumed.use(8, 12.0).lost == 2


def _events(n: int) -> list[tuple[str, float, object]]:
    """An IMU sample every 10 ms and a radar velocity every 250 ms (a gentle left turn)."""
    out = []
    for k in range(n):
        t = 100.0 + 0.01 * k
        out.append(("imu", t, ImuEvent(k, t, 0.1 + 0.001 * np.sin(k), 0.2, 0.5, k // 25)))
        if k % 25 == 24:
            registration = Registration(1.25, 0.02, 0.025, 0.8)
            out.append(("radar", t, RadarMeasurement(t, t - 0.25, 5.0, 0.08, 0.1, 0.8, registration, True)))
    return out


def _feed(fusion: Fusion, events) -> list:
    fused = []
    for kind, t, payload in events:
        fused.append(fusion.on_imu(payload) if kind == "imu" else fusion.on_radar(t, payload))
    return fused


def test_a_resumed_fusion_goes_on_exactly_as_the_one_it_replaces() -> None:
    config = FdrioConfig()
    events = _events(200)
    cut = 120
    whole = Fusion(config, 100.0, (1.0, 2.0, 0.3))
    before = _feed(whole, events[:cut])
    last = before[-1]
    after_whole = _feed(whole, events[cut:])
    resumed = Fusion(config, 100.0, (1.0, 2.0, 0.3), history=False)  # a new process: fresh filter
    resumed.resume(last.t, last.pose, last.state, whole_covariance_at(config, events[:cut]))
    after_resumed = _feed(resumed, events[cut:])
    np.testing.assert_allclose([f.pose for f in after_resumed], [f.pose for f in after_whole], rtol=0, atol=1e-9)
    np.testing.assert_allclose([f.state for f in after_resumed], [f.state for f in after_whole], rtol=0, atol=1e-9)


def test_a_fusion_resumed_after_an_imu_sample_integrates_a_gap_up_to_the_next_scan_as_the_one_it_replaces() -> None:
    # the IMU samples from the cut to the next scan lost (the restart's own gap):
    # the uninterrupted fusion holds the velocity after the last sample over
    # that interval; the scan's velocity is for intervals the radar alone measured
    config = FdrioConfig()
    events = _events(200)
    cut = next(i for i in range(100, len(events)) if events[i - 1][0] == events[i][0] == "imu")
    later = events[next(i for i in range(cut, len(events)) if events[i][0] == "radar"):]
    whole = Fusion(config, 100.0, (1.0, 2.0, 0.3))
    last = _feed(whole, events[:cut])[-1]
    covariance = whole.filter.covariance
    after_whole = _feed(whole, later)
    ends = {}
    for after_imu in (True, False):
        resumed = Fusion(config, 100.0, (1.0, 2.0, 0.3), history=False)
        resumed.resume(last.t, last.pose, last.state, covariance, after_imu=after_imu)
        ends[after_imu] = [f.pose for f in _feed(resumed, later)]
    np.testing.assert_allclose(ends[True], [f.pose for f in after_whole], rtol=0, atol=1e-9)
    assert np.hypot(*np.subtract(ends[False][0][:2], after_whole[0].pose[:2])) > 1e-4  # the case tells the two apart


def whole_covariance_at(config: FdrioConfig, events) -> np.ndarray:
    fusion = Fusion(config, 100.0, (1.0, 2.0, 0.3))
    _feed(fusion, events)
    return fusion.filter.covariance


def test_resume_restores_the_published_states_and_gyro_bias() -> None:
    config = FdrioConfig()
    config.kalman.estimate_gyro_bias = True
    fusion = Fusion(config, 0.0, (0.0, 0.0, 0.0))
    fusion.resume(5.0, (3.0, 4.0, 0.5), np.array([1.0, 0.1, 0.2, 0.0, 0.0]))
    assert fusion.filter.time == 5.0 and fusion.filter.gyro_bias == config.kalman.gyro_bias  # none published: initial
    np.testing.assert_array_equal(fusion.filter.state, [1.0, 0.1, 0.2, 0.0, 0.0])
    assert fusion.trajectory().x[-1] == 3.0
    fusion.resume(6.0, (3.0, 4.0, 0.5), np.array([1.0, 0.1, 0.2, 0.0, 0.0]), gyro_bias=0.0041)
    assert fusion.filter.gyro_bias == 0.0041  # the bias is not observable while moving: it must survive a restart
    assert fusion.filter.gyro_bias_variance == config.kalman.gyro_bias_initial_std**2  # none published: initial
    fusion.resume(7.0, (3.0, 4.0, 0.5), np.array([1.0, 0.1, 0.2, 0.0, 0.0]), gyro_bias=0.0041, gyro_bias_variance=4e-9)
    assert fusion.filter.gyro_bias_variance == 4e-9  # and so must how well it is known


def test_a_resumed_default_fusion_with_the_published_bias_variance_goes_on_as_the_one_it_replaces() -> None:
    """The default preset (the bias estimated): a restart from the published
    state, covariance, bias and bias variance goes on as the uninterrupted
    filter within what the unpublished cross-covariances of the bias allow,
    and closer than a restart that forgot the variance."""
    config = apply_preset(FdrioConfig(), DEFAULT_PRESET)
    events = _events(400)
    cut = 120
    whole = Fusion(config, 100.0, (1.0, 2.0, 0.3))
    last = _feed(whole, events[:cut])[-1]
    kf = whole.filter
    published = (kf.covariance, kf.gyro_bias, kf.gyro_bias_variance)
    after_whole = _feed(whole, events[cut:])
    ends = {}
    for name, variance in (("with the variance", published[2]), ("without", None)):
        resumed = Fusion(config, 100.0, (1.0, 2.0, 0.3), history=False)
        resumed.resume(last.t, last.pose, last.state, published[0], published[1], variance)
        after = _feed(resumed, events[cut:])
        ends[name] = float(np.hypot(*np.subtract(after[-1].pose[:2], after_whole[-1].pose[:2])))
    assert ends["with the variance"] < 1e-3 and ends["with the variance"] < ends["without"]


def _published(seqs: range) -> tuple[list[m.State], list[m.Pose]]:
    states = [m.State(k, 1.0 + k, np.zeros(5), "imu", np.eye(5), 0.0, k, 0, 0.0) for k in seqs]
    return states, [m.Pose(k, 1.0 + k, float(k), 0.0, 0.0, "imu") for k in seqs]


def test_a_restart_resumes_from_the_newest_event_whose_state_and_pose_were_both_published() -> None:
    states, poses = _published(range(10, 20))
    # killed between a batch of states (15 to 19) and its poses: the memory holds
    # the two newest batches of each key, and the poses stop with the batch before
    state, pose = matched_event(states, poses[:5])
    assert state.seq == pose.seq == 14 and state.imu_seq == 14
    state, pose = matched_event(states[:5], poses)  # the other way round too
    assert state.seq == pose.seq == 14
    later_states, _ = _published(range(30, 35))  # no event in common: the newest of each
    state, pose = matched_event(later_states, poses)
    assert (state.seq, pose.seq) == (34, 19)


def _raw(message: m.Message, **changes) -> bytes:
    raw = msgpack.unpackb(m.encode(message), raw=False)
    raw.update(changes)
    return msgpack.packb(raw, use_bin_type=True)


KEYS = m.Keys("v")
IMU = m.Imu(3, 1.6e9, 0.1, 0.2, 0.0, 1)


@pytest.mark.parametrize(
    "key, payload, reason",
    [
        (KEYS.imu, _raw(IMU, wz=float("nan")), "finite"),
        (KEYS.imu, _raw(IMU, t=float("inf")), "finite"),
        (KEYS.imu, _raw(IMU, seq=-1), "negative sequence"),
        (KEYS.eos, m.encode(IMU), "not a message for key"),
        (KEYS.imu, m.encode(m.Eos(0, 0.0, "replay", {})), "not a message for key"),
        # 2**32 x 2**32 wraps round to 0 in int64: must not pass for an empty array
        (KEYS.scan, _raw(m.Scan(0, 1.0, 1.0, 0, np.zeros((1, 1), np.uint8), np.zeros(1), np.zeros(1)),
                         power={"dtype": "|u1", "shape": [2**32, 2**32], "data": b""}), "data bytes"),
        (KEYS.odom_radar, _raw(m.OdomRadar(1, 1.0, "measurement", 0), vx=float("nan")), "finite"),
    ],
)
def test_hostile_shapes_values_and_keys_are_rejected(key: str, payload: bytes, reason: str) -> None:
    with pytest.raises(m.MessageError, match=reason):
        m.decode(payload, key)


def test_a_diverged_pose_still_decodes_for_the_logger_to_count() -> None:
    pose = m.decode(m.encode(m.Pose(0, 1.0, float("nan"), 0.0, 0.0, "imu")), KEYS.pose)
    assert np.isnan(pose.x)


@pytest.fixture()
def hub():
    """The hub plays the logger: the bus's memory."""
    yield from hub_on_free_port("v", "logger")


def test_recall_gives_the_newest_payload_a_store_holds(hub) -> None:
    port, store = hub
    store.serve_latest(store.keys.all)
    peer = Bus(loopback(port, hub=False), "v", "fusion")
    try:
        assert peer.recall(peer.keys.imu) is None  # nothing held yet
        publisher = peer.publisher(peer.keys.imu)
        deadline = time.monotonic() + 10
        seq = 0
        while (got := peer.recall_message(peer.keys.imu)) is None:  # until the store's subscription is in place
            assert time.monotonic() < deadline
            publisher.put(m.Imu(seq, 1.0 + seq, 0.0, 0.0, 0.0, 0))
            seq += 1
            time.sleep(0.05)
        for more in range(seq, seq + 5):
            publisher.put(m.Imu(more, 1.0 + more, 0.0, 0.0, 0.0, 0))
        while peer.recall_message(peer.keys.imu).seq != seq + 4:  # the newest wins
            assert time.monotonic() < deadline
            time.sleep(0.02)
        assert peer.recall_message(peer.keys.state) is None
        eos = peer.publisher(peer.keys.eos, control=True)  # one key, one marker per service: each is held
        for source in ("replay", "radar_odometry"):
            eos.put(m.Eos(0, time.time(), source, {}))
        while len(ended := {m.decode(p).source for p in peer.recall_all(peer.keys.eos)}) < 2:
            assert time.monotonic() < deadline
            time.sleep(0.02)
        assert ended == {"replay", "radar_odometry"}
    finally:
        peer.close(linger=0)


def test_peer_watch_reports_a_service_gone_and_gives_up_after_its_limit(hub) -> None:
    port, bus = hub
    upstream = Bus(loopback(port, hub=False), "v", "replay")
    upstream.announce()
    watch = bus.watch(["replay", "never_started"], timeout_s=0.3)
    assert bus.alive().wait_for(["replay"], timeout=10) == set()
    bus.stats.state = "running"
    assert watch.check() is None and bus.stats.state == "running"
    upstream.close(linger=0)
    deadline = time.monotonic() + 10
    while not watch.gone():
        assert time.monotonic() < deadline
        time.sleep(0.02)
    assert watch.check() is None and bus.stats.state == "waiting for replay"
    assert bus.stats.counts["peers_lost"] == 1
    time.sleep(0.35)
    assert "replay went away" in watch.check()


def test_a_restarted_logger_never_overwrites_and_sync_makes_the_open_chunk_durable(tmp_path: Path) -> None:
    first = tmp_path / "run.mcap"
    log = RunLogWriter(unused_path(first))
    for seq in range(50):  # sensor times 1 ms apart: no chunk closes by itself
        log.raw(KEYS.imu, m.encode(m.Imu(seq, 1.6e9 + 0.001 * seq, 0.0, 0.0, 0.0, 0)), int((1.6e9 + 0.001 * seq) * 1e9), "fdrio.Imu")
    assert len(list(RunLogReader(first).messages())) == 0 and log.durable_messages == 0
    assert log.sync() and log.durable_messages == 50
    assert len(list(RunLogReader(first).messages())) == 50  # an unfinished file: the synced chunk reads back
    second = unused_path(first)
    assert second.name == "run.1.mcap"
    RunLogWriter(second).close()
    assert unused_path(first).name == "run.2.mcap" and log_files(first) == [first, second]
    log.close()


DEPLOY = Path(__file__).resolve().parents[1] / "deploy"


def test_compose_and_systemd_restart_a_failed_service_a_bounded_number_of_times() -> None:
    import configparser

    compose = (DEPLOY.parent / "docker-compose.yml").read_text()
    anchor = compose[compose.index("x-fdrio: &fdrio") : compose.index("\nservices:")]
    assert re.search(r"^  restart: on-failure:\d+$", anchor, re.M)  # bounded, and exit 0 (a finished run) stays down
    assert compose.count("<<: *fdrio") == 4  # every service takes it
    for path in sorted((DEPLOY / "systemd").glob("fdrio-*.service")):
        unit = configparser.ConfigParser(strict=False, interpolation=None, delimiters=("=",))
        unit.optionxform = str
        unit.read_string(path.read_text())
        assert unit["Service"]["Restart"] == "on-failure" and unit["Service"]["RestartSec"], path.name
        assert int(unit["Unit"]["StartLimitBurst"]) > 0 and int(unit["Unit"]["StartLimitIntervalSec"]) > 0, path.name


def test_the_replays_credit_counts_hostile_answers_and_is_not_opened_by_them() -> None:
    import threading

    from fdrio.bus import ServiceStats
    from fdrio.services.replay import Credit
    from reliability_helpers import hostile_payloads

    stats = ServiceStats()
    credit = Credit(2, stats)
    for payload in hostile_payloads("odom/radar", 1000, np.random.default_rng(3)):
        credit.on_payload(KEYS.odom_radar, payload)
    assert stats.counts["rejected"] == 1000
    stop = threading.Event()
    threading.Timer(0.3, stop.set).start()
    started = time.monotonic()
    credit.wait(5, stop, gone=dict)  # nothing was answered: scan 5 must wait (here, until stopped)
    assert time.monotonic() - started >= 0.3
    credit.on_payload(KEYS.odom_radar, m.encode(m.OdomRadar(3, 1.0, "none", 0)))
    assert credit.wait(5, threading.Event(), gone=dict)  # a real answer opens it
