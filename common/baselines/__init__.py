"""Yardsticks and peers that FD-RIO is compared with, on the same scans.

Why they live in the project: a figure for FD-RIO means little without what a
user would get instead, measured the same way (the same scans, the same KITTI
scorer, the same machine, in the same process run). Each method returns a
:class:`~fdrio.baselines.method.MethodResult`: poses in the ground-truth
world (first pose from the ground truth, as ``fdrio run`` does) and its
timing.

* :mod:`.gyro_radar`: gyro heading plus phase-correlation translation, no
  filter (the loosely coupled baseline of the project's issue 7);
* :mod:`.dead_reckoning`: the IMU alone, integrated;
* :mod:`.kiss_icp_peer`: KISS-ICP on radar points (optional extra
  ``pip install '.[peers]'``);
* :mod:`.comparison`: all of them and FD-RIO in one run (``fdrio compare``).
"""
