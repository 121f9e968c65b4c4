"""The 5-state linear Kalman filter and SE(2) integration of its velocities."""
