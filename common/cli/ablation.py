"""``fdrio ablation``: the paper's Table IV on one sequence."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ..datasets.base import labelled
from ..evaluation.ablation import AblationRow
from ._common import add_config_arguments, add_sequence_arguments, config_from_args, open_from_args
from ..evaluation.kitti import default_step


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "ablation",
        help="reproduce the paper's ablation (Table IV) on one sequence",
        description="Radar only, IMU + KF, radar + KF, IMU + radar + KF, + gyro bias, + HPF, full FD-RIO, "
        "and two yardsticks without a filter (gyro heading + radar translation; IMU dead reckoning): "
        "KITTI drift of each. Prints a markdown table; writes ablation.md and ablation.json into --out.",
    )
    add_sequence_arguments(parser)
    add_config_arguments(parser)
    parser.add_argument("--gyro-bias", type=float, metavar="RAD_S",
                        help="gyro bias of the bias rows (default: calibrated where the ground truth stands still)")
    parser.add_argument("--out", type=Path, help="output folder (default: runs/<sequence>-ablation)")
    parser.add_argument("--step", type=int, help="KITTI start-frame step (default 4 for Boreas, else 10)")
    parser.add_argument("--workers", type=int, help="scan-loading processes (default: one per CPU)")
    parser.add_argument("--steps", action="store_true",
                        help="also score each step from the first refined preset to the default (fdrio.evaluation.steps)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..evaluation.ablation import ablation_markdown, run_ablation

    config = config_from_args(args)
    reader = open_from_args(args)
    step = args.step or default_step(reader.format_name)
    rows, gyro_bias = run_ablation(reader, config, step=step, gyro_bias=args.gyro_bias, workers=args.workers)
    table = ablation_markdown(rows, labelled(reader.name, reader.simulated))
    print(table)
    print(f"\ngyro bias of the bias rows: {gyro_bias:.6f} rad/s; KITTI step {step}; preset {args.preset}")
    steps = []
    if args.steps:
        from ..evaluation.steps import run_steps

        steps = run_steps(reader, step=step, workers=args.workers, first_number=rows[-1].number + 1)
        steps_table = ablation_markdown(steps, labelled(reader.name, reader.simulated))
        print(f"\nSteps to the default preset:\n\n{steps_table}")
        table += f"\n\nSteps to the default preset:\n\n{steps_table}"
    out = args.out or Path("runs") / f"{reader.name}-ablation"
    out.mkdir(parents=True, exist_ok=True)
    (out / "ablation.md").write_text(table + "\n")
    (out / "ablation.json").write_text(json.dumps({
        "sequence": reader.name,
        "simulated": reader.simulated,
        "gyro_bias": gyro_bias,
        "step": step,
        "preset": args.preset,
        "rows": [_row_document(r) for r in rows],
        "steps": [_row_document(r) for r in steps],
    }, indent=2) + "\n")
    print(f"wrote {out}/")
    return 0


def _row_document(row: AblationRow) -> dict:
    return {"number": row.number, "name": row.name, "metrics": row.metrics.to_dict() if row.metrics else None, "error": row.error}
