"""``fdrio compare``: FD-RIO, its yardsticks and peers on one sequence, one table."""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

from ._common import add_sequence_arguments, open_from_args
from ..evaluation.kitti import default_step


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "compare",
        help="FD-RIO beside the gyro + radar baseline, IMU dead reckoning and peers, on the same scans",
        description="Runs, on the same scans and in this one process: FD-RIO with the default preset and "
        "with the paper's, the gyro heading + radar translation baseline (no filter), IMU dead reckoning, "
        "and with --peer kiss-icp, KISS-ICP on radar points. Prints one markdown table (KITTI drift, "
        "scans/s whole process and registration only) and writes compare.md, compare.json and "
        "trajectories.png into --out.",
    )
    add_sequence_arguments(parser)
    parser.add_argument("--peer", action="append", default=[], choices=("kiss-icp",),
                        help="also run this peer (repeatable); kiss-icp needs pip install '.[peers]'")
    parser.add_argument("--out", type=Path, help="output folder (default: runs/<sequence>/compare)")
    parser.add_argument("--step", type=int, help="KITTI start-frame step (default 4 for Boreas, else 10)")
    parser.add_argument("--workers", type=int, help="scan-loading processes per method (default: one per CPU)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..baselines.comparison import comparison_document, comparison_markdown, plot_comparison, run_comparison
    from ..datasets.base import labelled

    reader = open_from_args(args)
    step = args.step or default_step(reader.format_name)
    title = f"{labelled(reader.name, reader.simulated)}, {reader.format_name} layout, KITTI step {step}"
    load_before = os.getloadavg()[0]
    rows = run_comparison(reader, step=step, peers=tuple(dict.fromkeys(args.peer)), workers=args.workers, progress=True)
    table = comparison_markdown(rows, title)
    print(table)
    out = args.out or Path("runs") / reader.name / "compare"
    out.mkdir(parents=True, exist_ok=True)
    (out / "compare.md").write_text(table + "\n")
    doc = comparison_document(rows, reader, step, title, load_before)
    (out / "compare.json").write_text(json.dumps(doc, indent=2) + "\n")
    cpu = doc["machine"]
    print(f"\n{cpu['cpu']}, {cpu['usable_cores']} cores; load average {load_before:.1f} before, "
          f"{cpu['load_average_1min']:.1f} after")
    plot_comparison(rows, reader.ground_truth(), out / "trajectories.png", title)
    if reader.report.problems:
        print(reader.report.summary())
    print(f"wrote {out}/")
    return 0

