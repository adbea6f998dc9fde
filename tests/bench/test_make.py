"""The make benchmarks' one ``make`` call: goals, -j2 and the three folders of one work folder."""

import subprocess
from pathlib import Path

import pytest

from pipeline.bench._make import make_argv, run_make

MAKEFILE = """\
show:
\t@printf '%s\\n' "$(RAW)" "$(PROCESSED)" "$(REPORTS)" "$(MAKEFLAGS)" > $(OUT)
fail:
\t@false
"""


def test_argv_names_goals_and_the_work_folders(tmp_path: Path) -> None:
    argv = make_argv(tmp_path, ("synth", "forces"), "processed-cold", Path("/repo"))
    assert argv[:4] == ["make", "-C", "/repo", "-j2"]
    assert argv[4:6] == ["synth", "forces"]
    assert argv[6:] == [
        f"RAW={tmp_path / 'raw'}",
        f"PROCESSED={tmp_path / 'processed-cold'}",
        f"REPORTS={tmp_path / 'reports'}",
    ]


def test_run_make_runs_the_goal_in_the_repo(tmp_path: Path) -> None:
    repo = tmp_path / "repo"
    repo.mkdir()
    (repo / "Makefile").write_text(MAKEFILE)
    out = tmp_path / "vars.txt"
    wall = run_make(tmp_path, "show", f"OUT={out}", repo=repo)
    raw, processed, reports, flags = out.read_text().splitlines()
    assert (raw, processed, reports) == tuple(
        str(tmp_path / d) for d in ("raw", "processed", "reports")
    )
    assert "j2" in flags  # make -j2
    assert wall > 0
    with pytest.raises(subprocess.CalledProcessError):
        run_make(tmp_path, "fail", repo=repo)
