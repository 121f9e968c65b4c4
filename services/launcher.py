"""Start the four services as separate processes on loopback, run one replay, stop them.

Why a launcher and not threads: the services are meant to be separate boxes
(containers, systemd units); running them as real processes over a real zenoh
session is what makes ``fdrio up`` and the end-to-end tests exercise the
deployment, not a shortcut. This process is the zenoh hub (it listens on a free
loopback port, the services connect to it and find each other by gossip) and
watches the services' status messages; the logger exiting after the final
end-of-stream marker is the signal that the run is complete.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from fdrio.bus import Bus, free_port, loopback, settings_to_args
from fdrio.config import FdrioConfig
from fdrio.messages import MessageError, Status, decode

#: start order: consumers first (the replay waits for their liveliness anyway)
ORDER = ("logger", "fusion", "radar_odometry", "replay")

#: seconds a service gets to exit by itself after a complete run
SELF_EXIT_S = 10.0
#: seconds it then gets after SIGINT, and after SIGTERM, before SIGKILL
SIGNAL_GRACE_S = (5.0, 5.0)


@dataclass
class LaunchResult:
    """What a launched run left and how every service ended."""

    mcap: Path
    exit_codes: dict[str, int]
    #: the last status counters of each service
    status: dict[str, dict[str, int]] = field(default_factory=dict)
    #: why the run failed ("" when it did not)
    failure: str = ""
    logs: dict[str, Path] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return not self.failure and all(code == 0 for code in self.exit_codes.values())


def _command(name: str, config_path: Path | None, config: FdrioConfig, bus_args: list[str], sequence: Path, mcap: Path) -> list[str]:
    base = [sys.executable, "-c", "import sys; from fdrio.cli import main; sys.exit(main())", "service", name]
    common = (["--config", str(config_path)] if config_path else []) + ["--vehicle", config.stream.vehicle] + bus_args
    if name == "logger":
        return base + ["--out", str(mcap)] + common
    args = base + common + ["--mode", config.stream.mode]
    if name == "replay":
        args += [str(sequence), "--rate", str(config.stream.rate)]
    return args


def _stop(processes: dict[str, subprocess.Popen], self_exit_s: float) -> None:
    """Wait for each process to end by itself, then SIGINT, SIGTERM, SIGKILL."""
    for sig, grace in zip((None, signal.SIGINT, signal.SIGTERM), (self_exit_s, *SIGNAL_GRACE_S)):
        running = [p for p in processes.values() if p.poll() is None]
        if not running:
            return
        for process in running:
            if sig is not None:
                process.send_signal(sig)
        deadline = time.monotonic() + grace
        for process in running:
            try:
                process.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
    for process in processes.values():
        if process.poll() is None:
            process.kill()
            process.wait()


def launch(
    sequence: Path,
    out_dir: Path,
    config: FdrioConfig,
    *,
    config_path: Path | None = None,
    timeout: float | None = None,
    stop: threading.Event | None = None,
) -> LaunchResult:
    """Run ``sequence`` through the four services; the MCAP log goes to ``out_dir``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    mcap = out_dir / f"{Path(sequence).name or 'run'}.mcap"
    port = free_port()
    hub = Bus(loopback(port, hub=True), config.stream.vehicle, "launcher", config.stream.mode)
    result = LaunchResult(mcap, {})
    processes: dict[str, subprocess.Popen] = {}
    try:
        def on_status(key: str, payload: bytes) -> None:
            try:
                message = decode(payload)
            except MessageError:
                return
            if isinstance(message, Status):
                result.status[message.service] = message.counts

        hub.subscribe(hub.keys.status_all, on_status)
        bus_args = settings_to_args(loopback(port, hub=False))
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        for name in ORDER:
            log = out_dir / f"{name}.log"
            result.logs[name] = log
            with open(log, "w") as sink:
                processes[name] = subprocess.Popen(
                    _command(name, config_path, config, bus_args, Path(sequence), mcap),
                    stdout=sink, stderr=subprocess.STDOUT, env=env,
                )
        deadline = None if timeout is None else time.monotonic() + timeout
        while not result.failure:
            if processes["logger"].poll() is not None:
                break
            failed = [n for n, p in processes.items() if p.poll() not in (None, 0)]
            if failed:
                result.failure = f"{', '.join(failed)} failed (see {', '.join(str(result.logs[n]) for n in failed)})"
            elif deadline is not None and time.monotonic() > deadline:
                result.failure = f"the run did not finish within {timeout:.0f} s"
            elif stop is not None and stop.is_set():
                result.failure = "interrupted"
            else:
                time.sleep(0.1)
    finally:
        _stop(processes, SELF_EXIT_S if not result.failure else 0.0)
        hub.close(linger=0)
    result.exit_codes = {name: p.returncode for name, p in processes.items()}
    if not result.failure and not result.ok:
        bad = [f"{n} exited {c}" for n, c in result.exit_codes.items() if c != 0]
        result.failure = "; ".join(bad)
    return result
