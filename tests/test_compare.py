"""``fdrio compare`` end to end on a short simulated drive (the session's
``short_drives``, Boreas layout): every method in one table with finite
figures; on a radar-only copy of the drive the IMU methods say they do not
apply and FD-RIO still runs; a missing KISS-ICP says how to install it."""

from __future__ import annotations

import json
import math
import os
import shutil
import sys
from pathlib import Path

import pytest

from fdrio.baselines import dead_reckoning, gyro_radar, kiss_icp_peer
from fdrio.baselines.comparison import presets_compared
from fdrio.cli import main
from fdrio.presets import DEFAULT_PRESET

pytestmark = pytest.mark.slow

FDRIO_ROWS = [f"FD-RIO {p}" + (" (default)" if p == DEFAULT_PRESET else "") for p in presets_compared()]


@pytest.fixture(scope="module")
def compared(short_drives: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("compare")
    assert main(["compare", str(short_drives["boreas"]), "--peer", "kiss-icp", "--out", str(out), "--workers", "2"]) == 0
    return out


def _finite(*values: float) -> bool:
    return all(isinstance(v, float) and math.isfinite(v) for v in values)


def test_compare_tables_every_method_with_finite_figures(compared: Path, short_drives: dict[str, Path]) -> None:
    doc = json.loads((compared / "compare.json").read_text())
    rows = {row["method"]: row for row in doc["rows"]}
    assert list(rows) == [*FDRIO_ROWS, gyro_radar.NAME, dead_reckoning.NAME, kiss_icp_peer.NAME]
    n_scans = len(list((short_drives["boreas"] / "radar").glob("*.png")))
    for name, row in rows.items():
        assert row["error"] == "", name
        metrics = row["metrics"]
        assert _finite(metrics["translation_error_percent"], metrics["rotation_error_deg_per_100m"]), name
        assert metrics["n_segments"] > 0, name
        assert row["scans"] == n_scans, name
        assert _finite(row["scans_per_second"], row["registration_scans_per_second"], row["cpu_scans_per_second"]), name
        # summed over the processes registering at once (FD-RIO's workers), hence the bound
        assert 0 < row["registration_s"] < row["wall_s"] * (os.cpu_count() or 1), name
    # the baseline found its standstill in the radar; dead reckoning calibrated on it
    assert rows[gyro_radar.NAME]["notes"]["standstill_source"] == "radar"
    assert rows[dead_reckoning.NAME]["notes"]["standstill_s"] == rows[gyro_radar.NAME]["notes"]["standstill_s"]
    assert doc["simulated"] is True
    table = (compared / "compare.md").read_text()
    assert "(simulated)" in table.splitlines()[0]
    for name in rows:
        assert f"| {name} |" in table
    assert (compared / "trajectories.png").stat().st_size > 0


def test_compare_on_radar_only_input_runs_what_applies(short_drives: dict[str, Path], tmp_path: Path, monkeypatch) -> None:
    source = short_drives["boreas"]
    radar_only = tmp_path / source.name  # the same drive without its IMU file
    (radar_only / "applanix").mkdir(parents=True)
    shutil.copy(source / "applanix" / "radar_poses.csv", radar_only / "applanix")
    for name in ("radar", "calib"):
        (radar_only / name).symlink_to(source / name)
    for module in ("kiss_icp", "kiss_icp.config", "kiss_icp.kiss_icp"):  # as if the peers extra were not installed
        monkeypatch.setitem(sys.modules, module, None)
    out = tmp_path / "out"
    assert main(["compare", str(radar_only), "--peer", "kiss-icp", "--out", str(out), "--workers", "1"]) == 0
    rows = {row["method"]: row for row in json.loads((out / "compare.json").read_text())["rows"]}
    for name in FDRIO_ROWS:
        assert rows[name]["error"] == "" and _finite(rows[name]["metrics"]["translation_error_percent"])
    for name in (gyro_radar.NAME, dead_reckoning.NAME):
        assert rows[name]["error"].startswith("not applicable: needs an IMU"), rows[name]["error"]
        assert rows[name]["metrics"] is None
    assert "pip install '.[peers]'" in rows[kiss_icp_peer.NAME]["error"]
    assert f"| {gyro_radar.NAME} | not applicable: needs an IMU" in (out / "compare.md").read_text()


def test_ablation_gains_the_yardstick_rows_scored_as_compare_scores_them(compared: Path, short_drives: dict[str, Path]) -> None:
    from fdrio.config import FdrioConfig
    from fdrio.datasets.registry import open_sequence
    from fdrio.evaluation.ablation import run_ablation
    from fdrio.presets import apply_preset

    # the short drive stands too briefly for the paper rows' ground-truth bias
    # calibration; their bias does not touch rows 8 and 9, so any value does
    reader = open_sequence(short_drives["boreas"])
    rows, _ = run_ablation(reader, apply_preset(FdrioConfig(), "paper"), step=4, gyro_bias=0.0, workers=2, progress=False)
    yardsticks = {row.name: (row.number, row.metrics) for row in rows if row.name in (gyro_radar.NAME, dead_reckoning.NAME)}
    assert [number for number, _ in yardsticks.values()] == [8, 9]
    # the same methods on the same scans, the same scorer: the same figures as compare's
    compare_rows = {row["method"]: row["metrics"] for row in json.loads((compared / "compare.json").read_text())["rows"]}
    for name, (_, metrics) in yardsticks.items():
        assert metrics.translation_error_percent == pytest.approx(compare_rows[name]["translation_error_percent"], rel=1e-9)
        assert metrics.rotation_error_deg_per_100m == pytest.approx(compare_rows[name]["rotation_error_deg_per_100m"], rel=1e-9)
