"""The fast PNG decoder gives OpenCV's pixels on every row filter, on
simulated and real scans, leaves other PNG kinds to OpenCV, and turns
damaged bytes into an error that names the file and the problem."""

from __future__ import annotations

import re
import struct
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest

from fdrio.datasets import png_fast
from fdrio.datasets.base import DatasetError
from fdrio.datasets.png import decode_gray_png, decode_with_opencv, encode_gray_png


def _predict(kind: int, left: np.ndarray, up: np.ndarray, upleft: np.ndarray) -> np.ndarray:
    """The PNG filter's prediction (specification section 9), vectorized: the
    encoder's side, written independently of the decoder's loop."""
    a, b, c = (v.astype(np.int64) for v in (left, up, upleft))
    if kind == 0:
        return np.zeros_like(a)
    if kind == 1:
        return a
    if kind == 2:
        return b
    if kind == 3:
        return (a + b) // 2
    p = a + b - c
    pa, pb, pc = np.abs(p - a), np.abs(p - b), np.abs(p - c)
    return np.where((pa <= pb) & (pa <= pc), a, np.where(pb <= pc, b, c))


def _chunk(kind: bytes, body: bytes) -> bytes:
    return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))


def _png(image: np.ndarray, filters: list[int], idat_parts: int = 1) -> bytes:
    """An 8-bit grayscale PNG of ``image`` whose row y uses filter ``filters[y]``,
    its data split over ``idat_parts`` IDAT chunks."""
    height, width = image.shape
    rows = []
    for y in range(height):
        up = image[y - 1] if y else np.zeros(width, np.uint8)
        left = np.concatenate([[0], image[y, :-1]]).astype(np.uint8)
        upleft = np.concatenate([[0], up[:-1]]).astype(np.uint8)
        residual = (image[y].astype(np.int64) - _predict(filters[y], left, up, upleft)) % 256
        rows.append(bytes([filters[y]]) + residual.astype(np.uint8).tobytes())
    data = zlib.compress(b"".join(rows), 6)
    cuts = np.linspace(0, len(data), idat_parts + 1).astype(int)
    idats = b"".join(_chunk(b"IDAT", data[a:b]) for a, b in zip(cuts[:-1], cuts[1:]))
    header = _chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0))
    return b"\x89PNG\r\n\x1a\n" + header + idats + _chunk(b"IEND", b"")


def _inflated(data: bytes) -> bytes:
    """The file's image data, inflated (filter bytes and rows)."""
    return zlib.decompress(b"".join(body for kind, body in png_fast._chunks(data) if kind == b"IDAT"))


@pytest.fixture(scope="module")
def image() -> np.ndarray:
    rng = np.random.default_rng(5)
    smooth = np.cumsum(rng.integers(-3, 4, (40, 57)), axis=1) + 128  # neighbours alike, as in a radar scan
    return np.clip(smooth + rng.integers(0, 2, smooth.shape), 0, 255).astype(np.uint8)


@pytest.mark.parametrize("kind", [0, 1, 2, 3, 4])
def test_every_filter_type_gives_the_image_back(image: np.ndarray, kind: int) -> None:
    data = _png(image, [kind] * image.shape[0])
    assert np.array_equal(decode_with_opencv(data), image)  # the hand-made file is a valid PNG
    assert np.array_equal(png_fast.decode_gray8(data), image)


def test_mixed_filters_over_several_idat_chunks(image: np.ndarray) -> None:
    filters = [(3 * y + 1) % 5 for y in range(image.shape[0])]
    data = _png(image, filters, idat_parts=4)
    assert np.array_equal(png_fast.decode_gray8(data), image)


def test_the_loop_itself_matches_without_compiling(image: np.ndarray) -> None:
    """The Python source of the compiled loop, run as Python, on every filter
    (on int64 arrays: compiled, numba widens each uint8 byte it reads to int64)."""
    small = image[:6, :9]
    data = _png(small, [0, 1, 2, 3, 4, 3])
    raw = np.frombuffer(_inflated(data), np.uint8).astype(np.int64)
    out = np.empty(small.size, np.int64)
    png_fast._unfilter_rows(raw, small.shape[1], *small.shape, out)
    assert np.array_equal(out.reshape(small.shape), small)
    window = np.empty(4 * 5, np.int64)
    png_fast._unfilter_rows(raw, small.shape[1], 4, 5, window)
    assert np.array_equal(window.reshape(4, 5), small[:4, :5])


@pytest.mark.parametrize("rows, columns", [(None, 20), (13, None), (7, 31), (40, 57), (100, 1), (0, 5)])
def test_a_window_is_the_same_pixels_as_the_whole_image(image: np.ndarray, rows: int | None, columns: int | None) -> None:
    # every filter type, each row depending on the one above: the window must not differ
    data = _png(image, [(3 * y + 1) % 5 for y in range(image.shape[0])])
    assert np.array_equal(png_fast.decode_gray8(data, rows, columns), image[:rows, :columns])
    assert png_fast.image_size(data) == image.shape


def test_a_window_still_checks_the_whole_file(image: np.ndarray) -> None:
    # a bad filter byte on the last row, outside a window of the first ten rows
    body = bytearray(_inflated(_png(image, [1] * image.shape[0])))
    body[(image.shape[0] - 1) * (image.shape[1] + 1)] = 7
    good = _png(image, [1] * image.shape[0])
    data = good[: good.index(b"IDAT") - 4] + _chunk(b"IDAT", zlib.compress(bytes(body))) + _chunk(b"IEND", b"")
    with pytest.raises(png_fast.PngError, match=f"row {image.shape[0] - 1} has the unknown filter type 7"):
        png_fast.decode_gray8(data, rows=10, columns=5)
    for damaged, reason in _damaged(image):
        with pytest.raises(png_fast.PngError, match=re.escape(reason)):
            png_fast.decode_gray8(damaged, rows=3, columns=4)


def test_a_simulated_scan_decodes_as_opencv_does(tmp_path: Path) -> None:
    rng = np.random.default_rng(2)
    scan = np.clip(rng.gamma(1.5, 20, (400, 3371)), 0, 255).astype(np.uint8)  # cv2 picks its filters per row
    data = encode_gray_png(scan)
    assert np.array_equal(decode_gray_png(data, tmp_path / "s.png"), scan)
    assert np.array_equal(png_fast.decode_gray8(data), decode_with_opencv(data))


def test_real_oxford_scans_decode_as_opencv_does(oxford_tiny: Path) -> None:
    files = sorted(oxford_tiny.rglob("*.png"))
    assert files, f"no PNG under {oxford_tiny}"
    for path in files:
        data = path.read_bytes()
        assert np.array_equal(png_fast.decode_gray8(data), decode_with_opencv(data)), path


def test_other_png_kinds_are_left_to_opencv(tmp_path: Path) -> None:
    colour = np.zeros((4, 5, 3), np.uint8)
    colour[..., 2] = 200
    wide = (np.arange(20, dtype=np.uint16).reshape(4, 5) * 1000)
    for array in (colour, wide):
        ok, buf = cv2.imencode(".png", array)
        assert ok and png_fast.decode_gray8(buf.tobytes()) is None
    ok, buf = cv2.imencode(".png", wide)
    with pytest.raises(DatasetError, match=r"w\.png: expected an 8-bit grayscale PNG"):
        decode_gray_png(buf.tobytes(), tmp_path / "w.png")


def _with_filter_byte(data: bytes, value: int) -> bytes:
    """The file with its first row's filter byte replaced (and a valid CRC)."""
    body = bytearray(_inflated(data))
    body[0] = value
    head = data[: data.index(b"IDAT") - 4]
    return head + _chunk(b"IDAT", zlib.compress(bytes(body))) + _chunk(b"IEND", b"")


def _damaged(image: np.ndarray) -> list[tuple[bytes, str]]:
    good = _png(image, [1] * image.shape[0])
    at = good.index(b"IDAT") + 20
    flipped = good[:at] + bytes([good[at] ^ 0xFF]) + good[at + 1:]
    header = _chunk(b"IHDR", struct.pack(">IIBBBBB", image.shape[1], image.shape[0] + 1, 8, 0, 0, 0, 0))
    taller = good[:8] + header + good[8 + len(header):]
    return [
        (b"GIF89a" + good[6:], "no signature"),
        (good[: len(good) // 2], "truncated"),
        (flipped, "CRC mismatch in the b'IDAT' chunk"),
        (_with_filter_byte(good, 9), "row 0 has the unknown filter type 9"),
        (taller, "inflate to"),
    ]


def test_damaged_files_raise_an_error_naming_file_and_problem(image: np.ndarray, tmp_path: Path) -> None:
    for data, reason in _damaged(image):
        with pytest.raises(png_fast.PngError, match=re.escape(reason)):
            png_fast.decode_gray8(data)
        with pytest.raises(DatasetError, match=r"scan\.png: corrupt PNG"):
            decode_gray_png(data, tmp_path / "scan.png")


def test_without_a_writable_cache_the_loop_compiles_in_memory_with_a_warning(
    image: np.ndarray, monkeypatch: pytest.MonkeyPatch
) -> None:
    import numba  # png_fast imports it only when it compiles

    real_njit = numba.njit

    def njit_without_locator(*args, cache: bool = False, **kwargs):
        if cache:  # what numba raises where no cache folder can be written
            raise RuntimeError("cannot cache function '_unfilter_rows': no locator available for file 'png_fast.py'")
        return real_njit(*args, **kwargs)

    monkeypatch.setattr(numba, "njit", njit_without_locator)
    png_fast.compile_decoder.cache_clear()
    try:
        with pytest.warns(RuntimeWarning, match="compiled without a cache"):
            png_fast.compile_decoder()
        assert np.array_equal(png_fast.decode_gray8(_png(image, [4] * image.shape[0])), image)
    finally:
        png_fast.compile_decoder.cache_clear()  # later tests get the cached loop again
