"""Format names, ``--format auto`` and the writers the simulator asks for."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fdrio.datasets.base import DatasetError, PoseSeries
from fdrio.datasets.boreas import BoreasReader
from fdrio.datasets.mulran import MulranReader
from fdrio.datasets.oxford import OxfordReader
from fdrio.datasets.registry import FORMAT_CHOICES, READERS, detect_format, open_sequence, writer_for


def written(fmt: str, root: Path) -> Path:
    """A minimal sequence written by the format's own writer (ground truth only)."""
    writer = writer_for(fmt, root)
    t = np.array([1.6e9, 1.6e9 + 0.25])
    writer.write_ground_truth(PoseSeries(t, np.zeros(2), np.zeros(2), np.zeros(2), np.array([1_600_000_000_000_000, 1_600_000_000_250_000])))
    writer.finish()
    return root


@pytest.mark.parametrize("fmt", ["boreas", "mulran", "oxford"])
def test_auto_detects_what_the_writer_wrote(tmp_path: Path, fmt: str) -> None:
    root = written(fmt, tmp_path / fmt)
    assert detect_format(root) == fmt
    reader = open_sequence(root)
    assert type(reader) is READERS[fmt] and reader.format_name == fmt


def test_auto_detects_the_real_samples(oxford_tiny: Path, boreas_gt: Path) -> None:
    assert isinstance(open_sequence(oxford_tiny), OxfordReader)
    assert isinstance(open_sequence(boreas_gt), BoreasReader)


def test_unknown_layout_lists_what_was_looked_for(tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("nothing here")
    with pytest.raises(DatasetError) as err:
        detect_format(tmp_path)
    message = str(err.value)
    assert str(tmp_path) in message
    for expected in ("boreas: applanix/radar_poses.csv", "mulran: sensor_data/radar/polar/*.png", "oxford: radar.timestamps"):
        assert expected in message


def test_ambiguous_layout_is_refused(tmp_path: Path) -> None:
    (tmp_path / "radar.timestamps").write_text("")
    (tmp_path / "sensor_data").mkdir()
    (tmp_path / "sensor_data" / "xsens_imu.csv").write_text("")
    with pytest.raises(DatasetError, match="more than one format.*mulran: sensor_data/xsens_imu.csv.*oxford: radar.timestamps"):
        detect_format(tmp_path)


def test_explicit_format_and_errors(tmp_path: Path) -> None:
    assert isinstance(open_sequence(tmp_path, format="mulran"), MulranReader)
    with pytest.raises(DatasetError, match="unknown format 'kitti'.*auto, boreas, mulran, oxford"):
        open_sequence(tmp_path, format="kitti")
    with pytest.raises(DatasetError, match="not a folder"):
        detect_format(tmp_path / "absent")
    with pytest.raises(DatasetError, match="unknown format"):
        writer_for("kitti", tmp_path)
    assert FORMAT_CHOICES == ("auto", "boreas", "mulran", "oxford")
