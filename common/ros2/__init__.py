"""FD-RIO as ROS 2 sees it: REP-105 frames, ROS 2 messages in CDR, rmw_zenoh's wire names.

Why a package of its own: the MCAP logger and the ROS 2 bridge must show a
ROS 2 tool the same frames and the same messages, so both build them here
(:class:`fdrio.ros2.view.RosView`) and only the sink differs (an MCAP
channel or a Zenoh key). Nothing here imports zenoh; CDR and the message
definitions come from ``rosbags`` (pure Python, no ROS install).
"""
