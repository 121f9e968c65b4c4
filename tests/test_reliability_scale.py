"""Several vehicles, one site: three pipelines with different vehicle names
run at once through one zenoh router (the shipped deploy/zenoh router and
client configurations, on a free port), every service a client. No message
crosses between vehicles, and each vehicle's log holds exactly the poses of
its own offline run."""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np
import pytest

from fdrio import messages as m
from fdrio.bus import BusSettings, free_port
from fdrio.config import load_config
from fdrio.datasets.registry import open_sequence
from fdrio.mcaplog import RunLogReader
from fdrio.pipeline import run_offline
from fdrio.services.launcher import launch
from reliability_helpers import patched_zenoh_config, raw_messages, start_router, write_config, write_drive

#: vehicle -> (speed m/s, yaw rate rad/s) of its drive
VEHICLES = {"car1": (5.0, 0.1), "car2": (8.0, -0.05), "car3": (3.0, 0.2)}


@pytest.mark.slow
def test_three_vehicles_through_one_router_stay_apart_and_each_log_is_its_own_run(tmp_path: Path) -> None:
    port = free_port()
    router = start_router(patched_zenoh_config("router.json5", port, tmp_path), tmp_path / "router.log")
    client = BusSettings(zenoh_config=patched_zenoh_config("client.json5", port, tmp_path))
    runs: dict[str, dict] = {}
    for seed, (vehicle, (speed, yaw_rate)) in enumerate(VEHICLES.items()):
        drive = write_drive(tmp_path / vehicle / "boreas-2021-08-05-13-34", seed=seed, speed=speed, yaw_rate=yaw_rate)
        config_path = write_config(tmp_path / vehicle / "fdrio.toml", vehicle)
        runs[vehicle] = {"drive": drive, "config_path": config_path, "config": load_config(config_path)}

    def run(vehicle: str) -> None:
        r = runs[vehicle]
        r["result"] = launch(r["drive"], tmp_path / vehicle / "out", r["config"], config_path=r["config_path"], timeout=600, bus=client)

    threads = [threading.Thread(target=run, args=(vehicle,)) for vehicle in VEHICLES]
    try:
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join(660)
    finally:
        router.kill()
        router.wait()
    for vehicle, r in runs.items():
        result = r["result"]
        assert result.ok, f"{vehicle}: {result.failure}"
        keys = m.Keys(vehicle)
        topics = {message.topic for path in result.mcaps for message in RunLogReader(path).messages()}
        bus_topics = {t for t in topics if t.startswith("fdrio/")}
        assert bus_topics and all(t.startswith(keys.root + "/") for t in bus_topics), (vehicle, sorted(bus_topics))
        offline = run_offline(open_sequence(r["drive"]), r["config"], workers=1, progress=False)
        radar = [p for p in raw_messages(result.mcaps, keys.pose) if p.source == "radar"]
        scan = offline.scan_poses
        np.testing.assert_allclose([[p.t, p.x, p.y, p.yaw] for p in radar], np.c_[scan.t, scan.x, scan.y, scan.yaw], rtol=0, atol=1e-9)
        eos = {e.source: e.counts for e in raw_messages(result.mcaps, keys.eos)}
        assert eos["replay"]["scan"] == offline.n_scans and eos["radar_odometry"]["odom"] == offline.n_scans
