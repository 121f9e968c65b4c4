"""fdrio.pipeline.span_scans: the newest scans kept as far back as an own-yaw span reaches, and a span's first scan found by one rule."""

from __future__ import annotations

import dataclasses

from fdrio.config import RadarConfig
from fdrio.pipeline.pairing import HeldScan
from fdrio.pipeline.span_scans import RecentScans, span_first_scan


def test_recent_scans_keep_back_as_far_as_a_span_reaches_and_nothing_for_a_span_of_one() -> None:
    kept: RecentScans[str] = RecentScans(3)
    for index in range(8):
        kept.keep(index, f"scan {index}")
    assert kept.values() == ["scan 4", "scan 5", "scan 6", "scan 7"]  # the span ending at 7 starts at 4
    assert kept.get(4) == "scan 4" and kept.get(3) is None
    single: RecentScans[str] = RecentScans(1)
    single.keep(0, "scan 0")
    assert single.values() == [] and single.get(0) is None


def test_a_spans_first_scan_is_the_partner_a_held_scan_or_fetched() -> None:
    partner = HeldScan(8, "partner", None)  # type: ignore[arg-type]  # only its seq and scan are read
    held: RecentScans[str] = RecentScans(8)
    held.keep(1, "held 1")
    fetched: list[int] = []

    def fetch(index: int) -> str | None:
        fetched.append(index)
        return f"fetched {index}" if index >= 0 else None

    config = RadarConfig(own_yaw_span=1)
    assert span_first_scan(config, 9, partner, held, fetch) == "partner"  # type: ignore[arg-type]
    spanned = dataclasses.replace(config, own_yaw_span=8)
    assert span_first_scan(spanned, 9, partner, held, fetch) == "held 1"  # type: ignore[arg-type]
    assert span_first_scan(spanned, 10, partner, held, fetch) == "fetched 2"  # type: ignore[arg-type]
    assert span_first_scan(spanned, 7, partner, held, fetch) is None  # before the first scan: nothing fetched
    assert fetched == [2]
