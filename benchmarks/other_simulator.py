"""Drives from a differently configured simulator, to check that the defaults carry over.

Usage: ``python benchmarks/other_simulator.py boreas|mulran SEED OUT [--seconds N] [--initial-rest S]``

Every default of this project was chosen on drives from ``fdrio simulate``
(a 3 s standstill at the start, a tactical-grade gyro: noise 0.002 rad/s
per sample, bias 0.004 rad/s walking 2e-5 rad/s per root second). These
drives change what an estimator could have been fitted to: a standstill of
only 1.5 s at the start (as in the issue's held-out drive), a gyro twice as
noisy with a negative bias that walks twice as fast, noisier and more
biased accelerometers, faster cruising, fewer and shorter stops. Then run
``fdrio compare OUT/<sequence> --peer kiss-icp`` on them. README
("Trajectories on simulated drives") quotes the figures.
"""

from __future__ import annotations

import argparse
import dataclasses

from fdrio.sim.config import ImuConfig, RouteConfig, SimConfig
from fdrio.sim.sequence import simulate_sequence

ROUTE = RouteConfig(max_speed=25.0, min_cruise=8.0, p_stop=0.15, stop_seconds=4.0, initial_rest=1.5)
IMU = ImuConfig(gyro_noise=0.004, gyro_bias=-0.0025, gyro_bias_walk=4e-5, accel_noise=0.1, accel_bias=(-0.05, 0.04))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("format", choices=("boreas", "mulran"))
    parser.add_argument("seed", type=int)
    parser.add_argument("out")
    parser.add_argument("--seconds", type=float, default=150.0)
    parser.add_argument("--initial-rest", type=float, default=ROUTE.initial_rest, help="standstill at the start, s (0: starts moving)")
    args = parser.parse_args()
    route = dataclasses.replace(ROUTE, initial_rest=args.initial_rest)
    config = SimConfig(seed=args.seed, seconds=args.seconds, route_config=route, imu=IMU)
    print(simulate_sequence(config, args.out, args.format))


if __name__ == "__main__":
    main()
