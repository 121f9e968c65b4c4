"""The Debian mirror for scripts/build-base-image.sh, read from apt's sources.

Why: the base image is debootstrapped from the mirror the host already uses,
and no mirror host is written into the project. scripts/debian-mirror.sh
takes the apt folder as its argument, so these tests hand it fake ones in
both formats apt reads.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DETECT = ROOT / "scripts" / "debian-mirror.sh"
BUILD = ROOT / "scripts" / "build-base-image.sh"
MAIN = "http://mirror.example.test/debian"
SECURITY = "http://mirror.example.test/debian-security"


def _apt(tmp_path: Path, sources_list: str | None = None, **parts: str) -> Path:
    """An apt folder: sources.list and sources.list.d/<name> files (``__`` in a keyword is a dot)."""
    apt = tmp_path / "apt"
    (apt / "sources.list.d").mkdir(parents=True)
    if sources_list is not None:
        (apt / "sources.list").write_text(sources_list)
    for name, text in parts.items():
        (apt / "sources.list.d" / name.replace("__", ".")).write_text(text)
    return apt


def _detect(apt: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["bash", str(DETECT), str(apt)], capture_output=True, text=True)


def _mirror(apt: Path) -> str:
    result = _detect(apt)
    assert result.returncode == 0, result.stderr
    return result.stdout.strip()


def test_deb822_sources_give_the_release_entry_not_security_or_comments(tmp_path: Path) -> None:
    apt = _apt(tmp_path, debian__sources=f"""Types: deb
# {SECURITY} (a comment naming another archive)
URIs: {MAIN}/
Suites: bookworm bookworm-updates
Components: main
Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg

Types: deb
URIs: {SECURITY}
Suites: bookworm-security
Components: main
""")
    assert _mirror(apt) == MAIN  # trailing slash dropped


def test_one_line_sources_skip_options_deb_src_security_and_updates(tmp_path: Path) -> None:
    apt = _apt(tmp_path, f"""# deb http://old.example.test/debian bookworm main
deb-src {MAIN} bookworm main
deb [arch=amd64 signed-by=/usr/share/keyrings/debian-archive-keyring.gpg] {SECURITY} bookworm-security main
deb http://mirror.example.test/debian bookworm-updates main
deb [ arch=amd64 ] {MAIN} trixie main contrib   # the release entry
""")
    assert _mirror(apt) == MAIN


def test_third_party_disabled_and_foreign_entries_are_not_the_debian_archive(tmp_path: Path) -> None:
    apt = _apt(
        tmp_path,
        "deb https://download.example.test/linux/debian bookworm stable\n",  # no main component
        a_nodesource__sources="Types: deb\nURIs: https://deb.example.test/node_20.x\nSuites: nodistro\nComponents: main\n",
        b_off__sources=f"Types: deb\nURIs: http://off.example.test/debian\nSuites: bookworm\nComponents: main\nEnabled: no\n",
        c_cloud__list="deb https://packages.example.test/apt cloud-sdk-bookworm main\n",
        d_saved__list__disabled="deb http://saved.example.test/debian bookworm main\n",  # not a name apt reads
        e_debian__sources=f"Types: deb-src deb\nURIs: {MAIN}\nSuites:\n bookworm\nComponents: contrib\n  main\n",
    )
    assert _mirror(apt) == MAIN  # the multi-line (continued) stanza


def test_no_debian_archive_is_an_error_naming_what_was_read(tmp_path: Path) -> None:
    apt = _apt(tmp_path, f"deb {SECURITY} bookworm-security main\n", other__list="deb-src http://x.example.test/debian bookworm main\n")
    result = _detect(apt)
    assert result.returncode == 1 and not result.stdout
    assert str(apt / "sources.list") in result.stderr and str(apt / "sources.list.d" / "other.list") in result.stderr
    empty = _detect(tmp_path / "nothing")
    assert empty.returncode == 1 and "none found" in empty.stderr


def test_the_build_script_takes_the_mirror_from_apt_or_an_argument_and_names_no_host() -> None:
    text = BUILD.read_text()
    assert "://" not in text, "build-base-image.sh must not name a mirror"
    assert "debian-mirror.sh" in text and "MIRROR=*)" in text


@pytest.mark.parametrize("argument", ["--mirror", "mirror=x"])
def test_the_build_script_rejects_an_unknown_argument(argument: str) -> None:
    result = subprocess.run(["bash", str(BUILD), argument], capture_output=True, text=True)
    assert result.returncode == 2 and "MIRROR=URL" in result.stderr
