"""Named configurations: the paper's exactly, and ours with the refinements on.

Why presets: the paper's configuration must stay reproducible with one word,
while a user wants the best measured configuration without learning a dozen
switches. A preset is applied first; a ``--config`` file then overrides it.
"""

from __future__ import annotations

import dataclasses
from typing import Callable

from .config import FdrioConfig
from .radar.odometry import refined_radar_config


def _paper(config: FdrioConfig) -> FdrioConfig:
    return config


def _refined(config: FdrioConfig) -> FdrioConfig:
    """The small-angle and sub-pixel fixes of the radar front end; a gyro bias
    estimated on line (a 6th state), made observable at every stop by the
    zero-rate update; the rotating-frame term that keeps the centripetal
    acceleration out of the lateral velocity."""
    config.radar = refined_radar_config(config.radar)
    config.kalman = dataclasses.replace(
        config.kalman,
        estimate_gyro_bias=True,
        stationary_speed=0.05,
        rotating_frame=True,
    )
    return config


PRESETS: dict[str, Callable[[FdrioConfig], FdrioConfig]] = {
    "paper": _paper,
    "refined": _refined,
}

#: what ``fdrio run`` uses when no preset is named
DEFAULT_PRESET = "paper"


def apply_preset(config: FdrioConfig, name: str) -> FdrioConfig:
    """Switch ``config`` to the named preset (``paper`` changes nothing)."""
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r} (known: {', '.join(PRESETS)})")
    return PRESETS[name](config)
