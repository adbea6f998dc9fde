"""``make test`` runs the lint beside pytest (Makefile): either failure fails the target, and
both outputs are printed. Run with a stand-in venv whose pytest, ruff and mypy only print
their name and exit with a chosen status."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.skipif(shutil.which("make") is None, reason="needs make")


def _make_test(tmp_path: Path, pytest_rc: int, mypy_rc: int) -> subprocess.CompletedProcess[str]:
    venv = tmp_path / f"venv-{pytest_rc}-{mypy_rc}"
    (venv / "bin").mkdir(parents=True)
    for tool, rc in (("pytest", pytest_rc), ("ruff", 0), ("mypy", mypy_rc)):
        script = venv / "bin" / tool
        script.write_text(f'#!/bin/sh\necho {tool}-ran "$@"\nexit {rc}\n')
        script.chmod(0o755)
    stamp = venv / "installed"
    stamp.touch()
    env = {k: v for k, v in os.environ.items() if not k.startswith("MAKE")}
    return subprocess.run(
        ["make", "-C", str(REPO), "--no-print-directory", "test", f"VENV={venv}", f"STAMP={stamp}"],
        capture_output=True,
        text=True,
        env=env,
    )


@pytest.mark.parametrize(
    ("pytest_rc", "mypy_rc", "fails"),
    [(0, 0, False), (0, 1, True), (1, 0, True), (1, 1, True), (5, 0, True)],
)
def test_make_test_fails_when_pytest_or_the_lint_fails(
    tmp_path: Path, pytest_rc: int, mypy_rc: int, fails: bool
) -> None:
    r = _make_test(tmp_path, pytest_rc, mypy_rc)
    assert (r.returncode != 0) == fails, r.stdout + r.stderr
    out = r.stdout + r.stderr
    # the whole suite, on every core, in the order tests/conftest.py gives
    assert "pytest-ran -m  -n auto --dist loadgroup --no-loadscope-reorder" in out
    assert "mypy-ran pipeline" in out and out.count("ruff-ran") == 2  # the lint ran, all of it
    assert ("make lint failed" in out) == (mypy_rc != 0)
    assert ("collected no tests" in out) == (pytest_rc == 5)
