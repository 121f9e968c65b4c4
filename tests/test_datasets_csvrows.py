"""The numeric CSV reader: the fast whole-table path and the row-by-row
checking path give the same rows, exact stamps and exact floats."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fdrio.datasets.base import InputReport
from fdrio.datasets.csvrows import read_rows, write_rows

COLUMNS = ("t_ns", "a", "b")


def test_fast_and_checked_paths_agree(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    rows = [(1_566_535_000_000_000_001 + k * 7, float(rng.normal()), float(rng.normal() * 1e-300)) for k in range(20)]
    clean = tmp_path / "clean.csv"
    write_rows(clean, rows, COLUMNS)
    fast = read_rows(clean, COLUMNS, InputReport(), header=True, int_columns=(0,))
    dirty = tmp_path / "dirty.csv"
    dirty.write_text(clean.read_text() + "1,2\n")  # one bad row forces the row-by-row path
    report = InputReport()
    checked = read_rows(dirty, COLUMNS, report, header=True, int_columns=(0,))
    assert report.problems == [f"{dirty}: line 22: expected 3 columns, got 2"]
    for got in (fast, checked):
        assert got.lines.tolist() == list(range(2, 22))
        assert got.ints[:, 0].tolist() == [r[0] for r in rows]  # ns stamps beyond float precision, exact
        assert np.array_equal(got.values[:, 1:], np.array([r[1:] for r in rows]))
