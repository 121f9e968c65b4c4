"""``fdrio simulate`` (write a simulated sequence) and ``fdrio compare-scans``
(the realism figure): thin shells over :mod:`fdrio.sim`."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from ..datasets.base import DatasetError


def register(subparsers: argparse._SubParsersAction) -> None:
    sim = subparsers.add_parser(
        "simulate",
        help="write a simulated radar + IMU sequence in a dataset's layout",
        description=(
            "Simulate a drive (spinning radar scans, IMU, ground truth) and write it as the dataset ships it. "
            "OUT is the sequence folder when its name already names one (boreas-YYYY-MM-DD-HH-MM, or e.g. KAIST01 "
            "for MulRan); otherwise the sequence is created inside OUT under that default name (Boreas: the name of "
            "the --trajectory sequence, else the start time; MulRan: SimNN with NN the seed). The same seed gives "
            "the same bytes."
        ),
    )
    sim.add_argument("--format", choices=("boreas", "mulran"), required=True, help="dataset layout to write")
    sim.add_argument("--out", type=Path, required=True, help="sequence folder, or the folder to create it in")
    source = sim.add_mutually_exclusive_group()
    source.add_argument("--trajectory", type=Path, help="a real Boreas <sequence>/applanix/radar_poses.csv to drive along")
    source.add_argument("--route", choices=("procedural",), default="procedural", help="generated route (default; >= 2 km)")
    sim.add_argument("--seconds", type=float, help="simulate only the first N seconds of the route")
    sim.add_argument("--seed", type=int, default=0, help="seed of every random draw (default 0)")
    sim.add_argument("--initial-rest", type=float, metavar="SECONDS",
                     help="standstill before the procedural route starts (default 3; 0: a drive that starts moving)")
    sim.add_argument("--workers", type=int, default=0, help="rendering processes (default: one per CPU)")
    sim.set_defaults(func=run_simulate)

    cmp_ = subparsers.add_parser(
        "compare-scans",
        help="draw a real Oxford scan next to a simulated one (the realism check)",
        description="Cartesian views and 8-bit level histograms of a real Oxford Radar RobotCar scan and a simulated scan.",
    )
    cmp_.add_argument("--oxford", type=Path, help="a raw Oxford radar PNG (default: the first in the shared oxford-tiny data)")
    cmp_.add_argument("--sim", type=Path, help="a simulated sequence folder (default: simulate 20 s in memory)")
    cmp_.add_argument("--seed", type=int, default=0, help="seed of the in-memory simulation")
    cmp_.add_argument("--out", type=Path, default=Path("docs/realism.png"), help="figure to write (default docs/realism.png)")
    cmp_.set_defaults(func=run_compare)


def run_simulate(args: argparse.Namespace) -> int:
    from ..sim.config import SimConfig
    from ..sim.sequence import simulate_sequence

    if args.seconds is not None and args.seconds <= 0:
        raise DatasetError(f"--seconds must be positive, got {args.seconds}")
    if args.initial_rest is not None and (args.initial_rest < 0 or args.trajectory):
        raise DatasetError(f"--initial-rest must be >= 0 and needs the procedural route, got {args.initial_rest}"
                           + (" with --trajectory" if args.trajectory else ""))
    route = str(args.trajectory) if args.trajectory else args.route
    config = SimConfig(seed=args.seed, route=route, seconds=args.seconds, workers=args.workers)
    if args.initial_rest is not None:
        config = dataclasses.replace(config, route_config=dataclasses.replace(config.route_config, initial_rest=args.initial_rest))
    root = simulate_sequence(config, args.out, args.format)
    print(root)
    return 0


def _default_oxford() -> Path:
    from ..sim.realism import default_oxford_scan

    path = default_oxford_scan()
    if path is None:
        raise DatasetError("no Oxford scan given and none found in the shared data (pass --oxford PNG)")
    return path


def run_compare(args: argparse.Namespace) -> int:
    from ..sim.realism import read_oxford_png, realism_figure, simulated_scan

    real = read_oxford_png(args.oxford or _default_oxford())
    sim = simulated_scan(args.sim, args.seed)
    print(realism_figure(real, sim, args.out))
    return 0
