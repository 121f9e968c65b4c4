"""The ROS 2 view of an fdrio run: bus messages in, ROS 2 topics (CDR) out.

Why one stateful translator: the ``odom`` frame is fixed by the run's initial
pose, and an ``Odometry`` pairs a pose with the filter state of the same
event (the fusion service publishes the state, then the pose; or a batch of
states, then the batch of their poses). The MCAP
logger and the ROS 2 bridge both feed their bus messages through a
:class:`RosView` and write or publish what comes out, so a log and a live
ROS 2 graph carry the same messages.

Topics: ``/tf_static`` (``map -> odom`` and ``base_link -> radar``, once per
run), ``/tf`` (``odom -> base_link`` at every pose), the odometry topic
(``/fdrio/odom`` by default) and, for the log, ``/imu``.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from ..messages import Imu, Init, Message, Pose, State
from . import messages as ros
from .frames import OdomFrame, Pose2, Transform, radar_mount
from .typesupport import IMU, ODOMETRY, TF_MESSAGE, serialize

TF_TOPIC = "/tf"
TF_STATIC_TOPIC = "/tf_static"
ODOM_TOPIC = "/fdrio/odom"
IMU_TOPIC = "/imu"
#: filter states held for the poses of their events (more than a fusion's batch)
STATES_WAITING = 256


@dataclass(frozen=True)
class RosOutput:
    """One ROS 2 message, serialized: what to put on ``topic`` at sensor time ``t``."""

    topic: str
    typename: str
    t: float
    data: bytes


class RosView:
    """Turns fdrio messages into ROS 2 messages (module docstring).

    ``imu_topic=None`` leaves the IMU out (the bridge: ROS 2 is where its IMU
    comes *from*). Poses with a non-finite value are skipped (the raw bus
    message keeps the evidence), and so are poses before the first one that
    fixes the odom frame.
    """

    def __init__(self, *, odom_topic: str = ODOM_TOPIC, imu_topic: str | None = IMU_TOPIC) -> None:
        self.odom_topic = odom_topic
        self.imu_topic = imu_topic
        self.frame: OdomFrame | None = None
        #: states waiting for the pose of their event, oldest first
        self._states: deque[State] = deque(maxlen=STATES_WAITING)
        #: poses that found no filter state of their event (no Odometry for them)
        self.unpaired = 0

    def feed(self, message: Message) -> list[RosOutput]:
        """The ROS 2 messages this bus message makes (none for most kinds)."""
        if isinstance(message, Init):
            self.frame = OdomFrame((message.x, message.y, message.yaw))
            return [self._statics(self.frame, radar_mount(message.format_name), message.t)]
        if isinstance(message, State):
            self._states.append(message)
            return []
        if isinstance(message, Pose):
            return self._pose(message)
        if isinstance(message, Imu) and self.imu_topic is not None:
            return [RosOutput(self.imu_topic, IMU, message.t, ros.imu_cdr(message.t, message.wz, message.ax, message.ay))]
        return []

    def odom_pose(self, message: Pose) -> Pose2 | None:
        """A bus pose (map) in the odom frame; ``None`` before the frame is known or for a non-finite pose."""
        pose = (message.x, message.y, message.yaw)
        if self.frame is None or not all(math.isfinite(v) for v in pose):
            return None
        return self.frame.to_odom(pose)

    def _statics(self, frame: OdomFrame, mount: Transform | None, t: float) -> RosOutput:
        statics = [frame.transform] + ([mount] if mount is not None else [])
        return self._out(TF_STATIC_TOPIC, TF_MESSAGE, t, ros.tf_message(t, statics))

    def _pose(self, message: Pose) -> list[RosOutput]:
        world = (message.x, message.y, message.yaw)
        if not all(math.isfinite(v) for v in (message.t, *world)):
            return []
        out, frame = [], self.frame
        if frame is None:  # no initial pose came: the first pose fixes odom
            frame = self.frame = OdomFrame(world)
            out.append(self._statics(frame, None, message.t))
        pose = frame.to_odom(world)
        out.append(self._out(TF_TOPIC, TF_MESSAGE, message.t, ros.tf_message(message.t, [ros.base_link_transform(pose)])))
        state = self._state_at(message.t)
        if state is None:
            self.unpaired += 1
            return out
        covariance = state.covariance[:3, :3] if state.covariance.size else state.covariance
        odometry = ros.odometry(message.t, pose, tuple(state.state[:3]), covariance)
        out.append(self._out(self.odom_topic, ODOMETRY, message.t, odometry))
        return out

    def _state_at(self, t: float) -> State | None:
        """The waiting state of the event at ``t`` (taken), forgetting the
        older ones: events come in time order, so theirs will never come."""
        while self._states and self._states[0].t < t:
            self._states.popleft()
        return self._states.popleft() if self._states and self._states[0].t == t else None

    @staticmethod
    def _out(topic: str, typename: str, t: float, message: object) -> RosOutput:
        return RosOutput(topic, typename, t, serialize(message))
