"""Bad input: every case names the file (and line) and the problem; strict
mode raises, lenient mode skips only the bad item and counts it."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from fdrio.datasets.base import DatasetError, ImuSeries
from fdrio.datasets.boreas import IMU_COLUMNS, BoreasReader, BoreasWriter
from fdrio.datasets.constants import BOREAS_OLD, OXFORD
from fdrio.datasets.csvrows import format_row
from fdrio.datasets.oxford import OxfordReader, OxfordWriter
from fdrio.datasets.registry import open_sequence

from scan_helpers import make_scan
from test_datasets_boreas import BEFORE_US


def boreas_sequence(root: Path, n_scans: int = 3, n_imu: int = 5) -> Path:
    writer = BoreasWriter(root)
    for k in range(n_scans):
        writer.write_scan(make_scan(BEFORE_US + k * 250_000, BOREAS_OLD, k))
    t = (BEFORE_US + np.arange(n_imu) * 5000) / 1e6
    writer.write_imu(ImuSeries(t, np.full(n_imu, 0.1), np.full(n_imu, 1.0), np.zeros(n_imu)))
    writer.finish()
    return root


def replace_imu_line(root: Path, line: int, text: str) -> Path:
    path = root / "applanix" / "imu.csv"
    lines = path.read_text().splitlines()
    lines[line - 1] = text
    path.write_text("\n".join(lines) + "\n")
    return path


def scan_file(root: Path, index: int) -> Path:
    return sorted((root / "radar").glob("*.png"), key=lambda p: int(p.stem))[index]


def assert_reported(reader_factory, read, pattern: str, kept: int) -> None:  # type: ignore[no-untyped-def]
    """Lenient: one problem matching ``pattern``, ``kept`` good items; strict: raises it."""
    lenient = reader_factory(False)
    items = read(lenient)
    assert len(items) == kept
    assert lenient.report.skipped == 1, lenient.report.problems
    assert re.search(pattern, lenient.report.problems[0])
    assert "skipped 1 bad item" in lenient.report.summary()
    with pytest.raises(DatasetError, match=pattern):
        read(reader_factory(True))


def scans_of(reader) -> list:  # type: ignore[no-untyped-def]
    return list(reader.scans())


def imu_of(reader) -> list:  # type: ignore[no-untyped-def]
    imu = reader.imu()
    return [] if imu is None else list(imu.t)


def test_truncated_png(tmp_path: Path) -> None:
    root = boreas_sequence(tmp_path)
    bad = scan_file(root, 1)
    bad.write_bytes(bad.read_bytes()[:5000])
    assert_reported(lambda s: BoreasReader(root, strict=s), scans_of, rf"{bad.name}: truncated PNG", kept=2)


def test_not_a_png(tmp_path: Path) -> None:
    root = boreas_sequence(tmp_path)
    bad = scan_file(root, 0)
    bad.write_text("hello")
    assert_reported(lambda s: BoreasReader(root, strict=s), scans_of, rf"{bad.name}: not a PNG", kept=2)


def test_wrong_width_for_the_format(tmp_path: Path) -> None:
    root = boreas_sequence(tmp_path)
    # an Oxford-width scan (3768 bins) where Boreas 2021-08 has 3360
    oxford = make_scan(BEFORE_US + 1_000_000, OXFORD, 9)
    path = OxfordWriter(tmp_path / "ox").write_scan(oxford)
    target = root / "radar" / f"{BEFORE_US + 1_000_000}.png"
    target.write_bytes(path.read_bytes())
    assert_reported(lambda s: BoreasReader(root, strict=s), scans_of, rf"{target.name}: image is 400 x 3779.*3360 range bins", kept=3)


def test_missing_scan_listed_in_the_index(tmp_path: Path) -> None:
    writer = OxfordWriter(tmp_path)
    for k in range(3):
        writer.write_scan(make_scan(BEFORE_US + k * 250_000, OXFORD, k))
    writer.finish()
    missing = scan_file(tmp_path, 1)
    missing.unlink()
    assert_reported(lambda s: OxfordReader(tmp_path, strict=s), scans_of, rf"{missing.name}: file not found", kept=2)


def test_missing_imu_file(tmp_path: Path) -> None:
    root = boreas_sequence(tmp_path)
    (root / "applanix" / "imu.csv").unlink()
    assert_reported(lambda s: BoreasReader(root, strict=s), imu_of, r"imu.csv: file not found", kept=0)


def test_csv_row_with_the_wrong_column_count(tmp_path: Path) -> None:
    root = boreas_sequence(tmp_path)
    replace_imu_line(root, 3, "1628184886.5,0.1,0.0,0.0")
    assert_reported(lambda s: BoreasReader(root, strict=s), imu_of, r"imu.csv: line 3: expected 7 columns, got 4", kept=4)


def test_csv_row_with_nan(tmp_path: Path) -> None:
    root = boreas_sequence(tmp_path)
    replace_imu_line(root, 4, format_row([1628184886.56, 0.1, 0.0, 0.0, 0.0, float("nan"), 0.0]))
    assert_reported(lambda s: BoreasReader(root, strict=s), imu_of, r"imu.csv: line 4: column accely is nan", kept=4)


def test_csv_row_going_back_in_time(tmp_path: Path) -> None:
    root = boreas_sequence(tmp_path)
    replace_imu_line(root, 4, format_row([1.0, 0.1, 0.0, 0.0, 0.0, 1.0, 0.0]))
    assert_reported(
        lambda s: BoreasReader(root, strict=s), imu_of, r"imu.csv: line 4: GPSTime 1.0 does not come after", kept=4
    )
    # the good neighbours on both sides survive, with their values
    imu = BoreasReader(root).imu()
    assert imu is not None and np.all(np.diff(imu.t) > 0) and np.all(imu.ax == 1.0)


def test_csv_with_a_wrong_header(tmp_path: Path) -> None:
    root = boreas_sequence(tmp_path)
    replace_imu_line(root, 1, ",".join(IMU_COLUMNS[::-1]))
    assert_reported(lambda s: BoreasReader(root, strict=s), imu_of, r"imu.csv: line 1: unexpected header", kept=0)


def test_scan_going_back_in_time(tmp_path: Path) -> None:
    root = boreas_sequence(tmp_path)
    # a file named later than its rows say: its scan time comes before the previous scan's
    early = make_scan(BEFORE_US - 1_000_000, BOREAS_OLD, 7)
    path = BoreasWriter(tmp_path / "other").write_scan(early)
    (root / "radar" / f"{BEFORE_US + 900_000}.png").write_bytes(path.read_bytes())
    assert_reported(lambda s: BoreasReader(root, strict=s), scans_of, r"does not come after the previous scan", kept=3)


def test_open_sequence_strict_flag_reaches_the_reader(tmp_path: Path) -> None:
    root = boreas_sequence(tmp_path)
    assert open_sequence(root, strict=True).report.strict is True
    assert open_sequence(root).report.strict is False


def test_mulran_scan_of_the_wrong_shape(tmp_path: Path) -> None:
    from fdrio.datasets.mulran import MulranReader
    from fdrio.datasets.png import write_gray_png

    polar = tmp_path / "sensor_data" / "radar" / "polar"
    write_gray_png(polar / "1566535000125000000.png", np.zeros((3360, 400), np.uint8))
    write_gray_png(polar / "1566535000375000000.png", np.zeros((400, 3360), np.uint8))  # not transposed
    assert_reported(
        lambda s: MulranReader(tmp_path, strict=s), scans_of, r"1566535000375000000.png: image is 400 x 3360, a MulRan scan is 3360 x 400", kept=1
    )


def test_mulran_imu_row_without_an_orientation(tmp_path: Path) -> None:
    from fdrio.datasets.csvrows import write_rows
    from fdrio.datasets.mulran import MulranReader

    good = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.1, 0.5, 0.0, 9.8, 0.0, 0.0, 0.0)
    zero_q = (0.0, 0.0, 0.0, 0.0) + good[4:]
    stamps = [1566535000000000000 + k * 10_000_000 for k in range(3)]
    write_rows(tmp_path / "sensor_data" / "xsens_imu.csv", [(stamps[0], *good), (stamps[1], *zero_q), (stamps[2], *good)])
    assert_reported(lambda s: MulranReader(tmp_path, strict=s), imu_of, r"xsens_imu.csv: line 2: orientation quaternion", kept=2)
