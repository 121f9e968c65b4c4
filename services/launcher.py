"""Start the four services as separate processes on loopback, run one replay, stop them.

Why a launcher and not threads: the services are meant to be separate boxes
(containers, systemd units); running them as real processes over a real zenoh
session is what makes ``fdrio up`` and the end-to-end tests exercise the
deployment, not a shortcut. This process is the zenoh hub (it listens on a free
loopback port, the services connect to it and find each other by gossip) and
watches the services' status messages; the logger exiting after the final
end-of-stream marker is the signal that the run is complete. Given a zenoh
configuration file instead (a client of a site's router, say), every process
uses that file and this one only watches.

Supervision (:class:`fdrio.supervise.Supervisor`): a service that dies is
started again after a back-off, up to ``RESTART_POLICY.max_restarts`` times;
the restarted one resumes from what the bus remembers (see the services). One
that dies after its status said "done" (its end of stream is out; it was
waiting for the logger to finish) is not restarted: a new life would find no
run to join. The services die with this process (``FDRIO_PARENT_PID``: they
get SIGTERM when it is gone). A restarted logger writes a new file beside the first
(``<name>.1.mcap``, ...): :attr:`LaunchResult.mcaps` lists them in order.
"""

from __future__ import annotations

import os
import re
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from fdrio.bus import Bus, BusSettings, free_port, loopback, settings_to_args
from fdrio.config import FdrioConfig
from fdrio.messages import MessageError, Status, decode
from fdrio.supervise import PARENT_PID_ENV, RestartPolicy, Supervisor

#: start order: consumers first (the replay waits for their liveliness anyway)
ORDER = ("logger", "fusion", "radar_odometry", "replay")

#: seconds a service gets to exit by itself after a complete run
SELF_EXIT_S = 10.0
#: restarts of a failed service: 3, after 0.5, 1 and 2 s
RESTART_POLICY = RestartPolicy()


@dataclass
class LaunchResult:
    """What a launched run left and how every service ended."""

    mcap: Path
    exit_codes: dict[str, int]
    #: the last status counters of each service
    status: dict[str, dict[str, int]] = field(default_factory=dict)
    #: the last state each service reported ("running", "done", ...)
    states: dict[str, str] = field(default_factory=dict)
    #: why the run failed ("" when it did not)
    failure: str = ""
    logs: dict[str, Path] = field(default_factory=dict)
    #: times each service was restarted
    restarts: dict[str, int] = field(default_factory=dict)
    #: every log file the logger wrote, in order (more than one after a logger restart)
    mcaps: list[Path] = field(default_factory=list)

    #: services that died after reporting their part of the run done (not restarted)
    settled: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.failure and all(code == 0 or name in self.settled for name, code in self.exit_codes.items())


def service_command(name: str, config_path: Path | None, config: FdrioConfig, bus_args: list[str], sequence: Path, mcap: Path) -> list[str]:
    """The command line of one service of a run (``sequence``: the replay's; ``mcap``: the logger's)."""
    base = [sys.executable, "-c", "import sys; from fdrio.cli import main; sys.exit(main())", "service", name]
    common = (["--config", str(config_path)] if config_path else []) + ["--vehicle", config.stream.vehicle] + bus_args
    if name == "logger":
        return base + ["--out", str(mcap)] + common
    args = base + common + ["--mode", config.stream.mode]
    if name == "replay":
        args += [str(sequence), "--rate", str(config.stream.rate)]
    return args


def log_files(mcap: Path) -> list[Path]:
    """``<name>.mcap`` and the ``<name>.<n>.mcap`` a restarted logger wrote, in order."""
    pattern = re.compile(re.escape(mcap.stem) + r"(?:\.(\d+))?" + re.escape(mcap.suffix))
    found = [(m.group(1), p) for p in mcap.parent.glob(f"{mcap.stem}*{mcap.suffix}") if (m := pattern.fullmatch(p.name))]
    return [p for _, p in sorted(found, key=lambda item: int(item[0] or 0))]


def launch(
    sequence: Path,
    out_dir: Path,
    config: FdrioConfig,
    *,
    config_path: Path | None = None,
    timeout: float | None = None,
    stop: threading.Event | None = None,
    bus: BusSettings | None = None,
) -> LaunchResult:
    """Run ``sequence`` through the four services; the MCAP log goes to ``out_dir``
    (replacing the previous run's). ``bus``: one zenoh configuration for every
    process (default: a loopback hub in this process)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    mcap = out_dir / f"{Path(sequence).name or 'run'}.mcap"
    for old in log_files(mcap):
        old.unlink()
    if bus is None:
        port = free_port()
        hub_settings, service_settings = loopback(port, hub=True), loopback(port, hub=False)
    else:
        hub_settings = service_settings = bus
    hub = Bus(hub_settings, config.stream.vehicle, "launcher", config.stream.mode)
    result = LaunchResult(mcap, {})
    supervisor = Supervisor(RESTART_POLICY, dict(os.environ, PYTHONUNBUFFERED="1", **{PARENT_PID_ENV: str(os.getpid())}))
    try:
        def on_status(key: str, payload: bytes) -> None:
            try:
                message = decode(payload)
            except MessageError:
                return
            if isinstance(message, Status):
                result.status[message.service] = message.counts
                result.states[message.service] = message.state

        hub.subscribe(hub.keys.status_all, on_status)
        bus_args = settings_to_args(service_settings)
        for name in ORDER:
            result.logs[name] = out_dir / f"{name}.log"
            supervisor.start(name, service_command(name, config_path, config, bus_args, Path(sequence), mcap), result.logs[name])
        deadline = None if timeout is None else time.monotonic() + timeout
        alive = hub.alive()
        pipeline = [c for name, c in supervisor.children.items() if name != "logger"]
        # done when the logger ended at the final end of stream, or (a logger
        # restarted after it) when every other service has ended its run
        while not result.failure and not supervisor.children["logger"].done and not all(c.done for c in pipeline):
            supervisor.poll(came_up=alive.seen, finished=lambda name: result.states.get(name) == "done")
            if failed := [c.name for c in supervisor.given_up()]:
                logs = ", ".join(str(result.logs[n]) for n in failed)
                result.failure = f"{', '.join(failed)} failed (see {logs})"
            elif deadline is not None and time.monotonic() > deadline:
                result.failure = f"the run did not finish within {timeout:.0f} s"
            elif stop is not None and stop.is_set():
                result.failure = "interrupted"
            else:
                time.sleep(0.1)
    finally:
        result.exit_codes = supervisor.stop(SELF_EXIT_S if not result.failure else 0.0)
        hub.close(linger=0)
    result.restarts = supervisor.restarts()
    result.settled = [c.name for c in supervisor.children.values() if c.settled]
    result.mcaps = log_files(mcap)
    if not result.failure and not result.ok:
        bad = [f"{n} exited {c}" for n, c in result.exit_codes.items() if c != 0 and n not in result.settled]
        result.failure = "; ".join(bad)
    return result
