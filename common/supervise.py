"""Keeping service processes alive, and making sure none outlives its parent.

Why a module of its own: ``fdrio up`` restarts a service that dies, the pools
of worker processes (the radar_odometry service's, ``fdrio run``'s) must end
when the process that owns them is killed, and the tests and the long-run
script count and measure those processes. All of it is about processes, none
of it about the method or the transport.

* :func:`exit_with_parent` ends the calling process when its parent dies: a
  pool initializer (workers die with their service, even under SIGKILL, which
  runs no clean-up in the parent) and a service started by a supervisor.
* :class:`Supervisor` starts processes, restarts one that fails (bounded
  retries, exponential back-off, as systemd's ``Restart=on-failure`` with
  ``StartLimitBurst`` and compose's ``restart: on-failure``) and stops them
  all in order.
* :func:`fork_pool` and :func:`default_sigterm`: workers that SIGTERM ends,
  whatever handler their parent installed.
* :func:`descendants` and :func:`rss_bytes` read ``/proc`` (Linux).
"""

from __future__ import annotations

import ctypes
import multiprocessing
import multiprocessing.pool
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

#: prctl option: the signal the kernel sends when the parent thread exits (linux/prctl.h)
_PR_SET_PDEATHSIG = 1
#: seconds between two looks at the parent pid (the fallback where prctl is not available)
PARENT_POLL_S = 0.5
#: seconds a process that was sent a catchable signal gets before SIGKILL
ESCALATE_AFTER_S = 10.0
#: environment variable that asks ``fdrio service`` to end with the process of that pid
#: (its supervisor: ``fdrio up`` sets it; compose and systemd need not)
PARENT_PID_ENV = "FDRIO_PARENT_PID"


def _arm_parent_death_signal(sig: int) -> bool:
    """Ask the Linux kernel to send ``sig`` when the parent exits; False elsewhere."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return int(libc.prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0)) == 0
    except (OSError, AttributeError):
        return False


def default_sigterm() -> None:
    """Let SIGTERM end this process (a forked worker), whatever handler its
    parent had.

    Why: a forked worker inherits its parent's Python signal handlers, and
    ``multiprocessing.Pool`` ends its workers with SIGTERM (``terminate``, at
    the end of a ``with Pool`` block) while it holds the lock of their task
    queue. A worker whose handler only sets a flag (a service's
    ``stop_on_signals``) goes on waiting for that lock for ever, and the
    pool's exit waits for the worker: a fresh-clone test run hung so in the
    simulator's pool, after a test had run ``ray.init`` in-process (Ray's
    driver installs its own SIGTERM handler). Use it as, or in, a pool's
    ``initializer``. It also unblocks SIGTERM, which :func:`fork_pool`
    blocks while it forks."""
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGTERM})


def fork_pool(workers: int) -> multiprocessing.pool.Pool:
    """A pool of ``workers`` forked processes that SIGTERM ends (see :func:`default_sigterm`).

    SIGTERM is blocked in this thread while the pool forks, so each worker
    starts with it blocked: one sent before a worker's initializer has run
    (a worker slow to start, which the pool ends as soon as its tasks are
    done) waits for the initializer and then ends the worker, instead of
    meeting the parent's handler and leaving the worker waiting on the task
    queue's lock, and the pool's exit waiting on the worker. A fresh-clone
    test run of 2026-12-25 hung so in
    ``test_pool_workers_end_on_sigterm_whatever_handler_their_parent_installed``
    (the worker, seen with gdb, blocked in the pool's ``get`` after its
    initializer). A SIGTERM for this process meanwhile is delivered when
    the mask is restored."""
    blocked = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGTERM})
    try:
        return multiprocessing.get_context("fork").Pool(workers, initializer=default_sigterm)
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, blocked)


def exit_with_parent(parent_pid: int | None = None, sig: int = signal.SIGKILL) -> None:
    """End this process with ``sig`` as soon as its parent process is gone.

    Use it as a pool's ``initializer`` (``sig`` SIGKILL: a worker holds
    nothing worth saving) or at the start of a supervised service (SIGTERM:
    the service ends cleanly, and is killed ``ESCALATE_AFTER_S`` later if it
    does not). Two mechanisms, because either alone has a hole:

    * ``prctl(PR_SET_PDEATHSIG)`` (Linux): the kernel signals us the moment
      the parent dies, SIGKILL included. It fires when the parent *thread*
      that started us exits, so start pools from a long-lived thread (the
      main one, as the services and ``fdrio run`` do).
    * a daemon thread that compares ``os.getppid()`` with the parent's pid
      every ``PARENT_POLL_S`` (any POSIX system; reparenting changes it).

    ``parent_pid``: the pid to outlive; default the multiprocessing parent
    (a pool worker) or the current parent. A parent that died before this
    call is noticed at once.
    """
    if parent_pid is None:
        parent = multiprocessing.parent_process()
        parent_pid = parent.pid if parent is not None and parent.pid is not None else os.getppid()
    _arm_parent_death_signal(sig)
    threading.Thread(target=_watch_parent, args=(parent_pid, sig), daemon=True, name="fdrio-parent-watch").start()


def _watch_parent(parent_pid: int, sig: int) -> None:
    while os.getppid() == parent_pid:
        time.sleep(PARENT_POLL_S)
    os.kill(os.getpid(), sig)
    if sig != signal.SIGKILL:
        time.sleep(ESCALATE_AFTER_S)
        os.kill(os.getpid(), signal.SIGKILL)


# --- /proc ---------------------------------------------------------------------


def _parent_pids() -> dict[int, int]:
    """pid -> parent pid of every process that can be read now."""
    parents: dict[int, int] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:  # ended meanwhile
            continue
        # the command name (field 2) is in parentheses and may hold spaces
        parents[int(entry.name)] = int(stat[stat.rindex(")") + 2 :].split()[1])
    return parents


def descendants(pid: int) -> list[int]:
    """Every living process below ``pid`` (children, their children, ...)."""
    children: dict[int, list[int]] = {}
    for child, parent in _parent_pids().items():
        children.setdefault(parent, []).append(child)
    found, todo = [], list(children.get(pid, []))
    while todo:
        child = todo.pop()
        found.append(child)
        todo.extend(children.get(child, []))
    return sorted(found)


def rss_bytes(pid: int) -> int | None:
    """Resident memory of a process (``None`` when it is gone)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    except OSError:
        return None
    return None


def tree_rss_bytes(pid: int) -> int:
    """Resident memory of a process and every process below it (a service and its workers)."""
    return sum(rss_bytes(p) or 0 for p in (pid, *descendants(pid)))


def cpu_seconds(pid: int, *, reaped_children: bool = True) -> float:
    """User + system CPU seconds of a process (0 when it is gone), with
    those of its children that ended and were waited for unless told not."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return 0.0
    fields = stat[stat.rindex(")") + 2 :].split()  # fields from the state (3rd) on
    ticks = sum(int(v) for v in fields[11 : 15 if reaped_children else 13])  # utime, stime, cutime, cstime
    return ticks / os.sysconf("SC_CLK_TCK")


def tree_cpu_seconds(pid: int) -> float:
    """CPU seconds of a process and every process below it, living or ended
    (a service and its workers: a worker's time moves into its parent's
    once it is waited for)."""
    return cpu_seconds(pid) + sum(cpu_seconds(p, reaped_children=False) for p in descendants(pid))


def services_below(pid: int) -> dict[str, int]:
    """``{NAME: pid}`` of every ``fdrio service NAME`` process below ``pid``
    (their worker processes are below them, not listed)."""
    return {name: child for child in descendants(pid) if (name := service_name(child)) is not None}


def command_line(pid: int) -> list[str]:
    """The argv of a process (empty when it is gone)."""
    try:
        return [a.decode(errors="replace") for a in Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0") if a]
    except OSError:
        return []


def service_name(pid: int) -> str | None:
    """The NAME of a ``fdrio service NAME`` process, else ``None``."""
    argv = command_line(pid)
    for i, arg in enumerate(argv[:-1]):
        if arg == "service":
            return argv[i + 1]
    return None


# --- supervision ---------------------------------------------------------------


@dataclass(frozen=True)
class RestartPolicy:
    """When a failed process is started again."""

    #: restarts of one process per run before the supervisor gives up on it
    max_restarts: int = 3
    #: wait before the first restart, seconds; doubled for each further one
    backoff_s: float = 0.5
    #: the longest wait between two starts, seconds
    max_backoff_s: float = 8.0

    def delay(self, restarts_so_far: int) -> float:
        return min(self.max_backoff_s, self.backoff_s * 2.0**restarts_so_far)


@dataclass
class Child:
    """One supervised process and its history."""

    name: str
    argv: list[str]
    log: Path
    process: subprocess.Popen | None = None
    restarts: int = 0
    #: exit status of each earlier life (negative: killed by that signal)
    exits: list[int] = field(default_factory=list)
    restart_at: float | None = None
    given_up: bool = False
    #: exited with an error after it had reported its part of the run done
    #: (see :meth:`Supervisor.poll`): not restarted, counted as done
    settled: bool = False

    @property
    def returncode(self) -> int | None:
        return None if self.process is None else self.process.poll()

    @property
    def done(self) -> bool:
        """Finished its job: ended by itself with status 0, or died after it
        had reported the job done (never restarted either way)."""
        return self.returncode == 0 or (self.settled and self.returncode is not None)


class Supervisor:
    """Starts processes, restarts the ones that fail, stops them all.

    A process that exits 0 has finished its job and stays down; one that exits
    otherwise (an error, a signal) is started again after the policy's
    back-off, up to ``max_restarts`` times, then given up (:meth:`given_up`).
    Each process's output goes to its log file, appended across restarts
    with a line that says why it was restarted.
    """

    def __init__(self, policy: RestartPolicy = RestartPolicy(), env: dict[str, str] | None = None) -> None:
        self.policy = policy
        self.env = dict(os.environ if env is None else env)
        self.children: dict[str, Child] = {}

    def start(self, name: str, argv: list[str], log: Path) -> Child:
        child = Child(name, list(argv), Path(log))
        self.children[name] = child
        child.log.write_text("")
        self._spawn(child)
        return child

    def _spawn(self, child: Child) -> None:
        with open(child.log, "a") as sink:
            child.process = subprocess.Popen(child.argv, stdout=sink, stderr=subprocess.STDOUT, env=self.env)

    def poll(
        self, came_up: Callable[[str], bool] = lambda name: True, finished: Callable[[str], bool] = lambda name: False
    ) -> list[str]:
        """Look at every process once: schedule or make the restarts that are
        due; returns the names restarted by this call. ``came_up(name)``:
        whether that process ever got going; one that failed before it did
        (a bad path, a bad configuration) is given up at once, since starting
        it again cannot help. ``finished(name)``: whether that process had
        reported its part of the run done; one that dies after that (killed
        while it waited to hand over, say) is settled, not restarted: a new
        life would find no run to join and wait for one until stopped."""
        restarted = []
        now = time.monotonic()
        for child in self.children.values():
            code = child.returncode
            if code is None or code == 0 or child.given_up or child.settled:
                continue
            if child.restart_at is None:
                child.exits.append(code)
                if finished(child.name):
                    child.settled = True
                    self._note(child, f"exited {code} after its part of the run was done; not restarted")
                    continue
                if not came_up(child.name):
                    child.given_up = True
                    self._note(child, f"exited {code} before it came up; not restarted")
                    continue
                if child.restarts >= self.policy.max_restarts:
                    child.given_up = True
                    self._note(child, f"exited {code}; {child.restarts} restarts used, giving up")
                    continue
                child.restart_at = now + self.policy.delay(child.restarts)
                self._note(child, f"exited {code}; restart {child.restarts + 1} in {child.restart_at - now:.1f} s")
            elif now >= child.restart_at:
                child.restarts += 1
                child.restart_at = None
                self._spawn(child)
                restarted.append(child.name)
        return restarted

    def _note(self, child: Child, text: str) -> None:
        with open(child.log, "a") as sink:
            sink.write(f"--- supervisor: {child.name} {text}\n")

    def given_up(self) -> list[Child]:
        return [c for c in self.children.values() if c.given_up]

    def restarts(self) -> dict[str, int]:
        return {name: c.restarts for name, c in self.children.items()}

    def stop(self, self_exit_s: float, grace_s: tuple[float, float] = (5.0, 5.0)) -> dict[str, int]:
        """Let each process end by itself for ``self_exit_s``, then SIGINT,
        then SIGTERM (``grace_s`` each), then SIGKILL; pending restarts are
        cancelled. Returns the final exit status of each."""
        for child in self.children.values():
            child.restart_at = None
        processes = [c.process for c in self.children.values() if c.process is not None]
        for sig, grace in zip((None, signal.SIGINT, signal.SIGTERM), (self_exit_s, *grace_s)):
            running = [p for p in processes if p.poll() is None]
            if not running:
                break
            for process in running:
                if sig is not None:
                    process.send_signal(sig)
            deadline = time.monotonic() + grace
            for process in running:
                try:
                    process.wait(max(0.0, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    pass
        for process in processes:
            if process.poll() is None:
                process.kill()
                process.wait()
        return {name: c.returncode for name, c in self.children.items() if c.returncode is not None}
