"""Scans decoded and pre-processed in worker processes, handed back in order.

Why: decoding a scan (PNG inflate, 11-12 ms for a Boreas scan) is the largest
per-scan cost of every radar method here, as it is of ``fdrio run``
(:mod:`fdrio.pipeline.offline` does the same for FD-RIO's own scans). Each
worker builds its own per-scan transform once (from a picklable factory, so
no FFT plan is shared across a fork) and returns its output for one scan;
the caller receives outputs in scan order, with a bounded number in flight so
memory stays flat whatever the sequence length.
"""

from __future__ import annotations

import multiprocessing
import os
import time
from collections import deque
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Generic, Iterator, TypeVar

from ..datasets.base import DatasetError, RadarScan, SequenceReader
from ..datasets.png import load_decoder_before_fork
from ..supervise import default_sigterm

T = TypeVar("T")
#: builds, in each worker, the function applied to every decoded scan
TransformFactory = Callable[[], Callable[[RadarScan], T]]

_worker: tuple[SequenceReader, Callable[[RadarScan], object]] | None = None


@dataclass(frozen=True)
class Loaded(Generic[T]):
    """One scan's transform output, or the error that stopped it (text, so one
    bad file never stops the pool), and the worker's seconds for it."""

    path: Path
    value: T | None
    error: str
    seconds: float


def _init_worker(reader: SequenceReader, factory: TransformFactory) -> None:
    global _worker
    default_sigterm()
    _worker = (reader, factory())


def _load(path: Path) -> Loaded:
    assert _worker is not None
    reader, transform = _worker
    start = time.perf_counter()
    try:
        value = transform(reader.read_scan(path))
    except DatasetError as err:
        return Loaded(path, None, str(err), time.perf_counter() - start)
    return Loaded(path, value, "", time.perf_counter() - start)


def load_scans(reader: SequenceReader, paths: list[Path], factory: TransformFactory, workers: int | None = None) -> Iterator[Loaded]:
    """``factory()(reader.read_scan(p))`` for every path, in order, computed in
    ``workers`` processes (default: one per CPU; 1: in this process)."""
    n_workers = workers or os.cpu_count() or 1
    if n_workers <= 1:
        _init_worker(reader, factory)
        for path in paths:
            yield _load(path)
        return
    depth = 2 * n_workers
    load_decoder_before_fork()
    context = multiprocessing.get_context("fork")
    with ProcessPoolExecutor(n_workers, mp_context=context, initializer=_init_worker, initargs=(reader, factory)) as pool:
        pending: deque[Future] = deque()
        try:
            for path in paths:
                pending.append(pool.submit(_load, path))
                if len(pending) > depth:
                    yield pending.popleft().result()
            while pending:
                yield pending.popleft().result()
        finally:
            for future in pending:
                future.cancel()
