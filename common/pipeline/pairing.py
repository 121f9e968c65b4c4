"""Which rendering of each scan a pair registers: each scan turned by its heading in a chain of gyro turns.

Why: with the gyro's turn as the rotation prior, a pair used to turn its
later image back by that turn (a cubic warp) and transform it again (a
forward FFT), on top of the plain image every scan is prepared with. Rendered
straight from its sweep at the earlier scan's heading plus the pair's turn
(:meth:`fdrio.radar.odometry.RadarFrontEnd.prepare`), each scan is warped and
transformed once and serves both its pairs as it is: the later scan of one,
the earlier of the next. It is also read from the sweep once, where the turned
image used to be interpolated twice.

The chain starts again every :data:`HEADING_BLOCK` scans (by sequence number):
the first pair into a block takes its earlier scan rendered unturned, so a
scan's rendering depends on its block's scans only. The offline runs and the
stream's runs are whole blocks, so both give the same measurements, in one
process or several. Pairs without a gyro turn (no IMU over the pair, or the
radar's own rotation configured) take both scans unturned, as before.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..datasets.base import RadarScan
from ..radar.odometry import PreparedScan, RadarFrontEnd

#: scans per heading chain; the offline and the stream run lengths are multiples of it
HEADING_BLOCK = 8


@dataclass
class HeldScan:
    """A decoded scan waiting to be the earlier scan of the next pair, and
    its rendering so far."""

    seq: int
    scan: RadarScan
    prepared: PreparedScan


class ScanPairer:
    """Prepares the scans of pairs at the headings they are registered at."""

    def __init__(self, front_end: RadarFrontEnd, rotation: bool) -> None:
        self.front_end = front_end
        #: whether scans get the rotation step's parts up front (some pair may need them)
        self.rotation = rotation
        #: the gyro's turn is used as the pair's rotation
        self._gyro_pairs = front_end.config.gyro_prior

    def first(self, seq: int, scan: RadarScan) -> HeldScan:
        """A scan with no partner (a chain's first, or a run's seam partner):
        prepared unturned. Raises ValueError for a sweep the front end cannot use."""
        return HeldScan(seq, scan, self.front_end.prepare(scan, rotation=self.rotation))

    def pair(self, earlier: HeldScan, seq: int, scan: RadarScan, turn: float | None) -> tuple[PreparedScan, PreparedScan]:
        """The earlier and later prepared scans of the pair ``earlier`` ->
        ``scan`` (sequence number ``seq``), whose gyro turn is ``turn`` (None:
        no IMU over it). ``earlier.prepared`` is replaced when the pair
        needs it rendered otherwise. Raises ValueError for a sweep the front
        end cannot use."""
        if turn is None or not self._gyro_pairs:
            start = self._unturned(earlier)
            return start, self.front_end.prepare(scan, rotation=self.rotation)
        same_block = earlier.seq // HEADING_BLOCK == seq // HEADING_BLOCK
        start = earlier.prepared if same_block else self._unturned(earlier)
        return start, self.front_end.prepare(scan, rotation=False, heading=start.heading + turn)

    def _unturned(self, held: HeldScan) -> PreparedScan:
        if held.prepared.heading != 0.0:
            held.prepared = self.front_end.prepare(held.scan, rotation=self.rotation)
        return held.prepared
