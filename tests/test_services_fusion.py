"""The fusion service's order buffer: streams that arrive late and interleaved
come out in the offline merged order; in live mode lost items never block it."""

from __future__ import annotations

import time

from fdrio.messages import Imu, OdomRadar
from fdrio.pipeline.ordering import EventOrder, measurement_from


def _merged(n_scans: int, imu_per_scan: int) -> list[Imu | OdomRadar]:
    """A merged stream as sensor_events makes it: scan k, then imu_per_scan IMU samples."""
    out: list[Imu | OdomRadar] = []
    n_imu = 0
    for k in range(n_scans):
        out.append(OdomRadar(k, float(len(out)), "none", n_imu))
        for _ in range(imu_per_scan):
            out.append(Imu(n_imu, float(len(out)), 0.0, 0.0, 0.0, k + 1))
            n_imu += 1
    return out


def test_lossless_restores_the_merged_order_whatever_the_radar_latency() -> None:
    events = _merged(6, 5)
    imu = [e for e in events if isinstance(e, Imu)]
    radar = [e for e in events if isinstance(e, OdomRadar)]
    order = EventOrder(hold_s=None)
    applied: list = []
    # the radar outputs arrive two scans late: all IMU first, radar trickling in
    for i, sample in enumerate(imu):
        order.add(sample)
        if i % 5 == 4 and radar:
            order.add(radar.pop(0))
        applied += [msg for msg, _ in order.ready()]
    for output in radar:
        order.add(output)
        applied += [msg for msg, _ in order.ready()]
    assert applied == events
    assert len(order) == 0 and order.forced == 0


def test_an_imu_sample_waits_for_the_scan_before_it() -> None:
    order = EventOrder(hold_s=None)
    order.add(Imu(0, 1.0, 0.0, 0.0, 0.0, 1))  # follows scan 0
    assert order.ready() == []
    scan0 = OdomRadar(0, 0.5, "none", 0)
    order.add(scan0)
    assert [type(msg) for msg, _ in order.ready()] == [OdomRadar, Imu]


def test_live_mode_lost_scan_is_resolved_by_the_next_one() -> None:
    order = EventOrder(hold_s=60.0)
    order.add(Imu(0, 1.0, 0.0, 0.0, 0.0, 1))  # after scan 0, which was dropped
    order.add(Imu(1, 2.0, 0.0, 0.0, 0.0, 2))  # after scan 1
    assert order.ready() == []
    order.add(OdomRadar(1, 1.5, "none", 1))   # scan 1 arrives: scan 0 will never come
    assert [msg.t for msg, _ in order.ready()] == [1.0, 1.5, 2.0]


def test_live_mode_goes_on_without_an_item_held_too_long() -> None:
    order = EventOrder(hold_s=0.05)
    order.add(Imu(0, 1.0, 0.0, 0.0, 0.0, 1))
    assert order.ready() == []
    time.sleep(0.06)
    released = order.ready()
    assert len(released) == 1 and released[0][1] >= 0.05 and order.forced == 1


def test_flush_releases_everything_in_order() -> None:
    order = EventOrder(hold_s=None)
    order.add(Imu(3, 4.0, 0.0, 0.0, 0.0, 2))
    order.add(Imu(2, 3.0, 0.0, 0.0, 0.0, 2))
    assert [msg.seq for msg, _ in order.ready(flush=True)] == [2, 3]


def test_a_measurement_message_rebuilds_the_radar_measurement() -> None:
    message = OdomRadar(3, 1.75, "measurement", 40, 1.5, 5.0, 0.1, 0.02, 0.8, True, 1.25, 0.025, 0.005, 0.7)
    m = measurement_from(message)
    assert (m.t, m.t_prev, m.vx, m.vy, m.wz, m.quality, m.accepted) == (1.75, 1.5, 5.0, 0.1, 0.02, 0.8, True)
    assert (m.registration.dx, m.registration.dy, m.registration.dyaw, m.registration.quality) == (1.25, 0.025, 0.005, 0.7)
    assert measurement_from(OdomRadar(0, 1.0, "none", 0)) is None
