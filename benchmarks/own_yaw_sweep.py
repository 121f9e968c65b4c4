"""Which pairs should measure the radar's own yaw before the first stop: a sweep.

Usage: ``python benchmarks/own_yaw_sweep.py SEQ [SEQ ...] [--every 1,2,4] [--max-rate 1,0.05,0.02,0.01] [--span 1,2,8]``

Each setting is the default preset with ``radar.own_yaw_every``,
``radar.own_yaw_max_rate`` or (``--span K``) ``radar.own_yaw_span``
changed, run whole, as ``fdrio run --config`` runs it. Why not one run
measuring every pair, re-fused with the pairs a setting would not measure
dropped (as this script did before): since the span (``own_yaw_span`` 8 by
default) a pair is measured only where the gyro's turn over the whole span
is slow enough, a rule of the registration that the re-fusion did not
apply, so its every-fourth column read 0.56 % / 0.139 deg/100m on Boreas
seed 17 where ``fdrio run`` reads 0.26 / 0.057. Running the pipeline keeps
every rule where it lives. Printed: t % / deg/100m per drive and setting,
and the mean over the drives. Meant for drives that start moving
(``fdrio simulate --initial-rest 0``): on a drive that starts parked no
pair is measured and every setting gives the same poses. README
("Presets and configuration") quotes the figures.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools

import numpy as np

from fdrio.config import FdrioConfig
from fdrio.datasets.registry import open_sequence
from fdrio.evaluation.kitti import default_step, evaluate_trajectory
from fdrio.pipeline.offline import run_offline
from fdrio.presets import DEFAULT_PRESET, apply_preset

#: a sweep's setting: the ``radar`` fields it changes in the default preset
Setting = tuple[tuple[str, float], ...]


def configured(setting: Setting) -> FdrioConfig:
    """The default preset with the setting's ``radar`` fields."""
    config = apply_preset(FdrioConfig(), DEFAULT_PRESET)
    config.radar = dataclasses.replace(config.radar, **dict(setting))
    return config


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("sequences", nargs="+")
    parser.add_argument("--every", default="1,2,4", help="own_yaw_every values, comma-separated")
    parser.add_argument("--max-rate", default="1,0.05,0.02,0.01", help="own_yaw_max_rate values (rad/s), comma-separated")
    parser.add_argument("--span", default="", help="also the default run with radar.own_yaw_span at these values, comma-separated")
    args = parser.parse_args()
    settings: list[Setting] = [
        (("own_yaw_every", int(every)), ("own_yaw_max_rate", float(rate)))
        for every, rate in itertools.product(args.every.split(","), args.max_rate.split(","))
    ] + [(("own_yaw_span", int(v)),) for v in args.span.split(",") if v]
    scores: dict[Setting, list[tuple[float, float]]] = {s: [] for s in settings}
    for path in args.sequences:
        reader = open_sequence(path)
        gt, step = reader.ground_truth(), default_step(reader.format_name)
        line = []
        for setting in settings:
            m = evaluate_trajectory(gt, run_offline(reader, configured(setting), progress=False).trajectory, step=step)
            scores[setting].append((m.translation_error_percent, m.rotation_error_deg_per_100m))
            line.append(f"{label(setting)}: {m.translation_error_percent:.2f} / {m.rotation_error_deg_per_100m:.3f}")
        print(f"{reader.name}: " + " | ".join(line), flush=True)
    for setting, values in scores.items():
        t, r = np.mean(values, axis=0)
        print(f"mean of {len(values)}: {label(setting)}: {t:.3f} % / {r:.4f} deg/100m")


def label(setting: Setting) -> str:
    """How a setting prints: its fields as the TOML's ``[radar]`` section would set them."""
    return ", ".join(f"{name} = {value:g}" for name, value in setting)


if __name__ == "__main__":
    main()
