"""A whole simulated sequence: route, world, scans, IMU, ground truth -> a dataset folder.

Why it is split this way: :class:`Simulation` holds everything that is decided
once (route, world, the scan schedule) and renders any scan on demand, so
tests look at scans in memory and ``simulate_sequence`` renders them in
parallel processes and hands them, in order, to the dataset's writer
(``fdrio.datasets.registry.writer_for``), which owns the file layout. Every
random draw comes from a stream keyed by (seed, purpose, scan index), so the
bytes do not depend on the number of processes or their scheduling.

A simulated sequence is marked as such twice, so that its results are never
taken for real-data ones: its folder name starts with ``sim-`` (the readers
and the Boreas devkit do not care about the name), and its root holds
:data:`~fdrio.datasets.base.SIMULATED_MARKER`, a JSON record of the
simulator's configuration and seed that ``SequenceReader.simulated`` reads.
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np

from .. import __version__
from ..datasets.base import SIMULATED_MARKER, ImuSeries, PoseSeries, RadarScan
from ..datasets.constants import (
    BOREAS_IMU_HZ,
    BOREAS_NEW,
    BOREAS_OLD,
    BOREAS_RESOLUTION_SWITCH_UNIX,
    MULRAN,
    MULRAN_IMU_HZ,
    NAVTECH_ENCODER_SIZE,
    RadarGeometry,
)
from ..supervise import fork_pool
from .config import SimConfig
from .imu import simulate_imu
from .render import render_scan
from .route import Route, procedural_route, route_from_radar_poses
from .world import build_world

FORMATS = ("boreas", "mulran")
_STREAM_ROUTE, _STREAM_WORLD, _STREAM_IMU, _STREAM_SCAN = 1, 2, 3, 4


@dataclass(frozen=True)
class FormatSpec:
    """What the simulator needs to know about a target dataset."""

    name: str
    geometry: RadarGeometry
    imu_hz: float
    #: ground-truth stamps: units per second of the dataset's integer stamps
    stamp_scale: float
    #: a folder name that names a real sequence of this dataset
    name_pattern: str


def format_spec(format_name: str, start_time: float) -> FormatSpec:
    """Geometry and rates of ``format_name`` for a drive starting at ``start_time``
    (Boreas changed its radar's range bins on 2021-09-21)."""
    if format_name == "boreas":
        geometry = BOREAS_OLD if start_time < BOREAS_RESOLUTION_SWITCH_UNIX else BOREAS_NEW
        return FormatSpec("boreas", geometry, BOREAS_IMU_HZ, 1e6, r"boreas-\d{4}(-\d\d){4}")
    if format_name == "mulran":
        return FormatSpec("mulran", MULRAN, MULRAN_IMU_HZ, 1e9, r"[A-Za-z]+\d\d")
    raise ValueError(f"unknown format {format_name!r} (known: {', '.join(FORMATS)})")


def sequence_name(spec: FormatSpec, seed: int, real_name: str | None = None) -> str:
    """The folder name of a simulated sequence: ``sim-<format>-seed<seed>``,
    or ``sim-<real sequence>-seed<seed>`` for a drive along a real one's
    trajectory. Never a real sequence's own name, so a simulated result is
    never mistaken for that sequence's."""
    return f"sim-{real_name or spec.name}-seed{seed}"


def _rng(seed: int, stream: int, index: int = 0) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([seed, stream, index]))


class Simulation:
    """Everything decided once for a sequence; scans rendered on demand."""

    def __init__(self, config: SimConfig, format_name: str) -> None:
        self.config = config
        if config.route == "procedural":
            route = procedural_route(config.route_config, _rng(config.seed, _STREAM_ROUTE), config.start_time)
        else:
            route = route_from_radar_poses(Path(config.route), config.route_config)
        # the world lines the whole route, so a short run sees the same town as a long one
        self.world = build_world(route.path(1.0), config.world, _rng(config.seed, _STREAM_WORLD), route.t0, route.duration)
        self.route: Route = route.clipped(config.seconds)
        self.spec = format_spec(format_name, self.route.t0)
        real_name = None
        if config.route != "procedural":
            # a drive along a real sequence names that sequence (after "sim-")
            source = Path(config.route)
            source = source.parent.parent if source.suffix == ".csv" else source
            if re.fullmatch(self.spec.name_pattern, source.name):
                real_name = source.name
        self.name = sequence_name(self.spec, config.seed, real_name)
        g = self.spec.geometry
        self._az_offsets = np.arange(g.n_azimuths) * (g.sweep_period / g.n_azimuths)
        encoder = np.round(np.arange(g.n_azimuths) * NAVTECH_ENCODER_SIZE / g.n_azimuths)
        self.azimuths = encoder / NAVTECH_ENCODER_SIZE * 2.0 * np.pi
        self._first = np.ceil(self.route.t0 * 1e6) / 1e6
        self.n_scans = max(0, int(np.floor((self.route.t1 - self._first - self._az_offsets[-1]) / g.sweep_period)) + 1)

    def azimuth_times(self, index: int) -> np.ndarray:
        """Measurement time of every azimuth of scan ``index`` (whole microseconds)."""
        start = self._first + index * self.spec.geometry.sweep_period
        return np.round((start + self._az_offsets) * 1e6) / 1e6

    def scan(self, index: int) -> RadarScan:
        """Render scan ``index`` (deterministic in the seed and the index)."""
        g = self.spec.geometry
        times = self.azimuth_times(index)
        power = render_scan(self.world, self.route, times, self.azimuths, g, self.config.render, _rng(self.config.seed, _STREAM_SCAN, index))
        return RadarScan(float(times[g.n_azimuths // 2 - 1]), times, self.azimuths.copy(), power, g.range_resolution, g.range_offset, f"sim:{index}", g.doppler_beta)

    def scan_times(self) -> np.ndarray:
        """``RadarScan.timestamp`` of every scan (the middle azimuth's time)."""
        mid = self.spec.geometry.n_azimuths // 2 - 1
        return np.array([self.azimuth_times(k)[mid] for k in range(self.n_scans)])

    def imu(self) -> ImuSeries:
        return simulate_imu(self.route, self.spec.imu_hz, self.config.imu, _rng(self.config.seed, _STREAM_IMU))

    def record(self) -> dict:
        """What :data:`SIMULATED_MARKER` holds: the simulator, the format, the
        sequence name, the seed and the whole configuration (less the worker
        count, which changes no byte of the output)."""
        config = dataclasses.asdict(self.config)
        del config["workers"]
        return {
            "simulator": f"fdrio {__version__}",
            "format": self.spec.name,
            "sequence": self.name,
            "seed": self.config.seed,
            "config": config,
        }

    def ground_truth(self) -> PoseSeries:
        """The route at the scan stamps, with the dataset's integer stamps."""
        t = self.scan_times()
        x, y, yaw = self.route.pose(t)
        return PoseSeries(t, x, y, yaw, np.round(t * self.spec.stamp_scale).astype(np.int64))


_ACTIVE: Simulation | None = None


def _render_one(index: int) -> RadarScan:
    assert _ACTIVE is not None
    return _ACTIVE.scan(index)


def _scans(sim: Simulation, workers: int) -> Iterator[RadarScan]:
    """Scans in order, rendered by ``workers`` forked processes (1: in this one)."""
    global _ACTIVE
    if workers <= 1:
        for k in range(sim.n_scans):
            yield sim.scan(k)
        return
    _ACTIVE = sim  # inherited by the forked workers, never pickled
    try:
        with fork_pool(workers) as pool:
            yield from pool.imap(_render_one, range(sim.n_scans), chunksize=2)
    finally:
        _ACTIVE = None


def resolve_out_dir(out_dir: Path, sim: Simulation) -> Path:
    """``out_dir`` itself when its name already names a sequence (the
    simulation's own name, or one of the format's, e.g.
    ``boreas-2021-08-05-13-34``), else the simulation's name inside it."""
    if out_dir.name == sim.name or re.fullmatch(sim.spec.name_pattern, out_dir.name):
        return out_dir
    return out_dir / sim.name


def simulate_sequence(config: SimConfig, out_dir: str | Path, format_name: str, *, progress: bool = True) -> Path:
    """Simulate and write a complete sequence; returns the sequence folder."""
    try:
        from ..datasets.registry import writer_for
    except ImportError as err:  # the writers are another module's job
        raise RuntimeError(f"no dataset writers available (fdrio.datasets.registry: {err})") from err
    sim = Simulation(config, format_name)
    root = resolve_out_dir(Path(out_dir), sim)
    writer = writer_for(format_name, root)
    # the marker first: even a simulation cut short is marked simulated
    root.mkdir(parents=True, exist_ok=True)
    (root / SIMULATED_MARKER).write_text(json.dumps(sim.record(), indent=2) + "\n")
    workers = config.workers or os.cpu_count() or 1
    scans = _scans(sim, workers)
    if progress:
        from tqdm import tqdm

        scans = tqdm(scans, total=sim.n_scans, unit="scan", desc=f"simulate {root.name}")
    writer.write_all(scans, sim.imu(), sim.ground_truth())
    return root
