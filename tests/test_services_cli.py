"""``fdrio up`` and ``fdrio service`` as a user runs them."""

from __future__ import annotations

from pathlib import Path

import pytest

from fdrio.cli import build_parser, main
from fdrio.config import load_config
from fdrio.services.launcher import launch


def test_every_service_has_a_command() -> None:
    parser = build_parser()
    for name in ("replay", "radar_odometry", "fusion", "logger"):
        extra = ["/data/seq"] if name == "replay" else ["--out", "x.mcap"] if name == "logger" else []
        args = parser.parse_args(["service", name, "--connect", "tcp/127.0.0.1:9", *extra])
        assert args.service == name and args.connect == ["tcp/127.0.0.1:9"] and callable(args.func)


def test_fdrio_up_on_real_oxford_scans(oxford_tiny: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["up", str(oxford_tiny), "--out", str(tmp_path), "--timeout", "120"]) == 0
    out = capsys.readouterr().out
    assert "radar_odometry: dropped 0, in 6, out 6" in out
    assert "poses in the log: 6" in out and "end-point error" in out
    assert (tmp_path / f"{oxford_tiny.name}.mcap").stat().st_size > 0


def test_a_failing_service_fails_the_run_and_the_others_are_stopped(tmp_path: Path) -> None:
    result = launch(tmp_path / "no-such-sequence", tmp_path / "out", load_config(None), timeout=60)
    assert not result.ok and "replay" in result.failure
    assert result.exit_codes["replay"] == 1
    assert "no-such-sequence" in result.logs["replay"].read_text()
    # the consumers were waiting for data; they were stopped, none was left running
    assert set(result.exit_codes) == {"logger", "fusion", "radar_odometry", "replay"}
    assert all(code is not None for code in result.exit_codes.values())
