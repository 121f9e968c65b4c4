"""Which pairs should measure the radar's own yaw before the first stop: a sweep.

Usage: ``python benchmarks/own_yaw_sweep.py SEQ [SEQ ...] [--every 1,2,4] [--max-rate 1,0.05,0.02,0.01] [--span 2,3]``

The default preset runs once per drive with the radar's own de-skewed yaw
measured on every pair the filter wants it for (``radar.own_yaw_every = 1``,
no limit on the turn); each setting then drops the pairs it would not have
measured (a pair's measurement does not depend on which others are
measured, so this is what the registration would have given) and the
filter runs again. Printed: t % / deg/100m per drive and setting, and the
mean over the drives. Meant for drives that start moving (``fdrio simulate
--initial-rest 0``): on a drive that starts parked no pair is measured and
every setting gives the same poses. ``--span K``: the default's pairs
again, each own yaw measured instead from the scan K pairs back to the
pair's last (around the gyro's turn over the K pairs, de-skewed at their
mean velocity): whether a longer baseline averages the measurement's
systematic error down. README ("Presets and configuration") quotes the
figures.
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
from fdrio.pipeline.offline import cart_resolution, refuse, run_offline
from fdrio.presets import DEFAULT_PRESET, apply_preset
from fdrio.radar.deskewed_yaw import DeskewedYaw, own_yaw_wanted
from fdrio.radar.odometry import RadarFrontEnd, RadarMeasurement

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


@dataclasses.dataclass(frozen=True)
class Span:
    """The pairs ``start`` to ``end`` (scan numbers) as one: from ``t0``,
    turned ``around`` (rad, the gyro's turn over them) at the body velocity
    ``velocity`` (their mean)."""

    start: int
    end: int
    t0: float
    around: float
    velocity: tuple[float, float, float]


def span_back(outputs: Outputs, index: int, span: int) -> Span | None:
    """The ``span`` pairs ending at scan ``index``, or None where one of them
    is missing, rejected or turned by the radar (no gyro turn to search around)."""
    pairs = [outputs[index - k][1] for k in range(span)] if index >= span else []
    if not pairs or any(m is None or not m.accepted or m.yaw_measured for m in pairs):
        return None
    t0, around = pairs[-1].t_prev, sum(m.registration.dyaw for m in pairs)
    velocity = (float(np.mean([m.vx for m in pairs])), float(np.mean([m.vy for m in pairs])), around / (pairs[0].t - t0))
    return Span(index - span, index, t0, around, velocity)


def over_span(reader: SequenceReader, config: FdrioConfig, outputs: Outputs, span: int) -> Outputs:
    """``outputs`` with every ``own_wz`` measured again over ``span`` pairs
    (:func:`span_back`; dropped where it finds none)."""
    front_end = RadarFrontEnd(config.radar, cart_resolution(config, reader.format_name))
    own_yaw, paths = DeskewedYaw(front_end), reader.scan_paths()
    again = list(outputs)
    for index, (t, m) in enumerate(outputs):
        if m is None or m.own_wz is None:
            continue
        pairs = span_back(outputs, index, span)
        own_wz = None
        if pairs is not None:
            earlier, later = (reader.read_scan(paths[k], front_end.reach) for k in (pairs.start, pairs.end))
            own_wz = own_yaw.turn(earlier, later, pairs.velocity, pairs.around) / (m.t - pairs.t0)
        again[index] = (t, dataclasses.replace(m, own_wz=own_wz))
    return again


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("sequences", nargs="+")
    parser.add_argument("--every", default="1,2,4", help="own_yaw_every values, comma-separated")
    parser.add_argument("--max-rate", default="1,0.05,0.02,0.01", help="own_yaw_max_rate values (rad/s), comma-separated")
    parser.add_argument("--span", default="", help="also the default's pairs with the own yaw over these many pairs, comma-separated")
    args = parser.parse_args()
    settings = list(itertools.product([int(v) for v in args.every.split(",")], [float(v) for v in args.max_rate.split(",")]))
    spans = [int(v) for v in args.span.split(",") if v]
    scores: dict[Setting, list[tuple[float, float]]] = {s: [] for s in settings + spans}
    for path in args.sequences:
        reader = open_sequence(path)
        gt, step = reader.ground_truth(), default_step(reader.format_name)
        config = apply_preset(FdrioConfig(), DEFAULT_PRESET)
        default_radar = config.radar
        config.radar = dataclasses.replace(default_radar, own_yaw_every=1, own_yaw_max_rate=float("inf"))
        outputs = run_offline(reader, config, progress=False).radar_outputs
        fused = {
            (every, max_rate): kept(outputs, dataclasses.replace(config.radar, own_yaw_every=every, own_yaw_max_rate=max_rate))
            for every, max_rate in settings
        }
        default_pairs = kept(outputs, default_radar)
        fused.update({span: over_span(reader, config, default_pairs, span) for span in spans})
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
    return f"the default's pairs over {setting} pairs"


if __name__ == "__main__":
    main()
