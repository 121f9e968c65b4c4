"""Static and loopback checks of the deployment files (deploy/, docker-compose.yml).

Why: these files are only exercised for real by scripts/compose-smoke.sh (a
Docker engine, minutes) or on a vehicle. These tests catch in a second what
would otherwise fail there: a service that starts the wrong command, a Zenoh
config zenoh rejects or whose endpoints do not meet, a unit that uses an
undefined variable, a Dockerfile that lost its user-facing base or its cache
order. The compose checks need a compose tool and skip without one.
"""

from __future__ import annotations

import configparser
import os
import re
import shutil
import subprocess
import threading
from pathlib import Path

import pytest
import zenoh

from fdrio.bus import free_port
from fdrio.cli.service import SERVICES

ROOT = Path(__file__).resolve().parents[1]
ZENOH_DIR = ROOT / "deploy" / "zenoh"
SYSTEMD_DIR = ROOT / "deploy" / "systemd"
COMPOSE_FILE = ROOT / "docker-compose.yml"
#: the opt-in override for mutual TLS and access control
SECURE_COMPOSE_FILE = ROOT / "docker-compose.secure.yml"
#: compose service name -> `fdrio service` name
COMPOSE_SERVICES = {"replay": "replay", "radar-odometry": "radar_odometry", "fusion": "fusion", "logger": "logger"}


# --- docker compose -----------------------------------------------------------

def _compose_tool() -> list[str]:
    docker = shutil.which("docker")
    if docker and subprocess.run([docker, "compose", "version"], capture_output=True).returncode == 0:
        return [docker, "compose"]
    if shutil.which("docker-compose"):
        return ["docker-compose"]
    pytest.skip("no compose tool (docker compose / docker-compose) installed")


def _compose(*args: str, env: dict[str, str] | None = None) -> str:
    clean = {k: v for k, v in os.environ.items() if not k.startswith("FDRIO_")}
    result = subprocess.run(
        [*_compose_tool(), "-f", str(COMPOSE_FILE), *args],
        capture_output=True, text=True, env={**clean, **(env or {})}, cwd=ROOT,
    )
    assert result.returncode == 0, f"compose {' '.join(args)} failed: {result.stderr}"
    return result.stdout


def _service_blocks(text: str | None = None) -> dict[str, str]:
    """Each top-level service's text in docker-compose.yml, or in ``text`` (by indentation)."""
    text = "\n" + (COMPOSE_FILE.read_text() if text is None else text)
    services = text[text.index("\nservices:\n"):]
    blocks = re.split(r"\n  (?=[a-z][\w-]*:\n)", services.split("\nvolumes:\n")[0])
    return {block.split(":", 1)[0]: block for block in blocks[1:]}


def test_compose_file_is_valid_and_names_the_four_services():
    _compose("config", "--quiet")
    assert set(_compose("config", "--services").split()) == set(COMPOSE_SERVICES)


def test_each_compose_service_runs_its_fdrio_service_with_a_shipped_zenoh_config():
    blocks = _service_blocks()
    assert set(blocks) == set(COMPOSE_SERVICES)
    for compose_name, block in blocks.items():
        cli_name = COMPOSE_SERVICES[compose_name]
        assert cli_name in SERVICES
        assert re.findall(r"fdrio service (\w+)", block) == [cli_name], compose_name
        configs = re.findall(r"/etc/fdrio/zenoh/([\w.-]+\.json5)", block)
        assert len(configs) == 1 and (ZENOH_DIR / configs[0]).is_file(), (compose_name, configs)


def test_the_compose_hub_is_the_service_the_others_connect_to():
    """The logger listens with compose-hub.json5; the peers connect to
    tcp/<that compose service name>:<that port>."""
    hub = zenoh.Config.from_file(str(ZENOH_DIR / "compose-hub.json5"))
    peer = zenoh.Config.from_file(str(ZENOH_DIR / "compose-peer.json5"))
    hub_port = _json_list(hub.get_json("listen/endpoints"))[0].rsplit(":", 1)[1]
    (target,) = _json_list(peer.get_json("connect/endpoints"))
    host, port = target.removeprefix("tcp/").rsplit(":", 1)
    assert port == hub_port
    assert "compose-hub.json5" in _service_blocks()[host]


def test_compose_settings_come_from_fdrio_environment_variables():
    defaults = _compose("config")
    assert "./data" not in defaults and str(ROOT / "data") in defaults  # resolved default
    custom = _compose("config", env={"FDRIO_DATA": "/srv/drives", "FDRIO_LOGS": "/srv/logs", "FDRIO_RATE": "2.5",
                                     "FDRIO_VEHICLE": "truck7", "FDRIO_SEQUENCE": "boreas-x"})
    for value in ("/srv/drives", "/srv/logs", "2.5", "truck7", "boreas-x"):
        assert value in custom and value not in defaults, value
    assert re.search(r"/srv/drives:/data:ro|read_only: true", custom)


def test_compose_variables_are_passed_in_and_documented():
    """Every variable a container command reads ($$X) is set in the services'
    environment, and every FDRIO_* setting of the file is in the guide's table."""
    text = COMPOSE_FILE.read_text()
    environment = text[text.index("  environment:\n"):text.index("  volumes:\n")]
    passed = set(re.findall(r"^\s+(\w+):", environment, re.M))
    read = set(re.findall(r"\$\$\{?([A-Z_]+)", text))
    assert read and read <= passed, sorted(read - passed)
    # the settings of both compose files and those the secure zenoh configs read (fdrio.bus expands them)
    secure = [SECURE_COMPOSE_FILE, *ZENOH_DIR.glob("secure-*.json5")]
    settings = set(re.findall(r"\$\{(FDRIO_\w+)", text + "".join(p.read_text() for p in secure)))
    guide = (ROOT / "deploy" / "DEPLOY.md").read_text()
    documented = set(re.findall(r"^\| `(FDRIO_\w+)`(?:, `(FDRIO_\w+)`)?", guide, re.M))
    documented_names = {name for pair in documented for name in pair if name}
    assert settings == documented_names, (sorted(settings - documented_names), sorted(documented_names - settings))


def test_the_secure_override_mounts_each_service_its_certificate_and_the_secure_config():
    """With docker-compose.secure.yml every service reads the secure zenoh
    config at the path its command names, knows its certificate's name, and
    gets its own key only."""
    resolved = _service_blocks(_compose("-f", str(SECURE_COMPOSE_FILE), "config", env={"FDRIO_TLS": "/srv/tls"}))
    for compose_name, cli_name in COMPOSE_SERVICES.items():
        block, name = resolved[compose_name], f"fdrio-{compose_name}"
        (plain,) = re.findall(r"--zenoh-config\s+(/etc/fdrio/zenoh/[\w.-]+\.json5)", block)
        secure = "secure-hub.json5" if cli_name == "logger" else "secure-peer.json5"
        assert f"deploy/zenoh/{secure}:{plain}:ro" in block, compose_name
        assert re.search(rf"FDRIO_TLS_NAME: {name}\n", block), compose_name
        assert re.findall(r"/srv/tls/([\w-]+-key\.pem):", block) == [f"{name}-key.pem"], compose_name


# --- Zenoh configurations -----------------------------------------------------

def _json_list(text: str) -> list[str]:
    import json

    return list(json.loads(text))


@pytest.mark.parametrize("path", sorted(ZENOH_DIR.glob("*.json5")), ids=lambda p: p.name)
def test_zenoh_config_is_accepted_by_zenoh(path: Path):
    config = zenoh.Config.from_file(str(path))
    assert config.get_json("mode").strip('"') in ("peer", "client", "router")
    assert config.get_json("scouting/multicast/enabled") == "false"  # explicit endpoints only


def _on_port(path: Path, port: int, key: str) -> zenoh.Config:
    """A shipped config with its one endpoint moved to a free loopback port
    (so the test never meets a real deployment on 7447)."""
    config = zenoh.Config.from_file(str(path))
    (endpoint,) = _json_list(config.get_json(f"{key}/endpoints"))
    assert endpoint.endswith(":7447"), endpoint
    config.insert_json5(f"{key}/endpoints", f'["tcp/127.0.0.1:{port}"]')
    return config


def _delivers(listener: zenoh.Config, connector: zenoh.Config) -> bool:
    """True when a put from the connecting session reaches a subscriber on the listening one."""
    received = threading.Event()
    with zenoh.open(listener) as hub:
        subscriber = hub.declare_subscriber("fdrio/test/**", lambda sample: received.set())
        with zenoh.open(connector) as other:
            publisher = other.declare_publisher("fdrio/test/ping")
            for _ in range(50):  # until the link and the subscription are up
                publisher.put(b"ping")
                if received.wait(0.2):
                    break
            publisher.undeclare()
        subscriber.undeclare()
    return received.is_set()


def test_onboard_peer_configs_meet_on_loopback():
    port = free_port()
    hub = _on_port(ZENOH_DIR / "peer-hub.json5", port, "listen")
    peer = _on_port(ZENOH_DIR / "peer.json5", port, "connect")
    assert _delivers(hub, peer)


def test_client_reaches_the_router_config():
    port = free_port()
    router = _on_port(ZENOH_DIR / "router.json5", port, "listen")
    client = _on_port(ZENOH_DIR / "client.json5", port, "connect")
    assert _delivers(router, client)


# --- systemd units ------------------------------------------------------------

def _unit(path: Path) -> configparser.ConfigParser:
    parser = configparser.ConfigParser(strict=False, interpolation=None, delimiters=("=",))
    parser.optionxform = str  # keys are case-sensitive in systemd
    parser.read_string(path.read_text(), source=str(path))
    return parser


def _environment(path: Path) -> set[str]:
    """Variables the unit defines (every Environment= line) or systemd sets."""
    names = {"STATE_DIRECTORY", "CACHE_DIRECTORY"}
    for line in path.read_text().splitlines():
        if line.startswith("Environment="):
            names |= set(re.findall(r"(\w+)=", line.removeprefix("Environment=")))
    return names


@pytest.mark.parametrize("name", SERVICES)
def test_systemd_unit_runs_its_service_and_restarts_on_failure(name: str):
    path = SYSTEMD_DIR / f"fdrio-{name.replace('_', '-')}.service"
    unit = _unit(path)
    exec_start = unit["Service"]["ExecStart"]
    assert re.findall(r"fdrio service (\w+)", exec_start) == [name]
    assert unit["Service"]["Restart"] == "on-failure"
    assert "network-online.target" in unit["Unit"]["After"].split()
    assert "network-online.target" in unit["Unit"]["Wants"].split()
    used = set(re.findall(r"\$\{(\w+)\}|\$\$(\w+)", exec_start))
    undefined = {v for pair in used for v in pair if v} - _environment(path)
    assert not undefined, f"{path.name}: ExecStart uses undefined {sorted(undefined)}"
    for config in re.findall(r"/etc/fdrio/zenoh/([\w.-]+\.json5)", path.read_text()):
        assert (ZENOH_DIR / config).is_file(), config


def test_units_cover_exactly_the_services():
    names = {p.name for p in SYSTEMD_DIR.glob("*.service")}
    assert names == {f"fdrio-{n.replace('_', '-')}.service" for n in SERVICES}


# --- Dockerfile -----------------------------------------------------------------

def test_dockerfile_defaults_to_the_public_base_and_installs_dependencies_before_code():
    text = (ROOT / "deploy" / "Dockerfile").read_text()
    assert re.search(r"^ARG BASE_IMAGE=python:3\.11-slim$", text, re.M)
    assert text.index("COPY wheelhouse/") < text.index("COPY common/")
    assert "--no-index" in text  # offline: only the wheelhouse
