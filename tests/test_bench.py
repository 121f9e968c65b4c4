"""``fdrio bench`` smoke test: it runs with one repetition and prints the
tables a reader expects (structure only; speed belongs to the benchmark
itself, never to a test)."""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

import pytest

from fdrio.bench import radar_configs
from fdrio.cli import main
from fdrio.presets import DEFAULT_PRESET

RADAR_STAGES = ("polar->cart", "prepare", "rotation", "translation", "register", "total per scan")
NUMBER = r"\d+(\.\d+)?(e[-+]?\d+)?"


def table_rows(text: str, title: str) -> dict[str, list[str]]:
    """The body rows (first cell -> other cells) of the markdown table under ``## title``."""
    section = text.split(f"## {title}", 1)[1].split("\n## ", 1)[0]
    lines = [line for line in section.splitlines() if line.startswith("|")]
    assert len(lines) >= 3, f"no table under {title!r}"
    assert set(lines[1].replace("|", "")) == {"-"}
    rows = {}
    for line in lines[2:]:
        cells = [c.strip() for c in line.strip("|").split("|")]
        rows[cells[0]] = cells[1:]
    return rows


def all_numbers(cells: list[str]) -> bool:
    return all(re.fullmatch(NUMBER, c) for c in cells)


def test_bench_prints_every_table_and_writes_json(tmp_path: Path, capsys, oxford_tiny: Path):
    out = tmp_path / "bench.json"
    assert main(["bench", "--repeats", "1", "--json", str(out), "--sequence", str(oxford_tiny)]) == 0
    text = capsys.readouterr().out
    assert text.startswith("# fdrio bench")
    assert re.search(r"Machine: .+, \d+ cores", text)
    assert "real Oxford scans" in text

    radar = table_rows(text, "Radar front end, ms per scan")
    assert tuple(radar) == RADAR_STAGES
    # paper, and the default preset without an IMU and with the gyro's turn
    assert all(len(cells) == 9 and all_numbers(cells) for cells in radar.values())
    loading = table_rows(text, "Loading, ms per scan")
    assert set(loading) == {
        "PNG decode, Boreas (simulated scan)", "the same file, OpenCV's decode (Boreas)",
        "the same, out to the default image's reach (108 m: what the registration decodes)",
        "PNG decode, Oxford (real scan)", "the same file, OpenCV's decode (Oxford)",
    }
    assert all(all_numbers(cells) for cells in loading.values())
    kf = table_rows(text, "Kalman filter, ms per call")
    assert set(kf) == {"per IMU sample", "per radar update"}
    end_to_end = table_rows(text, f"End to end (run_offline, {oxford_tiny})")
    workers = os.cpu_count() or 1
    every_core = f"{DEFAULT_PRESET}, {workers} processes" if workers > 1 else f"{DEFAULT_PRESET}, 1 process"
    assert set(end_to_end) == {every_core, f"{DEFAULT_PRESET}, 1 process", "paper, 1 process"}
    assert all(cells[0] == "6" and all_numbers(cells[1:]) for cells in end_to_end.values())  # six scans, and figures

    report = json.loads(out.read_text())
    assert report["machine"]["cores"] >= 1 and report["repeats"] == 1
    stages = {(r["group"], r["config"], r["stage"]) for r in report["stages"]}
    assert {("radar", c, s) for c in radar_configs() for s in RADAR_STAGES} <= stages
    assert all(r["ms_min"] <= r["ms_median"] and r["repeats"] == 1 for r in report["stages"])
    assert [(r["config"], r["workers"]) for r in report["sequence"]][-2:] == [(DEFAULT_PRESET, 1), ("paper", 1)]
    assert report["sequence"][0]["workers"] == workers
    assert all(r["decode_only_scans_per_s"] > 0 for r in report["sequence"])


def test_bench_falls_back_to_simulated_scans(tmp_path: Path, capsys, monkeypatch):
    monkeypatch.setenv("FDRIO_SHARED_DATA", str(tmp_path / "absent"))
    assert main(["bench", "--repeats", "1"]) == 0
    text = capsys.readouterr().out
    assert "simulated Boreas scans" in text
    assert "Oxford (real scan)" not in text
    assert tuple(table_rows(text, "Radar front end, ms per scan")) == RADAR_STAGES
    assert "End to end" not in text


@pytest.mark.parametrize("argv", [["bench", "--repeats", "0"], ["bench", "--workers", "-1"]])
def test_bench_rejects_bad_counts(argv, capsys):
    with pytest.raises(SystemExit) as err:
        main(argv)
    assert err.value.code == 2
    assert "must be >= 1" in capsys.readouterr().err
