"""Arguments shared by the commands that run the method (run, ablation, demo, up)."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..config import ConfigError, FdrioConfig, load_config, validate
from ..datasets.base import SequenceReader
from ..presets import DEFAULT_PRESET, PRESETS, apply_preset

FORMATS = ("auto", "boreas", "mulran", "oxford")


def add_sequence_arguments(parser: argparse.ArgumentParser, *, required: bool = True) -> None:
    """PATH, --format and --strict."""
    parser.add_argument("path", type=Path, nargs=None if required else "?", metavar="PATH",
                        help="sequence folder as the dataset ships it")
    parser.add_argument("--format", choices=FORMATS, default="auto",
                        help="dataset layout (default: detected from the folder)")
    parser.add_argument("--strict", action="store_true",
                        help="stop at the first bad input file instead of skipping and counting it")


def add_config_arguments(parser: argparse.ArgumentParser) -> None:
    """--preset, --config and --skip."""
    parser.add_argument("--preset", choices=sorted(PRESETS), default=DEFAULT_PRESET,
                        help=f"named configuration (default: {DEFAULT_PRESET}, the paper's exactly)")
    parser.add_argument("--config", type=Path, metavar="FILE",
                        help="TOML file overriding the preset (sections [radar], [kalman], [stream])")
    parser.add_argument("--skip", type=int, metavar="N",
                        help="use every N-th radar scan (the paper uses 2 on Boreas)")


def config_from_args(args: argparse.Namespace) -> FdrioConfig:
    """The preset, then the file, then the command-line overrides."""
    config = load_config(args.config, base=apply_preset(FdrioConfig(), args.preset))
    if getattr(args, "skip", None) is not None:
        config.radar.skip = args.skip
    try:
        validate(config)
    except ConfigError as err:
        raise ConfigError(f"--skip: {err}") from None
    return config


def open_from_args(args: argparse.Namespace) -> SequenceReader:
    """The sequence reader for PATH / --format / --strict."""
    from ..datasets.registry import open_sequence

    return open_sequence(args.path, args.format, strict=args.strict)
