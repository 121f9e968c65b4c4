"""``fdrio benchmark``: every sequence under a folder, one table (per sequence and the mean)."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from ._common import add_config_arguments, config_from_args


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "benchmark",
        help="run FD-RIO on every sequence under a folder and write one drift table",
        description="Find every sequence under ROOT (Boreas, MulRan and Oxford layouts, mixed), run the method on "
        "each as `fdrio run` does (outputs in OUT/<sequence>/), and write OUT/benchmark.md, .csv and .json: "
        "per-sequence KITTI drift and the mean over the sequences. Sequences run in local processes "
        "(--jobs) or as tasks on a Ray cluster (--ray). A sequence that fails is reported on its own line "
        "and marked in the table; the others finish. Exit status 1 when any sequence failed.",
    )
    parser.add_argument("root", type=Path, metavar="ROOT", help="folder holding sequence folders (searched recursively)")
    parser.add_argument("--out", type=Path, default=Path("runs") / "benchmark",
                        help="output folder (default: runs/benchmark)")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--jobs", type=int, default=1, metavar="N",
                       help="sequences run at once in local processes (default 1)")
    where.add_argument("--ray", metavar="ADDRESS",
                       help="run the sequences as Ray tasks: 'local' (a private instance on this machine), "
                       "'auto' (the cluster this machine joined with `ray start`) or HOST:PORT / ray://HOST:PORT; "
                       "needs the [ray] extra")
    parser.add_argument("--workers", type=int, metavar="N",
                        help="scan-loading processes per sequence (default: CPUs / --jobs locally, 1 on Ray); "
                        "on Ray, each task reserves this many CPUs")
    parser.add_argument("--strict", action="store_true",
                        help="a sequence stops (and fails) at its first bad input file instead of skipping it")
    parser.add_argument("--no-plots", action="store_true", help="skip the per-sequence PNG plots")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_config_arguments(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..evaluation import benchmark

    for option in ("jobs", "workers"):
        value = getattr(args, option)
        if value is not None and value < 1:
            print(f"fdrio benchmark: error: --{option} must be >= 1, got {value}", file=sys.stderr)
            return 2
    config = config_from_args(args)
    workers = args.workers or (1 if args.ray else benchmark.default_workers(args.jobs))
    tasks = benchmark.plan(args.root, args.out, config, workers=workers, plots=not args.no_plots, strict=args.strict)
    where = f"Ray ({args.ray})" if args.ray else f"{args.jobs} local process{'es' if args.jobs > 1 else ''}"
    print(f"{len(tasks)} sequences under {args.root}, {where}, {workers} scan loader(s) each", file=sys.stderr)
    started = time.perf_counter()
    try:
        runner = benchmark.run_on_ray(tasks, args.ray) if args.ray else benchmark.run_local(tasks, args.jobs)
        outcomes = benchmark.collect(runner, len(tasks), progress=not args.no_progress)
    except benchmark.BenchmarkError as err:
        print(f"fdrio benchmark: error: {err}", file=sys.stderr)
        return 1
    paths = benchmark.write_tables(args.out, outcomes, args.root, config)
    print(paths[0].read_text(), end="")
    failed = [o for o in outcomes if o.status == benchmark.FAILED]
    print(f"{len(outcomes)} sequences in {time.perf_counter() - started:.0f} s, {len(failed)} failed; "
          f"wrote {', '.join(str(p) for p in paths)}", file=sys.stderr)
    return 1 if failed else 0
