"""``fdrio bench --stream`` reads the pipeline's timing from the run log: the
wall-clock time the logger received each message (the records' publish
time), not the sensor time the log is ordered by. A hand-made log with known
receive times gives known throughput and latencies."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from fdrio.mcaplog import RunLogWriter
from fdrio.messages import Keys, Pose, Scan, encode
from fdrio.stream_bench import latencies_ms, log_times, throughput

VEHICLE = "bench"


def _scan(seq: int, t: float) -> Scan:
    return Scan(seq, t, t, 0, np.zeros((2, 3), np.uint8), np.zeros(2), np.full(2, t))


def _log(path: Path) -> Path:
    keys = Keys(VEHICLE)
    log = RunLogWriter(path)
    wall0 = 1_700_000_000 * 10**9
    for k, t in enumerate((100.0, 100.25, 100.5)):
        sensor_ns = int(t * 1e9)
        scan_in = wall0 + k * 100_000_000  # a scan every 100 ms of wall clock: 4x real time
        log.raw(keys.scan, encode(_scan(k, t)), sensor_ns, Scan.SCHEMA, scan_in)
        log.raw(keys.pose, encode(Pose(2 * k, t, 0.0, 0.0, 0.0, "imu")), sensor_ns, Pose.SCHEMA, scan_in + 1_000_000)
        pose_out = scan_in + (50 + 10 * k) * 1_000_000  # 50, 60, 70 ms later
        log.raw(keys.pose, encode(Pose(2 * k + 1, t, 0.0, 0.0, 0.0, "radar")), sensor_ns, Pose.SCHEMA, pose_out)
    log.close()
    return path


def test_throughput_and_latency_come_from_the_receive_times(tmp_path: Path) -> None:
    scans, poses = log_times(_log(tmp_path / "run.mcap"), VEHICLE)
    assert sorted(scans) == sorted(poses) == [100.0, 100.25, 100.5]
    np.testing.assert_allclose(sorted(latencies_ms(scans, poses)), [50.0, 60.0, 70.0])
    # 3 scans from the first scan in (0 ms) to the last pose out (270 ms): 2 intervals
    assert throughput(scans, poses) == pytest.approx(2 / 0.27)


def test_without_receive_times_the_publish_time_is_the_sensor_time(tmp_path: Path) -> None:
    from fdrio.mcaplog import RunLogReader

    log = RunLogWriter(tmp_path / "plain.mcap")
    log.raw(Keys(VEHICLE).scan, encode(_scan(0, 5.0)), 5_000_000_000, Scan.SCHEMA)
    log.close()
    (message,) = list(RunLogReader(tmp_path / "plain.mcap").messages())
    assert message.publish_time_ns == message.log_time_ns == 5_000_000_000


def test_the_recorder_logs_the_arrival_time_it_is_given(tmp_path: Path) -> None:
    from fdrio.mcaplog import RunLogReader
    from fdrio.services.logger import LogRecorder

    path = tmp_path / "run.mcap"
    recorder = LogRecorder(RunLogWriter(path), preview_every=0)
    recorder.record(Keys(VEHICLE).scan, encode(_scan(0, 100.0)), received_ns=1_700_000_000_123_456_789)
    recorder.close()
    (message,) = RunLogReader(path).messages()
    assert message.publish_time_ns == 1_700_000_000_123_456_789 and message.log_time_ns == 100 * 10**9


def test_service_cpu_counts_each_service_with_its_workers() -> None:
    import subprocess
    import sys

    from fdrio.stream_bench import ServiceCpu

    # a "service" that burns 0.4 s itself and 0.4 s in a worker, then idles
    burn = "import time\nt = time.process_time()\nwhile time.process_time() - t < 0.4: pass\n"
    code = (f"import subprocess, sys, time\n{burn}"
            f"w = subprocess.Popen([sys.executable, '-c', {burn!r} + 'time.sleep(3)'])\ntime.sleep(3)\nw.kill()")
    with ServiceCpu(every_s=0.1) as cpu:
        service = subprocess.Popen([sys.executable, "-c", code, "service", "dummy"])
        try:
            time.sleep(2.0)
        finally:
            service.kill()
            service.wait()
    assert set(cpu.seconds) == {"dummy"}
    assert 0.7 <= cpu.seconds["dummy"] <= 1.5
