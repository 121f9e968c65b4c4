"""``fdrio router``: a zenoh router for a site, from the fdrio install alone.

Why: with several vehicles (or tools that attach to the bus) the services run
as clients of one router per site (``deploy/zenoh/client.json5``), and the
Python zenoh package opens router sessions too, so no separate ``zenohd``
build is needed. Runs until SIGINT or SIGTERM::

    fdrio router --zenoh-config deploy/zenoh/router.json5
    fdrio router --listen tcp/0.0.0.0:7447
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..bus import DEFAULT_PORT, BusError, BusSettings, run_router, stop_on_signals


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("router", help="run a zenoh router (the hub of a site's vehicles)")
    parser.add_argument("--zenoh-config", type=Path, default=None, metavar="FILE", help="router json5 file (deploy/zenoh/router.json5)")
    parser.add_argument(
        "--listen", action="append", default=[], metavar="ENDPOINT",
        help=f"endpoint to listen on without a file (repeatable; default tcp/127.0.0.1:{DEFAULT_PORT})",
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    settings = BusSettings(listen=tuple(args.listen) or (f"tcp/127.0.0.1:{DEFAULT_PORT}",), connect=(), zenoh_config=args.zenoh_config)
    stop = stop_on_signals()
    try:
        run_router(settings, stop)
    except BusError as err:
        print(f"fdrio router: error: {err}", file=sys.stderr)
        return 1
    return 0
