"""How far the radar's own de-skewed yaw is off, and what the Doppler shift and the beam width do to it.

Usage:
``python benchmarks/own_yaw_error.py SEQ [SEQ ...] [--doppler-beta B] [--centrings N] [--by-acceleration] [--by-speed]``
``python benchmarks/own_yaw_error.py --doppler-pairs OUT [--seed S] [--seconds T]``
``python benchmarks/own_yaw_error.py --cost SEQ``
``python benchmarks/own_yaw_error.py --beam-pairs OUT [--seed S] [--seconds T] [--format F] [--narrow-beam W]``

The first form runs the default preset on each drive with the radar's own
yaw (:mod:`fdrio.radar.deskewed_yaw`) measured on every pair the filter
wants it for (``radar.own_yaw_every = 1``; the straight-road rule kept) and
prints its error against the ground truth: mean, its standard error, and
median, in 1e-3 rad/s. ``--doppler-beta`` and ``--centrings`` set
``radar.doppler_beta`` and ``radar.own_yaw_centrings``; ``--by-acceleration``
adds the error over the pairs where the ground truth slows down, speeds
up (by over 0.5 m/s^2) and neither, ``--by-speed`` over the ground truth's
mean speed bins (the distance a sweep travels, which the de-skew undoes,
grows with it). Meant for drives that
start moving (``fdrio simulate --initial-rest 0``): only they are measured.
This is a diagnosis: it reads the ground truth, which no estimator does.

The second form checks the Doppler step without the ground truth's turn:
the simulator renders one moving-start drive twice into OUT, with its
Doppler shift and without, and every moving pair's own yaw is compared
between the two renderings, paired by time (same scene, same speckle
draws): with the shift left in (``doppler_beta = 0``) and undone (the
scans' own constant). README ("Presets and configuration") quotes both.

``--beam-pairs``: the same for the antenna's beam width: one drive rendered
with the simulator's beam (1.8 degrees one way) and with a narrow one
(``--narrow-beam``, 0.3), each own yaw's error against the ground truth,
and the paired difference. README ("Known limitations") quotes it.

``--cost``: what the measurement costs, in CPU time of ``fdrio run`` with
one worker (so that nothing else shares the process clock): the default
on the drive without the radar's own yaw, with one parabola and with two,
twice each, alternating (the machine's speed drifts), and the extra CPU
per measured pair.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np

from fdrio.config import FdrioConfig
from fdrio.datasets.base import PoseSeries
from fdrio.datasets.registry import open_sequence
from fdrio.geometry import interpolate_poses, wrap_angle
from fdrio.pipeline.offline import run_offline
from fdrio.presets import DEFAULT_PRESET, apply_preset
from fdrio.sim.config import RenderConfig, RouteConfig, SimConfig
from fdrio.sim.sequence import simulate_sequence

#: what the radar's own yaw was measured as on one drive: pair end time -> (pair start time, rad/s)
OwnYaw = dict[float, tuple[float, float]]


def own_yaw(path: str | Path, doppler_beta: float | None = None, centrings: int | None = None) -> OwnYaw:
    """The radar's own yaw rate on every pair of ``path`` the default's filter wanted it for."""
    config = apply_preset(FdrioConfig(), DEFAULT_PRESET)
    radar = dataclasses.replace(config.radar, own_yaw_every=1, doppler_beta=doppler_beta)
    config.radar = radar if centrings is None else dataclasses.replace(radar, own_yaw_centrings=centrings)
    outputs = run_offline(open_sequence(path), config, progress=False).radar_outputs
    return {round(m.t, 6): (m.t_prev, float(m.own_wz)) for _, m in outputs if m is not None and m.own_wz is not None}


#: ground-truth acceleration bins of ``--by-acceleration``, m/s^2
ACCELERATION_BINS = (("slowing down", -np.inf, -0.5), ("between", -0.5, 0.5), ("speeding up", 0.5, np.inf))
#: ground-truth mean-speed bins of ``--by-speed``, m/s
SPEED_BINS = (("under 5 m/s", 0.0, 5.0), ("5 to 10 m/s", 5.0, 10.0), ("10 to 15 m/s", 10.0, 15.0), ("over 15 m/s", 15.0, np.inf))


def error_against_truth(
    path: str, doppler_beta: float | None, centrings: int | None, by_acceleration: bool = False, by_speed: bool = False
) -> str:
    """The own yaw's error against the ground truth's turn over each
    measured pair: one line, and with ``by_acceleration`` one more per
    :data:`ACCELERATION_BINS` bin of the ground truth's acceleration over
    the pair (both scans are de-skewed at the pair's mean velocity, so a
    car that speeds up swept them at others), with ``by_speed`` one per
    :data:`SPEED_BINS` bin of its mean speed over the pair."""
    return errors_line(path, own_yaw(path, doppler_beta, centrings), by_acceleration, by_speed)


def errors_line(path: str, measured: OwnYaw, by_acceleration: bool = False, by_speed: bool = False) -> str:
    """:func:`error_against_truth` for an own yaw already measured on ``path``."""
    gt = open_sequence(path).ground_truth()
    if gt is None:
        raise SystemExit(f"{path}: needs ground truth")
    if not measured:
        return f"{path}: no pair measured (a drive that starts parked?)"
    ends = np.array(sorted(measured))
    starts = np.array([measured[t][0] for t in ends])
    _, _, later = interpolate_poses(gt.t, gt.x, gt.y, gt.yaw, ends)
    _, _, earlier = interpolate_poses(gt.t, gt.x, gt.y, gt.yaw, starts)
    errors = np.array([measured[t][1] for t in ends]) - wrap_angle(later - earlier) / (ends - starts)
    lines = [f"{path}: " + summary(errors)]
    if by_acceleration:
        acceleration = (speed_at(gt, ends) - speed_at(gt, starts)) / (ends - starts)
        lines += binned(errors, acceleration, ACCELERATION_BINS, "m/s^2")
    if by_speed:
        lines += binned(errors, 0.5 * (speed_at(gt, ends) + speed_at(gt, starts)), SPEED_BINS, "m/s")
    return "\n".join(lines)


def binned(errors: np.ndarray, values: np.ndarray, bins: tuple[tuple[str, float, float], ...], unit: str) -> list[str]:
    """One :func:`summary` line per ``(label, low, high)`` bin of ``values``."""
    return [f"  {label} ({low:+g} to {high:+g} {unit}): " + summary(errors[(values >= low) & (values < high)]) for label, low, high in bins]


def speed_at(gt: PoseSeries, t: np.ndarray, half_window: float = 0.05) -> np.ndarray:
    """The ground truth's speed (m/s) at times ``t``, from its poses ``half_window`` s either side."""
    x0, y0, _ = interpolate_poses(gt.t, gt.x, gt.y, gt.yaw, t - half_window)
    x1, y1, _ = interpolate_poses(gt.t, gt.x, gt.y, gt.yaw, t + half_window)
    return np.hypot(x1 - x0, y1 - y0) / (2.0 * half_window)


def summary(errors: np.ndarray) -> str:
    """Mean +- standard error and median of ``errors`` (rad/s), in 1e-3 rad/s."""
    e = errors * 1e3
    if e.size == 0:
        return "no pairs"
    return f"{e.size} pairs: mean {e.mean():+.3f} +- {e.std() / np.sqrt(max(1, e.size)):.3f}, median {np.median(e):+.3f} (1e-3 rad/s)"


def rendered(out: Path, seed: int, seconds: float, renders: dict[str, RenderConfig], fmt: str = "boreas") -> dict[str, Path]:
    """One moving-start drive rendered once per sensor model of ``renders``
    into ``out / label``: the same route, world and random draws, so that
    the own yaws of two renderings pair up by time."""
    route = RouteConfig(initial_rest=0.0)
    return {
        label: simulate_sequence(SimConfig(seed=seed, seconds=seconds, route_config=route, render=render), out / label, fmt)
        for label, render in renders.items()
    }


def paired_difference(measured: OwnYaw, reference: OwnYaw) -> str:
    """:func:`summary` of ``measured`` minus ``reference`` over the pairs both measured."""
    common = sorted(set(measured) & set(reference))
    return summary(np.array([measured[t][1] - reference[t][1] for t in common]))


def doppler_pairs(out: Path, seed: int, seconds: float) -> None:
    """Render one moving-start drive with and without Doppler, print the paired differences."""
    beta = RenderConfig().doppler_beta
    drives = rendered(out, seed, seconds, {f"doppler-{beta:g}": RenderConfig(doppler_beta=beta), "doppler-0": RenderConfig(doppler_beta=0.0)})
    reference = own_yaw(drives["doppler-0"], doppler_beta=0.0)
    for label, undo in (("left in", 0.0), ("undone", None)):
        measured = own_yaw(drives[f"doppler-{beta:g}"], doppler_beta=undo)
        print(f"seed {seed}, {seconds:g} s, Doppler {label}: own yaw minus the Doppler-free rendering's, " + paired_difference(measured, reference))


def beam_pairs(out: Path, seed: int, seconds: float, fmt: str, narrow: float) -> None:
    """Render one moving-start drive with the simulator's antenna beam and
    with a ``narrow`` one (degrees), and print each own yaw's error against
    the ground truth and their paired difference: how much of the error the
    beam's width makes (a reflector's echo is an arc the beam's width long,
    whose orientation turns with the bearing between the two scans)."""
    wide = RenderConfig().beam_width_deg
    drives = rendered(out, seed, seconds, {f"beam-{wide:g}": RenderConfig(), f"beam-{narrow:g}": RenderConfig(beam_width_deg=narrow)}, fmt)
    measured = {label: own_yaw(path) for label, path in drives.items()}
    for label, path in drives.items():
        print(f"seed {seed} ({fmt}), {seconds:g} s, {label} degrees: " + errors_line(str(path), measured[label]))
    print(f"seed {seed} ({fmt}): beam {narrow:g} minus beam {wide:g} degrees, " + paired_difference(measured[f"beam-{narrow:g}"], measured[f"beam-{wide:g}"]))


def cost(path: str) -> None:
    """Print the CPU time of the default with no own yaw, one parabola and two, twice each."""
    reader = open_sequence(path)
    settings = {"no own yaw": ({}, {"radar_yaw_until_stop": False}), "one parabola": ({"own_yaw_centrings": 1}, {}), "two parabolas": ({}, {})}
    for _ in range(2):
        without = 0.0
        for label, (radar, kalman) in settings.items():
            config = apply_preset(FdrioConfig(), DEFAULT_PRESET)
            config.radar, config.kalman = dataclasses.replace(config.radar, **radar), dataclasses.replace(config.kalman, **kalman)
            started = time.process_time()
            run = run_offline(reader, config, workers=1, progress=False)
            seconds = time.process_time() - started
            measured = sum(1 for _, m in run.radar_outputs if m is not None and m.own_wz is not None)
            without = seconds if not measured else without
            extra = f", {(seconds - without) / measured * 1e3:.1f} ms more a measured pair" if measured else ""
            print(f"{path}: {label}: {seconds:.2f} s CPU, {seconds / run.n_scans * 1e3:.1f} ms a scan, {measured} pairs measured{extra}", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("sequences", nargs="*")
    parser.add_argument("--doppler-beta", type=float, default=None, help="radar.doppler_beta (default: the scans' own)")
    parser.add_argument("--centrings", type=int, default=None, help="radar.own_yaw_centrings (default: the preset's)")
    parser.add_argument("--doppler-pairs", type=Path, metavar="OUT", help="simulate one drive with and without Doppler into OUT and compare")
    parser.add_argument("--beam-pairs", type=Path, metavar="OUT", help="simulate one drive with the default and a narrow beam into OUT and compare")
    parser.add_argument("--narrow-beam", type=float, default=0.3, help="--beam-pairs: the narrow beam's one-way width, degrees")
    parser.add_argument("--format", default="boreas", choices=("boreas", "mulran"), help="--beam-pairs: the layout to render")
    parser.add_argument("--seed", type=int, default=17)
    parser.add_argument("--seconds", type=float, default=80.0)
    parser.add_argument("--cost", action="store_true", help="time the measurement on the drives instead")
    parser.add_argument("--by-acceleration", action="store_true", help="also the error binned by the ground truth's acceleration")
    parser.add_argument("--by-speed", action="store_true", help="also the error binned by the ground truth's mean speed")
    args = parser.parse_args()
    if not args.sequences and not args.doppler_pairs and not args.beam_pairs:
        parser.error("give drives, or --doppler-pairs OUT, or --beam-pairs OUT")
    if args.doppler_pairs:
        doppler_pairs(args.doppler_pairs, args.seed, args.seconds)
    if args.beam_pairs:
        if not 0 < args.narrow_beam != RenderConfig().beam_width_deg:
            parser.error(f"--narrow-beam must be positive and differ from the simulator's {RenderConfig().beam_width_deg:g} degrees")
        beam_pairs(args.beam_pairs, args.seed, args.seconds, args.format, args.narrow_beam)
    for path in args.sequences:
        if args.cost:
            cost(path)
        else:
            print(error_against_truth(path, args.doppler_beta, args.centrings, args.by_acceleration, args.by_speed), flush=True)


if __name__ == "__main__":
    main()
