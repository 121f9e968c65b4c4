"""``fdrio demo``: the main job on the built-in default data.

Simulates the default sequence once (Boreas layout, procedural route; cached
under ``$FDRIO_CACHE`` or ``~/.cache/fdrio``), runs FD-RIO on it with the
default preset (``--preset paper`` for the paper's exact configuration),
evaluates it against the simulator's ground truth and prints the metrics table.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

from ._common import add_config_arguments, config_from_args

if TYPE_CHECKING:
    from ..sim.config import SimConfig

#: bump when the simulator's output for the demo changes, so caches refresh
#: (3: the sequence is named sim-boreas-seed7 and carries the simulated marker)
DEMO_VERSION = 3
DEMO_SEED = 7
DEMO_FORMAT = "boreas"
#: the demo drive is shorter than the simulator's 2 km default so that the
#: first demo (simulation included) stays near two minutes on 2 cores; 1.5 km
#: still holds every KITTI segment length up to 800 m
DEMO_ROUTE_M = 1500.0


def cache_root() -> Path:
    return Path(os.environ.get("FDRIO_CACHE", Path.home() / ".cache" / "fdrio"))


def demo_sim_config() -> SimConfig:
    """The simulator settings of the demo drive."""
    from ..sim.config import SimConfig

    config = SimConfig(seed=DEMO_SEED)
    config.route_config.length_m = DEMO_ROUTE_M
    return config


def demo_sequence_path(*, progress: bool = True) -> Path:
    """The demo sequence folder, simulated on first use (atomically: an
    interrupted simulation never leaves a half-written cache)."""
    from ..sim.sequence import simulate_sequence

    home = cache_root() / f"demo-v{DEMO_VERSION}-seed{DEMO_SEED}"
    done = [p for p in home.iterdir() if p.is_dir()] if home.is_dir() else []
    if done:
        return done[0]
    home.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=".demo-", dir=home.parent))
    try:
        if progress:
            print(f"simulating the demo sequence into {home} (once; later runs reuse it)", file=sys.stderr)
        made = simulate_sequence(demo_sim_config(), staging / "seq", DEMO_FORMAT, progress=progress)
        final = home / made.name
        home.mkdir(exist_ok=True)
        made.rename(final)
        return final
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "demo",
        help="simulate the default sequence (cached), run FD-RIO, print the metrics",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    # the showcase runs the best measured configuration; --preset paper runs the paper's
    add_config_arguments(parser)
    parser.add_argument("--out", type=Path, default=Path("runs") / "demo", help="output folder (default: runs/demo)")
    parser.add_argument("--workers", type=int, help="scan-loading processes (default: one per CPU)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..datasets.registry import open_sequence
    from .evaluate import format_table
    from ..evaluation.report import run_and_write
    from .run import summary_line

    config = config_from_args(args)
    reader = open_sequence(demo_sequence_path())
    doc, metrics = run_and_write(reader, config, args.out, workers=args.workers)
    print(f"\nFD-RIO demo ({args.preset} preset) on the simulated sequence {reader.name}")
    if metrics is not None:
        print(format_table([metrics], simulated=[reader.simulated]))
    print(summary_line(doc))
    print(f"outputs in {args.out}/ (poses_tum.txt, metrics.json, trajectory.png, errors.png, registration.png)")
    return 0
