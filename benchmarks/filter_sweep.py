"""One Kalman setting swept over drives, the filter alone: which value the drives' mean prefers.

Usage: ``python benchmarks/filter_sweep.py NAME V[,V...] SEQ [SEQ ...]``

NAME is a float or a true/false field of ``[kalman]`` (``gyro_bias_noise``,
``stationary_rate_noise``, ``stationary_hold_at_start``, ...), or one float
of a tuple field (``radar_noise[2]``: the yaw-rate noise, which on drives
with an IMU only the radar's own yaw before the first stop is fused at).
The default preset's registrations run once
per drive; only the filter runs again for each value
(:func:`fdrio.pipeline.offline.refuse`), so a sweep costs seconds per value.
Printed: the KITTI drift of each value on each drive beside the gyro + radar
baseline's, the mean over the drives, and on how many drives each value
beats the baseline on both numbers. README ("Noise figures") quotes it.
Choose by the mean of many drives, never by one.
"""

from __future__ import annotations

import argparse
import dataclasses
import re

import numpy as np

from fdrio.baselines.gyro_radar import run_gyro_radar
from fdrio.config import FdrioConfig
from fdrio.datasets.registry import open_sequence
from fdrio.evaluation.kitti import default_step, evaluate_trajectory
from fdrio.pipeline.offline import refuse, run_offline
from fdrio.presets import DEFAULT_PRESET, apply_preset

BASELINE = "baseline"


def _field_and_index(name: str) -> tuple[str, int | None]:
    """``"radar_noise[2]"`` -> ("radar_noise", 2); a plain name -> (name, None)."""
    match = re.fullmatch(r"(\w+)\[(\d+)\]", name)
    return (match.group(1), int(match.group(2))) if match else (name, None)


def setting_type(name: str) -> type:
    """float or bool: the type of the default preset's ``kalman.<name>``
    (SystemExit for any other setting)."""
    field, index = _field_and_index(name)
    value = getattr(apply_preset(FdrioConfig(), DEFAULT_PRESET).kalman, field, None)
    if index is not None:
        value = value[index] if isinstance(value, tuple) and index < len(value) else None
    if isinstance(value, (bool, float)):
        return type(value)
    raise SystemExit(f"kalman.{name} is not a float or true/false setting of the default preset")


def with_setting(config: FdrioConfig, name: str, value: float | bool) -> FdrioConfig:
    """``config`` with ``kalman.<name>`` (or the tuple element it names) at ``value``."""
    field, index = _field_and_index(name)
    if index is not None:
        items = list(getattr(config.kalman, field))
        items[index] = value
        value = tuple(items)
    return dataclasses.replace(config, kalman=dataclasses.replace(config.kalman, **{field: value}))


def parse_values(text: str, kind: type) -> list[float | bool]:
    """The comma-separated values of a setting of type ``kind``."""
    if kind is float:
        return [float(v) for v in text.split(",")]
    words = {"true": True, "false": False}
    if any(v not in words for v in text.lower().split(",")):
        raise SystemExit(f"values of a true/false setting must be true or false, got {text!r}")
    return [words[v] for v in text.lower().split(",")]


def label(value: float | bool) -> str:
    return str(value).lower() if isinstance(value, bool) else f"{value:g}"


def sweep(path: str, name: str, values: list[float | bool]) -> dict[str, tuple[float, float]]:
    """(t %, deg/100m) of the default with ``kalman.<name>`` at each value, and of the baseline."""
    kind = setting_type(name)
    if any(type(value) is not kind for value in values):
        raise SystemExit(f"kalman.{name} takes {kind.__name__} values, got {values!r}")
    reader = open_sequence(path)
    gt, step = reader.ground_truth(), default_step(reader.format_name)
    if gt is None:
        raise SystemExit(f"{path}: needs ground truth")
    config = apply_preset(FdrioConfig(), DEFAULT_PRESET)
    outputs = run_offline(reader, config, progress=False).radar_outputs
    drift = {}
    for value in values:
        metrics = evaluate_trajectory(gt, refuse(reader, with_setting(config, name, value), outputs).trajectory(), step=step)
        drift[label(value)] = (metrics.translation_error_percent, metrics.rotation_error_deg_per_100m)
    metrics = evaluate_trajectory(gt, run_gyro_radar(reader).poses, step=step)
    drift[BASELINE] = (metrics.translation_error_percent, metrics.rotation_error_deg_per_100m)
    return drift


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("name", help="a float or true/false field of [kalman], or FIELD[i] of a tuple field")
    parser.add_argument("values", help="comma-separated values")
    parser.add_argument("sequences", nargs="+")
    args = parser.parse_args()
    values = parse_values(args.values, setting_type(args.name))
    rows = {}
    for path in args.sequences:
        rows[path] = sweep(path, args.name, values)
        print(f"{path}: " + "  ".join(f"{k} {t:.2f} / {r:.3f}" for k, (t, r) in rows[path].items()), flush=True)
    columns = list(next(iter(rows.values())))
    print("mean: " + "  ".join(
        f"{k} {np.mean([row[k][0] for row in rows.values()]):.3f} / {np.mean([row[k][1] for row in rows.values()]):.4f}" for k in columns
    ))
    wins = {k: sum(row[k][0] < row[BASELINE][0] and row[k][1] < row[BASELINE][1] for row in rows.values()) for k in columns if k != BASELINE}
    print(f"beats the baseline on both numbers, of {len(rows)} drives: " + ", ".join(f"{k} {n}" for k, n in wins.items()))


if __name__ == "__main__":
    main()
