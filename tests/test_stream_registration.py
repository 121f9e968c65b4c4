"""The radar odometry service's registration workers say when they are ready:
the service announces itself only then, so no scan of a live run waits for
a worker to start (measured before: the first scan's pose came 0.9 s late
and three of the first four scans were dropped)."""

from __future__ import annotations

from fdrio.config import FdrioConfig
from fdrio.pipeline.stream_registration import StreamRegistrar
from fdrio.presets import DEFAULT_PRESET, apply_preset


def test_workers_are_ready_once_started_and_warmed_up() -> None:
    registrar = StreamRegistrar(apply_preset(FdrioConfig(), DEFAULT_PRESET).radar, workers=2)
    try:
        assert registrar.wait_ready(timeout=60.0)
        assert registrar.in_flight == 0
    finally:
        registrar.close()


def test_workers_that_never_start_are_not_ready() -> None:
    registrar = StreamRegistrar(apply_preset(FdrioConfig(), DEFAULT_PRESET).radar, workers=1)
    try:
        for process in registrar._processes:  # killed while it is still importing
            process.kill()
            process.join()
        assert not registrar.wait_ready(timeout=1.0)
    finally:
        registrar.close()
