"""Which pairs should measure the radar's own yaw before the first stop: a sweep.

Usage: ``python benchmarks/own_yaw_sweep.py SEQ [SEQ ...] [--every 1,2,4] [--max-rate 1,0.05,0.02,0.01] [--span 1,2,8]``

The default preset runs once per drive with the radar's own de-skewed yaw
measured on every pair the filter wants it for (``radar.own_yaw_every = 1``,
no limit on the turn); each setting then drops the pairs it would not have
measured (a pair's measurement does not depend on which others are
measured, so this is what the registration would have given) and the
filter runs again. Printed: t % / deg/100m per drive and setting, and the
mean over the drives. Meant for drives that start moving (``fdrio simulate
--initial-rest 0``): on a drive that starts parked no pair is measured and
every setting gives the same poses. ``--span K``: the default run again
with ``radar.own_yaw_span = K`` (each own yaw measured from the scan K
back, :meth:`fdrio.radar.deskewed_yaw.DeskewedYaw.measure`): whether a
longer baseline averages the measurement's systematic error down. README
("Presets and configuration") quotes the figures.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools

import numpy as np

from fdrio.config import FdrioConfig, RadarConfig
from fdrio.datasets.base import SequenceReader
from fdrio.datasets.registry import open_sequence
from fdrio.evaluation.kitti import default_step, evaluate_trajectory
from fdrio.pipeline.offline import refuse, run_offline
from fdrio.presets import DEFAULT_PRESET, apply_preset
from fdrio.radar.deskewed_yaw import own_yaw_wanted
from fdrio.radar.odometry import RadarMeasurement

Outputs = list[tuple[float, RadarMeasurement | None]]
#: a sweep's setting: ``(own_yaw_every, own_yaw_max_rate)``, or a span (``--span``)
Setting = tuple[int, float] | int


def kept(outputs: Outputs, radar: RadarConfig) -> Outputs:
    """``outputs`` with ``own_wz`` only on the pairs ``radar`` would measure
    (:func:`fdrio.radar.deskewed_yaw.own_yaw_wanted`, the registration's rule)."""
    return [
        (t, m if m is None or m.own_wz is None or own_yaw_wanted(radar, m, index) else dataclasses.replace(m, own_wz=None))
        for index, (t, m) in enumerate(outputs)
    ]


def over_span(reader: SequenceReader, config: FdrioConfig, span: int) -> Outputs:
    """The default's run of ``reader`` with its own yaw measured over ``span``
    scans (``radar.own_yaw_span``): the pipeline itself, not a re-fusion,
    since a span's measurement depends on the scans it reaches back to."""
    config = dataclasses.replace(config, radar=dataclasses.replace(config.radar, own_yaw_span=span))
    return run_offline(reader, config, progress=False).radar_outputs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("sequences", nargs="+")
    parser.add_argument("--every", default="1,2,4", help="own_yaw_every values, comma-separated")
    parser.add_argument("--max-rate", default="1,0.05,0.02,0.01", help="own_yaw_max_rate values (rad/s), comma-separated")
    parser.add_argument("--span", default="", help="also the default run with radar.own_yaw_span at these values, comma-separated")
    args = parser.parse_args()
    settings = list(itertools.product([int(v) for v in args.every.split(",")], [float(v) for v in args.max_rate.split(",")]))
    spans = [int(v) for v in args.span.split(",") if v]
    scores: dict[Setting, list[tuple[float, float]]] = {s: [] for s in settings + spans}
    for path in args.sequences:
        reader = open_sequence(path)
        gt, step = reader.ground_truth(), default_step(reader.format_name)
        config = apply_preset(FdrioConfig(), DEFAULT_PRESET)
        config.radar = dataclasses.replace(config.radar, own_yaw_every=1, own_yaw_max_rate=float("inf"))
        outputs = run_offline(reader, config, progress=False).radar_outputs
        fused = {
            (every, max_rate): kept(outputs, dataclasses.replace(config.radar, own_yaw_every=every, own_yaw_max_rate=max_rate))
            for every, max_rate in settings
        }
        fused.update({span: over_span(reader, apply_preset(FdrioConfig(), DEFAULT_PRESET), span) for span in spans})
        line = []
        for setting, pairs in fused.items():
            m = evaluate_trajectory(gt, refuse(reader, config, pairs).trajectory(), step=step)
            scores[setting].append((m.translation_error_percent, m.rotation_error_deg_per_100m))
            line.append(f"{label(setting)}: {m.translation_error_percent:.2f} / {m.rotation_error_deg_per_100m:.3f}")
        print(f"{reader.name}: " + " | ".join(line), flush=True)
    for setting, values in scores.items():
        t, r = np.mean(values, axis=0)
        print(f"mean of {len(values)}: {label(setting)}: {t:.3f} % / {r:.4f} deg/100m")


def label(setting: Setting) -> str:
    """How a setting of :func:`main` prints: ``(every, max_rate)`` or a span."""
    if isinstance(setting, tuple):
        every, max_rate = setting
        return f"every {every}, under {max_rate:g} rad/s"
    return f"radar.own_yaw_span = {setting}"


if __name__ == "__main__":
    main()
