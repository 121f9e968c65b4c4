"""What every compared method returns, so that one scorer serves all."""

from __future__ import annotations

from dataclasses import dataclass, field

from ..datasets.base import PoseSeries


class NotApplicable(ValueError):
    """The method cannot run on this input (e.g. it needs an IMU the dataset
    lacks, or an optional package that is not installed); the message says why
    and, where it can, what to do."""


@dataclass(frozen=True)
class MethodResult:
    """One method's trajectory over a sequence and what it cost.

    ``wall_s`` is the whole process: from opening the sequence's files to the
    last pose, loading and decoding included. ``registration_s`` counts only
    the per-pair (or per-frame) work done after a scan is loaded and
    pre-processed in the loading workers: FD-RIO's pair registration and
    filter, the baseline's turn and correlation, KISS-ICP's ``register_frame``.
    It is summed over the processes that do that work at once (FD-RIO
    registers its pairs in its workers), so it can exceed ``wall_s``.
    """

    name: str
    #: body poses in the ground-truth world, first pose from the ground truth
    poses: PoseSeries
    n_scans: int
    wall_s: float
    registration_s: float
    #: method-specific facts worth printing (bias used, standstill found, ...)
    notes: dict[str, float | str] = field(default_factory=dict)
    #: CPU seconds of this process and its loading workers over the whole
    #: method (nan where not measured): the figure that holds on a shared machine
    cpu_s: float = float("nan")

    @property
    def scans_per_second(self) -> float:
        """Scans per second of whole-process wall time."""
        return self.n_scans / self.wall_s if self.wall_s > 0 else float("nan")

    @property
    def cpu_scans_per_second(self) -> float:
        """Scans per CPU second (all processes and threads of the method)."""
        return self.n_scans / self.cpu_s if self.cpu_s > 0 else float("nan")

    @property
    def registration_scans_per_second(self) -> float:
        """Scans per second of registration-only time."""
        return self.n_scans / self.registration_s if self.registration_s > 0 else float("nan")
