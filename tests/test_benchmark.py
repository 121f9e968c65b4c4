"""``fdrio benchmark``: discovery, the table, failures kept per sequence, and
the same table from local processes and from a local Ray instance."""

from __future__ import annotations

import contextlib
import csv
import io
import json
import signal
import sys
from collections.abc import Iterator
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from fdrio.cli import main
from fdrio.config import FdrioConfig
from fdrio.datasets.base import DatasetError, PoseSeries
from fdrio.evaluation import benchmark
from fdrio.evaluation.benchmark import FAILED, NOT_EVALUATED, OK, SequenceOutcome
from fdrio.evaluation.kitti import evaluate_trajectory


@contextlib.contextmanager
def sigterm_kept() -> Iterator[None]:
    """``ray.init`` installs its driver's SIGTERM handler in this process (even
    when it finds no cluster); the rest of the suite gets the handler back."""
    previous = signal.getsignal(signal.SIGTERM)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def touch(path: Path, text: str = "") -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)


def test_discovery_finds_every_layout_once_and_not_inside_a_sequence(tmp_path: Path) -> None:
    root = tmp_path / "data"
    touch(root / "boreas" / "boreas-2021-08-05-13-34" / "applanix" / "radar_poses.csv")
    touch(root / "boreas" / "boreas-2021-08-05-13-34" / "extra" / "radar.timestamps")  # inside a sequence
    touch(root / "mulran" / "KAIST01" / "sensor_data" / "navtech_top_stamp.csv")
    touch(root / "oxford" / "2019-01-10-14-36-48" / "radar.timestamps")
    touch(root / "notes" / "readme.txt")
    touch(root / ".cache" / "old" / "radar.timestamps")  # hidden
    (root / "mulran-again").symlink_to(root / "mulran")  # the same real folder
    found = benchmark.find_sequences(root)
    assert [benchmark.sequence_name(root, p) for p in found] == [
        "boreas/boreas-2021-08-05-13-34", "mulran/KAIST01", "oxford/2019-01-10-14-36-48"]
    single = root / "oxford" / "2019-01-10-14-36-48"
    assert benchmark.find_sequences(single) == [single]
    assert benchmark.sequence_name(single, single) == "2019-01-10-14-36-48"


def test_a_folder_without_sequences_says_what_was_looked_for(tmp_path: Path, capsys) -> None:
    touch(tmp_path / "notes" / "readme.txt")
    with pytest.raises(DatasetError, match=r"no sequence found in this folder or below it.*applanix/radar_poses\.csv"):
        benchmark.find_sequences(tmp_path)
    assert main(["benchmark", str(tmp_path / "missing")]) == 1
    assert "missing: not a folder" in capsys.readouterr().err


def straight(length_m: float, scale: float = 1.0) -> PoseSeries:
    s = np.arange(int(length_m) + 1, dtype=np.float64)
    return PoseSeries(s / 10.0, s * scale, np.zeros_like(s), np.zeros_like(s))


def test_the_table_holds_each_sequence_the_mean_and_the_failures() -> None:
    a = evaluate_trajectory(straight(900.0), straight(900.0, 1.01), step=4, name="a")
    b = evaluate_trajectory(straight(300.0), straight(300.0, 1.03), step=4, name="b")
    outcomes = [
        SequenceOutcome("a", OK, "boreas", scans=900, skipped_inputs=0, metrics=a),
        SequenceOutcome("b", OK, "mulran", scans=300, skipped_inputs=2, metrics=b),
        SequenceOutcome("c", NOT_EVALUATED, "oxford", scans=6, skipped_inputs=0, error="too short"),
        SequenceOutcome("d", FAILED, "boreas", error="d/radar: bad | file"),
    ]
    rows = benchmark.table_rows(outcomes)
    assert [r["sequence"] for r in rows] == ["a", "b", "c", "d", "mean"]
    mean = rows[-1]
    assert mean["translation_error_percent"] == pytest.approx((a.translation_error_percent + b.translation_error_percent) / 2)
    assert mean["translation_error_percent"] == pytest.approx(2.0, abs=0.05) and mean["status"] == "2 of 4 sequences"
    md = benchmark.markdown_table(rows).splitlines()
    assert md[2].startswith("| a | boreas | 900 | 900.0 | 1.00") and "2 bad input items skipped" in md[3]
    assert md[5] == "| d | boreas |  |  |  |  | failed: d/radar: bad \\| file |"  # one row, the pipe escaped
    parsed = list(csv.DictReader(io.StringIO(benchmark.csv_table(rows))))
    assert float(parsed[0]["translation_error_percent"]) == a.translation_error_percent  # full precision
    assert parsed[3]["status"] == "failed" and parsed[3]["scans"] == ""
    doc = benchmark.json_document(outcomes, Path("/data"), FdrioConfig())
    assert doc["failed"] == ["d"] and doc["mean"]["n_sequences"] == 2
    assert doc["sequences"][1]["kitti"]["translation_error_percent"] == b.translation_error_percent


def test_a_crash_inside_one_sequence_becomes_its_failure(tmp_path: Path, monkeypatch) -> None:
    touch(tmp_path / "seq" / "radar.timestamps")

    def explode(*args, **kwargs):
        raise RuntimeError("a bug")

    monkeypatch.setattr("fdrio.evaluation.report.run_and_write", explode)
    monkeypatch.setattr("fdrio.datasets.registry.open_sequence", lambda path, strict=False: SimpleNamespace(format_name="oxford"))
    [task] = benchmark.plan(tmp_path, tmp_path / "out", FdrioConfig(), workers=1)
    outcome = benchmark.run_sequence(task)
    assert (outcome.status, outcome.format_name, outcome.error) == (FAILED, "oxford", "RuntimeError: a bug")
    lines: list[str] = []
    benchmark.collect(iter([outcome]), 1, progress=False, report=lines.append)
    assert lines == ["FAILED seq (oxford): RuntimeError: a bug"]


def test_ray_missing_says_how_to_install_it(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    with pytest.raises(benchmark.BenchmarkError, match=r"pip install 'fdrio\[ray\]'"):
        next(benchmark.run_on_ray([], "local"))


def test_no_ray_cluster_at_the_address_is_a_clear_error(monkeypatch) -> None:
    monkeypatch.delenv("RAY_ADDRESS", raising=False)  # 'auto' would otherwise follow it
    with sigterm_kept(), pytest.raises(benchmark.BenchmarkError, match="--ray auto: Could not find any running Ray instance"):
        next(benchmark.run_on_ray([], "auto"))


# -- end to end: two short simulated drives and a broken one, both ways -----
@pytest.fixture(scope="module")
def dataset(short_drives: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A Boreas and a MulRan drive (linked in, mixed layouts) and a Boreas
    folder whose radar scans are missing."""
    root = tmp_path_factory.mktemp("dataset")
    for fmt, sequence in short_drives.items():
        (root / fmt).mkdir()
        (root / fmt / sequence.name).symlink_to(sequence)
    touch(root / "broken" / "applanix" / "radar_poses.csv", "not a csv\n")
    return root


@pytest.fixture(scope="module")
def local_run(dataset: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, int, str]:
    out = tmp_path_factory.mktemp("local")
    return out, *_benchmark(dataset, out, ["--jobs", "2"])


@pytest.fixture(scope="module")
def ray_run(dataset: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, int, str]:
    out = tmp_path_factory.mktemp("ray")
    with sigterm_kept():
        return out, *_benchmark(dataset, out, ["--ray", "local"])


def _benchmark(root: Path, out: Path, how: list[str]) -> tuple[int, str]:
    capture = io.StringIO()  # module fixtures cannot use capsys
    with contextlib.redirect_stderr(capture):
        status = main(["benchmark", str(root), "--out", str(out), "--no-plots", "--no-progress", *how])
    return status, capture.getvalue()


@pytest.mark.slow
def test_local_and_ray_give_the_same_tables(local_run, ray_run) -> None:
    for name in benchmark.TABLE_FILES:
        assert (local_run[0] / name).read_bytes() == (ray_run[0] / name).read_bytes(), name


@pytest.mark.slow
@pytest.mark.parametrize("which", ["local_run", "ray_run"])
def test_the_broken_sequence_fails_alone(which: str, dataset: Path, short_drives: dict[str, Path], request) -> None:
    out, status, stderr = request.getfixturevalue(which)
    assert status == 1  # something failed
    failed = [line for line in stderr.splitlines() if line.startswith("FAILED")]
    assert failed == [f"FAILED broken (boreas): {dataset / 'broken'}: needs at least two readable radar scans, found 0"]
    doc = json.loads((out / "benchmark.json").read_text())
    expected = sorted([(f"{fmt}/{path.name}", OK) for fmt, path in short_drives.items()] + [("broken", FAILED)])
    assert [(s["name"], s["status"]) for s in doc["sequences"]] == expected


@pytest.mark.slow
def test_the_table_holds_each_runs_own_figures_and_their_mean(local_run) -> None:
    out = local_run[0]
    doc = json.loads((out / "benchmark.json").read_text())
    drift = []
    for sequence in doc["sequences"]:
        if sequence["status"] != OK:
            continue
        run = json.loads((out / sequence["name"] / "metrics.json").read_text())
        assert sequence["kitti"]["translation_error_percent"] == run["translation_error_percent"]
        assert sequence["scans"] == run["scans"] == 80
        assert (out / sequence["name"] / "gt_tum.txt").exists() and (out / sequence["name"] / "poses_tum.txt").exists()
        drift.append(run["translation_error_percent"])
    assert doc["mean"]["translation_error_percent"] == pytest.approx(np.mean(drift), rel=1e-12)
    md = (out / "benchmark.md").read_text().splitlines()
    assert md[-1].startswith("| **mean** |") and f"{np.mean(drift):.3f}" in md[-1]
