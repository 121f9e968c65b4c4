"""Run logs: readable by the mcap library with CRCs, Foxglove schemas, crash safety, exact poses."""

from __future__ import annotations

import base64
import json
import math
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import cv2
import jsonschema
import numpy as np
import pytest
from mcap.reader import NonSeekingReader, make_reader

from fdrio.mcaplog import (
    FOXGLOVE_SCHEMAS,
    POSE_TOPIC,
    PREVIEW_TOPIC,
    RunLogError,
    RunLogReader,
    RunLogWriter,
    read_poses,
    summarize,
)

T0 = 1_624_000_000.123456  # an epoch time: float seconds as the datasets give them
IMU_TOPIC = "fdrio/test/imu"


def _poses(n: int, seed: int = 1) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(seed)
    t = T0 + np.cumsum(rng.uniform(0.001, 0.3, n))
    return t, rng.normal(0, 300, n), rng.normal(0, 300, n), rng.uniform(-3 * np.pi, 3 * np.pi, n)


def _write_run(path: Path, n: int = 50, **kwargs: object) -> tuple[list[bytes], np.ndarray]:
    """A small run: raw IMU payloads, poses, one preview; returns the payloads and the preview."""
    payloads = [bytes([i % 256]) * (i + 1) for i in range(n)]
    preview = (np.add.outer(np.arange(64), np.arange(80)) % 251).astype(np.uint8)
    t, x, y, yaw = _poses(n)
    with RunLogWriter(path, **kwargs) as log:
        for i in range(n):
            log.raw(IMU_TOPIC, payloads[i], int(t[i] * 1e9), "fdrio.Imu")
            log.pose(t[i], x[i], y[i], yaw[i])
        log.radar_preview(t[0], preview)
    return payloads, preview


def test_log_reads_back_with_the_mcap_library_with_crcs_validated(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    payloads, _ = _write_run(path, chunk_size=512)
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        assert summary is not None and len(summary.chunk_indexes) > 1
        got = list(reader.iter_messages(topics=[IMU_TOPIC], log_time_order=False))
    assert [m.data for _, _, m in got] == payloads
    assert {(s.name, c.message_encoding) for s, c, _ in got} == {("fdrio.Imu", "msgpack")}
    counts = {summary.channels[c].topic: n for c, n in summary.statistics.channel_message_counts.items()}
    assert counts == {IMU_TOPIC: 50, POSE_TOPIC: 50, PREVIEW_TOPIC: 1}
    # The linear reader also checks the data-section CRC in DataEnd.
    with open(path, "rb") as f:
        assert sum(1 for _ in NonSeekingReader(f, validate_crcs=True).iter_messages()) == 101


def _same_fields(message: object, schema: dict) -> None:
    """Every object in the message has exactly the schema's fields (a misspelt key fails)."""
    if schema.get("type") == "object":
        assert isinstance(message, dict) and set(message) == set(schema["properties"])
        for key, value in message.items():
            _same_fields(value, schema["properties"][key])


def test_foxglove_channels_decode_with_their_json_schemas(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    _, preview = _write_run(path, n=5)
    seen = set()
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f, validate_crcs=True).iter_messages(topics=[POSE_TOPIC, PREVIEW_TOPIC]):
            assert schema.encoding == "jsonschema" and channel.message_encoding == "json"
            schema_doc = json.loads(schema.data)
            assert schema_doc == FOXGLOVE_SCHEMAS[schema.name]
            decoded = json.loads(message.data)
            jsonschema.validate(decoded, schema_doc)
            _same_fields(decoded, schema_doc)
            assert message.log_time == decoded["timestamp"]["sec"] * 10**9 + decoded["timestamp"]["nsec"]
            seen.add(channel.topic)
            if channel.topic == PREVIEW_TOPIC:
                assert decoded["format"] == "png"
                image = cv2.imdecode(np.frombuffer(base64.b64decode(decoded["data"]), np.uint8), cv2.IMREAD_UNCHANGED)
                np.testing.assert_array_equal(image, preview)
            if channel.topic == POSE_TOPIC:
                assert decoded["frame_id"] == "odom"  # REP-105: the trajectory lives in odom
    assert seen == {POSE_TOPIC, PREVIEW_TOPIC}


def test_pose_orientation_is_a_ccw_rotation_about_z(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    with RunLogWriter(path) as log:
        log.pose(T0, 1.0, 2.0, math.pi / 2)  # facing +y (left)
    with open(path, "rb") as f:
        ((_, _, message),) = list(make_reader(f).iter_messages())
    pose = json.loads(message.data)
    assert pose["frame_id"] == "odom"
    q = pose["pose"]["orientation"]
    assert (q["x"], q["y"]) == (0.0, 0.0) and q["z"] == pytest.approx(math.sqrt(0.5)) and q["w"] == pytest.approx(math.sqrt(0.5))
    assert pose["pose"]["position"] == {"x": 1.0, "y": 2.0, "z": 0.0}


def test_read_poses_returns_exactly_what_was_written(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    t, x, y, yaw = _poses(300, seed=7)
    with RunLogWriter(path, chunk_size=4096) as log:
        for row in zip(t, x, y, yaw):
            log.pose(*row)
    poses = read_poses(path)
    np.testing.assert_array_equal(poses.t, t)  # nanosecond stamps give the same float seconds back
    np.testing.assert_array_equal(poses.x, x)
    np.testing.assert_array_equal(poses.y, y)
    assert np.all((poses.yaw >= -np.pi) & (poses.yaw < np.pi))
    np.testing.assert_allclose(np.angle(np.exp(1j * (poses.yaw - yaw))), 0.0, atol=1e-12)


def test_chunks_close_by_age_so_a_slow_stream_is_durable(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    log = RunLogWriter(path, chunk_size=1 << 30, max_chunk_s=1.0)
    for i in range(50):  # 10 Hz for 5 s: never fills a chunk by size
        log.pose(T0 + 0.1 * i, i, 0.0, 0.0)
    assert log.durable_messages >= 40
    log.close()
    assert log.durable_messages == 50
    assert summarize(path)["chunks"] >= 4


def test_close_is_idempotent_and_later_writes_are_refused_and_counted(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    log = RunLogWriter(path)
    assert log.raw(IMU_TOPIC, b"x", 1, "fdrio.Imu")
    log.close()
    log.close()
    assert log.closed
    assert not log.raw(IMU_TOPIC, b"y", 2, "fdrio.Imu") and not log.pose(T0, 0, 0, 0)
    assert log.late_messages == 2
    info = summarize(path)
    assert info["complete"] and info["messages"] == 1


def test_a_close_that_interrupts_a_write_waits_for_the_end_of_that_write(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """What a signal handler calling close() on the writing thread does."""
    path = tmp_path / "run.mcap"
    log = RunLogWriter(path)
    add_message = log._writer.add_message

    def interrupted(*args: object, **kwargs: object) -> None:
        log.close()  # the "handler": the write is half done, so this must only take note
        assert not log.closed
        add_message(*args, **kwargs)

    monkeypatch.setattr(log._writer, "add_message", interrupted)
    assert log.raw(IMU_TOPIC, b"payload", 5, "fdrio.Imu")
    assert log.closed
    with open(path, "rb") as f:
        (_, _, message), = make_reader(f, validate_crcs=True).iter_messages()
    assert message.data == b"payload" and RunLogReader(path).complete


# --- crash safety: real processes, real signals ----------------------------------

_CHILD = textwrap.dedent(
    """
    import signal, sys, time
    from fdrio.mcaplog import RunLogWriter
    log = RunLogWriter(sys.argv[1], chunk_size=4096)
    mode = sys.argv[2]
    if mode == "term":
        signal.signal(signal.SIGTERM, lambda *_: log.close())
    i, reported = 0, 0
    def write():
        global i
        ok = log.raw("fdrio/test/seq", i.to_bytes(4, "little") * 25, 10**18 + i * 10**6, "fdrio.Seq")
        i += ok
        return ok
    if mode == "park":  # close a few chunks, then leave 3 messages in the open one
        while log.durable_messages < 200 or log.durable_messages != i:
            write()
        for _ in range(3):
            write()
        print(log.durable_messages, i, flush=True)
        time.sleep(60)
    while write():  # run until killed, or until SIGTERM closed the log
        if log.durable_messages != reported:
            reported = log.durable_messages
            print(reported, flush=True)
    """
)


def _start_child(path: Path, mode: str) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-c", _CHILD, str(path), mode], stdout=subprocess.PIPE, text=True)


def _sequence(path: Path) -> list[int]:
    reader = RunLogReader(path)
    return [int.from_bytes(m.data[:4], "little") for m in reader.messages()]


def test_sigkill_loses_only_the_chunk_being_filled(tmp_path: Path) -> None:
    path = tmp_path / "killed.mcap"
    child = _start_child(path, "park")
    durable, written = map(int, child.stdout.readline().split())
    child.send_signal(signal.SIGKILL)
    child.wait(10)
    assert written == durable + 3
    reader = RunLogReader(path)
    assert not reader.complete
    assert _sequence(path) == list(range(durable))  # every finished chunk, CRC-checked, in order


def test_sigkill_mid_run_keeps_a_consistent_prefix(tmp_path: Path) -> None:
    path = tmp_path / "killed.mcap"
    child = _start_child(path, "run")
    reported = [int(child.stdout.readline()) for _ in range(5)]
    child.send_signal(signal.SIGKILL)
    child.wait(10)
    sequence = _sequence(path)
    assert len(sequence) >= reported[-1]
    assert sequence == list(range(len(sequence)))
    assert not RunLogReader(path).complete


def test_sigterm_gives_a_complete_file(tmp_path: Path) -> None:
    path = tmp_path / "stopped.mcap"
    child = _start_child(path, "term")
    for _ in range(3):
        child.stdout.readline()
    child.send_signal(signal.SIGTERM)
    child.stdout.read()
    assert child.wait(10) == 0
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        stats = reader.get_summary().statistics
        assert stats.message_count == sum(1 for _ in reader.iter_messages())
    assert RunLogReader(path).complete
    sequence = _sequence(path)
    assert sequence == list(range(len(sequence))) and len(sequence) == stats.message_count


# --- damaged files -----------------------------------------------------------------


def test_a_torn_tail_is_cut_at_the_last_whole_chunk(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    _write_run(path, n=200, chunk_size=1024)
    whole = summarize(path)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    torn = summarize(path)
    assert not torn["complete"] and 0 < torn["chunks"] < whole["chunks"]
    assert 0 < torn["messages"] < whole["messages"]
    poses = read_poses(path)
    np.testing.assert_array_equal(poses.t, _poses(200)[0][: len(poses)])


def test_a_corrupt_chunk_is_an_error_naming_the_file(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    _write_run(path, n=20, compression="none")
    data = bytearray(path.read_bytes())
    data[data.index(b"\x13" * 20)] ^= 0xFF  # inside payload 19 of a chunk
    path.write_bytes(bytes(data))
    with pytest.raises(RunLogError, match=r"run\.mcap.*corrupt"):
        summarize(path)


def test_not_an_mcap_file_is_an_error_naming_it(tmp_path: Path) -> None:
    path = tmp_path / "notes.mcap"
    path.write_text("hello")
    with pytest.raises(RunLogError, match=r"notes\.mcap: not an MCAP file"):
        read_poses(path)
    with pytest.raises(RunLogError, match="not found"):
        read_poses(tmp_path / "missing.mcap")


def test_a_non_finite_pose_is_refused_so_the_json_stays_valid(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    with RunLogWriter(path) as log:
        with pytest.raises(ValueError, match="/fdrio/pose.*non-finite"):
            log.pose(T0, float("nan"), 0.0, 0.0)
        log.pose(T0 + 1, 1.0, 2.0, 0.5)
    np.testing.assert_array_equal(read_poses(path).x, [1.0])


def test_a_log_without_poses_is_an_error(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    with RunLogWriter(path) as log:
        log.raw(IMU_TOPIC, b"x", 1, "fdrio.Imu")
    with pytest.raises(RunLogError, match="no poses"):
        read_poses(path)


def test_fdrio_evaluate_on_a_log_gives_the_metrics_of_the_same_poses_in_a_file(tmp_path: Path, boreas_gt: Path) -> None:
    """Real Boreas ground truth, a drifting estimate: the .mcap and the TUM file score the same."""
    from fdrio.cli import main
    from fdrio.cli.evaluate import load_ground_truth
    from fdrio.datasets.base import PoseSeries
    from fdrio.evaluation.formats import write_tum

    gt = load_ground_truth(boreas_gt)
    drift = np.linspace(0.0, 0.05, len(gt))  # a slowly growing heading and scale error
    x0, y0 = gt.x[0], gt.y[0]
    est = PoseSeries(gt.t, x0 + (gt.x - x0) * (1 + drift), y0 + (gt.y - y0) * (1 - drift), gt.yaw + drift)
    with RunLogWriter(tmp_path / "run.mcap") as log:
        for row in zip(est.t, est.x, est.y, est.yaw):
            log.pose(*row)
    write_tum(tmp_path / "est.txt", est)
    scores = []
    for name in ("run.mcap", "est.txt"):
        out = tmp_path / f"{name}.json"
        assert main(["evaluate", "--gt", str(boreas_gt), "--est", str(tmp_path / name), "--json", str(out)]) == 0
        scores.append(json.loads(out.read_text()))
    from_log, from_file = scores
    assert 0.1 < from_log["translation_error_percent"] < 20  # the drift is seen
    assert from_log["translation_error_percent"] == pytest.approx(from_file["translation_error_percent"], rel=1e-6)
    assert from_log["rotation_error_deg_per_100m"] == pytest.approx(from_file["rotation_error_deg_per_100m"], rel=1e-6)
