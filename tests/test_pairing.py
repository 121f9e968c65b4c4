"""Which rendering each pair registers: the chain of gyro headings, its
restart at every heading block, and the unturned pairs without a turn."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from fdrio.datasets.oxford import OxfordReader
from fdrio.pipeline.pairing import HEADING_BLOCK, HeldScan, ScanPairer
from fdrio.pipeline.registration import RUN_LENGTH
from fdrio.pipeline.stream_registration import STREAM_RUN_LENGTH
from fdrio.radar.odometry import RadarFrontEnd, refined_radar_config
from test_radar_odometry import RES


@pytest.fixture(scope="module")
def scans(oxford_tiny: Path):
    return list(OxfordReader(oxford_tiny).scans())[:3]


def _pairer(gyro_prior: bool = True) -> ScanPairer:
    return ScanPairer(RadarFrontEnd(dataclasses.replace(refined_radar_config(), gyro_prior=gyro_prior), RES), rotation=False)


def test_runs_are_whole_heading_blocks() -> None:
    assert RUN_LENGTH % HEADING_BLOCK == 0 and STREAM_RUN_LENGTH % HEADING_BLOCK == 0


def test_inside_a_block_each_scan_is_rendered_once_at_the_earlier_heading_plus_the_turn(scans) -> None:
    pairer = _pairer()
    held = pairer.first(0, scans[0])
    assert held.prepared.heading == 0.0
    earlier, later = pairer.pair(held, 1, scans[1], 0.1)
    assert earlier is held.prepared and later.heading == pytest.approx(0.1)
    earlier, last = pairer.pair(HeldScan(1, scans[1], later), 2, scans[2], -0.03)
    assert earlier is later  # the later scan of one pair is the earlier of the next, as rendered
    assert last.heading == pytest.approx(0.07)
    assert last.signature is None  # a gyro pair needs no rotation step


def test_the_first_pair_into_a_block_takes_its_earlier_scan_unturned(scans) -> None:
    pairer = _pairer()
    held = pairer.first(HEADING_BLOCK - 2, scans[0])
    _, later = pairer.pair(held, HEADING_BLOCK - 1, scans[1], 0.2)
    partner = HeldScan(HEADING_BLOCK - 1, scans[1], later)
    earlier, first_of_block = pairer.pair(partner, HEADING_BLOCK, scans[2], 0.05)
    assert earlier.heading == 0.0 and partner.prepared is earlier  # rendered again, and kept
    np.testing.assert_array_equal(earlier.image, pairer.first(0, scans[1]).prepared.image)
    assert first_of_block.heading == pytest.approx(0.05)


@pytest.mark.parametrize("gyro_prior, turn", [(True, None), (False, 0.2)])
def test_pairs_without_a_gyro_turn_are_registered_unturned(scans, gyro_prior, turn) -> None:
    pairer = _pairer(gyro_prior)
    held = pairer.first(0, scans[0])
    _, turned = pairer.pair(held, 1, scans[1], 0.1) if gyro_prior else (None, pairer.first(1, scans[1]).prepared)
    earlier, later = pairer.pair(HeldScan(1, scans[1], turned), 2, scans[2], turn)
    assert earlier.heading == 0.0 and later.heading == 0.0


def test_turned_and_unturned_chains_measure_the_same_motion(scans) -> None:
    """The registration of a real pair at its headings agrees with the
    unturned one to a few hundredths of a pixel (the renderings differ by
    their interpolation only)."""
    front_end = _pairer().front_end
    unturned = front_end.register(front_end.prepare(scans[0]), front_end.prepare(scans[1]), None)
    turn = unturned.dyaw
    for heading in (0.0, 0.4, -2.0):
        earlier = front_end.prepare(scans[0], rotation=False, heading=heading)
        later = front_end.prepare(scans[1], rotation=False, heading=heading + turn)
        turned = front_end.register(earlier, later, turn)
        assert turned.dx == pytest.approx(unturned.dx, abs=0.15 * RES)
        assert turned.dy == pytest.approx(unturned.dy, abs=0.15 * RES)
