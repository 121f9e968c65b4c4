"""Phase-correlation radar odometry: polar to cartesian, rotation, translation."""
