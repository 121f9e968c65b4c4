"""The streaming pipeline's speed, as ``fdrio bench --stream`` reports it.

Why from the log: the logger hears every key, so the times it received the
messages (the records' publish times: wall clock, one clock; the log times
are the sensor's) measure the whole chain of
processes, Zenoh included, without touching the services:

* throughput (lossless, ``--rate 0``): scans per second from the first scan
  message to the last scan's pose;
* where the CPU goes (lossless): each service's CPU seconds, its workers
  included, sampled from ``/proc`` while the run goes on (:class:`ServiceCpu`);
* latency (live, real time): for every scan, from its message reaching the
  logger to the fused pose at the scan's time reaching it (scan in, pose out),
  reported as p50 / p99. The scan's own publication is a hop earlier than its
  arrival at the logger, so this is within a fraction of a millisecond of
  the latency the odometry sees.

A live run replays only the first ``live_seconds`` of the sequence (a copy
written with the dataset's own writer), since it runs in real time.
"""

from __future__ import annotations

import copy
import os
import tempfile
import threading
from pathlib import Path

import numpy as np

from .config import FdrioConfig, to_toml
from .datasets.base import RadarScan, SequenceReader
from .datasets.registry import open_sequence, writer_for
from .mcaplog import RunLogReader
from .messages import Keys, Pose, Scan, decode_all
from .supervise import services_below, tree_cpu_seconds


def log_times(mcap: Path, vehicle: str) -> tuple[dict[float, int], dict[float, int]]:
    """(scan timestamp -> the logger's receive time of its scan message, scan
    timestamp -> its receive time of the first radar-sourced pose at that
    time), wall-clock nanoseconds."""
    keys = Keys(vehicle)
    scans: dict[float, int] = {}
    poses: dict[float, int] = {}
    for logged in RunLogReader(mcap).messages([keys.scan, keys.pose]):
        for message in decode_all(logged.data):  # a batch arrived at once
            if isinstance(message, Scan) and not message.error:
                scans.setdefault(message.t, logged.publish_time_ns)
            elif isinstance(message, Pose) and message.source == "radar":
                poses.setdefault(message.t, logged.publish_time_ns)
    return scans, poses


def throughput(scans: dict[float, int], poses: dict[float, int]) -> float:
    """Scans per second from the first scan message to the last scan's pose."""
    matched = [t for t in scans if t in poses]
    if len(matched) < 2:
        return float("nan")
    span_ns = max(poses[t] for t in matched) - min(scans[t] for t in matched)
    return (len(matched) - 1) / (span_ns * 1e-9) if span_ns > 0 else float("nan")


def latencies_ms(scans: dict[float, int], poses: dict[float, int]) -> np.ndarray:
    """Scan-in to pose-out latency of every scan that got its pose, ms."""
    return np.array([(poses[t] - scans[t]) * 1e-6 for t in scans if t in poses])


def first_seconds(reader: SequenceReader, seconds: float, root: Path) -> Path:
    """A copy of the first ``seconds`` of a sequence, in its own layout."""
    scans: list[RadarScan] = []
    for scan in reader.scans():
        if scans and scan.timestamp - scans[0].timestamp > seconds:
            break
        scans.append(scan)
    if not scans:
        raise ValueError(f"{reader.root}: no readable scan to replay")
    t0, t1 = scans[0].timestamp - 1.0, scans[-1].timestamp + 1.0
    imu = reader.imu()
    gt = reader.ground_truth()
    out = root / reader.name
    if gt is not None:
        keep = (gt.t >= t0) & (gt.t <= t1)
        gt = type(gt)(gt.t[keep], gt.x[keep], gt.y[keep], gt.yaw[keep], gt.stamps[keep] if gt.stamps.size else gt.stamps)
    writer_for(reader.format_name, out).write_all(scans, imu.slice(t0, t1) if imu is not None else None, gt)
    return out


def bench_stream(sequence: Path, config: FdrioConfig, live_seconds: float = 30.0, timeout: float = 1800.0) -> dict:
    """Lossless throughput on the whole sequence and live real-time latency on
    its first ``live_seconds``, each through ``fdrio up``'s four processes."""
    out: dict = {"sequence": str(sequence), "workers": config.stream.workers}
    with tempfile.TemporaryDirectory(prefix="fdrio-bench-stream-") as tmp:
        with ServiceCpu() as cpu:
            lossless = _run(sequence, config, "lossless", 0.0, Path(tmp) / "lossless", timeout)
        scans, poses = log_times(lossless, config.stream.vehicle)
        out["lossless_scans"] = sum(t in poses for t in scans)
        out["lossless_scans_per_s"] = throughput(scans, poses)
        out["lossless_cpu_s"] = dict(sorted(cpu.seconds.items()))
        short = first_seconds(open_sequence(sequence), live_seconds, Path(tmp) / "short")
        scans, poses = log_times(_run(short, config, "live", 1.0, Path(tmp) / "live", timeout), config.stream.vehicle)
        latency = latencies_ms(scans, poses)
        out["live_seconds"] = live_seconds
        out["live_scans"] = int(len(scans))
        out["live_scans_with_pose"] = int(latency.size)
        out["live_latency_ms_p50"] = float(np.percentile(latency, 50)) if latency.size else float("nan")
        out["live_latency_ms_p99"] = float(np.percentile(latency, 99)) if latency.size else float("nan")
    return out


class ServiceCpu:
    """CPU seconds of every ``fdrio service NAME`` process below this one,
    each with its workers, sampled every ``every_s`` while the block runs.

    Why sampled: the services end on their own, and a process's CPU time
    can only be read while it exists; what a service spends after the last
    sample (at most ``every_s``, its shutdown) is not counted.
    """

    def __init__(self, every_s: float = 0.25) -> None:
        self.every_s = every_s
        self.seconds: dict[str, float] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._watch, name="service-cpu", daemon=True)

    def __enter__(self) -> "ServiceCpu":
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()

    def _watch(self) -> None:
        while not self._stop.wait(self.every_s):
            for name, pid in services_below(os.getpid()).items():
                self.seconds[name] = max(self.seconds.get(name, 0.0), tree_cpu_seconds(pid))


def _run(sequence: Path, config: FdrioConfig, mode: str, rate: float, out: Path, timeout: float) -> Path:
    """One ``fdrio up`` run of ``config`` in ``mode`` at ``rate``; its MCAP log."""
    from .services.launcher import launch

    config = copy.deepcopy(config)
    config.stream.mode, config.stream.rate = mode, rate
    out.mkdir(parents=True, exist_ok=True)
    config_path = out / "fdrio.toml"
    config_path.write_text(to_toml(config))
    result = launch(sequence, out, config, config_path=config_path, timeout=timeout)
    if not result.ok:
        raise RuntimeError(f"fdrio up ({mode}) failed: {result.failure}")
    return result.mcap
