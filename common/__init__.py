"""FD-RIO: fast dense radar-inertial odometry.

The library (this package) holds every algorithm and data format; it never
imports the transport. The streaming services live in ``fdrio.services`` and
are thin loops over these objects, so a streamed run and an offline run
compute the same poses.

Frame convention used everywhere inside the library: body/radar frame with
x forward, y left, z up, yaw counter-clockwise positive; times in float
seconds (UNIX epoch).
"""

__version__ = "0.1.0"
