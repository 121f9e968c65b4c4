"""The method end to end: the sensor-event merge, the fusion step, the offline run.

The streaming services import the same pieces, so a streamed run and
``fdrio run`` compute the same poses.
"""

from .estimator import FusedState, Fusion
from .events import ImuEvent, ScanEvent, clipped_imu, selected_scans, sensor_events
from .offline import RunResult, StageTimes, cart_resolution, initial_pose, own_yaw_throughout, refuse, run_offline

__all__ = [
    "FusedState",
    "Fusion",
    "ImuEvent",
    "RunResult",
    "ScanEvent",
    "StageTimes",
    "cart_resolution",
    "clipped_imu",
    "initial_pose",
    "own_yaw_throughout",
    "refuse",
    "run_offline",
    "selected_scans",
    "sensor_events",
]
