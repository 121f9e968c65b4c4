"""SE(2) integration: exact arcs, independent of the step size."""

from __future__ import annotations

import numpy as np
import pytest

from fdrio.fusion.integrate import TrajectoryIntegrator


@pytest.mark.parametrize("steps", [1, 7, 400])
def test_constant_turn_is_an_exact_circle_for_any_step(steps):
    v, w, duration = 10.0, 0.2, 2 * np.pi / 0.2  # one full circle of radius 50 m
    integ = TrajectoryIntegrator(0.0, (0.0, 0.0, 0.0))
    for t in np.linspace(0.0, duration, steps + 1)[1:]:
        integ.advance(t, v, 0.0, w)
    poses = integ.poses()
    radius = v / w
    # centre of the circle of a left turn starting at the origin heading +x
    assert np.hypot(poses.x, poses.y - radius) == pytest.approx(np.full(len(poses), radius), abs=1e-9)
    assert (poses.x[-1], poses.y[-1]) == pytest.approx((0.0, 0.0), abs=1e-9)
    assert len(poses) == steps + 1


def test_poses_at_follow_the_held_velocity_not_the_chord():
    integ = TrajectoryIntegrator(0.0, (1.0, 2.0, 0.5))
    integ.advance(1.0, 2.0, 0.0, 0.0)
    integ.advance(3.0, 1.0, 0.0, np.pi / 4)  # a quarter turn over 2 s
    got = integ.poses_at([0.5, 2.0, 3.0])
    assert (got.x[0], got.y[0], got.yaw[0]) == pytest.approx((1.0 + np.cos(0.5), 2.0 + np.sin(0.5), 0.5))
    # halfway through the turn: 45 degrees along the arc of radius v / w = 4 / pi
    x1, y1 = 1.0 + 2 * np.cos(0.5), 2.0 + 2 * np.sin(0.5)
    r, theta = 4 / np.pi, np.pi / 4
    bx, by = r * np.sin(theta), r * (1 - np.cos(theta))
    expected = (x1 + np.cos(0.5) * bx - np.sin(0.5) * by, y1 + np.sin(0.5) * bx + np.cos(0.5) * by, 0.5 + theta)
    assert (got.x[1], got.y[1], got.yaw[1]) == pytest.approx(expected, abs=1e-12)
    assert (got.x[2], got.y[2]) == pytest.approx(integ.pose[:2])


def test_same_time_event_adds_no_pose_and_backwards_is_refused():
    integ = TrajectoryIntegrator(5.0, (0.0, 0.0, 0.0))
    integ.advance(6.0, 1.0, 0.0, 0.0)
    assert integ.advance(6.0, 3.0, 0.0, 0.0) == integ.pose
    assert len(integ.poses()) == 2
    with pytest.raises(ValueError, match="backwards"):
        integ.advance(5.5, 1.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="outside the integrated span"):
        integ.poses_at([4.0])
