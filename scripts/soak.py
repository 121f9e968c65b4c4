#!/usr/bin/env python3
"""The long run: a 30-minute simulated drive through ``fdrio up`` at full speed.

Why a script and not a test: the drive takes minutes to make and the run
minutes more; the figures it prints go into the README's Reliability section.
It measures what only a long run shows: whether any service's resident memory
grows (each service with its worker processes, sampled every ``--sample-s``
seconds; least-squares slope after the first minute), whether the MCAP log
holds exactly what was published (message count per key against the
services' end-of-stream counts), the log's size per scan, and the radar
branch's latency (p50 / p99 of ``odom/radar.latency``).

    .venv/bin/python scripts/soak.py                                  # 30 min, lossless, as fast as it goes
    .venv/bin/python scripts/soak.py --mode live --rate 20 --out /tmp/reliability/soak/live20
    .venv/bin/python scripts/soak.py --compare-compression            # bytes per scan: none, lz4, zstd

The drive is made once under ``--data`` and reused. ``--tile-seconds N``
simulates only N seconds and repeats them end to end (timestamps shifted)
until the duration is reached: far quicker to make on a busy machine, fine
for memory and message counts, but the ground truth jumps at every seam, so
such a drive gives no accuracy figure (none is printed). Output:
``<out>/rss.csv`` (time, service, RSS) and ``<out>/soak.json``.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time
from collections import defaultdict
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from fdrio.datasets.base import SIMULATED_MARKER, ImuSeries, PoseSeries, RadarScan
from fdrio.datasets.registry import open_sequence, writer_for
from fdrio.mcaplog import RunLogReader
from fdrio.messages import Eos, Keys, OdomRadar, Status, decode
from fdrio.services.launcher import log_files
from fdrio.supervise import services_below, tree_rss_bytes

#: cruise speeds are 6-20 m/s with stops: 14 m of route per second of drive is enough
ROUTE_M_PER_S = 14.0
#: samples in the first minute are start-up (imports, pools, caches), not growth
WARM_UP_S = 60.0


# --- the drive -------------------------------------------------------------------


def _simulate(out: Path, seconds: float, seed: int) -> Path:
    from fdrio.sim.config import RouteConfig, SimConfig
    from fdrio.sim.sequence import simulate_sequence

    config = SimConfig(seed=seed, seconds=seconds, route_config=RouteConfig(length_m=max(2000.0, ROUTE_M_PER_S * seconds)))
    return simulate_sequence(config, out, "boreas", progress=True)


def _copy_tile(piece: Path, out: Path, shift: float) -> int:
    """Write every scan of ``piece`` into ``out`` with its times shifted."""
    reader, writer = open_sequence(piece), writer_for("boreas", out)
    for path in reader.scan_paths():
        scan = reader.read_scan(path)
        writer.write_scan(RadarScan(
            scan.timestamp + shift, scan.azimuth_times + shift, scan.azimuths, scan.power,
            scan.range_resolution, scan.range_offset,
        ))
    return len(reader.scan_paths())


def _tile(piece: Path, out: Path, seconds: float, workers: int = 2) -> Path:
    """``piece`` repeated end to end (every time shifted by the piece's span
    plus one scan period) until it lasts ``seconds``; the copies are written
    by ``workers`` processes (each scan is decoded and encoded again)."""
    reader = open_sequence(piece)
    times = np.array([reader.scan_time(p) for p in reader.scan_paths()])
    span = times[-1] - times[0] + float(np.median(np.diff(times)))
    shifts = [k * span for k in range(int(np.ceil(seconds / span)))]
    with ProcessPoolExecutor(workers) as pool:
        for done, n in enumerate(pool.map(_copy_tile, [piece] * len(shifts), [out] * len(shifts), shifts), 1):
            print(f"tile {done}/{len(shifts)} written ({n} scans)", file=sys.stderr, flush=True)
    imu, gt = reader.imu(), reader.ground_truth()

    def tiled(series: object, names: tuple[str, ...]) -> list[np.ndarray]:
        return [np.concatenate([getattr(series, f) + (dt if f == "t" else 0.0) for dt in shifts]) for f in names]

    writer = writer_for("boreas", out)
    writer.write_imu(ImuSeries(*tiled(imu, ("t", "wz", "ax", "ay"))))
    writer.write_ground_truth(PoseSeries(*tiled(gt, ("t", "x", "y", "yaw"))))
    writer.finish()
    shutil.copy(piece / SIMULATED_MARKER, out / SIMULATED_MARKER)
    return out


def make_drive(data: Path, minutes: float, tile_seconds: float | None, seed: int) -> Path:
    """The drive's sequence folder (made on the first call, then reused)."""
    done = data / "done.json"
    if done.exists():
        return Path(json.loads(done.read_text())["sequence"])
    started = time.monotonic()
    seconds = 60.0 * minutes
    if tile_seconds:
        pieces = data / "piece"
        made = [p for p in pieces.iterdir() if p.is_dir()] if pieces.is_dir() else []
        piece = made[0] if made else _simulate(pieces, tile_seconds, seed)
        sequence = _tile(piece, data / "boreas-2021-08-05-14-00", seconds)
    else:
        sequence = _simulate(data, seconds, seed)
    made = {"sequence": str(sequence), "seconds": seconds, "tile_seconds": tile_seconds, "made_s": time.monotonic() - started}
    done.write_text(json.dumps(made))
    return sequence


# --- the run ---------------------------------------------------------------------


def _sample(root_pid: int) -> dict[str, int]:
    """RSS of each service, its worker processes included."""
    return {name: tree_rss_bytes(pid) for name, pid in services_below(root_pid).items()}


def _slope_mb_per_hour(samples: list[tuple[float, int]]) -> float:
    t = np.array([s[0] for s in samples]) / 3600.0
    mb = np.array([s[1] for s in samples]) / 1e6
    return float(np.polyfit(t, mb, 1)[0]) if len(t) >= 3 else float("nan")


def run_up(sequence: Path, out: Path, mode: str, rate: float, compression: str, sample_s: float) -> dict:
    """``fdrio up`` on the drive, sampled; the figures as a dict."""
    out.mkdir(parents=True, exist_ok=True)
    config = out / "soak.toml"
    config.write_text(f'[stream]\nmcap_compression = "{compression}"\n')
    command = [sys.executable, "-c", "import sys; from fdrio.cli import main; sys.exit(main())", "up", str(sequence), "--out", str(out / "up"),
               "--config", str(config), "--mode", mode, "--rate", str(rate)]
    started = time.monotonic()
    rss: dict[str, list[tuple[float, int]]] = defaultdict(list)
    with open(out / "up.txt", "w") as sink:
        process = subprocess.Popen(command, stdout=sink, stderr=subprocess.STDOUT)
        with open(out / "rss.csv", "w") as csv:
            csv.write("seconds,service,rss_bytes\n")
            while process.poll() is None:
                now = time.monotonic() - started
                for name, value in _sample(process.pid).items():
                    rss[name].append((now, value))
                    csv.write(f"{now:.1f},{name},{value}\n")
                csv.flush()
                try:
                    process.wait(sample_s)
                except subprocess.TimeoutExpired:
                    pass
    wall = time.monotonic() - started
    mcaps = log_files(out / "up" / f"{sequence.name}.mcap")
    memory = {}
    for name, samples in sorted(rss.items()):
        steady = [s for s in samples if s[0] >= WARM_UP_S] or samples
        memory[name] = {
            "first_mb": samples[0][1] / 1e6, "peak_mb": max(v for _, v in samples) / 1e6,
            "last_mb": samples[-1][1] / 1e6, "slope_mb_per_h": _slope_mb_per_hour(steady), "samples": len(samples),
        }
    return {"exit": process.returncode, "wall_s": wall, "memory": memory, "log": _log_figures(mcaps)}


def _log_figures(mcaps: list[Path]) -> dict:
    """Message counts per key against the end-of-stream counts, size, latency."""
    counts: dict[str, int] = defaultdict(int)
    eos: dict[str, dict[str, int]] = {}
    latency: list[float] = []
    logger_queued = 0
    for path in mcaps:
        for message in RunLogReader(path).messages():
            counts[message.topic] += 1
            if message.topic.endswith(("/eos", "/odom/radar", "/status/logger")):
                decoded = decode(message.data)
                if isinstance(decoded, Eos):
                    eos[decoded.source] = decoded.counts
                elif isinstance(decoded, OdomRadar):
                    latency.append(decoded.latency)
                elif isinstance(decoded, Status):
                    logger_queued = max(logger_queued, decoded.counts.get("queued", 0))
    keys = Keys(next(iter(counts)).split("/")[1]) if counts else None
    published = {}
    if keys is not None and {"replay", "radar_odometry", "fusion"} <= set(eos):
        published = {
            keys.scan: eos["replay"]["scan"], keys.imu: eos["replay"]["imu"], keys.odom_radar: eos["radar_odometry"]["odom"],
            keys.state: eos["fusion"]["state"], keys.pose: eos["fusion"]["pose"],
        }
    size = sum(p.stat().st_size for p in mcaps)
    scans = counts.get(keys.scan, 0) if keys else 0
    return {
        "files": [str(p) for p in mcaps], "bytes": size, "bytes_per_scan": size / scans if scans else None,
        "logged": {k: counts.get(k, 0) for k in published}, "published": published,
        "all_logged": all(counts.get(k, 0) == n for k, n in published.items()) and bool(published),
        "eos": eos,
        "logger_queued_max": logger_queued,
        "odom_latency_ms": {q: 1000 * float(np.percentile(latency, q)) for q in (50, 99)} if latency else {},
    }


def _print(figures: dict) -> None:
    print(f"exit {figures['exit']}, wall {figures['wall_s']:.0f} s")
    print("service          first MB  peak MB  last MB  slope MB/h (after the first minute)")
    for name, m in figures["memory"].items():
        print(f"{name:15s} {m['first_mb']:9.1f} {m['peak_mb']:8.1f} {m['last_mb']:8.1f} {m['slope_mb_per_h']:10.2f}")
    log = figures["log"]
    print(f"log: {len(log['files'])} file(s), {log['bytes'] / 1e9:.2f} GB, {log['bytes_per_scan'] or 0:.0f} bytes per scan")
    for key, n in log["published"].items():
        print(f"  {key}: published {n}, logged {log['logged'][key]}")
    print(f"every published message logged: {log['all_logged']}; odom latency ms p50/p99: {log['odom_latency_ms']}")
    print(f"logger backlog (messages received, not yet written), largest in its status: {log['logger_queued_max']}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--minutes", type=float, default=30.0, help="drive length (default 30: 7200 scans)")
    parser.add_argument("--tile-seconds", type=float, default=None, help="simulate only this much and repeat it")
    parser.add_argument("--data", type=Path, default=Path("/tmp/reliability/soak"), help="where the drive is made (kept)")
    parser.add_argument("--out", type=Path, default=None, help="run folder (default: <data>/run-<mode>-<rate>)")
    parser.add_argument("--seed", type=int, default=5)
    parser.add_argument("--mode", choices=("lossless", "live"), default="lossless")
    parser.add_argument("--rate", type=float, default=0.0, help="replay rate (0: as fast as consumed)")
    parser.add_argument("--compression", choices=("zstd", "lz4", "none"), default="zstd")
    parser.add_argument("--sample-s", type=float, default=10.0, help="seconds between RSS samples")
    parser.add_argument("--make-only", action="store_true", help="make the drive and stop")
    parser.add_argument("--compare-compression", action="store_true", help="log size per scan for each compression, on the drive's first piece")
    args = parser.parse_args(argv)
    sequence = make_drive(args.data, args.minutes, args.tile_seconds, args.seed)
    print(f"drive: {sequence}")
    if args.make_only:
        return 0
    if args.compare_compression:
        piece = args.data / "piece"
        target = next(p for p in piece.iterdir() if p.is_dir()) if piece.is_dir() else sequence
        sizes = {}
        for compression in ("none", "lz4", "zstd"):
            figures = run_up(target, args.data / f"compression-{compression}", "lossless", 0.0, compression, args.sample_s)
            sizes[compression] = figures["log"]["bytes_per_scan"]
            print(f"{compression}: {sizes[compression]:.0f} bytes per scan (exit {figures['exit']})")
        (args.data / "compression.json").write_text(json.dumps(sizes, indent=1))
        return 0
    out = args.out or args.data / f"run-{args.mode}-{args.rate:g}-{args.compression}"
    figures = run_up(sequence, out, args.mode, args.rate, args.compression, args.sample_s)
    (out / "soak.json").write_text(json.dumps(figures, indent=1))
    _print(figures)
    return 0 if figures["exit"] == 0 and figures["log"]["all_logged"] else 1


if __name__ == "__main__":
    sys.exit(main())
