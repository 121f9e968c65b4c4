"""A radar + IMU simulator that writes the real datasets' file layouts."""
