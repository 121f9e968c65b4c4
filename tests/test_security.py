"""No stranger on the bus: mutual TLS and access control (deploy/zenoh/secure-*.json5).

The four services run as processes with the shipped secure configurations and
certificates from scripts/make-test-certs.sh, on a short simulated drive.
Meanwhile four strangers try to join: without a certificate, with plain TCP,
with a certificate of another CA that claims a service's name, and with a
certificate of the vehicle's CA whose name is not in the access list. Each
subscribes to ``fdrio/**``, declares a liveliness token and keeps publishing
into the pipeline (an IMU sample, an end-of-stream marker that would end the
run early, a malformed scan). None of them may receive anything, the log must
hold none of their messages, and the run must complete as without them. An
observer holding a service's certificate receives the data at the same time,
so the strangers' silence is the access control's doing, not an idle bus.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import threading
import time
from collections import Counter
from pathlib import Path

import pytest
import zenoh
from mcap import reader as mcap_reader

from fdrio import messages as m
from fdrio.bus import BusSettings, expand_environment, free_port, zenoh_config
from fdrio.cli.service import SERVICES


ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "make-test-certs.sh"
HUB_FILE = ROOT / "deploy" / "zenoh" / "secure-hub.json5"
PEER_FILE = ROOT / "deploy" / "zenoh" / "secure-peer.json5"
VEHICLE = "sec"
STRANGER = "fdrio-stranger"
#: a stranger's IMU samples carry this sequence number, so the log can be searched for them
STRANGER_SEQ = 7_000_000
CONFIG_TOML = f"""
[radar]
image_size = 128
[stream]
vehicle = "{VEHICLE}"
workers = 1
"""

needs_openssl = pytest.mark.skipif(shutil.which("openssl") is None, reason="openssl is not installed (scripts/make-test-certs.sh needs it)")


def certificate_name(service: str) -> str:
    """The certificate common name of a service (as the systemd unit names it)."""
    return "fdrio-" + service.replace("_", "-")


def _make_certs(folder: Path, *extra: str) -> Path:
    result = subprocess.run(["bash", str(SCRIPT), str(folder), *extra], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    return folder


@pytest.fixture(scope="module")
def certs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _make_certs(tmp_path_factory.mktemp("tls"), STRANGER)


@pytest.fixture(scope="module")
def rogue(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Certificates with the services' names from another CA."""
    return _make_certs(tmp_path_factory.mktemp("rogue"))


def _secure(path: Path, **environ: str) -> zenoh.Config:
    """A shipped secure configuration with these environment values."""
    return zenoh.Config.from_json5(expand_environment(path.read_text(), environ))


def _openssl(*args: str) -> str:
    return subprocess.run(["openssl", *args], capture_output=True, text=True, check=True).stdout


# --- the environment references ------------------------------------------------

def test_environment_references_expand_with_defaults_and_escaping() -> None:
    text = '{ a: "${A}", b: "${B:-fallback}", c: "${C:-x}", d: "${D}" }'
    expanded = expand_environment(text, {"A": "/etc/tls", "C": "", "D": 'say "hi"\\'})
    assert expanded == '{ a: "/etc/tls", b: "fallback", c: "x", d: "say \\"hi\\"\\\\" }'
    with pytest.raises(KeyError, match="MISSING"):
        expand_environment('"${MISSING}"', {})


def test_an_unset_variable_is_named_with_the_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from fdrio.bus import BusError

    monkeypatch.delenv("FDRIO_TLS_NAME", raising=False)
    with pytest.raises(BusError, match=r"secure-peer\.json5: environment variable FDRIO_TLS_NAME is not set"):
        zenoh_config(BusSettings(zenoh_config=PEER_FILE))


# --- the certificates ------------------------------------------------------------

@needs_openssl
def test_test_certificates_verify_name_each_service_and_keep_keys_private(certs: Path) -> None:
    names = sorted(p.stem for p in certs.glob("*.pem") if not p.stem.endswith("-key") and p.stem != "ca")
    assert names == sorted([*map(certificate_name, SERVICES), STRANGER])
    for name in names:
        pem = certs / f"{name}.pem"
        assert _openssl("verify", "-CAfile", str(certs / "ca.pem"), str(pem)).strip().endswith("OK")
        text = _openssl("x509", "-in", str(pem), "-noout", "-subject", "-ext", "subjectAltName,extendedKeyUsage")
        assert f"CN = {name}" in text or f"CN={name}" in text
        for san in ("DNS:localhost", "IP Address:127.0.0.1", f"DNS:{name.removeprefix('fdrio-')}"):
            assert san in text, (name, san)
        assert "TLS Web Server Authentication" in text and "TLS Web Client Authentication" in text
        assert (certs / f"{name}-key.pem").stat().st_mode & 0o077 == 0, f"{name}-key.pem is readable by others"


@needs_openssl
def test_a_second_run_keeps_the_ca_and_adds_a_name(tmp_path: Path) -> None:
    folder = _make_certs(tmp_path / "tls")
    ca = (folder / "ca.pem").read_bytes()
    fusion = (folder / "fdrio-fusion.pem").read_bytes()
    _make_certs(folder, "fdrio-monitor")
    assert (folder / "ca.pem").read_bytes() == ca and (folder / "fdrio-fusion.pem").read_bytes() == fusion
    _openssl("verify", "-CAfile", str(folder / "ca.pem"), str(folder / "fdrio-monitor.pem"))
    bad = subprocess.run(["bash", str(SCRIPT), str(folder), "Bad Name"], capture_output=True, text=True)
    assert bad.returncode != 0 and "not a valid name" in bad.stderr


# --- the secure configurations ---------------------------------------------------

def test_both_secure_configs_share_one_tls_setup_and_the_services_access_list() -> None:
    env = {"FDRIO_TLS_NAME": "fdrio-x"}
    hub, peer = _secure(HUB_FILE, **env), _secure(PEER_FILE, **env)
    for section in ("transport/link", "access_control", "scouting"):
        assert hub.get_json(section) == peer.get_json(section), section
    import json

    assert json.loads(peer.get_json("transport/link/protocols")) == ["tls"]
    tls = json.loads(peer.get_json("transport/link/tls"))
    assert tls["enable_mtls"] is True and tls["listen_certificate"] == "/etc/fdrio/tls/fdrio-x.pem"
    acl = json.loads(peer.get_json("access_control"))
    assert acl["enabled"] is True and acl["default_permission"] == "deny"
    (subject,) = acl["subjects"]
    assert sorted(subject["cert_common_names"]) == sorted(map(certificate_name, SERVICES))
    (rule,) = acl["rules"]
    assert rule["permission"] == "allow" and rule["key_exprs"] == ["fdrio/**"]


# --- the pipeline among strangers --------------------------------------------------

class Probe:
    """A session that listens to ``fdrio/**`` (data and liveliness tokens) from other processes."""

    def __init__(self, config: zenoh.Config, token: str | None = None) -> None:
        self.session = zenoh.open(config)
        self.samples: Counter[str] = Counter()
        self.tokens: set[str] = set()
        self.session.declare_subscriber("fdrio/**", self._on_sample, allowed_origin=zenoh.Locality.REMOTE)
        self.session.liveliness().declare_subscriber("fdrio/**", self._on_token, history=True)
        self.token = token
        if token is not None:
            self.session.liveliness().declare_token(token)
        self.puts = 0

    def _on_sample(self, sample: zenoh.Sample) -> None:
        self.samples[str(sample.key_expr)] += 1

    def _on_token(self, sample: zenoh.Sample) -> None:
        if str(sample.key_expr) != self.token:
            self.tokens.add(str(sample.key_expr))

    def connected(self) -> bool:
        return any(True for _ in self.session.info.peers_zid())

    def intrude(self, keys: m.Keys) -> None:
        """One round of messages into the pipeline, each harmful if accepted."""
        self.session.put(keys.imu, m.encode(m.Imu(STRANGER_SEQ + self.puts, 0.0, 9.0, 9.0, 9.0, 0)))
        self.session.put(keys.eos, m.encode(m.Eos(STRANGER_SEQ, 0.0, "replay", {"scan": 0, "imu": 0})))
        self.session.put(keys.scan, b"\x93not-a-scan")
        self.puts += 1


def _strangers(certs: Path, rogue: Path, port: int, keys: m.Keys) -> dict[str, Probe]:
    hub = f"127.0.0.1:{port}"

    def secure(tls_dir: Path, name: str) -> zenoh.Config:
        config = _secure(PEER_FILE, FDRIO_TLS_DIR=str(tls_dir), FDRIO_TLS_NAME=name, FDRIO_ZENOH_HUB=hub)
        config.insert_json5("access_control/enabled", "false")  # a stranger filters nothing of its own
        config.insert_json5("transport/link/tls/root_ca_certificate", f'"{certs / "ca.pem"}"')  # the public CA certificate
        return config

    no_certificate = secure(certs, STRANGER)
    for key in ("listen_certificate", "listen_private_key", "connect_certificate", "connect_private_key"):
        no_certificate.insert_json5(f"transport/link/tls/{key}", "null")
    no_certificate.insert_json5("listen/endpoints", "[]")
    plain_tcp = zenoh_config(BusSettings(listen=(), connect=(f"tcp/{hub}",)))
    configs = {
        "no certificate": no_certificate,
        "plain tcp": plain_tcp,
        "another CA, a service's name": secure(rogue, "fdrio-replay"),
        "the vehicle's CA, not in the access list": secure(certs, STRANGER),
    }
    return {label: Probe(config, keys.alive(f"stranger{i}")) for i, (label, config) in enumerate(configs.items())}


def _start(name: str, certs: Path, port: int, config_path: Path, sequence: Path, mcap: Path, out: Path) -> subprocess.Popen:
    """``fdrio service NAME`` as a deployment starts it: a secure config file,
    and the service's certificate and addresses in its environment."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(("FDRIO_TLS", "FDRIO_ZENOH"))}
    env.update(PYTHONUNBUFFERED="1", FDRIO_TLS_DIR=str(certs), FDRIO_TLS_NAME=certificate_name(name))
    if name == "logger":
        env["FDRIO_ZENOH_LISTEN"] = f"127.0.0.1:{port}"
        extra = ["--out", str(mcap)]
    else:
        env["FDRIO_ZENOH_HUB"] = f"127.0.0.1:{port}"
        extra = [str(sequence), "--rate", "0"] if name == "replay" else []
    command = [sys.executable, "-c", "from fdrio.cli import main; raise SystemExit(main())", "service", name,
               "--config", str(config_path), "--zenoh-config", str(HUB_FILE if name == "logger" else PEER_FILE), *extra]
    with open(out / f"{name}.log", "w") as log:
        return subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT, env=env)


def _stop(processes: dict[str, subprocess.Popen], self_exit_s: float) -> None:
    """Give each process ``self_exit_s`` to end by itself, then SIGTERM, then SIGKILL."""
    for process in processes.values():
        for ask in (None, process.terminate, process.kill):
            if ask is not None:
                ask()
            try:
                process.wait(self_exit_s)
                break
            except subprocess.TimeoutExpired:
                pass


@pytest.fixture(scope="module")
def drive(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Five seconds of the simulator's drive (Boreas layout)."""
    from fdrio.sim.config import RouteConfig, SimConfig
    from fdrio.sim.sequence import simulate_sequence

    config = SimConfig(seed=5, seconds=5.0, workers=1, route_config=RouteConfig(initial_rest=0.5))
    return simulate_sequence(config, tmp_path_factory.mktemp("drive"), "boreas", progress=False)


def _log(mcap: Path) -> dict[str, list[m.Message]]:
    """The run log's raw messages by key."""
    by_key: dict[str, list[m.Message]] = {}
    with open(mcap, "rb") as stream:
        for _, channel, message in mcap_reader.make_reader(stream, validate_crcs=True).iter_messages():
            if channel.message_encoding == "msgpack":
                by_key.setdefault(channel.topic, []).extend(m.decode_all(message.data))
    return by_key


@needs_openssl
@pytest.mark.slow
def test_strangers_neither_publish_nor_receive_while_the_pipeline_runs(
    certs: Path, rogue: Path, drive: Path, tmp_path: Path
) -> None:
    keys = m.Keys(VEHICLE)
    config_path = tmp_path / "fdrio.toml"
    config_path.write_text(CONFIG_TOML)
    port, mcap = free_port(), tmp_path / "run.mcap"
    processes = {"logger": _start("logger", certs, port, config_path, drive, mcap, tmp_path)}
    probes: list[Probe] = []
    try:
        hub = f"127.0.0.1:{port}"
        observer = Probe(_secure(PEER_FILE, FDRIO_TLS_DIR=str(certs), FDRIO_TLS_NAME="fdrio-logger", FDRIO_ZENOH_HUB=hub))
        probes.append(observer)
        strangers = _strangers(certs, rogue, port, keys)
        probes.extend(strangers.values())
        stop = threading.Event()

        def intrude() -> None:
            while not stop.wait(0.05):
                for stranger in strangers.values():
                    stranger.intrude(keys)

        intruder = threading.Thread(target=intrude, daemon=True)
        intruder.start()
        for name in ("fusion", "radar_odometry", "replay"):
            processes[name] = _start(name, certs, port, config_path, drive, mcap, tmp_path)
        try:
            processes["logger"].wait(timeout=120)
        except subprocess.TimeoutExpired:
            pass
        stop.set()
        intruder.join()
        connected = {label: s.connected() for label, s in strangers.items()}
    finally:
        _stop(processes, 10.0)
        for probe in probes:
            probe.session.close()
    logs = {n: (tmp_path / f"{n}.log").read_text()[-1500:] for n in processes}
    assert {n: p.returncode for n, p in processes.items()} == dict.fromkeys(processes, 0), logs

    # the run is complete, as without strangers
    log = _log(mcap)
    eos = {e.source: e.counts for e in log[keys.eos]}
    assert len(log[keys.eos]) == 3 and set(eos) == {"replay", "radar_odometry", "fusion"}, log[keys.eos]
    n_scans, n_imu = eos["replay"]["scan"], eos["replay"]["imu"]
    assert n_scans >= 15 and [o.seq for o in log[keys.odom_radar]] == list(range(n_scans))
    assert [i.seq for i in log[keys.imu]] == list(range(n_imu))
    assert len(log[keys.pose]) == n_scans + n_imu
    assert eos["radar_odometry"]["rejected"] == 0 and eos["fusion"]["rejected"] == 0

    # a session with a service's certificate got the data meanwhile; no stranger got anything
    assert observer.samples[keys.imu] > 0 and observer.samples[keys.pose] > 0, observer.samples
    assert {keys.alive(n) for n in SERVICES} <= observer.tokens
    assert not any("stranger" in token for token in observer.tokens), observer.tokens
    for label, stranger in strangers.items():
        assert stranger.puts >= 20, (label, stranger.puts)  # it kept trying through the run
        assert not stranger.samples and not stranger.tokens, (label, stranger.samples, stranger.tokens)
    # the certificate of the vehicle's CA is the only one that even connects: there the access list stops it
    assert connected == {label: label.startswith("the vehicle's CA") for label in strangers}, connected
