"""The transport over real zenoh sessions on loopback (one hub, peers that connect)."""

from __future__ import annotations

import time
from collections.abc import Iterator

import numpy as np
import pytest

from fdrio import messages as m
from fdrio.bus import HELD_DEPTH, UNCHECKED_DEPTH, Bus, BusError, BusSettings, Latest, LatestValues, free_port, loopback


@pytest.fixture()
def port() -> int:
    return free_port()


@pytest.fixture()
def hub(port: int) -> Iterator[Bus]:
    bus = Bus(loopback(port, hub=True), "t", "hub")
    yield bus
    bus.close(linger=0)


def _peer(port: int, service: str, mode: str = "lossless") -> Bus:
    return Bus(loopback(port, hub=False), "t", service, mode)


def _drain(box, n: int, timeout: float = 10.0) -> list[tuple[str, bytes]]:
    got, deadline = [], time.monotonic() + timeout
    while len(got) < n and time.monotonic() < deadline:
        item = box.get(0.1)
        if item is not None:
            got.append(item)
    return got


def test_lossless_delivers_everything_in_order_after_the_handshake(hub: Bus, port: int) -> None:
    sender, receiver = _peer(port, "sender"), _peer(port, "receiver")
    try:
        box = receiver.inbox(receiver.keys.imu, receiver.keys.eos)
        receiver.announce()
        sender.wait_for(["receiver"], timeout=10)
        imu = sender.publisher(sender.keys.imu)
        eos = sender.publisher(sender.keys.eos, control=True)
        n = 3000
        for i in range(n):
            imu.put(m.Imu(i, float(i), 0.0, 0.0, 0.0, 0))
        eos.put(m.Eos(0, 0.0, "sender", {"imu": n}))
        got = _drain(box, n + 1)
        decoded = [m.decode(payload) for _, payload in got]
        assert [d.seq for d in decoded[:-1]] == list(range(n))
        assert isinstance(decoded[-1], m.Eos) and decoded[-1].counts == {"imu": n}
        assert imu.sent == n
    finally:
        sender.close(linger=0)
        receiver.close(linger=0)


def test_wait_for_times_out_naming_the_missing_service(hub: Bus) -> None:
    with pytest.raises(BusError, match="nobody"):
        hub.wait_for(["nobody"], timeout=0.3)


def test_liveliness_follows_the_service(hub: Bus, port: int) -> None:
    peer = _peer(port, "worker")
    peer.announce()
    alive = hub.alive()
    assert alive.wait_for(["worker"], timeout=10) == set()
    peer.close(linger=0)
    deadline = time.monotonic() + 10
    while "worker" in alive.names() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert "worker" not in alive.names()


def test_status_messages_carry_the_counters(hub: Bus, port: int) -> None:
    box = hub.inbox(hub.keys.status_all)
    peer = _peer(port, "counter")
    try:
        hub.alive().wait_for(["counter"], timeout=0)  # subscribe to liveliness before it appears
        peer.announce()
        hub.wait_for(["counter"], timeout=10)
        peer.stats.add("in", 5)
        peer.stats.add("dropped")
        peer.stats.latency(0.5)
        peer.stats.latency(1.5)
        peer.start_status(period=0.1)
        got = _drain(box, 1)
        status = m.decode(got[0][1])
        assert isinstance(status, m.Status) and status.service == "counter"
        assert status.counts == {"in": 5, "dropped": 1} and status.latency == pytest.approx(1.0)
    finally:
        peer.close(linger=0)


def test_latest_keeps_the_newest_and_counts_what_it_overwrote() -> None:
    slot = Latest()
    for i in range(5):
        slot.push("k", bytes([i]))
    assert slot.get(0.0) == ("k", bytes([4]))
    assert slot.dropped == 4
    assert slot.get(0.01) is None


def _held(memory: LatestValues) -> dict[tuple[str, str], m.Message]:
    """The newest message of each slot."""
    return {slot: m.decode_all(payloads[-1])[-1] for slot, payloads in memory.held().items()}


def test_the_memory_answers_the_newest_valid_payload_of_each_key_and_each_ended_stream() -> None:
    keys = m.Keys("t")
    memory = LatestValues()
    for seq in range(3 * UNCHECKED_DEPTH):  # more than it holds unchecked: the newest still wins
        memory.push(keys.imu, m.encode_batch([m.Imu(2 * seq + k, 1.0 + seq, 0.0, 0.0, 0.0, 0) for k in range(2)]))
    memory.push(keys.eos, m.encode(m.Eos(0, 5.0, "replay", {})))
    memory.push(keys.eos, m.encode(m.Eos(0, 6.0, "radar_odometry", {})))
    held = _held(memory)
    assert held[(keys.imu, "")].seq == 2 * (3 * UNCHECKED_DEPTH - 1) + 1  # a batch: its last message
    assert {slot for key, slot in held if key == keys.eos} == {"replay", "radar_odometry"}
    memory.push(keys.imu, b"\x93not a message")  # malformed: never displaces the good one, then or later
    memory.push(keys.imu, m.encode(m.State(0, 1.0, np.zeros(5), "imu", np.eye(5), 0.0)))  # a state is not an IMU sample
    assert _held(memory)[(keys.imu, "")].seq == held[(keys.imu, "")].seq
    assert _held(memory)[(keys.imu, "")].seq == held[(keys.imu, "")].seq
    memory.push(keys.imu, m.encode(m.Imu(999, 99.0, 0.0, 0.0, 0.0, 0)))
    assert _held(memory)[(keys.imu, "")].seq == 999
    # the newest HELD_DEPTH valid payloads of a key are answered, oldest first; one marker per ended stream
    kept = memory.held()
    assert [m.decode_all(p)[-1].seq for p in kept[(keys.imu, "")]] == [held[(keys.imu, "")].seq, 999][-HELD_DEPTH:]
    assert len(kept[(keys.eos, "replay")]) == len(kept[(keys.eos, "radar_odometry")]) == 1


def test_a_missing_zenoh_config_file_is_named(tmp_path) -> None:
    with pytest.raises(BusError, match="no-such.json5"):
        Bus(BusSettings(zenoh_config=tmp_path / "no-such.json5"), "t", "x")


def test_a_zenoh_json5_file_overrides_the_defaults(tmp_path, port: int) -> None:
    path = tmp_path / "peer.json5"
    path.write_text(
        '{ mode: "peer", listen: { endpoints: ["tcp/127.0.0.1:%d"] }, scouting: { multicast: { enabled: false } } }' % port
    )
    listener = Bus(BusSettings(zenoh_config=path), "t", "listener")
    talker = _peer(port, "talker")
    try:
        box = listener.inbox(listener.keys.pose)
        listener.announce()
        talker.wait_for(["listener"], timeout=10)
        talker.publisher(talker.keys.pose).put(m.Pose(0, 1.0, 2.0, 3.0, 0.1, "imu"))
        assert m.decode(_drain(box, 1)[0][1]) == m.Pose(0, 1.0, 2.0, 3.0, 0.1, "imu")
    finally:
        talker.close(linger=0)
        listener.close(linger=0)


def test_default_sessions_are_loopback_peers_without_multicast() -> None:
    import json

    from fdrio.bus import zenoh_config

    config = zenoh_config(loopback(7001, hub=False))
    assert json.loads(config.get_json("mode")) == "peer"
    assert json.loads(config.get_json("scouting/multicast/enabled")) is False
    assert json.loads(config.get_json("connect/endpoints")) == ["tcp/127.0.0.1:7001"]
    assert json.loads(config.get_json("listen/endpoints")) == ["tcp/127.0.0.1:0"]
    hub = zenoh_config(loopback(7001, hub=True))
    assert json.loads(hub.get_json("listen/endpoints")) == ["tcp/127.0.0.1:7001"]
    assert json.loads(hub.get_json("connect/endpoints")) == []


def test_a_bounded_inbox_drops_and_counts_what_would_wait_beyond_its_bound() -> None:
    from fdrio.bus import Inbox

    box = Inbox({"v/scan": 2, "v/imu": 3})
    for k in range(5):
        box.push("v/scan", b"%d" % k)
        box.push("v/imu", b"i%d" % k)
        box.push("v/eos", b"e%d" % k)  # keys without a bound are never dropped
    assert box.dropped_by_key == {"v/scan": 3, "v/imu": 2} and box.dropped == 5
    items = [box.get(0.0) for _ in range(10)]
    assert [p for k, p in items if k == "v/scan"] == [b"0", b"1"]  # the first two waited; later ones dropped
    assert [p for k, p in items if k == "v/imu"] == [b"i0", b"i1", b"i2"]
    assert len([p for k, p in items if k == "v/eos"]) == 5 and box.get(0.0) is None
    box.push("v/scan", b"5")  # room again once they were taken
    assert box.get(0.0) == ("v/scan", b"5") and box.dropped == 5


def test_an_inbox_stamps_each_message_with_its_arrival_not_the_time_it_is_taken() -> None:
    from fdrio.bus import Inbox

    box = Inbox()
    before = time.time_ns()
    box.push("v/pose", b"p")
    arrived = time.time_ns()
    time.sleep(0.05)  # a consumer busy elsewhere (the logger compressing a chunk)
    key, payload, stamp = box.get_stamped(0.0)
    assert (key, payload) == ("v/pose", b"p") and before <= stamp <= arrived
