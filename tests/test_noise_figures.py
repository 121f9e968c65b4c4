"""The filter's noise figures (``fdrio noise``): the radar's own yaw over its spans.

Hand-made spans whose radar error is known, and the spans of a short
simulated drive (``fdrio.pipeline.own_yaw_throughout``).
"""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path

import numpy as np
import pytest

from fdrio.cli.noise import radar_yaw_noise_line
from fdrio.config import FdrioConfig
from fdrio.datasets.base import PoseSeries
from fdrio.datasets.registry import open_sequence
from fdrio.evaluation.noise import measure_noise, radar_yaw_errors
from fdrio.pipeline import own_yaw_throughout, run_offline
from fdrio.presets import DEFAULT_PRESET, apply_preset
from fdrio.radar.odometry import RadarMeasurement, Registration

RATE = 0.01  # rad/s, the ground truth's constant turn
BIAS = 0.004  # rad/s, the gyro's
PAIR_S, SPAN_S = 0.25, 2.0


def _turning_truth() -> PoseSeries:
    t = np.arange(0.0, 20.0, 0.01)
    return PoseSeries(t, 10.0 * t, np.zeros_like(t), RATE * t)


def _span(end: float, radar_error: float) -> tuple[float, float, RadarMeasurement]:
    """A span ending at ``end`` whose radar turn over it is off by
    ``radar_error`` rad/s: the pair's gyro rate carries the bias, and
    ``own_wz`` is that rate plus the radar's turn less the gyro's, per second
    of the span (as :mod:`fdrio.radar.deskewed_yaw` makes it)."""
    gyro_rate = RATE + BIAS
    gyro_turn, radar_turn = gyro_rate * SPAN_S, (RATE + radar_error) * SPAN_S
    registration = Registration(2.5, 0.0, gyro_rate * PAIR_S, 1.0, 0.0, "gyro")
    pair = RadarMeasurement(end, end - PAIR_S, 10.0, 0.0, gyro_rate, 1.0, registration, True,
                            own_wz=gyro_rate + (radar_turn - gyro_turn) / SPAN_S)
    return end - SPAN_S, gyro_turn, pair


def test_the_radar_yaw_error_is_its_turn_over_the_span_less_the_truths_whatever_the_gyro_bias() -> None:
    errors = [3e-4, -5e-4, 1e-4, 0.0, -2e-4]
    spans = [_span(3.0 + k, e) for k, e in enumerate(errors)]
    np.testing.assert_allclose(radar_yaw_errors(spans, _turning_truth()), errors, atol=1e-12)
    figures = measure_noise("hand-made", [m for _, _, m in spans], None, _turning_truth(), spans)
    assert figures.radar_yaw_spans == 5
    assert figures.radar_yaw_std == pytest.approx(1.4826 * 2e-4)  # the median absolute deviation about 0
    assert np.isnan(measure_noise("none", [m for _, _, m in spans], None, _turning_truth()).radar_yaw_std)


def test_a_drive_measures_the_radar_yaw_on_every_straight_pair_its_rules_pick(short_drives: dict[str, Path]) -> None:
    """The noise pass measures the radar's own yaw on every pair the
    configuration's rules pick, whatever the run fused: over a run that
    measured none (``radar_yaw_until_stop`` off), it measures exactly what
    the default's run measures on this drive, which never stops after its
    start (every fourth straight moving pair, over spans of eight scans),
    to well below the bias it must teach (0.004 rad/s on the simulated gyro)."""
    config = apply_preset(FdrioConfig(), DEFAULT_PRESET)
    reader = open_sequence(short_drives["boreas"])
    default = run_offline(reader, config, workers=1, progress=False)
    measured = {m.t: m.own_wz for _, m in default.radar_outputs if m is not None and m.own_wz is not None}
    without = copy.deepcopy(config)
    without.kalman.radar_yaw_until_stop = False
    run = run_offline(reader, without, workers=1, progress=False)
    assert len(measured) >= 5 and not any(m is not None and m.own_wz is not None for _, m in run.radar_outputs)
    spans = own_yaw_throughout(reader, config, run, workers=1, progress=False)
    assert {m.t: m.own_wz for _, _, m in spans} == pytest.approx(measured, abs=1e-12)
    index = {t: i for i, (t, _) in enumerate(run.radar_outputs)}
    for start, _, m in spans:
        assert index[m.t] % config.radar.own_yaw_every == 0 and index[m.t] - index[start] == config.radar.own_yaw_span
    assert np.median(np.abs(radar_yaw_errors(spans, reader.ground_truth()))) < 0.25 * BIAS


def test_the_snippet_says_why_it_has_no_radar_yaw_noise_rather_than_printing_nan() -> None:
    assert tomllib.loads(radar_yaw_noise_line(0.00044839)) == {"radar_yaw_noise": 0.0004484}
    assert tomllib.loads(radar_yaw_noise_line(float("nan"))) == {}
    assert "radar_yaw_until_stop" in radar_yaw_noise_line(float("nan"))
