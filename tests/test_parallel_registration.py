"""fdrio run's registration in worker processes (runs of scans, the seam's
partner decoded twice) gives exactly the serial result, bad scans included."""

from __future__ import annotations

import multiprocessing
import shutil
from pathlib import Path

import numpy as np
import pytest

from fdrio.config import FdrioConfig
from fdrio.datasets.registry import open_sequence
from fdrio.pipeline import run_offline
from fdrio.pipeline.offline import cart_resolution
from fdrio.pipeline.registration import RUN_LENGTH, OwnYawHorizon, register_sequence
from fdrio.presets import DEFAULT_PRESET, apply_preset


def _poses(result) -> np.ndarray:
    traj = result.trajectory
    return np.c_[traj.t, traj.x, traj.y, traj.yaw]


@pytest.fixture(scope="module")
def damaged_drive(short_drives: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The Boreas drive with one scan truncated just after a run seam."""
    root = tmp_path_factory.mktemp("damaged") / short_drives["boreas"].name
    shutil.copytree(short_drives["boreas"], root)
    victim = sorted((root / "radar").glob("*.png"))[RUN_LENGTH]
    victim.write_bytes(victim.read_bytes()[:500])
    return root


@pytest.mark.parametrize("layout", ["boreas", "mulran"])
def test_workers_reproduce_the_serial_run(short_drives: dict[str, Path], layout: str) -> None:
    config = apply_preset(FdrioConfig(), DEFAULT_PRESET)
    serial = run_offline(open_sequence(short_drives[layout]), config, workers=1, progress=False)
    parallel = run_offline(open_sequence(short_drives[layout]), config, workers=2, progress=False)
    assert serial.n_scans > 2 * RUN_LENGTH  # several runs, so seams are crossed
    assert [m.t for m in parallel.measurements] == [m.t for m in serial.measurements]
    np.testing.assert_allclose(_poses(parallel), _poses(serial), rtol=0, atol=1e-9)


def test_a_bad_scan_at_a_seam_is_skipped_the_same_way(damaged_drive: Path) -> None:
    config = apply_preset(FdrioConfig(), DEFAULT_PRESET)
    serial = run_offline(open_sequence(damaged_drive), config, workers=1, progress=False)
    parallel = run_offline(open_sequence(damaged_drive), config, workers=2, progress=False)
    assert serial.report.skipped == parallel.report.skipped == 1
    assert "radar" in serial.report.problems[0]
    # the scan after the bad one is registered against the one before it
    assert len(serial.measurements) == serial.n_scans - 2
    np.testing.assert_allclose(_poses(parallel), _poses(serial), rtol=0, atol=1e-9)


def test_the_workers_start_at_once_and_stop_when_the_iterator_is_closed(short_drives: dict[str, Path]) -> None:
    # the workers start before the first outcome is asked for (fdrio run sets its
    # fusion up meanwhile), so closing an iterator nobody read must still stop them
    reader = open_sequence(short_drives["boreas"])
    config = apply_preset(FdrioConfig(), DEFAULT_PRESET)
    paths = reader.scan_paths()
    before = set(multiprocessing.active_children())
    outcomes = register_sequence(reader, config, cart_resolution(config, reader.format_name), paths, None, workers=2)
    assert len(set(multiprocessing.active_children()) - before) == 2
    outcomes.close()
    assert set(multiprocessing.active_children()) == before
    # and one that was read gives every scan's outcome, in order
    outcomes = register_sequence(reader, config, cart_resolution(config, reader.format_name), paths, None, workers=2)
    assert [o.index for o in outcomes] == list(range(len(paths)))
    assert set(multiprocessing.active_children()) == before


@pytest.fixture(scope="module")
def parked_drive(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """20 s in the Boreas layout that start with the simulator's usual 3 s standstill."""
    from fdrio.sim.config import SimConfig
    from fdrio.sim.sequence import simulate_sequence

    return simulate_sequence(SimConfig(seed=5, seconds=20.0), tmp_path_factory.mktemp("parked"), "boreas", progress=False)


@pytest.mark.parametrize("workers", [1, 2])
def test_a_drive_that_starts_parked_closes_the_own_yaw_horizon_at_its_first_pair(parked_drive: Path, workers: int) -> None:
    # it learns its gyro bias before it moves, so no pair measures the radar's
    # own yaw: the workers close the horizon themselves, not waiting for the fusion
    from fdrio.pipeline.events import ScanEvent, sensor_events
    from fdrio.pipeline.offline import gyro_integral
    from fdrio.pipeline.registration import OwnYawHorizon

    reader = open_sequence(parked_drive)
    config = apply_preset(FdrioConfig(), DEFAULT_PRESET)
    scans = [e for e in sensor_events(reader, config) if isinstance(e, ScanEvent)]
    horizon = OwnYawHorizon()
    outcomes = list(register_sequence(reader, config, cart_resolution(config, reader.format_name), [e.path for e in scans],
                                      gyro_integral(reader, config, scans), workers=workers, horizon=horizon))
    measured = [o.measurement for o in outcomes if o.measurement is not None]
    assert np.hypot(measured[0].vx, measured[0].vy) < config.kalman.stationary_speed
    assert horizon.until == measured[0].t_prev
    assert all(m.own_wz is None for m in measured) and len(measured) > 2 * RUN_LENGTH


def test_the_horizon_tells_the_other_workers_when_the_first_pair_is_seen() -> None:
    """A worker that would measure before the drive's first pair is judged
    waits for the verdict, which another process gives through shared
    memory; it waits only so long for a verdict that does not come."""
    horizon = OwnYawHorizon()
    assert not horizon.wait_for_the_first_pair(timeout=0.01)
    context = multiprocessing.get_context("fork")
    first_run = context.Process(target=lambda: (horizon.close_at(3.0), horizon.first_pair_seen()))
    first_run.start()
    assert horizon.wait_for_the_first_pair(timeout=30.0)
    first_run.join()
    assert horizon.until == 3.0
