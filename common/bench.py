"""Runtime of each stage of the method, as ``fdrio bench`` prints it.

Why a benchmark of its own: the paper's speed claim (70 ms per scan on an
i7-13700 *including* loading; rotation 6 ms, translation 22 ms; about 1 ms per
IMU sample) splits the work into stages, and so must any comparison: the
radar front end per stage for the paper's and the refined configuration, the
PNG decode (loading), the Kalman filter per IMU sample and per radar update,
and - on a sequence - the whole offline run in scans per second.

Content matters only for the PNG decode (zlib); the radar stages cost the same
on any scan of one geometry. Real Oxford scans are used when the shared data
is there (``FDRIO_SHARED_DATA``), else scans of the built-in simulator.

Times are wall-clock (``perf_counter``) medians and minima, with the CPU time
of this process beside them: on a shared machine the wall time includes
waiting for a core, the CPU time does not.
"""

from __future__ import annotations

import dataclasses
import itertools
import os
import platform
import resource
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from .config import FdrioConfig, RadarConfig
from .datasets.base import RadarScan
from .datasets.constants import OXFORD
from .presets import DEFAULT_PRESET, apply_preset
from .radar.odometry import RadarFrontEnd
from .supervise import fork_pool

#: simulated scans used when no real data is there (consecutive, one drive)
_SIM_SCANS = 3
#: IMU samples per KF repetition (a second at the Boreas rate)
_KF_SAMPLES = 200


@dataclass(frozen=True)
class Timing:
    """One timed stage: per-call wall and CPU times over the repetitions."""

    group: str
    config: str
    stage: str
    wall_ms: tuple[float, ...]
    cpu_ms: tuple[float, ...]

    def row(self) -> dict:
        return {
            "group": self.group,
            "config": self.config,
            "stage": self.stage,
            "ms_median": float(np.median(self.wall_ms)),
            "ms_min": float(np.min(self.wall_ms)),
            "ms_mean": float(np.mean(self.wall_ms)),
            "cpu_ms_median": float(np.median(self.cpu_ms)),
            "repeats": len(self.wall_ms),
        }


def _timed(fn: Callable[[], object], repeats: int, per_call: int = 1) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Wall and CPU milliseconds per call of ``fn`` (``per_call`` = calls it makes)."""
    wall, cpu = [], []
    for _ in range(repeats):
        w0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append((time.perf_counter() - w0) * 1e3 / per_call)
        cpu.append((time.process_time() - c0) * 1e3 / per_call)
    return tuple(wall), tuple(cpu)


def machine() -> dict:
    """What ran the benchmark: CPU model, cores, load, library versions."""
    import cv2
    import pyfftw

    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return {
        "cpu": model,
        "cores": os.cpu_count(),
        "usable_cores": usable,
        "load_average_1min": load,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "pyfftw": pyfftw.__version__,
        "opencv": cv2.__version__,
    }


def oxford_folder() -> Path | None:
    """The shared real Oxford sample (``oxford-tiny``), if it is there."""
    from .sim.realism import default_oxford_scan

    first = default_oxford_scan()
    return first.parent.parent if first is not None else None


def bench_scans() -> tuple[list[RadarScan], str]:
    """Consecutive radar scans to time the front end on, and where they came from."""
    folder = oxford_folder()
    if folder is not None:
        from .datasets.oxford import OxfordReader

        return list(OxfordReader(folder).scans()), f"real Oxford scans ({folder})"
    from .sim.config import SimConfig
    from .sim.sequence import Simulation

    sim = Simulation(SimConfig(seed=0, seconds=10.0), "boreas")
    return [sim.scan(i) for i in range(_SIM_SCANS)], "simulated Boreas scans"


def radar_configs() -> dict[str, RadarConfig]:
    """The configurations every table compares: the paper's, and the default
    preset's front end with and without the gyro's turn (the no-IMU fallback)."""
    default = apply_preset(FdrioConfig(), DEFAULT_PRESET).radar
    return {"paper": RadarConfig(), f"{DEFAULT_PRESET}, no IMU": dataclasses.replace(default, gyro_prior=False),
            f"{DEFAULT_PRESET}, gyro turn": default}


def bench_radar(repeats: int, scans: list[RadarScan] | None = None, resolution: float = OXFORD.cart_resolution) -> list[Timing]:
    """Per-stage times of the radar front end, per configuration: polar->cart,
    prepare (windowed FFT; the rotation signature and search images where the
    radar's own rotation step needs them), rotation, translation, register
    (what a pair costs: rotation + translation, except that with the angle
    search the translation peak comes from the search's own trials, and with
    the gyro's turn there is no rotation step) and the total per scan
    (polar->cart + prepare + register). Repetitions cycle through the
    consecutive pairs of ``scans``; the gyro's turn is the radar's own angle
    of the pair, which costs the same as any other. With the gyro's turn the
    scans are rendered at their headings in the chain of those turns, as
    the runs register them (:mod:`fdrio.pipeline.pairing`): the polar warp is
    then a turned one, and the translation needs no turning."""
    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    if scans is None:
        scans, _ = bench_scans()
    if len(scans) < 2:
        raise ValueError("the radar benchmark needs at least two consecutive scans")
    out: list[Timing] = []
    for name, config in radar_configs().items():
        front_end = RadarFrontEnd(config, resolution)
        rotation = not config.gyro_prior
        prepared = [front_end.prepare(s) for s in scans]
        turns = [front_end.rotation(a, b)[0] for a, b in zip(prepared, prepared[1:])]
        headings = list(np.cumsum([0.0, *turns])) if config.gyro_prior else [0.0] * len(scans)
        if config.gyro_prior:
            prepared = [front_end.prepare(s, rotation=False, heading=h) for s, h in zip(scans, headings)]
        pairs = list(zip(prepared, prepared[1:]))
        turned = [(a, b, turn - (b.heading - a.heading)) for (a, b), turn in zip(pairs, turns)]
        gyro_pairs = [(a, b, turn) for (a, b), turn in zip(pairs, turns)]
        scan_it, prepared_it, pair_it, turned_it, gyro_it = (itertools.cycle(x) for x in (zip(scans, headings), prepared, pairs, turned, gyro_pairs))
        stages = {
            "polar->cart": lambda: front_end.cartesian(*next(scan_it)),
            "prepare": lambda: front_end.prepare_image(next(prepared_it).image, 0.0, 0.0, rotation=rotation),
            "rotation": (lambda: front_end.rotation(*next(pair_it))) if rotation else None,
            "translation": lambda: front_end.translation(*next(turned_it)),
            "register": (lambda: front_end.register(*next(pair_it))) if rotation else (lambda: front_end.register(*next(gyro_it))),
        }
        timed = {stage: Timing("radar", name, stage, *_timed(fn, repeats)) for stage, fn in stages.items() if fn is not None}
        timed.setdefault("rotation", Timing("radar", name, "rotation", (0.0,) * repeats, (0.0,) * repeats))
        out.extend(timed[stage] for stage in stages)
        per_scan = [timed[s] for s in ("polar->cart", "prepare", "register")]
        total_wall = tuple(np.sum([t.wall_ms for t in per_scan], axis=0))
        total_cpu = tuple(np.sum([t.cpu_ms for t in per_scan], axis=0))
        out.append(Timing("radar", name, "total per scan", total_wall, total_cpu))
    return out


def default_image_reach(format_name: str) -> float:
    """The farthest range (m) the default preset's cartesian image reads on ``format_name``'s scans."""
    from .pipeline.offline import cart_resolution
    from .radar.polar import PolarToCartesian

    config = apply_preset(FdrioConfig(), DEFAULT_PRESET)
    return PolarToCartesian(config.radar.image_size, cart_resolution(config, format_name)).reach


def bench_loading(repeats: int) -> list[Timing]:
    """PNG decode into a :class:`RadarScan`: a Boreas-layout file (written from
    a simulated scan, so it compresses as real data does) and, when the shared
    data is there, a real Oxford file; beside each, OpenCV's decode of the same
    file, which :mod:`fdrio.datasets.png_fast` replaces (its gain on this machine)."""
    from .datasets.boreas import BoreasReader, BoreasWriter
    from .datasets.png import decode_with_opencv
    from .sim.realism import simulated_scan

    out = []
    with tempfile.TemporaryDirectory(prefix="fdrio-bench-") as tmp:
        path = BoreasWriter(tmp).write_scan(simulated_scan(None))
        reader = BoreasReader(Path(tmp))
        out.append(Timing("loading", "-", "PNG decode, Boreas (simulated scan)", *_timed(lambda: reader.read_scan(path), repeats)))
        reach = default_image_reach("boreas")
        out.append(Timing("loading", "-", f"the same, out to the default image's reach ({reach:.0f} m: what the registration decodes)",
                          *_timed(lambda: reader.read_scan(path, reach), repeats)))
        out.append(Timing("loading", "-", "the same file, OpenCV's decode (Boreas)", *_timed(lambda: decode_with_opencv(path.read_bytes()), repeats)))
    folder = oxford_folder()
    if folder is not None:
        from .datasets.oxford import OxfordReader

        oxford = OxfordReader(folder)
        first = oxford.scan_paths()[0]
        out.append(Timing("loading", "-", "PNG decode, Oxford (real scan)", *_timed(lambda: oxford.read_scan(first), repeats)))
        out.append(Timing("loading", "-", "the same file, OpenCV's decode (Oxford)", *_timed(lambda: decode_with_opencv(first.read_bytes()), repeats)))
    return out


def bench_kf(repeats: int) -> list[Timing]:
    """Kalman filter cost per IMU sample and per radar update (each includes
    its predict step), for the paper's filter and the default preset's."""
    from .fusion.kf import FusionFilter

    rng = np.random.default_rng(0)
    imu = rng.normal(0.0, 0.1, (_KF_SAMPLES, 3))
    out = []
    for name in ("paper", DEFAULT_PRESET):
        kf = FusionFilter(apply_preset(FdrioConfig(), name).kalman, 0.0)
        clock = iter(range(1, 10**9))

        def imu_run() -> None:
            for wz, ax, ay in imu:
                kf.process_imu(next(clock) * 0.005, wz, ax, ay)

        def radar_run() -> None:
            for _ in range(_KF_SAMPLES):
                kf.process_radar(next(clock) * 0.005, 5.0, 0.0, 0.01, 0.3, pair_dt=0.25)

        out.append(Timing("kf", name, "per IMU sample", *_timed(imu_run, repeats, _KF_SAMPLES)))
        out.append(Timing("kf", name, "per radar update", *_timed(radar_run, repeats, _KF_SAMPLES)))
    return out


def _decode_only(paths: list[Path]) -> None:
    import cv2

    for path in paths:
        cv2.imread(str(path), cv2.IMREAD_UNCHANGED)


def decode_rate(paths: list[Path], workers: int) -> float:
    """Scans per second that ``workers`` processes reach doing nothing but
    ``cv2.imread`` on ``paths`` (each its contiguous share): the floor of
    loading, against which a whole run is measured."""
    shares = [paths[i::workers] for i in range(workers)]
    start = time.perf_counter()
    with fork_pool(workers) as pool:
        pool.map(_decode_only, shares)
    return len(paths) / (time.perf_counter() - start)


def _cpu_seconds_with_children() -> float:
    """CPU seconds of this process and of its children that have ended
    (``run_offline`` joins its worker pool before it returns, so a run's
    workers are counted once it is over)."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def bench_sequence(path: Path, workers: int | None = None) -> list[dict]:
    """End to end: ``run_offline`` on a sequence folder (loading included),
    for the default preset with ``workers`` processes (default: one per
    CPU, as ``fdrio run``) and with one, and for the paper's preset with one
    (as the paper times it: one thread); scans per second of wall time, the
    stage sums it reports, and beside it the decode-only rate of the same
    scans with the same number of processes."""
    from .datasets.registry import open_sequence
    from .pipeline import run_offline

    workers = workers or os.cpu_count() or 1
    rows = []
    for preset, n in dict.fromkeys(((DEFAULT_PRESET, workers), (DEFAULT_PRESET, 1), ("paper", 1))):
        reader = open_sequence(path)
        cpu0 = _cpu_seconds_with_children()
        result = run_offline(reader, apply_preset(FdrioConfig(), preset), workers=n, progress=False)
        cpu = _cpu_seconds_with_children() - cpu0
        floor = decode_rate(reader.scan_paths(), n)
        times = result.times
        rows.append(
            {
                "config": preset,
                "sequence": str(path),
                "workers": n,
                "scans": result.n_scans,
                "imu_samples": result.n_imu,
                "wall_s": times.wall,
                "scans_per_s": result.radar_hz,
                "decode_only_scans_per_s": floor,
                "fraction_of_decode_floor": result.radar_hz / floor if floor > 0 else float("nan"),
                "ms_per_scan": 1e3 * times.wall / result.n_scans if result.n_scans else float("nan"),
                "cpu_ms_per_scan": 1e3 * cpu / result.n_scans if result.n_scans else float("nan"),
                "load_and_prepare_s": times.load_and_prepare,
                "register_s": times.register,
                "fusion_s": times.fusion,
            }
        )
    return rows


def run_benchmarks(
    repeats: int, sequence: Path | None = None, workers: int | None = None, stream: bool = False, live_seconds: float = 30.0
) -> dict:
    """Everything ``fdrio bench`` reports, as one JSON-ready document
    (``stream``: also ``fdrio up`` on ``sequence``, see :mod:`fdrio.stream_bench`)."""
    from .stream_bench import bench_stream

    scans, source = bench_scans()
    timings = bench_radar(repeats, scans) + bench_loading(repeats) + bench_kf(repeats)
    default = apply_preset(FdrioConfig(), DEFAULT_PRESET)
    return {
        "machine": machine(),
        "radar_scans": source,
        "repeats": repeats,
        "stages": [t.row() for t in timings],
        "sequence": bench_sequence(sequence, workers) if sequence is not None else [],
        "stream": bench_stream(sequence, default, live_seconds) if stream and sequence is not None else {},
    }


def _cell(row: dict) -> str:
    return f"{row['ms_median']:.3g} | {row['ms_min']:.3g} | {row['cpu_ms_median']:.3g}"


def markdown(report: dict) -> str:
    """The benchmark document as markdown tables (a header, then one table per group)."""
    m = report["machine"]
    lines = [
        "# fdrio bench",
        "",
        f"Machine: {m['cpu']}, {m['cores']} cores ({m['usable_cores']} usable), load average {m['load_average_1min']:.2f}; "
        f"Python {m['python']}, numpy {m['numpy']}, pyfftw {m['pyfftw']}, OpenCV {m['opencv']}.",
        f"Radar stages on {report['radar_scans']}; {report['repeats']} repetitions; "
        "ms = wall-clock median | minimum | CPU-time median.",
    ]
    titles = {"radar": "Radar front end, ms per scan", "loading": "Loading, ms per scan", "kf": "Kalman filter, ms per call"}
    for group, title in titles.items():
        rows = [r for r in report["stages"] if r["group"] == group]
        configs = list(dict.fromkeys(r["config"] for r in rows))
        stages = list(dict.fromkeys(r["stage"] for r in rows))
        header = " | ".join(f"{c} median | {c} min | {c} CPU" if c != "-" else "median | min | CPU" for c in configs)
        lines += ["", f"## {title}", "", f"| stage | {header} |", "|---" * (1 + 3 * len(configs)) + "|"]
        for stage in stages:
            cells = [_cell(r) for c in configs for r in rows if r["config"] == c and r["stage"] == stage]
            lines.append(f"| {stage} | {' | '.join(cells)} |")
    if report["sequence"]:
        lines += ["", f"## End to end (run_offline, {report['sequence'][0]['sequence']})", "",
                  "| config | scans | wall s | scans/s | decode-only scans/s | ratio | ms/scan | CPU ms/scan |",
                  "|---|---|---|---|---|---|---|---|"]
        for r in report["sequence"]:
            lines.append(
                f"| {r['config']}, {r['workers']} process{'es' if r['workers'] > 1 else ''} | {r['scans']} "
                f"| {r['wall_s']:.2f} | {r['scans_per_s']:.2f} "
                f"| {r['decode_only_scans_per_s']:.1f} | {r['fraction_of_decode_floor']:.2f} "
                f"| {r['ms_per_scan']:.1f} | {r['cpu_ms_per_scan']:.1f} |"
            )
    if report.get("stream"):
        st = report["stream"]
        lines += ["", f"## Streaming (fdrio up, four processes, {DEFAULT_PRESET} preset, {st['workers']} odometry workers)", "",
                  "| run | scans | figure |", "|---|---|---|",
                  f"| lossless, --rate 0 (whole sequence) | {st['lossless_scans']} | {st['lossless_scans_per_s']:.1f} scans/s |",
                  f"| live, real time (first {st['live_seconds']:.0f} s) | {st['live_scans_with_pose']} of {st['live_scans']} "
                  f"| scan in to pose out p50 {st['live_latency_ms_p50']:.1f} ms, p99 {st['live_latency_ms_p99']:.1f} ms |"]
        if st.get("lossless_cpu_s"):
            n = max(st["lossless_scans"], 1)
            lines += ["", "CPU of the lossless run per service, its workers included (sampled from /proc):", "",
                      "| service | CPU s | CPU ms per scan |", "|---|---|---|"]
            lines += [f"| {name} | {sec:.1f} | {1e3 * sec / n:.1f} |" for name, sec in st["lossless_cpu_s"].items()]
            total = sum(st["lossless_cpu_s"].values())
            lines += [f"| all four | {total:.1f} | {1e3 * total / n:.1f} |"]
    return "\n".join(lines) + "\n"
