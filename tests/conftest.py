"""Shared test fixtures: the real data in ../shared, skipped with a reason when absent."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

SHARED_DATA = Path(os.environ.get("FDRIO_SHARED_DATA", Path(__file__).resolve().parents[1].parent / "shared" / "data"))


def _shared(sub: str) -> Path:
    path = SHARED_DATA / sub
    if not path.exists():
        pytest.skip(f"real data not available: {path} is absent (set FDRIO_SHARED_DATA to the shared/data folder)")
    return path


@pytest.fixture(scope="session")
def oxford_tiny() -> Path:
    """Six consecutive real Oxford Radar RobotCar scans with ground-truth odometry."""
    return _shared("oxford-tiny")


@pytest.fixture(scope="session")
def boreas_gt() -> Path:
    """The real ground-truth radar poses of one Boreas drive."""
    return _shared("boreas-gt/boreas-2021-08-05-13-34")


@pytest.fixture(scope="session")
def short_drives(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Two short simulated drives, simulated once per session: 20 s each (80
    scans, about 170 m: long enough for 100 m KITTI segments), one per layout:
    Boreas (seed 1, with a 90 degree turn) and MulRan (seed 2, straight)."""
    from fdrio.sim.config import RouteConfig, SimConfig
    from fdrio.sim.sequence import simulate_sequence

    root = tmp_path_factory.mktemp("short-drives")
    drives = {}
    for fmt, seed in (("boreas", 1), ("mulran", 2)):
        config = SimConfig(seed=seed, seconds=20.0, route_config=RouteConfig(initial_rest=0.5))
        drives[fmt] = simulate_sequence(config, root / fmt, fmt, progress=False)
    return drives


@pytest.fixture(scope="session")
def demo_run(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Four seconds of the simulator's drive through ``fdrio up`` (its MCAP log) and
    ``fdrio run`` (its ``poses_tum.txt``), made once for the ROS 2 and Foxglove tests.

    Keys: ``sequence``, ``mcap``, ``run`` (the ``fdrio run`` output folder)."""
    from fdrio.cli import main
    from fdrio.sim.config import RouteConfig, SimConfig
    from fdrio.sim.sequence import simulate_sequence

    root = tmp_path_factory.mktemp("demo_run")
    sequence = simulate_sequence(
        SimConfig(seed=5, seconds=4.0, workers=1, route_config=RouteConfig(initial_rest=0.5)), root / "sim", "boreas", progress=False
    )
    config = root / "fdrio.toml"  # the refined preset (its gyro-bias state moves), small images for speed
    config.write_text('preset = "refined"\n[radar]\nimage_size = 128\n[stream]\nvehicle = "demo"\nworkers = 1\n')
    assert main(["up", str(sequence), "--out", str(root / "up"), "--config", str(config), "--timeout", "180"]) == 0
    assert main(["run", str(sequence), "--out", str(root / "run"), "--config", str(config), "--no-plots", "--workers", "1"]) == 0
    return {"sequence": sequence, "mcap": root / "up" / f"{sequence.name}.mcap", "run": root / "run"}
