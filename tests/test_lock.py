"""The lock file (docs/install.md): complete, hashed, and what ``make install`` installs.

Each test fails on its own kind of drift: an install recipe that stops using the lock (or adds
an unpinned install), a dependency added to ``pyproject.toml`` without a new lock, a pin
without hashes, or an environment whose versions are not the lock's.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import tomllib
from importlib import metadata
from pathlib import Path

import pytest
from packaging.markers import Marker
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

from pipeline.codehash import LOCK_NAME, lock_hash
from pipeline.io.provenance import versions

REPO = Path(__file__).resolve().parents[1]
LOCK = REPO / LOCK_NAME

_PIN = re.compile(r"^([A-Za-z0-9._-]+)==([^\s;\\]+)\s*(?:;\s*([^\\]+?))?\s*\\?$")


def parse_lock(text: str) -> dict[str, tuple[str, str | None, int]]:
    """``{canonical name: (version, marker or None, number of hashes)}`` of a uv/pip-compile
    requirements file with ``--generate-hashes``."""
    pins: dict[str, tuple[str, str | None, int]] = {}
    current: str | None = None
    for line in text.splitlines():
        m = _PIN.match(line)
        if m:
            current = canonicalize_name(m.group(1))
            assert current not in pins, f"{current} pinned twice"
            pins[current] = (m.group(2), m.group(3), 0)
        elif current and line.strip().startswith("--hash=sha256:"):
            v, mk, n = pins[current]
            pins[current] = (v, mk, n + 1)
    return pins


def _declared() -> list[Requirement]:
    doc = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))
    reqs = list(doc["project"]["dependencies"])
    reqs += doc["project"]["optional-dependencies"]["dev"]
    reqs += doc["build-system"]["requires"]
    return [Requirement(r) for r in reqs]


def test_parse_lock_reads_pins_markers_and_hashes() -> None:
    text = (
        "# header\n"
        "numpy==2.4.6 \\\n"
        "    --hash=sha256:aa \\\n"
        "    --hash=sha256:bb\n"
        "    # via llpipe\n"
        "colorama==0.4.6 ; sys_platform == 'win32' \\\n"
        "    --hash=sha256:cc\n"
    )
    assert parse_lock(text) == {
        "numpy": ("2.4.6", None, 2),
        "colorama": ("0.4.6", "sys_platform == 'win32'", 1),
    }


def test_every_pin_has_hashes_and_one_version() -> None:
    pins = parse_lock(LOCK.read_text(encoding="utf-8"))
    assert len(pins) > 20
    assert all(n >= 1 for _, _, n in pins.values()), [k for k, (_, _, n) in pins.items() if not n]


def test_lock_covers_every_declared_dependency() -> None:
    """Every requirement of pyproject.toml (runtime, dev and build back-end) is pinned, inside
    its declared range: a dependency added without `make lock` fails here."""
    pins = parse_lock(LOCK.read_text(encoding="utf-8"))
    for req in _declared():
        name = canonicalize_name(req.name)
        assert name in pins, f"{req.name} is declared in pyproject.toml but not in {LOCK_NAME}"
        assert req.specifier.contains(pins[name][0], prereleases=True), (req, pins[name][0])


@pytest.mark.skipif(
    bool(os.environ.get("LLPIPE_UNLOCKED")), reason="make test-latest: the newest releases"
)
def test_installed_versions_are_the_locks() -> None:
    """The environment running the tests holds exactly the lock's versions (make install)."""
    pins = parse_lock(LOCK.read_text(encoding="utf-8"))
    wrong = {}
    for name, (version, marker, _) in pins.items():
        if marker is not None and not Marker(marker).evaluate():
            continue
        try:
            got = metadata.version(name)
        except metadata.PackageNotFoundError:
            got = "missing"
        if got != version:
            wrong[name] = (version, got)
    assert not wrong, f"installed versions differ from {LOCK_NAME} (locked, installed): {wrong}"


@pytest.mark.skipif(shutil.which("make") is None, reason="needs GNU make")
def test_make_install_installs_only_from_the_lock(tmp_path: Path) -> None:
    """`make -n install` into a new venv: every pip install is the hashed lock or the package
    itself without dependencies; nothing is resolved from the ranges."""
    out = subprocess.run(
        ["make", "-n", "-B", "-C", str(REPO), "install", f"VENV={tmp_path / 'v'}", "V=1"],
        capture_output=True,
        text=True,
        check=True,
        env={k: v for k, v in os.environ.items() if k not in ("MAKEFLAGS", "MFLAGS")},
    ).stdout
    installs = [ln for ln in out.splitlines() if "pip install" in ln]
    assert any(f"--require-hashes -r {LOCK_NAME}" in ln for ln in installs), out
    for ln in installs:
        assert "--no-deps" in ln, ln
        assert "--require-hashes" in ln or ln.rstrip().endswith("-e ."), ln
    assert "pip check" in out


def test_provenance_records_the_lock() -> None:
    v = versions()
    assert v["requirements_lock"] == lock_hash() != "none"
    assert re.fullmatch(r"[0-9a-f]{16}", v["requirements_lock"])


def test_lock_hash_outside_a_checkout(tmp_path: Path) -> None:
    pkg = tmp_path / "pipeline"
    pkg.mkdir()
    assert lock_hash(pkg) == "none"
    (tmp_path / LOCK_NAME).write_text("x==1\n")
    assert lock_hash(pkg) != "none"


def test_supported_pythons_are_stated() -> None:
    """README and pyproject agree on the oldest supported Python, and this one is supported."""
    doc = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))
    assert doc["project"]["requires-python"] == ">=3.11"
    assert "3.11" in (REPO / "README.md").read_text(encoding="utf-8")
    assert sys.version_info >= (3, 11)
