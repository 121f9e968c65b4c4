"""``fdrio service NAME``: run one streaming service (docker compose, systemd, ``fdrio up``).

Every service takes the same configuration and transport options, so a
deployment starts each box the same way::

    fdrio service radar_odometry --config fdrio.toml --zenoh-config peer.json5
    fdrio service replay /data/boreas-2021-08-05-13-34 --rate 1
    fdrio service logger --out logs/run.mcap     (the logger's own options)
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from ..bus import BusError, add_bus_arguments, settings_from_args
from ..config import FdrioConfig, load_config, validate

SERVICES = ("replay", "radar_odometry", "fusion", "logger")


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("service", help="run one streaming service (replay, radar_odometry, fusion, logger)")
    names = parser.add_subparsers(dest="service", metavar="NAME", required=True)
    for name in SERVICES[:3]:
        sub = names.add_parser(name, help=f"the {name} service")
        sub.add_argument("--config", type=Path, default=None, help="fdrio TOML configuration (default: the paper's)")
        sub.add_argument("--vehicle", default=None, help="key namespace fdrio/<vehicle>/ (overrides stream.vehicle)")
        sub.add_argument("--mode", choices=("lossless", "live"), default=None, help="delivery mode (overrides stream.mode)")
        add_bus_arguments(sub)
        if name == "replay":
            sub.add_argument("sequence", type=Path, help="sequence folder (any dataset the readers support)")
            sub.add_argument("--rate", type=float, default=None, help="1 real time, k x real time, 0 as fast as consumed")
            sub.add_argument("--wait-for", default=None, help="comma-separated services to wait for (default: radar_odometry,fusion,logger)")
        sub.set_defaults(func=run)
    from ..services.logger import add_arguments as add_logger_arguments

    logger = names.add_parser("logger", help="the MCAP logger")
    add_logger_arguments(logger)
    logger.set_defaults(func=run)


def with_stream_overrides(config: FdrioConfig, **overrides: object) -> FdrioConfig:
    """``config`` with the command line's stream options (those not None) applied."""
    config.stream = dataclasses.replace(config.stream, **{k: v for k, v in overrides.items() if v is not None})
    validate(config)
    return config


def run(args: argparse.Namespace) -> int:
    """Run the service; a transport failure is a one-line error and exit status 1."""
    try:
        return _run(args)
    except BusError as err:
        print(f"fdrio service {args.service}: error: {err}", file=sys.stderr)
        return 1


def _run(args: argparse.Namespace) -> int:
    if args.service == "logger":
        from ..services import logger

        return logger.run(args)
    config = with_stream_overrides(load_config(args.config), vehicle=args.vehicle, mode=args.mode, rate=getattr(args, "rate", None))
    settings = settings_from_args(args)
    if args.service == "replay":
        from ..services import replay

        wait_for = tuple(n for n in args.wait_for.split(",") if n) if args.wait_for is not None else replay.CONSUMERS
        return replay.run(config, settings, args.sequence, wait_for=wait_for)
    if args.service == "radar_odometry":
        from ..services import radar_odometry

        return radar_odometry.run(config, settings)
    from ..services import fusion

    return fusion.run(config, settings)
