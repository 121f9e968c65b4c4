"""Arguments shared by the commands that run the method (run, ablation, demo, up)."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..config import ConfigError, FdrioConfig, config_from_dict, read_config_file, validate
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


def add_config_arguments(parser: argparse.ArgumentParser, default_preset: str = DEFAULT_PRESET) -> None:
    """--preset, --config and --skip; ``default_preset`` is the command's own
    (kept apart from --preset so that a preset in the file can replace it)."""
    parser.add_argument("--preset", choices=sorted(PRESETS), default=None,
                        help=f"named configuration (default: {default_preset}, the best measured; 'paper' reproduces the "
                        "paper's exact configuration; a preset named in the --config file replaces it)")
    parser.add_argument("--config", type=Path, metavar="FILE",
                        help="TOML file overriding the preset (sections [radar], [kalman], [stream]; may name its own preset)")
    parser.add_argument("--skip", type=int, metavar="N",
                        help="use every N-th radar scan (the paper uses 2 on Boreas)")
    parser.set_defaults(default_preset=default_preset)


def config_from_args(args: argparse.Namespace) -> FdrioConfig:
    """The configuration, lowest precedence first: the defaults; the preset
    (the file's ``preset =`` if it names one, else --preset, else the
    command's default); the file's keys; the command-line flags.

    A --preset that contradicts the file's preset is an error, not a silent
    choice. ``args.preset`` is set to the preset used, for the commands that
    print or record it."""
    data = read_config_file(args.config) if args.config is not None else {}
    in_file = data.get("preset")
    if args.preset is not None and in_file is not None and in_file != args.preset:
        raise ConfigError(f"--preset {args.preset} contradicts preset = {in_file!r} in {args.config}: give one of them")
    command_preset = args.preset or args.default_preset
    config = config_from_dict(data, str(args.config), base=apply_preset(FdrioConfig(), command_preset))
    args.preset = in_file if in_file is not None else command_preset  # a valid name: config_from_dict checked it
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
