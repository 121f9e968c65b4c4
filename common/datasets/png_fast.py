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


def _unfilter_rows(raw: NDArray[np.uint8], width: int, rows: int, columns: int, out: NDArray[np.uint8]) -> None:
    """Undo the per-row filters of an inflated 8-bit grayscale image (one
    filter byte, 0 to 4, then ``width`` bytes per row) for its top-left
    ``rows`` x ``columns`` into ``out`` (that window, flat).

    One byte per pixel, so "left" is the previous byte of the row and "up" the
    same byte of the row above (zero on the first row), as the PNG
    specification's section 9 defines each filter. Neither reaches right or
    down, so the window comes out exactly as it does from the whole image."""
    stride = width + 1
    for y in range(rows):
        kind = raw[y * stride]
        src = y * stride + 1
        dst = y * columns
        above = dst - columns
        if kind == 0 or (kind == 2 and y == 0):
            out[dst : dst + columns] = raw[src : src + columns]
        elif kind == 1 or (kind == 4 and y == 0):  # Paeth with no row above predicts "left"
            left = 0
            for x in range(columns):
                left = (raw[src + x] + left) & 255
                out[dst + x] = left
        elif kind == 2:
            for x in range(columns):
                out[dst + x] = (raw[src + x] + out[above + x]) & 255
        elif kind == 3:
            left = 0
            for x in range(columns):
                up = out[above + x] if y > 0 else 0
                left = (raw[src + x] + ((left + up) >> 1)) & 255
                out[dst + x] = left
        else:  # 4, Paeth
            left = 0
            upleft = 0
            for x in range(columns):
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


@functools.cache
def compile_decoder() -> Callable[..., None]:
    """:func:`_unfilter_rows` compiled (:func:`fdrio.compiled.compile_cached`),
    at the first decode or when an image build calls it, to ship the
    compiled loop in its cache: a process that never decodes a scan (the
    fusion, the replay in lossless mode) does not pay numba's import."""
    # the warm-up has the types of every decode: a read-only buffer view, ints
    return compile_cached(_unfilter_rows, "PNG decoder", np.frombuffer(bytes(2), np.uint8), 1, 1, 1, np.empty(1, np.uint8))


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


def image_size(data: bytes) -> tuple[int, int]:
    """(height, width) a PNG's header gives, without decoding it (check the
    bytes first: :func:`decode_gray8` does)."""
    width, height = struct.unpack_from(">II", data, len(SIGNATURE) + 8)
    return height, width


def decode_gray8(data: bytes, rows: int | None = None, columns: int | None = None) -> NDArray[np.uint8] | None:
    """The image of an 8-bit grayscale, non-interlaced PNG, or only its
    top-left ``rows`` x ``columns`` (None: all); None for any other kind of
    PNG (the caller decodes those with OpenCV). Raises :class:`PngError` for
    bytes that are not a whole, intact PNG, whatever the window.

    Why a window: the registration reads only the range bins its image
    reaches, about half of a Boreas sweep's, and undoing the filters of the
    rest was a fifth of the decode."""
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
    inflated = np.frombuffer(raw, np.uint8)
    unknown = np.flatnonzero(inflated[:: width + 1] > 4)  # every row's filter, inside the window or not
    if unknown.size:
        raise PngError(f"row {unknown[0]} has the unknown filter type {inflated[unknown[0] * (width + 1)]}")
    rows = height if rows is None else max(0, min(rows, height))
    columns = width if columns is None else max(0, min(columns, width))
    out = np.empty(rows * columns, np.uint8)
    compile_decoder()(inflated, width, rows, columns, out)
    return out.reshape(rows, columns)
