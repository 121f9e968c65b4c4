"""A scan travels as its file stores it: the replay forwards the PNG's bytes,
and the odometry's workers (and the logger's preview) decode them to exactly
the scan the dataset reader gives; a file that does not decode is an error
naming it, answered like any unreadable scan."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from fdrio import messages as m
from fdrio.config import FdrioConfig
from fdrio.datasets.base import DatasetError, RadarScan
from fdrio.datasets.registry import decode_scan, open_sequence
from fdrio.pipeline.events import ScanEvent
from fdrio.pipeline.scan_messages import decoded_scan_message, radar_scan_of, stored_scan_message
from fdrio.pipeline.stream_registration import StreamTask, _WorkerState
from fdrio.presets import DEFAULT_PRESET, apply_preset
from fdrio.services.replay import ScanSource


def _assert_same_scan(a: RadarScan, b: RadarScan) -> None:
    for f in dataclasses.fields(RadarScan):
        x, y = getattr(a, f.name), getattr(b, f.name)
        assert np.array_equal(x, y) if isinstance(x, np.ndarray) else x == y, f.name


def _stored(reader, path: Path, seq: int = 0) -> m.Scan:
    event = ScanEvent(seq, reader.scan_time(path), path)
    return m.decode(m.encode(stored_scan_message(event, reader.read_scan_file(path), 0, reader.format_name)))


def test_a_stored_scan_decodes_to_the_readers_scan_in_every_layout(oxford_tiny: Path, short_drives: dict[str, Path]) -> None:
    for root in (oxford_tiny, short_drives["boreas"], short_drives["mulran"]):
        reader = open_sequence(root)
        path = reader.scan_paths()[1]
        message = _stored(reader, path)
        assert message.power.size == 0 and message.encoded == path.read_bytes()
        assert message.t == reader.read_scan(path).timestamp
        _assert_same_scan(radar_scan_of(message), reader.read_scan(path))
        # decoded, as a driver sends it: the sensor's Doppler constant travels too
        decoded = m.decode(m.encode(decoded_scan_message(ScanEvent(1, message.time, path), reader.read_scan(path), 0)))
        _assert_same_scan(radar_scan_of(decoded), reader.read_scan(path))


def test_a_decoded_scan_message_gives_its_own_arrays_back() -> None:
    power = np.arange(24, dtype=np.uint8).reshape(4, 6)
    message = m.Scan(0, 1.0, 1.0, 0, power, np.arange(4) * 0.1, 1.0 + np.arange(4) * 1e-3, 0.05, 0.1, "driver")
    scan = radar_scan_of(message)
    assert np.array_equal(scan.power, power) and (scan.range_resolution, scan.range_offset) == (0.05, 0.1)


def test_a_file_that_cannot_be_read_travels_as_an_error(tmp_path: Path) -> None:
    event = ScanEvent(3, 1.5, tmp_path / "missing.png")
    message = stored_scan_message(event, "radar/missing.png: file not found", 7, "boreas")
    assert message.error and not message.encoded and m.decode(m.encode(message)).imu_before == 7


def test_bytes_that_do_not_decode_are_an_error_naming_the_file(oxford_tiny: Path) -> None:
    reader = open_sequence(oxford_tiny)
    path = reader.scan_paths()[0]
    data = bytearray(path.read_bytes())
    data[200:4000] = bytes(3800)  # whole file (signature and end chunk), zlib stream broken
    with pytest.raises(DatasetError, match=rf"{path.name}.*corrupt PNG"):
        decode_scan("oxford", bytes(data), path)
    with pytest.raises(DatasetError, match="unknown scan format 'lidar'"):
        decode_scan("lidar", bytes(data), path)


def test_a_worker_answers_a_corrupt_stored_scan_with_its_error_and_registers_the_good_ones(oxford_tiny: Path) -> None:
    reader = open_sequence(oxford_tiny)
    paths = reader.scan_paths()
    worker = _WorkerState(apply_preset(FdrioConfig(), DEFAULT_PRESET).radar)
    empty = np.zeros(0)

    def task(dispatch: int, message: m.Scan) -> StreamTask:
        return StreamTask(dispatch, m.encode(message), 0.2384 * 2, empty, empty)

    first = worker.handle(task(0, _stored(reader, paths[0], 0)))
    corrupt = dataclasses.replace(_stored(reader, paths[1], 1), encoded=paths[1].read_bytes()[:100] + bytes(50_000) + b"IEND\xaeB`\x82")
    bad = worker.handle(task(1, corrupt))
    good = worker.handle(task(2, _stored(reader, paths[2], 2)))
    assert first is not None and first.measurement is None and first.error == ""
    assert bad is not None and bad.measurement is None and paths[1].name in bad.error
    assert good is not None and good.measurement is not None  # paired with scan 0, the newest readable
    assert good.measurement.t_prev == reader.read_scan(paths[0]).timestamp


def test_the_replay_forwards_files_in_lossless_mode_and_decoded_sweeps_in_live_mode(tmp_path: Path, oxford_tiny: Path) -> None:
    reader = open_sequence(oxford_tiny)
    paths = reader.scan_paths()
    events = [ScanEvent(i, reader.scan_time(p), p) for i, p in enumerate(paths[:3])]
    events[1] = ScanEvent(1, events[1].time, tmp_path / "gone.png")
    sources = (ScanSource(reader, stored=True), ScanSource(reader, stored=False))
    stored, decoded = ([source.message(e, data, 5) for e, data in zip(events, source.reads(events))] for source in sources)
    assert [bool(s.encoded) for s in stored] == [True, False, True] and "gone.png: file not found" in stored[1].error
    assert [s.power.size > 0 for s in decoded] == [True, False, True] and "gone.png: file not found" in decoded[1].error
    for a, b in zip(stored[::2], decoded[::2]):
        assert a.imu_before == b.imu_before == 5 and a.t == b.t
        _assert_same_scan(radar_scan_of(a), radar_scan_of(b))
