"""Why the radar's own yaw does not teach the filter its gyro bias: the
radar's rotation error against the ground truth, on straight road.

Usage: ``python benchmarks/radar_yaw_error.py SEQ [SEQ ...] [--span N] [--every K] [--deskew] [--fuse S,S,...]``

For every K-th scan k (default 8), the radar's own rotation (the default
preset's front end, no gyro prior) between scans k-1 and k-1+N (default
N = 1, a pair) is compared with the ground truth's turn over the same
times. Printed per drive: the mean and spread of the error over the
windows where the car moves (over 1 m) and turns less than 2 degrees, and
what the radar and the gyro together would say the bias is there
((gyro turn - radar turn) / time) beside what the ground truth says. A
bias estimate needs an error mean far below 1e-4 rad/s times the window;
README ("Presets and configuration", the gyro bias) quotes these figures.

``--deskew``: both scans de-skewed at the pair's own velocity first
(``radar.motion_compensation``). This is a diagnosis: it reads the ground
truth, which no estimator here does.

``--fuse S,...``: the test of the lever itself, no ground truth in the
estimator. The default preset runs once as it is (its pairs turned by the
gyro) and once with the radar's own rotation, de-skewed; the filter is then
run again on the first run's pairs with the second's yaw fused as a radar
measurement of the yaw rate, at each yaw noise S (rad/s): the bias becomes
observable while moving. Printed: the KITTI drift of the default and of each
S, beside the gyro + radar baseline's.
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from fdrio.baselines.gyro_radar import run_gyro_radar
from fdrio.config import FdrioConfig
from fdrio.datasets.base import PoseSeries, SequenceReader
from fdrio.datasets.registry import decode_scan, open_sequence
from fdrio.geometry import interpolate_poses, wrap_angle
from fdrio.evaluation.kitti import default_step, evaluate_trajectory
from fdrio.pipeline.offline import cart_resolution, refuse, run_offline
from fdrio.presets import DEFAULT_PRESET, apply_preset
from fdrio.radar.odometry import RadarOdometry

#: windows turning less than this count as straight road, rad
STRAIGHT = np.radians(2.0)
#: windows moving less than this are stops, m
MOVING = 1.0


def window_errors(reader: SequenceReader, span: int, every: int, deskew: bool) -> np.ndarray:
    """Rows of (seconds, distance m, true turn, radar turn, raw gyro turn), one per window."""
    config = apply_preset(FdrioConfig(), DEFAULT_PRESET)
    config.radar = dataclasses.replace(config.radar, gyro_prior=False, motion_compensation=deskew)
    odometry = RadarOdometry(config.radar, cart_resolution(config, reader.format_name))
    gt, imu, paths = reader.ground_truth(), reader.imu(), reader.scan_paths()
    if gt is None or imu is None:
        raise SystemExit(f"{reader.root}: needs ground truth and an IMU")
    yaw = np.unwrap(gt.yaw)
    rows = []
    for k in range(every, len(paths) - span, every):
        a, b = (decode_scan(reader.format_name, paths[i].read_bytes(), paths[i]) for i in (k - 1, k - 1 + span))
        m = odometry.register(odometry.front_end.prepare(a), odometry.front_end.prepare(b))
        times = [a.timestamp, b.timestamp]
        x, y, turn = interpolate_poses(gt.t, gt.x, gt.y, yaw, times)
        inside = (imu.t >= times[0]) & (imu.t <= times[1])
        gyro = float(np.trapezoid(imu.wz[inside], imu.t[inside]))
        rows.append((times[1] - times[0], np.hypot(x[1] - x[0], y[1] - y[0]), turn[1] - turn[0], m.wz * (m.t - m.t_prev), gyro))
    return np.array(rows)


def fused_with_radar_yaw(reader: SequenceReader, sigmas: list[float]) -> dict[str, PoseSeries]:
    """Trajectories of the default, of each radar yaw noise in ``sigmas`` (the
    default's pairs with the de-skewed radar yaw fused), and of the baseline."""
    config = apply_preset(FdrioConfig(), DEFAULT_PRESET)
    turned = run_offline(reader, config, progress=False)
    own = dataclasses.replace(config, radar=dataclasses.replace(config.radar, gyro_prior=False, motion_compensation=True))
    measured = run_offline(reader, own, progress=False).radar_outputs
    hybrid = []
    for (t, pair), (_, radar) in zip(turned.radar_outputs, measured):
        if pair is not None and radar is not None:
            registration = dataclasses.replace(pair.registration, dyaw=radar.registration.dyaw, rotation_source="radar")
            pair = dataclasses.replace(pair, wz=radar.wz, registration=registration)
        hybrid.append((t, pair))
    runs = {"default": turned.trajectory}
    for sigma in sigmas:
        noisy = dataclasses.replace(config, kalman=dataclasses.replace(config.kalman, radar_noise=(*config.kalman.radar_noise[:2], sigma)))
        runs[f"radar yaw fused, noise {sigma:g} rad/s"] = refuse(reader, noisy, hybrid).trajectory()
    runs["gyro + radar baseline"] = run_gyro_radar(reader).poses
    return runs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("sequences", nargs="+")
    parser.add_argument("--span", type=int, default=1, help="scans between the two registered (1: a pair)")
    parser.add_argument("--every", type=int, default=8, help="one window every this many scans")
    parser.add_argument("--deskew", action="store_true", help="de-skew both scans first")
    parser.add_argument("--fuse", default="", metavar="S,S,...", help="fuse the de-skewed radar yaw at these noises (rad/s) instead")
    args = parser.parse_args()
    for path in args.sequences:
        if args.fuse:
            reader = open_sequence(path)
            gt, step = reader.ground_truth(), default_step(reader.format_name)
            for name, poses in fused_with_radar_yaw(reader, [float(v) for v in args.fuse.split(",")]).items():
                metrics = evaluate_trajectory(gt, poses, step=step, name=name)
                print(f"{path}: {name}: {metrics.translation_error_percent:.2f} % / {metrics.rotation_error_deg_per_100m:.3f} deg/100m")
            continue
        r = window_errors(open_sequence(path), args.span, args.every, args.deskew)
        seconds, distance, true, radar, gyro = r.T
        error = wrap_angle(radar - true)
        straight = (np.abs(true) < STRAIGHT) & (distance > MOVING)
        e = np.degrees(error[straight])
        print(f"{path}: span {args.span}, {'de-skewed' if args.deskew else 'as scanned'}; {straight.sum()} of {len(r)} "
              f"windows straight and moving: radar yaw error mean {e.mean():+.4f} deg, std {e.std():.4f}, "
              f"median |e| {np.median(np.abs(e)):.4f}; bias from radar and gyro "
              f"{np.mean(((gyro - radar) / seconds)[straight]):.5f} rad/s, from the ground truth "
              f"{np.mean(((gyro - true) / seconds)[straight]):.5f}")


if __name__ == "__main__":
    main()
