"""The scans an own-yaw span may start at, kept as far back as it reaches.

Why one module: the radar's own yaw is measured from the scan
``radar.own_yaw_span`` back (:func:`fdrio.radar.deskewed_yaw.span_start`),
and three places must keep that many of the newest scans and find a span's
first one: the offline registration workers, the stream's workers and the
stream's dispatcher (which keeps the messages, for a worker that did not
have the scan). They keep different things (decoded scans, or messages),
in one bounded map, and look the first scan up by one rule.
"""

from __future__ import annotations

from typing import Callable, Generic, TypeVar

from ..config import RadarConfig
from ..datasets.base import RadarScan
from ..radar.deskewed_yaw import span_start
from .pairing import HeldScan

T = TypeVar("T")


class RecentScans(Generic[T]):
    """What is kept of the newest scans, by index (or stream sequence
    number), back as far as a span of ``span`` scans reaches; a span of one
    keeps nothing (its first scan is the pair's partner)."""

    def __init__(self, span: int) -> None:
        self.span = span
        self._items: dict[int, T] = {}

    def keep(self, index: int, item: T) -> None:
        """Keep ``item`` for scan ``index`` and forget what no span ending
        at ``index`` or later reaches."""
        if self.span == 1:
            return
        self._items[index] = item
        for old in [k for k in self._items if k < index - self.span]:
            del self._items[old]

    def get(self, index: int) -> T | None:
        return self._items.get(index)

    def values(self) -> list[T]:
        return list(self._items.values())


def span_first_scan(
    config: RadarConfig, index: int, partner: HeldScan, held: RecentScans[RadarScan], fetch: Callable[[int], RadarScan | None]
) -> RadarScan | None:
    """The scan the pair ending at scan ``index`` (partner ``partner``)
    measures the radar's own yaw from: the partner for a span of one, else
    the scan ``radar.own_yaw_span`` back, held or got by ``fetch`` (from a
    file or a message; None where it cannot be read); None before the
    first scan."""
    start = span_start(config, index, partner.seq)
    if start is None:
        return None
    if start == partner.seq:
        return partner.scan
    scan = held.get(start)
    return scan if scan is not None else fetch(start)
