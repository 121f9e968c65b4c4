"""The message codec: every message round-trips exactly; anything else is rejected
with MessageError (which the services count), never another exception."""

from __future__ import annotations

import dataclasses

import msgpack
import numpy as np
import pytest

from fdrio import messages as m


def _scan(n_az: int = 8, n_bins: int = 16) -> m.Scan:
    rng = np.random.default_rng(1)
    return m.Scan(
        seq=3, t=1.6e9 + 0.125, time=1.6e9 + 0.25, imu_before=41,
        power=rng.integers(0, 256, (n_az, n_bins), dtype=np.uint8),
        azimuths=np.linspace(0, 2 * np.pi, n_az, endpoint=False),
        azimuth_times=1.6e9 + np.arange(n_az) * 1e-3,
        range_resolution=0.0596, range_offset=-0.31, source="radar/1.png", doppler_beta=0.049,
    )


EXAMPLES = [
    m.Init(0, 1.6e9, 1.0, -2.0, 0.3, "seq-a", "boreas", 0.2384, 10, 500),
    _scan(),
    m.Scan(4, 1.0, 1.1, 0, np.zeros((0, 0), np.uint8), np.zeros(0), np.zeros(0), error="radar/2.png: bad PNG"),
    m.Scan(5, 1.0, 1.0, 0, np.zeros((0, 0), np.uint8), np.zeros(0), np.zeros(0), source="radar/3.png",
           encoded=b"\x89PNG\r\n\x1a\n...", encoding="boreas"),
    m.Imu(7, 1.6e9 + 0.01, 0.01, -0.2, 0.05, 2),
    m.OdomRadar(2, 1.5, "none", 30),
    m.OdomRadar(3, 1.75, "measurement", 40, 1.5, 5.0, 0.1, 0.02, 0.8, True, 1.25, 0.025, 0.005, 0.8, 0.01),
    m.State(5, 2.0, np.arange(5, dtype=np.float64), "imu"),
    m.Pose(5, 2.0, 10.0, -3.0, 0.5, "radar"),
    m.Eos(0, 123.0, "fusion", {"state": 10, "pose": 10}),
    m.Status(9, 123.0, "radar_odometry", {"in": 4, "dropped": 1}, 0.05, "running"),
]


@pytest.mark.parametrize("message", EXAMPLES, ids=lambda msg: type(msg).__name__)
def test_round_trip_is_exact(message: m.Message) -> None:
    back = m.decode(m.encode(message))
    assert type(back) is type(message)
    for f in dataclasses.fields(message):
        a, b = getattr(message, f.name), getattr(back, f.name)
        if isinstance(a, np.ndarray):
            assert b.dtype == a.dtype and b.shape == a.shape and np.array_equal(a, b)
        else:
            assert a == b, f.name


def test_every_message_type_has_an_example() -> None:
    assert {type(e) for e in EXAMPLES} == set(m.MESSAGE_TYPES.values())


def test_big_endian_arrays_are_accepted_and_converted() -> None:
    scan = _scan()
    swapped = dataclasses.replace(scan, azimuths=scan.azimuths.astype(">f8"))
    assert np.array_equal(m.decode(m.encode(swapped)).azimuths, scan.azimuths)


def _tampered(message: m.Message, **changes) -> bytes:
    raw = msgpack.unpackb(m.encode(message), raw=False)
    raw.update(changes)
    return msgpack.packb(raw, use_bin_type=True)


def _array_map(array: np.ndarray) -> dict:
    return {"dtype": array.dtype.str, "shape": list(array.shape), "data": array.tobytes()}


@pytest.mark.parametrize(
    "payload, reason",
    [
        (b"\xc1garbage", "msgpack"),
        (msgpack.packb([1, 2, 3]), "not a msgpack map"),
        (_tampered(EXAMPLES[4], schema="fdrio.Lidar"), "unknown schema"),
        (_tampered(EXAMPLES[4], version=m.SCHEMA_VERSION + 1), "version"),
        (_tampered(EXAMPLES[4], wz="fast"), "Imu.wz"),
        (_tampered(EXAMPLES[4], radar_before=1.5), "radar_before"),
        (_tampered(EXAMPLES[4], colour=1), "unknown field"),
        (msgpack.packb({"schema": "fdrio.Imu", "version": m.SCHEMA_VERSION, "seq": 1, "t": 0.0}), "missing field"),
        (_tampered(EXAMPLES[7], state=_array_map(np.zeros(4))), r"shape \(5,\)"),
        (_tampered(EXAMPLES[7], state=_array_map(np.zeros(5, np.float32))), "dtype"),
        (_tampered(EXAMPLES[7], state=_array_map(np.zeros((5, 1)))), "1-d shape"),
        (_tampered(EXAMPLES[1], power=_array_map(np.zeros((7, 16), np.uint8))), "azimuth rows"),
        (_tampered(EXAMPLES[1], power={"dtype": "|u1", "shape": [8, 16], "data": b"short"}), "data bytes"),
        (_tampered(EXAMPLES[1], power={"dtype": "no-such", "shape": [8, 16], "data": b""}), "dtype"),
        (_tampered(EXAMPLES[5], kind="maybe"), "kind"),
        (_tampered(EXAMPLES[9], counts={"a": "b"}), "counts"),
        (_tampered(EXAMPLES[3], encoded="text, not bytes"), "Scan.encoded"),
        (_tampered(EXAMPLES[3], encoding=""), "encoded scan needs its encoding"),
        (_tampered(EXAMPLES[1], encoded=b"png", encoding="boreas"), "no decoded power"),
    ],
)
def test_bad_payloads_raise_message_error_naming_the_problem(payload: bytes, reason: str) -> None:
    with pytest.raises(m.MessageError, match=reason):
        m.decode(payload)


def test_a_version_4_scan_without_the_stored_file_fields_still_reads() -> None:
    raw = msgpack.unpackb(m.encode(_scan()), raw=False)
    raw["version"] = 4
    del raw["encoded"], raw["encoding"]
    back = m.decode(msgpack.packb(raw, use_bin_type=True))
    assert (back.encoded, back.encoding) == (b"", "") and np.array_equal(back.power, _scan().power)


def test_encode_refuses_an_inconsistent_message() -> None:
    with pytest.raises(m.MessageError, match="empty scan"):
        m.encode(m.Scan(0, 0.0, 0.0, 0, np.zeros((0, 3), np.uint8), np.zeros(0), np.zeros(0)))


def test_keys_live_under_the_vehicle_namespace() -> None:
    keys = m.Keys("car7")
    assert keys.scan == "fdrio/car7/radar/scan" and keys.odom_radar == "fdrio/car7/odom/radar"
    assert keys.status("fusion") == "fdrio/car7/status/fusion"
    assert keys.alive("fusion").startswith("fdrio/car7/alive/")
    with pytest.raises(ValueError, match="vehicle"):
        m.Keys("a/b")


def test_final_eos_is_the_fusion_marker() -> None:
    assert m.is_final_eos(m.Eos(0, 0.0, m.FINAL_EOS_SOURCE, {}))
    assert not m.is_final_eos(m.Eos(0, 0.0, "replay", {}))


# --- batches -----------------------------------------------------------------


def _imu_run(n: int, first: int = 10) -> list[m.Imu]:
    return [m.Imu(first + i, 1.6e9 + 0.005 * i, 0.01 * i, -0.2, 0.05, 2) for i in range(n)]


def _batch_map(items: list) -> bytes:
    return msgpack.packb({"schema": m.BATCH_SCHEMA, "version": m.SCHEMA_VERSION, "items": items}, use_bin_type=True)


def _item_maps(messages: list[m.Message]) -> list[dict]:
    return [msgpack.unpackb(m.encode(message), raw=False) for message in messages]


@pytest.mark.parametrize("key, messages", [
    ("imu", _imu_run(50)),
    ("state", [m.State(i, 2.0 + i, np.arange(5, dtype=np.float64) + i, "imu", np.eye(5) * i, 1e-4, i, 3, 1.5) for i in range(3)]),
    ("pose", [m.Pose(i, 2.0 + i, 10.0 + i, -3.0, 0.5, "imu" if i else "radar") for i in range(4)]),
])
def test_a_batch_round_trips_every_message_exactly(key: str, messages: list[m.Message]) -> None:
    back = m.decode_all(m.encode_batch(messages), f"fdrio/car/{key}")
    assert len(back) == len(messages)
    for got, sent in zip(back, messages):
        assert type(got) is type(sent)
        for f in dataclasses.fields(sent):
            assert np.array_equal(getattr(got, f.name), getattr(sent, f.name)), f.name


def test_a_batch_of_one_is_the_plain_message_and_every_message_decodes_as_a_list() -> None:
    sample = _imu_run(1)[0]
    assert m.encode_batch([sample]) == m.encode(sample)
    scan = m.decode_all(m.encode(EXAMPLES[1]))
    assert len(scan) == 1 and isinstance(scan[0], m.Scan) and np.array_equal(scan[0].power, EXAMPLES[1].power)


def test_decode_refuses_a_batch_saying_how_to_read_it() -> None:
    with pytest.raises(m.MessageError, match="decode_all"):
        m.decode(m.encode_batch(_imu_run(3)))


@pytest.mark.parametrize("messages, reason", [
    ([], "at least one"),
    ([*_imu_run(2), m.Pose(20, 2.0, 1.0, 1.0, 0.0, "imu")], "one IMU-rate type"),
    (_imu_run(2) + _imu_run(2), "do not increase"),
    ([EXAMPLES[5], EXAMPLES[6]], "one IMU-rate type"),  # radar outputs travel one by one
])
def test_encode_batch_refuses_what_a_batch_cannot_hold(messages: list[m.Message], reason: str) -> None:
    with pytest.raises(ValueError, match=reason):
        m.encode_batch(messages)


@pytest.mark.parametrize("payload, key, reason", [
    (_batch_map(_item_maps(_imu_run(1))), None, "two or more"),
    (_batch_map([]), None, "two or more"),
    (_batch_map([1, 2]), None, "message maps"),
    (msgpack.packb({"schema": m.BATCH_SCHEMA, "version": m.SCHEMA_VERSION, "items": "x"}), None, "list"),
    (msgpack.packb({"schema": m.BATCH_SCHEMA, "version": m.SCHEMA_VERSION}), None, "items"),
    (msgpack.packb({"schema": m.BATCH_SCHEMA, "version": m.SCHEMA_VERSION + 1, "items": []}), None, "version"),
    (_batch_map(_item_maps(_imu_run(2)[::-1])), None, "do not increase"),
    (_batch_map(_item_maps([*_imu_run(1), m.Pose(30, 2.0, 1.0, 1.0, 0.0, "imu")])), None, "one IMU-rate type"),
    (_batch_map(_item_maps([EXAMPLES[5], EXAMPLES[6]])), None, "one IMU-rate type"),
    (_batch_map(_item_maps(_imu_run(2))), "fdrio/car/pose", "not a message for key"),
    (_batch_map([*_item_maps(_imu_run(1)), {**_item_maps(_imu_run(1, 11))[0], "wz": float("nan")}]), None, "finite"),
])
def test_a_bad_batch_raises_message_error_naming_the_problem(payload: bytes, key: str | None, reason: str) -> None:
    with pytest.raises(m.MessageError, match=reason):
        m.decode_all(payload, key)
