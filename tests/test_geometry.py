"""``fdrio.geometry.turned``: the 2-D turn the filter's mid-pair chord and the span's start velocity share."""

from __future__ import annotations

import math

import pytest

from fdrio.geometry import compose, turned


def test_a_quarter_turn_takes_x_to_y_and_y_to_minus_x() -> None:
    assert turned(1.0, 0.0, math.pi / 2) == pytest.approx((0.0, 1.0), abs=1e-15)
    assert turned(0.0, 2.0, math.pi / 2) == pytest.approx((-2.0, 0.0), abs=1e-15)


def test_it_is_the_translation_of_a_point_seen_from_a_frame_turned_by_the_angle() -> None:
    for x, y, angle in ((2.5, -0.3, 0.02), (-1.0, 4.0, -2.1)):
        assert turned(x, y, angle) == pytest.approx(compose((0.0, 0.0, angle), (x, y, 0.0))[:2], abs=1e-12)
        assert turned(*turned(x, y, angle), -angle) == pytest.approx((x, y), abs=1e-12)
