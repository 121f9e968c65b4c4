"""The logger service: what it records (fed directly), and the real process over Zenoh on loopback."""

from __future__ import annotations

import base64
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
from fdrio import messages as m
from fdrio.datasets.registry import open_sequence
from fdrio.mcaplog import (
    POSE_TOPIC,
    PREVIEW_TOPIC,
    STATE_TOPIC,
    RunLogReader,
    RunLogWriter,
    read_poses,
    summarize,
)
from fdrio.pipeline.events import ScanEvent
from fdrio.pipeline.scan_messages import stored_scan_message
from fdrio.ros2.view import ODOM_TOPIC, TF_STATIC_TOPIC, TF_TOPIC
from fdrio.services.logger import LogRecorder, ViewRate
from mcap.reader import make_reader

T0 = 1_630_000_000.0
KEYS = m.Keys("t1")


def _scan(seq: int, targets: tuple[tuple[float, float], ...] = ()) -> m.Scan:
    """A 400-azimuth sweep, 0.5 m bins, with bright returns at (azimuth cw from forward, range m)."""
    azimuths = np.arange(400) * (2 * np.pi / 400)
    power = np.zeros((400, 300), np.uint8)
    for azimuth, range_m in targets:
        rows = np.abs(np.angle(np.exp(1j * (azimuths - azimuth)))) < 0.03
        power[rows, int(range_m / 0.5) - 4 : int(range_m / 0.5) + 4] = 255
    t = T0 + 0.25 * seq
    return m.Scan(seq, t, t, 0, power, azimuths, t - 0.125 + np.arange(400) * 6.25e-4, 0.5, 0.0, f"radar/{seq}.png")


def _poses(n: int) -> list[m.Pose]:
    return [m.Pose(i, T0 + 0.01 * i, 0.5 * i, -0.1 * i, 0.02 * i - 1.0, "imu") for i in range(n)]


def _init() -> m.Init:
    # 0.5 m/px over 640 px: the 320 px preview gets 1 m/px, covering +-160 m
    return m.Init(0, T0, 0.0, 0.0, 0.0, "seq", "boreas", 0.5, 12, 100)


def _topics(path: Path) -> dict[str, int]:
    return {topic: c["count"] for topic, c in summarize(path)["channels"].items()}


def test_every_message_is_logged_raw_and_poses_go_to_the_foxglove_channels(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    recorder = LogRecorder(RunLogWriter(path), preview_every=5)
    status = m.Status(0, time.time(), "replay", {"out": 0}, 0.0, "starting")  # wall clock, before any sensor time
    done = [recorder.record(KEYS.status("replay"), m.encode(status)), recorder.record(KEYS.init, m.encode(_init()))]
    done += [recorder.record(KEYS.scan, m.encode(_scan(i))) for i in range(12)]
    done += [recorder.record(KEYS.pose, m.encode(p)) for p in _poses(20)]
    done += [recorder.record(KEYS.imu, b"\x93not a message")]
    done += [recorder.record(KEYS.pose, m.encode(m.Pose(99, float("nan"), 0.0, 0.0, 0.0, "imu")))]
    done += [recorder.record(KEYS.pose, m.encode(m.Pose(98, T0 + 0.5, float("nan"), 0.0, 0.0, "imu")))]
    done += [recorder.record(KEYS.eos, m.encode(m.Eos(0, time.time(), "radar_odometry", {"odom": 12})))]
    assert not any(done)
    assert recorder.record(KEYS.eos, m.encode(m.Eos(1, time.time(), "fusion", {"pose": 20})))
    recorder.close()

    assert recorder.rejected == 2 and recorder.bad_poses == 1 and recorder.previews == 3  # scans 0, 5, 10
    assert _topics(path) == {
        KEYS.status("replay"): 1, KEYS.init: 1, KEYS.scan: 12, KEYS.pose: 22, KEYS.imu: 1, KEYS.eos: 2,
        POSE_TOPIC: 20, TF_TOPIC: 20, TF_STATIC_TOPIC: 1, PREVIEW_TOPIC: 3,
    }
    raw = {msg.topic: msg for msg in RunLogReader(path).messages([KEYS.scan, KEYS.imu, KEYS.status("replay")])}
    assert raw[KEYS.scan].schema_name == "fdrio.RadarScan" and raw[KEYS.scan].message_encoding == "msgpack"
    assert m.decode(raw[KEYS.scan].data).source == "radar/11.png"  # the payload exactly as it travelled
    assert raw[KEYS.imu].data == b"\x93not a message" and raw[KEYS.imu].schema_name == ""
    # the log's timeline is the drive's: wall-clock messages sit at sensor time
    info = summarize(path)
    assert info["start_s"] == pytest.approx(T0) and info["end_s"] == pytest.approx(_scan(11).t)
    assert raw[KEYS.status("replay")].log_time_ns == int(T0 * 1e9)
    raw_pose_times = [msg.log_time_ns for msg in RunLogReader(path).messages([KEYS.pose])]
    assert raw_pose_times[:20] == [round(p.t * 1e9) for p in _poses(20)]  # each at its own sensor time
    poses = read_poses(path)
    np.testing.assert_array_equal(poses.x, [p.x for p in _poses(20)])
    np.testing.assert_array_equal(poses.t, [p.t for p in _poses(20)])


def test_view_rate_lets_every_radar_update_and_at_most_hz_imu_events_through() -> None:
    view = ViewRate(20.0)
    imu_times = T0 + 0.005 * np.arange(60)  # 200 Hz for 0.3 s
    due = [t for t in imu_times if view.due(t, "imu")]
    np.testing.assert_allclose(np.array(due) - T0, [0.0, 0.05, 0.1, 0.15, 0.2, 0.25], atol=1e-6)
    assert view.due(T0 + 0.251, "radar") and not view.due(T0 + 0.252, "imu")  # a radar update always, and it restarts the period
    assert view.due(T0 + 0.251, "imu")  # the pose of the event just let through (same time) follows its state
    every = ViewRate(0.0)
    assert all(every.due(t, "imu") for t in imu_times)
    with pytest.raises(ValueError, match="view rate"):
        ViewRate(-1.0)


def _fused_events(n: int) -> list[tuple[m.State, m.Pose]]:
    """100 Hz events, every 10th a radar update: (state, pose) of each."""
    events = []
    for i, pose in enumerate(_poses(n)):
        source = "radar" if i % 10 == 7 else "imu"
        state = m.State(i, pose.t, np.array([1.0, 0.0, 0.1 * i, 0.0, 0.0]), source, np.eye(5), 0.001)
        events.append((state, m.Pose(i, pose.t, pose.x, pose.y, pose.yaw, source)))
    return events


def _viewer_channels(path: Path) -> dict[str, list[bytes]]:
    topics = [POSE_TOPIC, TF_TOPIC, STATE_TOPIC, ODOM_TOPIC]
    out: dict[str, list[bytes]] = {topic: [] for topic in topics}
    for message in RunLogReader(path).messages(topics):
        out[message.topic].append(message.data)
    return out


def _record_fused(path: Path, batch: int) -> LogRecorder:
    """A log of an init and 40 fused events, sent as the fusion sends them:
    ``batch`` events' states in one message, then their poses."""
    recorder = LogRecorder(RunLogWriter(path), view_hz=20.0)
    recorder.record(KEYS.init, m.encode(_init()))
    events = _fused_events(40)
    for i in range(0, len(events), batch):
        states, poses = zip(*events[i : i + batch])
        recorder.record(KEYS.state, m.encode_batch(states))
        recorder.record(KEYS.pose, m.encode_batch(poses))
    recorder.close()
    return recorder


@pytest.mark.parametrize("batch", [1, 10], ids=["one by one", "in batches"])
def test_viewer_channels_follow_the_view_rate_and_the_raw_channels_keep_every_event(tmp_path: Path, batch: int) -> None:
    path = tmp_path / "run.mcap"
    recorder = _record_fused(path, batch)
    topics = _topics(path)
    assert topics[KEYS.state] == topics[KEYS.pose] == 40 // batch and recorder.poses == 40
    # view: 0, 0.05, 0.07 (radar), 0.12, 0.17 (radar), 0.22, 0.27 (radar), 0.32, 0.37 (radar)
    assert topics[POSE_TOPIC] == topics[TF_TOPIC] == topics[STATE_TOPIC] == topics[ODOM_TOPIC] == 9
    assert recorder.ros.unpaired == 0  # every viewed pose found its event's state
    assert [p.seq for msg in RunLogReader(path).messages([KEYS.pose]) for p in m.decode_all(msg.data)] == list(range(40))


def test_a_batch_gives_the_viewer_channels_of_its_messages_one_by_one(tmp_path: Path) -> None:
    logs = {batch: tmp_path / f"batch{batch}.mcap" for batch in (1, 8)}
    for batch, path in logs.items():
        _record_fused(path, batch)
    assert _viewer_channels(logs[8]) == _viewer_channels(logs[1])
    np.testing.assert_array_equal(read_poses(logs[8]).x, read_poses(logs[1]).x)


def _preview_image(path: Path) -> np.ndarray:
    with open(path, "rb") as f:
        (_, _, message), = make_reader(f, validate_crcs=True).iter_messages(topics=[PREVIEW_TOPIC])
    png = base64.b64decode(json.loads(message.data)["data"])
    return cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_UNCHANGED)


@pytest.mark.parametrize(
    ("azimuth", "row_col"),
    [(0.0, (110, 160)), (np.pi / 2, (160, 210))],  # 50 m ahead -> up; 50 m to the right -> right
    ids=["ahead", "right"],
)
def test_radar_preview_is_cartesian_with_forward_up(tmp_path: Path, azimuth: float, row_col: tuple[int, int]) -> None:
    path = tmp_path / "run.mcap"
    recorder = LogRecorder(RunLogWriter(path), preview_every=10, preview_size=320)
    recorder.record(KEYS.init, m.encode(_init()))
    recorder.record(KEYS.scan, m.encode(_scan(0, ((azimuth, 50.0),))))
    recorder.close()
    image = _preview_image(path)
    assert image.shape == (320, 320) and image.dtype == np.uint8
    bright = np.argwhere(image > 128)
    assert len(bright) >= 6  # the target is about 3 m x 4 m: a few 1 m pixels
    np.testing.assert_allclose(bright.mean(axis=0), row_col, atol=3)


def test_a_scan_stored_as_its_file_is_logged_as_it_came_and_previewed_like_its_decoded_self(
    tmp_path: Path, oxford_tiny: Path
) -> None:
    reader = open_sequence(oxford_tiny)
    path = reader.scan_paths()[0]
    scan = reader.read_scan(path)
    event = ScanEvent(0, scan.timestamp, path)
    stored = m.encode(stored_scan_message(event, reader.read_scan_file(path), 0, "oxford"))
    decoded = m.encode(m.Scan(0, scan.timestamp, scan.timestamp, 0, scan.power, scan.azimuths, scan.azimuth_times,
                              scan.range_resolution, scan.range_offset, str(path)))
    images = []
    for name, payload in (("stored", stored), ("decoded", decoded)):
        log = tmp_path / f"{name}.mcap"
        recorder = LogRecorder(RunLogWriter(log), preview_every=1)
        recorder.record(KEYS.init, m.encode(m.Init(0, scan.timestamp, 0.0, 0.0, 0.0, "seq", "oxford", 0.5, 1, 0)))
        recorder.record(KEYS.scan, payload)
        recorder.close()
        (_, _, raw), = make_reader(log.open("rb")).iter_messages(topics=[KEYS.scan])
        assert raw.data == payload
        images.append(_preview_image(log))
    assert images[0].max() > 0 and np.array_equal(images[0], images[1])


def test_a_scan_the_preview_cannot_warp_is_still_logged_and_counted(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    recorder = LogRecorder(RunLogWriter(path), preview_every=1)
    scan = _scan(0)
    backwards = m.Scan(0, scan.t, scan.t, 0, scan.power, scan.azimuths[::-1].copy(), scan.azimuth_times, 0.5, 0.0)
    recorder.record(KEYS.scan, m.encode(backwards))
    recorder.record(KEYS.scan, m.encode(_scan(1)))
    recorder.close()
    assert (recorder.preview_errors, recorder.previews) == (1, 1)
    assert _topics(path) == {KEYS.scan: 2, PREVIEW_TOPIC: 1}


def test_held_wall_clock_messages_are_written_even_without_sensor_data(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    recorder = LogRecorder(RunLogWriter(path))
    recorder.record(KEYS.status("replay"), m.encode(m.Status(0, time.time(), "replay", {}, 0.0, "starting")))
    recorder.close()
    assert _topics(path) == {KEYS.status("replay"): 1}


# --- the real service over Zenoh on loopback ---------------------------------------


@pytest.fixture()
def hub():
    """This test's zenoh peer, listening on a free loopback port; the logger connects to it."""
    from fdrio.bus import Bus, free_port, loopback

    port = free_port()
    bus = Bus(loopback(port, hub=True), "t1", "replay")
    yield bus, f"tcp/127.0.0.1:{port}"
    bus.close(linger=0.0)


def _start_logger(path: Path, endpoint: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "fdrio.services.logger", "--out", str(path), "--vehicle", "t1",
         "--connect", endpoint, "--preview-every", "2"],
        stderr=subprocess.PIPE, text=True,
    )


def _publish_run(bus, n_poses: int) -> None:
    init, scans, poses = bus.publisher(KEYS.init, control=True), bus.publisher(KEYS.scan), bus.publisher(KEYS.pose)
    init.put(_init())
    for i in range(3):
        scans.put(_scan(i, ((0.0, 30.0),)))
    for pose in _poses(n_poses):
        poses.put(pose)


def test_logger_over_zenoh_records_a_run_and_exits_at_end_of_stream(tmp_path: Path, hub) -> None:
    bus, endpoint = hub
    path = tmp_path / "run.mcap"
    logger = _start_logger(path, endpoint)
    try:
        bus.wait_for(["logger"], timeout=30)
        _publish_run(bus, 40)
        bus.publisher(KEYS.eos, control=True).put(m.Eos(0, time.time(), "fusion", {"pose": 40}))
        bus.publisher(KEYS.status("fusion"), control=True).put(m.Status(9, time.time(), "fusion", {"pose": 40}, 0.0, "done"))
        assert logger.wait(30) == 0, logger.stderr.read()
    finally:
        logger.kill()
    assert RunLogReader(path).complete
    topics = _topics(path)
    assert {k: topics[k] for k in (KEYS.init, KEYS.scan, KEYS.pose, KEYS.eos, POSE_TOPIC, TF_TOPIC, PREVIEW_TOPIC)} == {
        KEYS.init: 1, KEYS.scan: 3, KEYS.pose: 40, KEYS.eos: 1, POSE_TOPIC: 8, TF_TOPIC: 8, PREVIEW_TOPIC: 2,
    }  # the viewer channels at stream.view_hz = 20 of the 100 Hz poses: t = 0, 0.05, ..., 0.35 s
    assert topics[KEYS.status("fusion")] == 1  # a final status just after the end of stream is kept
    with open(path, "rb") as f:
        (run,) = make_reader(f).iter_metadata()
    assert run.name == "fdrio.run" and run.metadata["vehicle"] == "t1"
    assert json.loads(run.metadata["config"])["radar"]["image_size"] == 640
    poses = read_poses(path)
    np.testing.assert_array_equal(poses.y, [p.y for p in _poses(40)])


#: the logger service with every record slowed to RECORD_S: a logger that lags behind the bus
RECORD_S = 0.5
_SLOW_LOGGER = (
    "import sys, time; from fdrio.services import logger; record = logger.LogRecorder.record; "
    f"logger.LogRecorder.record = lambda self, *a: (time.sleep({RECORD_S}), record(self, *a))[1]; "
    "sys.exit(logger.main(sys.argv[1:]))"
)


def test_a_lagging_logger_answers_recalls_with_the_newest_message_not_the_newest_written(tmp_path: Path, hub) -> None:
    bus, endpoint = hub
    logger = subprocess.Popen(
        [sys.executable, "-c", _SLOW_LOGGER, "--out", str(tmp_path / "run.mcap"), "--vehicle", "t1", "--connect", endpoint],
        stderr=subprocess.PIPE, text=True,
    )
    try:
        bus.wait_for(["logger"], timeout=30)
        bus.wait_for_memory()
        poses = bus.publisher(KEYS.pose)
        sent = time.monotonic()
        for pose in _poses(20):
            poses.put(pose)
        # writing the 20 takes the logger 10 s; a memory fed as it writes answers seq 19 only then
        while (newest := bus.recall_message(KEYS.pose)) is None or newest.seq < 19:
            assert time.monotonic() - sent < 20 * RECORD_S * 0.8, f"still {newest}: the memory follows the writing"
            time.sleep(0.05)
    finally:
        logger.kill()
        logger.wait(10)


def test_logger_finishes_the_file_on_sigterm(tmp_path: Path, hub) -> None:
    bus, endpoint = hub
    path = tmp_path / "run.mcap"
    status = bus.inbox(KEYS.status("logger"))
    logger = _start_logger(path, endpoint)
    try:
        bus.wait_for(["logger"], timeout=30)
        _publish_run(bus, 25)
        deadline = time.monotonic() + 30
        logged = 0
        while logged < 25 and time.monotonic() < deadline:
            item = status.get(timeout=1.0)
            if item is not None:
                logged = m.decode(item[1]).counts.get("poses", 0)
        assert logged == 25  # its status says every pose is logged
        logger.send_signal(signal.SIGTERM)
        assert logger.wait(30) == 0, logger.stderr.read()
    finally:
        logger.kill()
    assert RunLogReader(path).complete
    assert _topics(path)[POSE_TOPIC] == 5  # 25 poses at 100 Hz through the 20 Hz view: t = 0, 0.05, ..., 0.2 s
