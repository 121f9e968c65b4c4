"""benchmarks/other_simulator.py: its drives are another simulator configuration, recorded as such, in a layout the readers open."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from benchmark_scripts import load_benchmark
from fdrio.datasets.base import SIMULATED_MARKER
from fdrio.datasets.registry import open_sequence


def test_the_drive_records_the_other_imu_and_route_and_opens(tmp_path: Path, monkeypatch) -> None:
    module = load_benchmark("other_simulator")
    monkeypatch.setattr(sys, "argv", ["other_simulator.py", "boreas", "7", str(tmp_path), "--seconds", "2"])
    module.main()
    (sequence,) = [p for p in tmp_path.iterdir() if p.is_dir()]
    record = json.loads((sequence / SIMULATED_MARKER).read_text())
    text = json.dumps(record)
    assert '"gyro_bias": -0.0025' in text and '"initial_rest": 1.5' in text
    reader = open_sequence(sequence)
    assert len(reader.scan_paths()) == 8 and reader.imu() is not None


def test_its_initial_rest_can_be_removed(tmp_path: Path, monkeypatch) -> None:
    module = load_benchmark("other_simulator")
    monkeypatch.setattr(sys, "argv", ["other_simulator.py", "mulran", "7", str(tmp_path), "--seconds", "1", "--initial-rest", "0"])
    module.main()
    (sequence,) = [p for p in tmp_path.iterdir() if p.is_dir()]
    assert '"initial_rest": 0.0' in (sequence / SIMULATED_MARKER).read_text()
