"""Thin Zenoh service processes: subscribe, call the library, publish."""
