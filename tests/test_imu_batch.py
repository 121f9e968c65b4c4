"""Batching at the sender (fdrio.bus.Batcher: the replay's IMU samples, the fusion's outputs): what is held goes as one message, in order, every message once; and the replay's pacing."""

from __future__ import annotations

from fdrio import messages as m
from fdrio.bus import BATCH_MOST, Batcher, Publisher
from fdrio.services.replay import Pacing


class _Wire:
    """Stands in for a zenoh publisher: keeps what was put."""

    def __init__(self) -> None:
        self.payloads: list[bytes] = []

    def put(self, payload: bytes) -> None:
        self.payloads.append(payload)


def _samples(n: int, first: int = 0) -> list[m.Imu]:
    return [m.Imu(first + i, 100.0 + 0.005 * (first + i), 0.1, 0.0, 0.0, 0) for i in range(n)]


def test_samples_wait_for_the_flush_and_leave_as_one_message() -> None:
    wire = _Wire()
    publisher = Publisher(wire)
    batch = Batcher(publisher)
    for sample in _samples(3):
        batch.add(sample)
    assert wire.payloads == []  # due at once: held until the replay would wait or send a scan
    batch.flush()
    batch.flush()  # nothing pending: nothing sent
    assert len(wire.payloads) == 1 and publisher.sent == 3 and batch.next_seq == 3
    assert [s.seq for s in m.decode_all(wire.payloads[0], "fdrio/v/imu")] == [0, 1, 2]


def test_a_long_run_of_due_samples_is_cut_into_bounded_messages() -> None:
    wire = _Wire()
    publisher = Publisher(wire)
    batch = Batcher(publisher)
    n = 2 * BATCH_MOST + 5
    for sample in _samples(n):
        batch.add(sample)
    batch.flush()
    sizes = [len(m.decode_all(p)) for p in wire.payloads]
    assert sizes == [BATCH_MOST, BATCH_MOST, 5] and publisher.sent == n
    assert [s.seq for p in wire.payloads for s in m.decode_all(p)] == list(range(n))


def test_a_sample_flushed_alone_is_a_plain_imu_message() -> None:
    wire = _Wire()
    batch = Batcher(Publisher(wire))
    batch.add(_samples(1, 7)[0])
    batch.flush()
    assert m.decode(wire.payloads[0]) == _samples(1, 7)[0]  # at real time nothing changes on the wire


def test_pacing_is_real_time_times_the_rate_from_the_first_event_and_at_once_for_rate_0() -> None:
    assert Pacing(0.0).delay(5.0) == 0.0 and Pacing(0.0).delay(1e9) == 0.0
    pacing = Pacing(2.0)
    assert abs(pacing.delay(100.0)) < 0.05  # the first event is due now
    assert 0.45 < pacing.delay(101.0) <= 0.5  # one sensor second later, at 2 x: half a second from the start
