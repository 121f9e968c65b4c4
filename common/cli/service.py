"""``fdrio service NAME``: run one streaming service (docker compose, systemd, ``fdrio up``).

Every service takes the same configuration and transport options, so a
deployment starts each box the same way::

    fdrio service radar_odometry --config fdrio.toml --zenoh-config peer.json5
    fdrio service replay /data/boreas-2021-08-05-13-34 --rate 1
    fdrio service logger --out logs/run.mcap     (the logger's own options)
    fdrio service ros2_bridge --domain 0         (FD-RIO as a ROS 2 node over rmw_zenoh)
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import signal
import sys
from pathlib import Path

from ..bus import BusError, add_bus_arguments, settings_from_args
from ..config import FdrioConfig, load_config, validate
from ..supervise import PARENT_PID_ENV, exit_with_parent

SERVICES = ("replay", "radar_odometry", "fusion", "logger")
#: services that are not part of a run's pipeline (``fdrio up`` does not start them)
EXTRA_SERVICES = ("ros2_bridge",)


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("service", help="run one streaming service (replay, radar_odometry, fusion, logger, ros2_bridge)")
    names = parser.add_subparsers(dest="service", metavar="NAME", required=True)
    for name in (*SERVICES[:3], *EXTRA_SERVICES):
        sub = names.add_parser(name, help=f"the {name} service")
        sub.add_argument("--config", type=Path, default=None, help="fdrio TOML configuration (default: the paper's)")
        sub.add_argument("--vehicle", default=None, help="key namespace fdrio/<vehicle>/ (overrides stream.vehicle)")
        sub.add_argument("--mode", choices=("lossless", "live"), default=None, help="delivery mode (overrides stream.mode)")
        add_bus_arguments(sub)
        if name == "replay":
            sub.add_argument("sequence", type=Path, help="sequence folder (any dataset the readers support)")
            sub.add_argument("--rate", type=float, default=None, help="1 real time, k x real time, 0 as fast as consumed")
            sub.add_argument("--wait-for", default=None, help="comma-separated services to wait for (default: radar_odometry,fusion,logger)")
        if name == "ros2_bridge":
            sub.add_argument("--domain", type=int, default=None, help="ROS_DOMAIN_ID (default: $ROS_DOMAIN_ID, else 0)")
            sub.add_argument("--odom-topic", default="/fdrio/odom", help="ROS 2 topic of the fused odometry")
            sub.add_argument("--imu-topic", default="/imu", help="ROS 2 sensor_msgs/msg/Imu topic fed into FD-RIO ('' for none)")
            sub.add_argument("--static-period", type=float, default=1.0, help="seconds between repeats of /tf_static")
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
    if parent := os.environ.get(PARENT_PID_ENV):
        exit_with_parent(int(parent), signal.SIGTERM)  # never outlive `fdrio up`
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
    if args.service == "ros2_bridge":
        from ..services import ros2_bridge

        domain = args.domain if args.domain is not None else int(os.environ.get("ROS_DOMAIN_ID") or 0)
        return ros2_bridge.run(
            config, settings, domain=domain, odom_topic=args.odom_topic, imu_topic=args.imu_topic,
            static_period=args.static_period,
        )
    from ..services import fusion

    return fusion.run(config, settings)
