"""Whole-dataset evaluation: every sequence under a folder, one table.

Why: a dataset is many sequences, and the figures people compare are per
sequence plus the mean over the sequences (as the Boreas odometry leaderboard
and the paper report them). ``fdrio benchmark`` finds the sequences, runs the
method on each exactly as ``fdrio run`` does (same outputs, in
``OUT/<sequence>/``), and writes one table as markdown, CSV and JSON.

How it scales: sequences are independent, so they run side by side, as local
processes (``jobs``) or as tasks on a Ray cluster (``address``), the way a
user with a whole dataset outgrows one machine. Ray is optional (the
``[ray]`` extra) and imported only when asked for.

Failures stay per sequence: a sequence that cannot be read or run is caught
where it runs, reported on its own line and marked in the table; the others
finish. The tables hold no timing, so the same sequences give the same bytes
whichever way they ran.
"""

from __future__ import annotations

import csv
import io
import json
import multiprocessing
import os
import sys
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator

from tqdm import tqdm

from ..config import FdrioConfig
from ..datasets.base import DatasetError
from ..datasets.registry import MARKERS, detect_format
from .kitti import Metrics, mean_metrics

#: the table files written into the output folder
TABLE_FILES = ("benchmark.md", "benchmark.csv", "benchmark.json")
#: what to install for ``--ray``
RAY_INSTALL_HINT = "pip install 'fdrio[ray]' (in a checkout: pip install '.[ray]')"

OK, NOT_EVALUATED, FAILED = "ok", "not evaluated", "failed"


class BenchmarkError(RuntimeError):
    """The benchmark as a whole cannot run (not a single sequence's failure)."""


@dataclass(frozen=True)
class SequenceTask:
    """One sequence to run: everything a worker process or Ray task needs."""

    name: str
    path: Path
    out: Path
    config: FdrioConfig
    workers: int
    plots: bool
    strict: bool


@dataclass(frozen=True)
class SequenceOutcome:
    """What one sequence gave: its drift, or why there is none."""

    name: str
    status: str
    format_name: str = ""
    scans: int | None = None
    skipped_inputs: int | None = None
    metrics: Metrics | None = None
    #: why the sequence failed or was not evaluated ("" when ok)
    error: str = ""


# -- discovery --------------------------------------------------------------
def find_sequences(root: Path) -> list[Path]:
    """Every folder under ``root`` (``root`` included) whose layout a reader
    recognises, in sorted order. A recognised folder is not searched further
    (its sub-folders are its own data); symbolic links are followed, each real
    folder visited once; hidden folders are skipped."""
    root = Path(root)
    if not root.is_dir():
        raise DatasetError(f"{root}: not a folder")
    found: list[Path] = []
    seen: set[Path] = set()

    def visit(folder: Path) -> None:
        real = folder.resolve()
        if real in seen:
            return
        seen.add(real)
        try:
            detect_format(folder)
        except DatasetError:
            for child in sorted(folder.iterdir()):
                if child.is_dir() and not child.name.startswith("."):
                    visit(child)
            return
        found.append(folder)

    visit(root)
    if not found:
        layouts = "; ".join(f"{name}: {' or '.join(markers)}" for name, markers in MARKERS.items())
        raise DatasetError(f"{root}: no sequence found in this folder or below it (a sequence folder holds {layouts})")
    return found


def sequence_name(root: Path, sequence: Path) -> str:
    """The sequence's path below ``root`` (unique, and its output folder's
    path below ``OUT``); ``root`` itself is named by its folder name."""
    relative = sequence.relative_to(root)
    return relative.as_posix() if relative.parts else root.resolve().name


def plan(root: Path, out: Path, config: FdrioConfig, *, workers: int, plots: bool = True, strict: bool = False) -> list[SequenceTask]:
    """One task per sequence found under ``root``, writing to ``out/<name>/``."""
    tasks = []
    for path in find_sequences(root):
        name = sequence_name(root, path)
        tasks.append(SequenceTask(name, path, out / name, config, workers, plots, strict))
    return tasks


# -- one sequence -----------------------------------------------------------
def run_sequence(task: SequenceTask) -> SequenceOutcome:
    """Run one sequence as ``fdrio run`` does; never raises.

    Any exception becomes a failed outcome naming it: one sequence's bad data
    (or a bug it triggers) must not cost the others their results.
    """
    from .report import run_and_write  # the one run-and-write path `fdrio run` and the demo use
    from ..datasets.registry import open_sequence

    format_name = ""
    try:
        reader = open_sequence(task.path, strict=task.strict)
        format_name = reader.format_name
        doc, metrics = run_and_write(reader, task.config, task.out, workers=task.workers, plots=task.plots, progress=False)
    except (DatasetError, ValueError, OSError) as err:
        return SequenceOutcome(task.name, FAILED, format_name, error=str(err))
    except Exception as err:  # noqa: BLE001 -- isolation is the point, see the docstring
        return SequenceOutcome(task.name, FAILED, format_name, error=f"{type(err).__name__}: {err}")
    return SequenceOutcome(
        task.name,
        OK if metrics is not None else NOT_EVALUATED,
        format_name,
        scans=doc["scans"],
        skipped_inputs=len(doc["skipped_inputs"]),
        metrics=metrics,
        error="" if metrics is not None else doc.get("evaluation_error", "no ground truth"),
    )


def _lost(task: SequenceTask, err: BaseException) -> SequenceOutcome:
    """The outcome of a task whose process died (killed, out of memory) before answering."""
    return SequenceOutcome(task.name, FAILED, error=f"the process running it died: {type(err).__name__}: {err}")


# -- running many -----------------------------------------------------------
def run_local(tasks: list[SequenceTask], jobs: int) -> Iterator[SequenceOutcome]:
    """The tasks in ``jobs`` local processes (in this process when 1), as they finish.

    The pool starts its processes with ``spawn``: each run forks its own
    scan-loading pool, and a fresh interpreter has no threads (progress bars,
    Ray) to fork."""
    if jobs <= 1:
        for task in tasks:
            yield run_sequence(task)
        return
    with ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
        futures: dict[Future, SequenceTask] = {pool.submit(run_sequence, task): task for task in tasks}
        for future in as_completed(futures):
            err = future.exception()
            yield _lost(futures[future], err) if err is not None else future.result()


def run_on_ray(tasks: list[SequenceTask], address: str) -> Iterator[SequenceOutcome]:
    """The tasks as Ray tasks, as they finish. ``address`` is what
    ``ray.init`` takes: ``local`` starts a private instance on this machine,
    ``auto`` joins the cluster this machine belongs to (``ray start``), else
    ``HOST:PORT`` or ``ray://HOST:PORT``. Each task reserves as many CPUs as
    its run has scan-loading processes; the cluster runs as many at once as
    its free CPUs allow. Workers must have fdrio installed and see the
    dataset and the output folder at the same paths (a shared file system)."""
    try:
        import ray
    except ImportError:
        raise BenchmarkError(f"--ray needs Ray, which is not installed: {RAY_INSTALL_HINT}") from None
    try:
        ray.init(address=address, include_dashboard=False, logging_level="warning")
    except ConnectionError as err:
        raise BenchmarkError(f"--ray {address}: {err}") from None
    try:
        remote = ray.remote(max_retries=0)(run_sequence)  # a failure is reported, not retried
        pending = {remote.options(num_cpus=task.workers).remote(task): task for task in tasks}
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            task = pending.pop(ready[0])
            try:
                yield ray.get(ready[0])
            except ray.exceptions.RayError as err:
                yield _lost(task, err)
    finally:
        ray.shutdown()


def collect(outcomes: Iterator[SequenceOutcome], total: int, *, progress: bool = True,
            report: Callable[[str], None] | None = None) -> list[SequenceOutcome]:
    """Drain ``outcomes`` behind a progress bar over the sequences, with one
    line (through ``report``, default: above the bar on stderr) for each
    sequence that failed; returns them sorted by name."""
    done: list[SequenceOutcome] = []
    with tqdm(total=total, unit="seq", desc="sequences", disable=not progress) as bar:
        say = report or (lambda line: bar.write(line, file=sys.stderr))
        for outcome in outcomes:
            done.append(outcome)
            if outcome.status == FAILED:
                say(failure_line(outcome))
            bar.update(1)
    return sorted(done, key=lambda o: o.name)


def failure_line(outcome: SequenceOutcome) -> str:
    fmt = f" ({outcome.format_name})" if outcome.format_name else ""
    return f"FAILED {outcome.name}{fmt}: {outcome.error}"


def default_workers(jobs: int) -> int:
    """Scan-loading processes per run when ``jobs`` runs share this machine."""
    return max(1, (os.cpu_count() or 1) // max(jobs, 1))


# -- the table --------------------------------------------------------------
def summary(outcomes: list[SequenceOutcome]) -> Metrics | None:
    """The mean over the evaluated sequences of their figures (each sequence
    weighs the same), or None when none was evaluated."""
    evaluated = [o.metrics for o in outcomes if o.metrics is not None]
    return mean_metrics(evaluated) if evaluated else None


def table_rows(outcomes: list[SequenceOutcome]) -> list[dict[str, Any]]:
    """One row per sequence, then the mean row (the columns of every table file)."""
    rows = []
    for o in outcomes:
        m = o.metrics
        rows.append({
            "sequence": o.name,
            "format": o.format_name,
            "status": o.status,
            "scans": o.scans,
            "length_m": m.path_length_m if m else None,
            "translation_error_percent": m.translation_error_percent if m else None,
            "rotation_error_deg_per_100m": m.rotation_error_deg_per_100m if m else None,
            "segments": m.n_segments if m else None,
            "skipped_inputs": o.skipped_inputs,
            "error": o.error,
        })
    mean = summary(outcomes)
    if mean is not None:
        rows.append({
            "sequence": "mean",
            "format": "",
            "status": f"{mean.n_sequences} of {len(outcomes)} sequences",
            "scans": None,
            "length_m": None,
            "translation_error_percent": mean.translation_error_percent,
            "rotation_error_deg_per_100m": mean.rotation_error_deg_per_100m,
            "segments": mean.n_segments,
            "skipped_inputs": None,
            "error": "",
        })
    return rows


def markdown_table(rows: list[dict[str, Any]]) -> str:
    def cell(value: Any, fmt: str = "") -> str:
        if value is None:
            return ""
        text = format(value, fmt) if fmt else str(value)
        return text.replace("|", "\\|").replace("\n", " ")

    lines = [
        "| sequence | format | scans | length [m] | t [%] | r [deg/100m] | status |",
        "|---|---|---:|---:|---:|---:|---|",
    ]
    for r in rows:
        status = r["status"] + (f": {r['error']}" if r["error"] else "")
        if r["skipped_inputs"]:
            status += f" ({r['skipped_inputs']} bad input items skipped)"
        name = f"**{r['sequence']}**" if r["sequence"] == "mean" else r["sequence"]
        lines.append(
            f"| {cell(name)} | {cell(r['format'])} | {cell(r['scans'])} | {cell(r['length_m'], '.1f')} "
            f"| {cell(r['translation_error_percent'], '.3f')} | {cell(r['rotation_error_deg_per_100m'], '.4f')} "
            f"| {cell(status)} |"
        )
    return "\n".join(lines) + "\n"


def csv_table(rows: list[dict[str, Any]]) -> str:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(rows[0]) if rows else ["sequence"], lineterminator="\n")
    writer.writeheader()
    for r in rows:
        writer.writerow({k: "" if v is None else (repr(v) if isinstance(v, float) else v) for k, v in r.items()})
    return buffer.getvalue()


def json_document(outcomes: list[SequenceOutcome], root: Path, config: FdrioConfig) -> dict[str, Any]:
    mean = summary(outcomes)
    return {
        "root": str(root),
        "sequences": [
            {
                "name": o.name,
                "format": o.format_name,
                "status": o.status,
                "scans": o.scans,
                "skipped_inputs": o.skipped_inputs,
                "error": o.error,
                "kitti": o.metrics.to_dict() if o.metrics else None,
            }
            for o in outcomes
        ],
        "mean": mean.to_dict() if mean else None,
        "failed": [o.name for o in outcomes if o.status == FAILED],
        "config": config.to_dict(),
    }


def write_tables(out: Path, outcomes: list[SequenceOutcome], root: Path, config: FdrioConfig) -> list[Path]:
    """``benchmark.md``, ``benchmark.csv`` and ``benchmark.json`` in ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    rows = table_rows(outcomes)
    texts = (
        markdown_table(rows),
        csv_table(rows),
        json.dumps(json_document(outcomes, root, config), indent=2) + "\n",
    )
    paths = [out / name for name in TABLE_FILES]
    for path, text in zip(paths, texts):
        path.write_text(text)
    return paths
