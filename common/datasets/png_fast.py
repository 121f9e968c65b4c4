"""A faster decoder for the PNGs radar scans are stored in: 8-bit grayscale, not interlaced.

Why: decoding the scan's PNG is half of the default's CPU per scan, and
``cv2.imdecode`` spends it in two places: inflating the compressed rows
(zlib: 6 ms of a simulated Boreas scan's 16 ms on a 2-core EPYC) and undoing
each row's PNG filter (Sub, Up, Average or Paeth: libpng's loops and copies,
most of the rest). ISA-L inflates in about half zlib's time and a compiled
loop undoes the filters in 4 ms, so the scan decodes in about 8 ms, to the
same bytes as OpenCV (a test says so, on every filter type and on real
Oxford scans).

Any other PNG (colour, palette, 16-bit, interlaced) is left to OpenCV:
:func:`decode_gray8` answers None for it.
"""

from __future__ import annotations

import functools
import struct
from typing import Any, Callable

import numpy as np
from isal import isal_zlib
from numpy.typing import NDArray

from ..compiled import compile_cached

#: the eight bytes every PNG file starts with
SIGNATURE = b"\x89PNG\r\n\x1a\n"
_CHUNK_HEAD = struct.Struct(">I4s")
_IHDR = struct.Struct(">IIBBBBB")
#: IHDR's colour type of a grayscale image without alpha
_GRAY = 0


class PngError(ValueError):
    """The bytes are not a whole, intact PNG (the reason says what is wrong)."""


def _unfilter_rows(raw: NDArray[np.uint8], height: int, width: int, out: NDArray[np.uint8]) -> int:
    """Undo the per-row filters of an inflated 8-bit grayscale image (one
    filter byte, then ``width`` bytes per row) into ``out`` (``height x width``,
    flat); the index of the first row with an unknown filter type, or -1.

    One byte per pixel, so "left" is the previous byte of the row and "up" the
    same byte of the row above (zero on the first row), as the PNG
    specification's section 9 defines each filter."""
    stride = width + 1
    for y in range(height):
        kind = raw[y * stride]
        src = y * stride + 1
        dst = y * width
        above = dst - width
        if kind == 0 or (kind == 2 and y == 0):
            out[dst : dst + width] = raw[src : src + width]
        elif kind == 1 or (kind == 4 and y == 0):  # Paeth with no row above predicts "left"
            left = 0
            for x in range(width):
                left = (raw[src + x] + left) & 255
                out[dst + x] = left
        elif kind == 2:
            for x in range(width):
                out[dst + x] = (raw[src + x] + out[above + x]) & 255
        elif kind == 3:
            left = 0
            for x in range(width):
                up = out[above + x] if y > 0 else 0
                left = (raw[src + x] + ((left + up) >> 1)) & 255
                out[dst + x] = left
        elif kind == 4:
            left = 0
            upleft = 0
            for x in range(width):
                up = np.int64(out[above + x])
                pa = abs(up - upleft)  # |p - left| with p = left + up - upleft
                pb = abs(left - upleft)  # |p - up|
                pc = abs(left + up - 2 * upleft)  # |p - upleft|
                if pa <= pb and pa <= pc:
                    predicted = left
                elif pb <= pc:
                    predicted = up
                else:
                    predicted = upleft
                left = np.int64((raw[src + x] + predicted) & 255)
                out[dst + x] = left
                upleft = up
        else:
            return y
    return -1


@functools.cache
def compile_decoder() -> Callable[..., int]:
    """:func:`_unfilter_rows` compiled (:func:`fdrio.compiled.compile_cached`),
    at the first decode or when an image build calls it, to ship the
    compiled loop in its cache: a process that never decodes a scan (the
    fusion, the replay in lossless mode) does not pay numba's import."""
    # the warm-up has the types of every decode: a read-only buffer view, ints
    return compile_cached(_unfilter_rows, "PNG decoder", np.frombuffer(bytes(2), np.uint8), 1, 1, np.empty(1, np.uint8))


def _chunks(data: bytes) -> list[tuple[bytes, Any]]:
    """(type, body as a memoryview) of every chunk up to IEND, CRCs checked."""
    if not data.startswith(SIGNATURE):
        raise PngError("not a PNG (no signature)")
    view = memoryview(data)
    chunks = []
    pos = len(SIGNATURE)
    while True:
        if pos + 12 > len(data):
            raise PngError(f"truncated at byte {pos} (no IEND chunk)")
        length, kind = _CHUNK_HEAD.unpack_from(data, pos)
        end = pos + 12 + length
        if end > len(data):
            raise PngError(f"truncated {kind!r} chunk at byte {pos}")
        (crc,) = struct.unpack_from(">I", data, end - 4)
        if isal_zlib.crc32(view[pos + 4 : end - 4]) != crc:
            raise PngError(f"CRC mismatch in the {kind!r} chunk at byte {pos}")
        chunks.append((kind, view[pos + 8 : end - 4]))
        if kind == b"IEND":
            return chunks
        pos = end


def decode_gray8(data: bytes) -> NDArray[np.uint8] | None:
    """The image of an 8-bit grayscale, non-interlaced PNG; None for any
    other kind of PNG (the caller decodes those with OpenCV). Raises
    :class:`PngError` for bytes that are not a whole, intact PNG."""
    chunks = _chunks(data)
    if chunks[0][0] != b"IHDR" or len(chunks[0][1]) != _IHDR.size:
        raise PngError("the first chunk is not a valid IHDR")
    width, height, depth, colour, compression, filtering, interlace = _IHDR.unpack(chunks[0][1])
    if (depth, colour, interlace) != (8, _GRAY, 0):
        return None
    if compression != 0 or filtering != 0 or width == 0 or height == 0:
        raise PngError(f"IHDR of a {width} x {height} image with compression {compression}, filter method {filtering}")
    compressed = b"".join(body for kind, body in chunks if kind == b"IDAT")
    expected = height * (width + 1)
    try:
        raw = isal_zlib.decompress(compressed, bufsize=expected)
    except isal_zlib.error as err:
        raise PngError(f"the image data do not inflate ({err})") from None
    if len(raw) != expected:
        raise PngError(f"the image data inflate to {len(raw)} bytes, {width} x {height} needs {expected}")
    out = np.empty(height * width, np.uint8)
    bad_row = compile_decoder()(np.frombuffer(raw, np.uint8), height, width, out)
    if bad_row >= 0:
        raise PngError(f"row {bad_row} has the unknown filter type {raw[bad_row * (width + 1)]}")
    return out.reshape(height, width)
