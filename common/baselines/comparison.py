"""FD-RIO beside its yardsticks and peers: one sequence, one process run, one scorer.

Why one run: speed figures taken on different days or machines cannot be
compared, and accuracy figures scored by different tools neither. Here every
method reads the same scans (all of them, in time order) from a page cache
warmed once before the first, its poses are scored by the same KITTI 2-D
drift (:func:`fdrio.evaluation.kitti.evaluate_trajectory`, first pose from
the ground truth, no alignment), and its timing is taken the same way (see
:class:`~fdrio.baselines.method.MethodResult`).

Methods that cannot run on the input (no IMU: the gyro baseline and dead
reckoning; KISS-ICP not installed) get a row that says why.
"""

from __future__ import annotations

import dataclasses
import resource
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from ..config import FdrioConfig
from ..datasets.base import PoseSeries, SequenceReader
from ..evaluation.kitti import EvaluationError, Metrics, evaluate_trajectory
from ..pipeline.offline import run_offline
from ..presets import DEFAULT_PRESET, apply_preset
from . import dead_reckoning, gyro_radar, kiss_icp_peer
from .gyro import Standstill
from .method import MethodResult, NotApplicable

#: optional peers by their ``--peer`` name: (row name, runner)
PEERS: dict[str, tuple[str, Callable[..., MethodResult]]] = {"kiss-icp": (kiss_icp_peer.NAME, kiss_icp_peer.run_kiss_icp)}


@dataclass(frozen=True)
class ComparisonRow:
    """One method's line: its result and drift, or why there is none."""

    name: str
    result: MethodResult | None
    metrics: Metrics | None
    error: str = ""


def run_fdrio(reader: SequenceReader, preset: str, *, workers: int | None = None, progress: bool = False) -> MethodResult:
    """FD-RIO with a named preset, through ``run_offline`` (the ``fdrio run`` path)."""
    result = run_offline(reader, apply_preset(FdrioConfig(), preset), workers=workers, progress=progress)
    times = result.times
    return MethodResult(f"FD-RIO {preset}", result.trajectory, result.n_scans, times.wall, times.register + times.fusion, {"preset": preset})


def presets_compared() -> list[str]:
    """The default preset and the paper's, once each (they may be the same)."""
    return list(dict.fromkeys((DEFAULT_PRESET, "paper")))


def warm_page_cache(reader: SequenceReader) -> int:
    """Read every scan file once so that no method pays the cold disk read
    the one before it saved the next; returns the bytes read."""
    return sum(len(path.read_bytes()) for path in reader.scan_paths())


def yardsticks(reader: SequenceReader, *, workers: int | None = None, progress: bool = False) -> list[tuple[str, Callable[[], MethodResult]]]:
    """The gyro + radar baseline, then IMU dead reckoning calibrated on the
    standstill the baseline found (on the first 1.5 s of IMU data when the
    baseline could not run): (row name, runner), to run in this order."""
    found: list[Standstill] = []

    def baseline() -> MethodResult:
        result = gyro_radar.run_gyro_radar(reader, workers=workers, progress=progress)
        found.append(standstill_of(result))
        return result

    return [
        (gyro_radar.NAME, baseline),
        (dead_reckoning.NAME, lambda: dead_reckoning.run_dead_reckoning(reader, standstill=found[0] if found else None)),
    ]


def _cpu_seconds() -> float:
    """CPU time of this process and of its finished (joined) children."""
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def run_methods(methods: list[tuple[str, Callable[[], MethodResult]]], gt: PoseSeries | None, step: int) -> list[ComparisonRow]:
    """Run each method in turn (its CPU time measured), score it, and turn
    :class:`NotApplicable` into a row that says why."""
    rows = []
    for name, method in methods:
        cpu = _cpu_seconds()
        try:
            result = method()
        except NotApplicable as err:
            rows.append(ComparisonRow(name, None, None, f"not applicable: {err}"))
            continue
        rows.append(score(name, dataclasses.replace(result, cpu_s=_cpu_seconds() - cpu), gt, step))
    return rows


def run_comparison(
    reader: SequenceReader,
    *,
    step: int,
    peers: tuple[str, ...] = (),
    workers: int | None = None,
    progress: bool = False,
) -> list[ComparisonRow]:
    """Every method on ``reader``'s sequence, in this order: FD-RIO (default
    preset, then the paper's), the yardsticks, then the peers."""
    unknown = [p for p in peers if p not in PEERS]
    if unknown:
        raise ValueError(f"unknown peer(s) {', '.join(unknown)} (known: {', '.join(PEERS)})")
    warm_page_cache(reader)
    methods: list[tuple[str, Callable[[], MethodResult]]] = [
        (f"FD-RIO {p}" + (" (default)" if p == DEFAULT_PRESET else ""), lambda p=p: run_fdrio(reader, p, workers=workers, progress=progress))
        for p in presets_compared()
    ]
    methods += yardsticks(reader, workers=workers, progress=progress)
    methods += [(PEERS[p][0], lambda p=p: PEERS[p][1](reader, workers=workers, progress=progress)) for p in peers]
    return run_methods(methods, reader.ground_truth(), step)


def standstill_of(result: MethodResult) -> Standstill:
    """The standstill a gyro + radar result calibrated on (its notes)."""
    t0 = float(result.notes["standstill_t0"])
    return Standstill(t0, t0 + float(result.notes["standstill_s"]), str(result.notes["standstill_source"]))


def score(name: str, result: MethodResult, gt: PoseSeries | None, step: int) -> ComparisonRow:
    """The KITTI drift of one method's poses (none without ground truth)."""
    if gt is None or len(gt) < 2:
        return ComparisonRow(name, result, None, "no ground truth to score against")
    try:
        return ComparisonRow(name, result, evaluate_trajectory(gt, result.poses, step=step, name=name))
    except EvaluationError as err:
        return ComparisonRow(name, result, None, str(err))


def comparison_markdown(rows: list[ComparisonRow], title: str) -> str:
    """The one table: drift and speed per method."""
    lines = [
        f"**{title}**",
        "",
        "| method | t % | deg/100m | scans/s, whole process | scans/s, registration only | scans per CPU second |",
        "|---|---|---|---|---|---|",
    ]
    for row in rows:
        if row.result is None:
            lines.append(f"| {row.name} | {row.error} | | | | |")
            continue
        r = row.result
        drift = (
            f"{row.metrics.translation_error_percent:.2f} | {row.metrics.rotation_error_deg_per_100m:.3f}"
            if row.metrics is not None
            else f"n/a ({row.error}) |"
        )
        lines.append(f"| {row.name} | {drift} | {r.scans_per_second:.1f} | {r.registration_scans_per_second:.1f} | {r.cpu_scans_per_second:.1f} |")
    return "\n".join(lines)


def comparison_document(rows: list[ComparisonRow], reader: SequenceReader, step: int, title: str, load_before: float) -> dict[str, Any]:
    """``compare.json``: every row with its metrics, timing and notes, and the
    machine with its 1-minute load average before and after the runs."""
    from ..bench import machine

    return {
        "sequence": reader.name,
        "format": reader.format_name,
        "simulated": reader.simulated,
        "title": title,
        "step": step,
        "default_preset": DEFAULT_PRESET,
        "machine": machine(),
        "load_average_1min_before": load_before,
        "rows": [
            {
                "method": row.name,
                "error": row.error,
                "metrics": row.metrics.to_dict() if row.metrics is not None else None,
                **(
                    {
                        "scans": row.result.n_scans,
                        "wall_s": row.result.wall_s,
                        "registration_s": row.result.registration_s,
                        "cpu_s": row.result.cpu_s,
                        "scans_per_second": row.result.scans_per_second,
                        "registration_scans_per_second": row.result.registration_scans_per_second,
                        "cpu_scans_per_second": row.result.cpu_scans_per_second,
                        "notes": dict(row.result.notes),
                    }
                    if row.result is not None
                    else {}
                ),
            }
            for row in rows
        ],
    }


def plot_comparison(rows: list[ComparisonRow], gt: PoseSeries | None, path: Path, title: str) -> Path:
    """Every method's trajectory over the ground truth on one figure, in the
    style of :func:`fdrio.evaluation.plots.plot_trajectory` (the poses are
    already in the ground truth's world: no anchoring needed)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7, 7))
    ax = fig.add_subplot()
    if gt is not None:
        ax.plot(gt.x, gt.y, "--k", linewidth=1.5, label="ground truth")
    for row in rows:
        if row.result is not None:
            ax.plot(row.result.poses.x, row.result.poses.y, linewidth=1.0, label=row.name)
    start = gt if gt is not None else next((r.result.poses for r in rows if r.result is not None), None)
    if start is not None:
        ax.plot(start.x[0], start.y[0], "ks", markerfacecolor="none", markersize=9, label="start")
    if gt is not None:  # dead reckoning may leave by kilometres: frame the ground truth
        pad = 0.1 * max(float(gt.x.max() - gt.x.min()), float(gt.y.max() - gt.y.min()), 10.0)
        ax.set_xlim(float(gt.x.min()) - pad, float(gt.x.max()) + pad)
        ax.set_ylim(float(gt.y.min()) - pad, float(gt.y.max()) + pad)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="box")
    ax.ticklabel_format(useOffset=False, style="plain")
    ax.grid(True, linewidth=0.3)
    ax.legend(loc="best", fontsize="small")
    ax.set_title(title)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    return path
