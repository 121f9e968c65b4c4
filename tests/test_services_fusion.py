"""The fusion service's order buffer: streams that arrive late and interleaved
come out in the offline merged order; in live mode lost items never block it.
And its output: what it fused at once leaves in bounded batches."""

from __future__ import annotations

import dataclasses
import time

from fdrio.bus import BATCH_MOST, Publisher, ServiceStats
from fdrio.config import FdrioConfig
from fdrio.messages import Imu, Init, Keys, OdomRadar, Pose, Status, decode_all, encode, encode_batch
from fdrio.pipeline.ordering import EventOrder, measurement_from
from fdrio.services.fusion import _Fuser, _Publisher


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


class _Wire:
    """Stands in for a zenoh publisher: keeps what was put."""

    def __init__(self) -> None:
        self.payloads: list[bytes] = []

    def put(self, payload: bytes) -> None:
        self.payloads.append(payload)


class _Bus:
    """What the fusion's publisher needs of a bus: keys, and publishers that keep their payloads."""

    def __init__(self) -> None:
        self.keys = Keys("v")
        self.wires: dict[str, _Wire] = {}

    def publisher(self, key: str) -> Publisher:
        return Publisher(self.wires.setdefault(key, _Wire()))


def _fused_payloads(batch: int) -> tuple[_Bus, list[Pose]]:
    """A fuser fed an init and 4 s of a merged stream (scans at 4 Hz, IMU at
    200 Hz), the IMU ``batch`` samples per message; the poses it sent."""
    bus = _Bus()
    fuser = _Fuser(FdrioConfig(), _Publisher(bus), ServiceStats())
    t0 = 100.0
    fuser.receive(bus.keys.init, encode(Init(0, t0, 0.0, 0.0, 0.0, "s", "boreas", 0.25, 16, 800)))
    samples: list[Imu] = []
    for k in range(16):
        fuser.receive(bus.keys.odom_radar, encode(OdomRadar(k, t0 + 0.25 * k, "none", len(samples))))
        fuser.apply_ready()
        scan_samples = [Imu(len(samples) + i, t0 + 0.25 * k + 0.005 * (i + 1), 0.1, 0.5, 0.0, k + 1) for i in range(50)]
        samples += scan_samples
        for i in range(0, 50, batch):
            fuser.receive(bus.keys.imu, encode_batch(scan_samples[i : i + batch]))
            fuser.apply_ready()
    fuser.apply_ready(flush=True)
    poses = [p for payload in bus.wires[bus.keys.pose].payloads for p in decode_all(payload, bus.keys.pose)]
    return bus, [p for p in poses if isinstance(p, Pose)]


def test_the_fusion_sends_what_it_fused_at_once_as_bounded_batches_with_the_same_poses() -> None:
    one_by_one_bus, one_by_one = _fused_payloads(1)
    batched_bus, batched = _fused_payloads(50)
    assert len(one_by_one_bus.wires[one_by_one_bus.keys.pose].payloads) == len(one_by_one) == 16 + 800
    pose_payloads = batched_bus.wires[batched_bus.keys.pose].payloads
    assert 16 < len(pose_payloads) < len(batched) / 10  # batches, not one message per event
    assert all(len(decode_all(p)) <= BATCH_MOST for p in pose_payloads)
    assert [p.seq for p in batched] == list(range(len(one_by_one)))
    assert batched == one_by_one  # the same events, fused the same
    states = [s for p in batched_bus.wires[batched_bus.keys.state].payloads for s in decode_all(p)]
    assert [s.seq for s in states] == [p.seq for p in batched] and [s.t for s in states] == [p.t for p in batched]


def test_a_restarted_fusion_counts_the_losses_of_the_state_it_resumes_from_not_of_an_older_status() -> None:
    # the status comes once a second: one from before the gap was counted
    # must not make a restart forget it (a kill test run lost 50 IMU samples that way)
    bus = _Bus()
    fuser = _Fuser(FdrioConfig(), _Publisher(bus), ServiceStats())
    t0 = 100.0
    init = Init(0, t0, 0.0, 0.0, 0.0, "s", "boreas", 0.25, 1, 30)
    fuser.receive(bus.keys.init, encode(init))
    fuser.receive(bus.keys.odom_radar, encode(OdomRadar(0, t0, "none", 0)))
    for seq in [*range(10), *range(20, 30)]:  # samples 10 to 19 never came
        fuser.receive(bus.keys.imu, encode(Imu(seq, t0 + 0.005 * (seq + 1), 0.1, 0.5, 0.0, 1)))
    fuser.apply_ready(flush=True)
    states = [s for payload in bus.wires[bus.keys.state].payloads for s in decode_all(payload)]
    poses = [p for payload in bus.wires[bus.keys.pose].payloads for p in decode_all(payload)]
    assert fuser.stats.counts["imu_lost"] == 10 and states[-1].imu_lost == 10 and states[-1].scans_lost == 0
    assert states[9].imu_lost == 0  # each state carries the count as it stood at its event
    stale = Status(0, t0, "fusion", {"imu_lost": 0, "scans_lost": 0, "resumed": 0}, 0.0, "running")
    restarted = _Fuser(FdrioConfig(), _Publisher(_Bus()), ServiceStats())
    restarted.resume(init, states[-1], poses[-1], poses[-1].seq + 1, stale)
    assert restarted.stats.counts["imu_lost"] == 10 and restarted.stats.counts["resumed"] == 1
    older = dataclasses.replace(states[-1], imu_lost=-1)  # a version-9 state: the status's count stands
    restarted = _Fuser(FdrioConfig(), _Publisher(_Bus()), ServiceStats())
    restarted.resume(init, older, poses[-1], poses[-1].seq + 1, dataclasses.replace(stale, counts={"imu_lost": 7}))
    assert restarted.stats.counts["imu_lost"] == 7
