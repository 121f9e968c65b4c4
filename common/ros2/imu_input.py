"""A ROS 2 IMU driver's samples as fdrio IMU messages (the ROS 2 bridge's input side).

Why the checks: a sample enters FD-RIO exactly as the replay's IMU does, on
``fdrio/<vehicle>/imu`` in the body frame, so the fusion cannot tell a ROS 2
driver from a dataset. fdrio does not rotate a sample into ``base_link``
(there is no TF tree in the pipeline): a sample stamped in another frame is
refused and counted, as are samples without rmw_zenoh's attachment, bytes
that are not a CDR ``sensor_msgs/msg/Imu``, non-finite values, and samples
older than the previous one.

Ordering: each fdrio IMU message carries ``radar_before``, the number of
scans before it in the merged stream (:mod:`fdrio.pipeline.ordering`). A live
source cannot know scans that have not arrived yet; the relay counts the
scans it has seen on ``fdrio/<vehicle>/radar/scan`` whose ordering time is
at or before the sample's time. In live mode a sample that overtook its
scan is then applied first and that scan's radar output is counted late by
the fusion (``stream.mode = "live"`` is the mode for real sensors).
"""

from __future__ import annotations

import bisect
import math
from collections import Counter

from ..messages import Imu, Scan
from .frames import BASE_LINK
from .messages import imu_sample
from .rmw_zenoh import AttachmentError, decode_attachment
from .typesupport import IMU, deserialize


class ImuRelay:
    """Turns CDR ``sensor_msgs/msg/Imu`` samples into :class:`fdrio.messages.Imu`."""

    def __init__(self, frame: str = BASE_LINK) -> None:
        self.frame = frame
        self._scan_times: list[float] = []
        self._last_t = -math.inf
        self.relayed = 0
        #: refused samples by reason
        self.refused: Counter[str] = Counter()

    def on_scan(self, scan: Scan) -> None:
        """Note a scan seen on the bus (its ordering time)."""
        bisect.insort(self._scan_times, scan.time)

    def relay(self, payload: bytes, attachment: bytes | None) -> Imu | None:
        """The fdrio message for one ROS 2 sample, or ``None`` (counted in :attr:`refused`)."""
        try:
            decode_attachment(attachment)
            message = deserialize(payload, IMU)
        except (AttachmentError, ValueError):
            self.refused["malformed"] += 1
            return None
        if message.header.frame_id != self.frame:
            self.refused["other_frame"] += 1
            return None
        t, wz, ax, ay = imu_sample(message)
        if not all(math.isfinite(v) for v in (t, wz, ax, ay)):
            self.refused["non_finite"] += 1
            return None
        if t < self._last_t:
            self.refused["out_of_order"] += 1
            return None
        self._last_t = t
        radar_before = bisect.bisect_right(self._scan_times, t)
        imu = Imu(self.relayed, t, wz, ax, ay, radar_before)
        self.relayed += 1
        return imu
