"""8-bit grayscale PNG file I/O with errors that name the file.

Why a module of its own: every radar format here stores scans as 8-bit PNGs,
and every reader must turn a missing, truncated or non-PNG file into a
:class:`DatasetError` instead of OpenCV's silent ``None``. Writing uses one
fixed compression level so the simulator's output is the same bytes for the
same seed.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from . import png_fast
from .base import DatasetError

_PNG_END = b"IEND\xaeB`\x82"
_COMPRESSION = 3


def read_png_file(path: Path) -> bytes:
    """A PNG file's bytes, checked to be a whole PNG (signature and end
    chunk) without decoding it: cheap enough for a replay that forwards the
    file as stored and leaves the decoding to the consumer."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise DatasetError(f"{path}: file not found") from None
    except OSError as err:
        raise DatasetError(f"{path}: cannot read ({err.strerror})") from None
    if not data.startswith(png_fast.SIGNATURE):
        raise DatasetError(f"{path}: not a PNG file")
    if _PNG_END not in data[-64:]:
        raise DatasetError(f"{path}: truncated PNG (no end chunk; {len(data)} bytes)")
    return data


def decode_gray_png(data: bytes, path: Path, rows: int | None = None, columns: int | None = None) -> NDArray[np.uint8]:
    """Decode the bytes of a single-channel 8-bit PNG (``path``: the file
    they came from, for the error), or only its top-left ``rows`` x
    ``columns`` (None: all; the whole file is checked either way): 8-bit
    grayscale with :mod:`fdrio.datasets.png_fast` (the same pixels in half
    the time), any other PNG with OpenCV, which then says what it is."""
    try:
        fast = png_fast.decode_gray8(data, rows, columns)
    except png_fast.PngError as err:
        raise DatasetError(f"{path}: corrupt PNG ({err})") from None
    if fast is not None:
        return fast
    image = decode_with_opencv(data)
    if image is None:
        raise DatasetError(f"{path}: corrupt PNG (cannot be decoded)")
    if image.ndim != 2 or image.dtype != np.uint8:
        raise DatasetError(f"{path}: expected an 8-bit grayscale PNG, got shape {image.shape} {image.dtype}")
    return np.ascontiguousarray(image[:rows, :columns])


def load_decoder_before_fork() -> None:
    """Load the compiled PNG decoder in this process now. Why: worker
    processes forked after this inherit it, where each one forked before
    would import numba and load it for itself (about 0.5 s of CPU per worker
    at the start of every ``fdrio run``, and of every method ``fdrio
    compare`` runs in its pools)."""
    png_fast.compile_decoder()


def decode_with_opencv(data: bytes) -> NDArray[Any] | None:
    """OpenCV's decode of any PNG, as stored (None where it cannot): the
    decoder for what :mod:`fdrio.datasets.png_fast` leaves, and its yardstick
    in ``fdrio bench``."""
    return cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)


def read_gray_png(path: Path) -> NDArray[np.uint8]:
    """Read and decode a single-channel 8-bit PNG."""
    return decode_gray_png(read_png_file(path), path)


def encode_gray_png(image: NDArray[np.uint8]) -> bytes:
    """Encode a 2-D uint8 array as PNG bytes (deterministic)."""
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(image), [cv2.IMWRITE_PNG_COMPRESSION, _COMPRESSION])
    if not ok:
        raise ValueError(f"cannot encode an array of shape {image.shape} as PNG")
    return buf.tobytes()


def write_gray_png(path: Path, image: NDArray[np.uint8]) -> None:
    """Write a 2-D uint8 array as a PNG file, creating the folder."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(encode_gray_png(image))
