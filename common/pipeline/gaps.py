"""Counting what a stream lost: gaps in its sequence numbers, and the time they span.

Why: every stream on the bus numbers its messages (the replay numbers scans
and IMU samples; the radar odometry answers each scan under the scan's
number), so a consumer sees exactly which items never reached it, whatever
the cause: a restarted service, a broken link, a live-mode drop. For the
radar stream the span matters as much as the count: the filter ran on the
IMU alone from the last radar output before a gap to the first after it
("seconds without radar").

A number at or below the last one seen is a duplicate (a restarted replay
resends what it is not sure arrived) and is to be skipped.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Gap:
    """Items ``first_seq .. first_seq + lost - 1`` never arrived; the stream
    was silent from ``t_before`` (the item before) to ``t_after`` (the one after)."""

    stream: str
    first_seq: int
    lost: int
    t_before: float
    t_after: float

    @property
    def seconds(self) -> float:
        return self.t_after - self.t_before


class SequenceGaps:
    """The sequence numbers of one stream, as they are used.

    ``last_seq`` / ``last_t`` start a counter where an earlier one stopped (a
    restarted consumer that knows what its previous life used)."""

    def __init__(self, stream: str, last_seq: int = -1, last_t: float | None = None) -> None:
        self.stream = stream
        self.last_seq = last_seq
        self.last_t = last_t

    def is_duplicate(self, seq: int) -> bool:
        return seq <= self.last_seq

    def use(self, seq: int, t: float) -> Gap | None:
        """Item ``seq`` (time ``t``) is being used; the gap it ends, if any.
        (Call :meth:`is_duplicate` first: a duplicate must not be used.)"""
        gap = None
        if seq > self.last_seq + 1:
            before = self.last_t if self.last_t is not None else t
            gap = Gap(self.stream, self.last_seq + 1, seq - self.last_seq - 1, before, t)
        self.last_seq, self.last_t = seq, t
        return gap
