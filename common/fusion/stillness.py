"""Noticing, from the IMU alone, that a standing vehicle has started to move.

Why: the radar says "standing still" once per scan pair, about the pair that
just ended, so a zero-rate update held until the next pair says "moving"
would go on for up to a quarter second into the motion. A car pulling away
from a stop light often turns as it goes; holding its yaw rate at zero then
costs a few tenths of a degree of heading at every such start. The IMU sees
the start within milliseconds: the readings leave the spread they had while
standing.

How: the readings of the current stop are summed (Welford's running mean and
variance of the yaw rate and both accelerations); once ``MIN_SAMPLES`` are
in, a reading more than ``K_SIGMA`` standard deviations (at least the
floors) from its stop's mean is motion. The spread is the stop's own, so no
noise figure of the sensor has to be known; the floors keep a noise-free
(simulated) IMU from calling rounding errors motion.
"""

from __future__ import annotations

import math

#: readings of a stop before it can be left (enough for a fair spread)
MIN_SAMPLES = 20
#: how many standard deviations from the stop's mean count as motion
K_SIGMA = 6.0
#: the smallest spreads assumed: yaw rate rad/s, accelerations m/s^2
FLOORS = (2e-4, 5e-3, 5e-3)


class StillnessWatch:
    """Running statistics of the IMU during one stop, and the motion test."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        """A new stop begins."""
        self._n = 0
        self._mean = [0.0, 0.0, 0.0]
        self._m2 = [0.0, 0.0, 0.0]

    @property
    def count(self) -> int:
        """Readings of the current stop."""
        return self._n

    @property
    def mean_rate(self) -> float:
        """Mean yaw rate reading of the current stop (the gyro's bias, if it stood still)."""
        return self._mean[0]

    def moved(self, *reading: float) -> bool:
        """Whether ``reading`` (yaw rate, ax, ay) leaves the stop's spread;
        a still reading joins the statistics."""
        if self._n >= MIN_SAMPLES:
            for value, mean, m2, floor in zip(reading, self._mean, self._m2, FLOORS):
                std = max(math.sqrt(m2 / (self._n - 1)), floor)
                if abs(value - mean) > K_SIGMA * std:
                    return True
        self._n += 1
        for i, value in enumerate(reading):
            delta = value - self._mean[i]
            self._mean[i] += delta / self._n
            self._m2[i] += delta * (value - self._mean[i])
        return False
