"""The radar odometry service's registration workers: they say when they are
ready (the service announces itself only then, so no scan of a live run
waits for a worker to start; measured before: the first scan's pose came 0.9 s
late and three of the first four scans were dropped), and their runs follow
sequence numbers, whatever scans were lost."""

from __future__ import annotations

import time
from pathlib import Path

from fdrio.config import FdrioConfig
from fdrio.datasets.registry import open_sequence
from fdrio.fusion.gyro import GyroIntegral
from fdrio.messages import encode
from fdrio.pipeline import ImuEvent, ScanEvent, cart_resolution, sensor_events
from fdrio.pipeline.pairing import HEADING_BLOCK
from fdrio.pipeline.scan_messages import stored_scan_message
from fdrio.pipeline.stream_registration import StreamRegistrar
from fdrio.presets import DEFAULT_PRESET, apply_preset
from fdrio.radar.odometry import RadarMeasurement


def test_workers_are_ready_once_started_and_warmed_up() -> None:
    registrar = StreamRegistrar(apply_preset(FdrioConfig(), DEFAULT_PRESET).radar, workers=2)
    try:
        assert registrar.wait_ready(timeout=60.0)
        assert registrar.in_flight == 0
    finally:
        registrar.close()


def test_workers_that_never_start_are_not_ready() -> None:
    registrar = StreamRegistrar(apply_preset(FdrioConfig(), DEFAULT_PRESET).radar, workers=1)
    try:
        for process in registrar._processes:  # killed while it is still importing
            process.kill()
            process.join()
        assert not registrar.wait_ready(timeout=1.0)
    finally:
        registrar.close()


def _streamed(config: FdrioConfig, drive: Path, until: int, skipped: set[int]) -> dict[int, RadarMeasurement | None]:
    """The measurement of each scan before ``until`` but those in ``skipped``
    (lost before the service, or in flight when it died), dispatched as the
    radar odometry service does: stored, with the gyro since the partner."""
    reader = open_sequence(drive)
    events = list(sensor_events(reader, config))
    gyro = GyroIntegral()
    gyro.extend([e.t for e in events if isinstance(e, ImuEvent)], [e.wz for e in events if isinstance(e, ImuEvent)])
    resolution = cart_resolution(config, reader.format_name)
    registrar = StreamRegistrar(config.radar, workers=2)
    try:
        partner_t, sent = None, 0
        for event in (e for e in events if isinstance(e, ScanEvent) and e.seq < until and e.seq not in skipped):
            message = stored_scan_message(event, reader.read_scan_file(event.path), 0, reader.format_name)
            registrar.dispatch(event.seq, encode(message), resolution, gyro, (partner_t or event.time, event.time))
            partner_t, sent = event.time, sent + 1
        results: dict[int, RadarMeasurement | None] = {}
        deadline = time.monotonic() + 120
        while len(results) < sent and time.monotonic() < deadline:
            results.update((r.header[0], r.measurement) for r in registrar.ready(1.0))
        return results
    finally:
        registrar.close()


def test_runs_follow_sequence_numbers_so_scans_lost_before_a_block_leave_its_measurements_as_they_were(short_drives) -> None:
    # the runs are whole heading blocks by sequence number: scans lost in one
    # block (10 and 11) must not shift the later blocks onto other workers,
    # where their chain of headings would start at another scan
    config = apply_preset(FdrioConfig(), DEFAULT_PRESET)
    assert config.radar.gyro_prior  # the chain of headings is what is at stake
    blocks = range(2 * HEADING_BLOCK, 3 * HEADING_BLOCK)
    full = _streamed(config, short_drives["boreas"], blocks.stop, set())
    gapped = _streamed(config, short_drives["boreas"], blocks.stop, {HEADING_BLOCK + 2, HEADING_BLOCK + 3})
    for seq in blocks:
        assert full[seq] is not None and gapped[seq] is not None, f"scan {seq} was not measured"
        assert (gapped[seq].vx, gapped[seq].vy, gapped[seq].wz) == (full[seq].vx, full[seq].vy, full[seq].wz), f"scan {seq}"
