"""``fdrio bench``: per-stage runtime tables (radar front end, loading, Kalman
filter, and optionally a whole offline run), as markdown and JSON."""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def register(subparsers: argparse._SubParsersAction) -> None:
    bench = subparsers.add_parser(
        "bench",
        help="time every stage of the method and print markdown tables",
        description="Time the radar front end per stage (polar->cart, prepare incl. FFTs, rotation, translation) "
        "for the paper's configuration and the default preset's (with the gyro's turn, and without an IMU), the PNG "
        "decode, the Kalman filter per IMU sample and per radar update, and with --sequence the whole offline run in "
        "scans/s beside the decode-only rate of the same scans. Uses the real Oxford scans of the shared data "
        "(FDRIO_SHARED_DATA) when present, else simulated scans.",
    )
    bench.add_argument("--repeats", type=_positive_int, default=20, metavar="N", help="repetitions per stage (default 20)")
    bench.add_argument("--sequence", type=Path, metavar="PATH", help="also run the whole method on this sequence folder")
    bench.add_argument("--workers", type=_positive_int, default=None, metavar="N",
                       help="registration processes of the default preset's run on --sequence (default: one per CPU, "
                       "as fdrio run); it is also timed with one, and the paper's preset with one, as the paper times it")
    bench.add_argument("--stream", action="store_true",
                       help="with --sequence: also run it through fdrio up (lossless at full speed: scans/s; live in real "
                       "time on its first --live-seconds: scan-in to pose-out latency p50/p99)")
    bench.add_argument("--live-seconds", type=float, default=30.0, metavar="S", help="length of the live run (default 30)")
    bench.add_argument("--json", type=Path, metavar="FILE", help="also write the figures as JSON")
    bench.set_defaults(func=bench_command)


def bench_command(args: argparse.Namespace) -> int:
    from ..bench import markdown, run_benchmarks

    if args.sequence is not None and not args.sequence.is_dir():
        raise FileNotFoundError(f"{args.sequence}: sequence folder not found")
    if args.stream and args.sequence is None:
        raise FileNotFoundError("--stream needs --sequence PATH: the sequence to stream")
    report = run_benchmarks(args.repeats, args.sequence, args.workers, args.stream, args.live_seconds)
    print(markdown(report), end="")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(report, indent=2) + "\n")
    return 0
