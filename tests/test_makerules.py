"""The generated make rules cover every stage and have the right dependencies."""

import os
import subprocess
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_config import GOOD, write
from test_config_names import manifest, safe_names

from pipeline.cli import COMMANDS
from pipeline.config import load_campaign
from pipeline.errors import PipelineError
from pipeline.layout import INGEST_TABLES
from pipeline.makerules import rules


def _raw(tmp_path: Path, text: str = GOOD) -> Path:
    """The manifest in ``tmp_path/raw`` (outputs go beside RAW, never inside it)."""
    raw = tmp_path / "raw"
    raw.mkdir(exist_ok=True)
    return write(raw, text)


def test_every_stage_command_is_in_the_rules(tmp_path: Path) -> None:
    campaign = load_campaign(_raw(tmp_path))
    text = rules(campaign, tmp_path / "p", tmp_path / "r")
    not_in_make = {"synth", "inspect", "validate", "replay"}  # synth and validate: in the Makefile
    # itself; inspect and replay: on demand, they write no output of make all
    for name in COMMANDS:
        if name not in not_in_make:
            assert f"$(LLPIPE) {name} " in text, name


def test_trial_outputs_depend_on_their_own_log_not_on_other_trials(tmp_path: Path) -> None:
    campaign = load_campaign(_raw(tmp_path))
    text = rules(campaign, tmp_path / "p", tmp_path / "r")
    lines = text.splitlines()
    dyn_rule = next(x for x in lines if x.split(" ")[0].endswith("dynamic/pid-low-1.parquet"))
    assert "ingest/t1/ingest.json" in dyn_rule and "calibration/cal-1.json" in dyn_rule
    cal_rule = next(x for x in lines if x.split(" ")[0].endswith("calibration/cal-1.json"))
    assert "t1" not in cal_rule  # touching a trial log never rebuilds the calibration


# --- the Makefile itself: grouped targets, regenerated rules, outputs that follow the code ---

REPO = Path(__file__).resolve().parents[1]


def _make(raw: Path, work: Path, *args: str, **env: str) -> str:
    """``make`` in the repository on the campaign in ``raw``, outputs under ``work``."""
    import os
    import shutil
    import subprocess

    if shutil.which("make") is None or not (REPO / ".venv" / ".installed").exists():
        pytest.skip("needs GNU make and the project's .venv (make install)")
    cmd = [
        "make",
        "--no-print-directory",
        "-C",
        str(REPO),
        f"RAW={raw}",
        f"PROCESSED={work / 'p'}",
        f"REPORTS={work / 'r'}",
        *args,
    ]
    proc = subprocess.run(
        cmd, capture_output=True, text=True, env={**os.environ, **env}, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


def _recipes(out: str) -> list[str]:
    return [line for line in out.splitlines() if "/llpipe " in line]


@pytest.fixture
def made(tmp_path: Path) -> tuple[Path, Path]:
    """A campaign whose every output exists and is up to date (``make -t``: touched)."""
    raw = tmp_path / "raw"
    raw.mkdir()
    campaign = load_campaign(write(raw, GOOD))
    work = tmp_path / "work"
    folders = ["p/calibration", "p/dynamic", "p/forces", "p/flow", "r/calibration", "r/figures"]
    folders += ["r/tables", "r/replay"]
    folders += [f"p/ingest/{campaign.log_name(t.log)}" for t in campaign.trials]
    folders += [f"p/ingest/{campaign.log_name(c.log)}" for c in campaign.calibrations]
    for folder in folders:  # make -t touches files but creates no folders
        (work / folder).mkdir(parents=True, exist_ok=True)
    _make(raw, work, "-t", "all")
    assert _recipes(_make(raw, work, "-n", "all")) == []
    return raw, work


def test_deleting_one_output_of_a_multi_output_recipe_reruns_that_recipe(
    made: tuple[Path, Path],
) -> None:
    raw, work = made
    (work / "r" / "figures" / "supp_fig2b_force_histograms.svg").unlink()
    recipes = _recipes(_make(raw, work, "-n", "all"))
    assert any(" buoyancy " in r for r in recipes), recipes
    assert not any(" forces " in r or " ingest " in r for r in recipes), recipes
    (work / "p" / "ingest" / "t1" / "pose.parquet").unlink()
    recipes = _recipes(_make(raw, work, "-n", "all"))
    assert any(" ingest " in r and "t1" in r for r in recipes), recipes


def test_touching_the_rule_generator_regenerates_the_rules(
    made: tuple[Path, Path], tmp_path: Path
) -> None:
    import os

    raw, work = made
    sources = tmp_path / "makerules_copy.py"
    sources.write_text("# stands for pipeline/makerules.py\n")
    mk = work / "p" / ".make" / "campaign.mk"
    before = mk.stat().st_mtime_ns
    os.utime(sources, ns=(before + 10**9, before + 10**9))
    out = _make(raw, work, "-n", "all", RULE_SOURCES=str(sources), V="1")  # V=1: commands shown
    assert "pipeline.makerules" in out
    assert mk.stat().st_mtime_ns > before  # regenerated (make remakes makefiles even under -n)
    assert _recipes(out) == []  # the regenerated rules name the same outputs


def test_a_change_of_the_code_rebuilds_every_output(made: tuple[Path, Path]) -> None:
    raw, work = made
    stage_runs = _recipes(_make(raw, work, "-n", "all", CODE_HASH="0123456789abcdef"))
    stages = {r.split("/llpipe ")[1].split()[0] for r in stage_runs}
    assert set(COMMANDS) - {"synth", "inspect", "validate", "replay"} <= stages, stages


def test_the_rule_generator_imports_no_numpy() -> None:
    """make runs it before any recipe on a fresh PROCESSED: its imports delay everything."""
    probe = "import sys, pipeline.makerules; print('numpy' in sys.modules)"
    out = subprocess.run(
        [sys.executable, "-c", probe],
        cwd=Path(__file__).resolve().parents[1],
        capture_output=True,
        text=True,
        check=True,
    )
    assert out.stdout.strip() == "False"


# --- names (issue 30): every output inside PROCESSED or REPORTS, none shared, none in RAW ---


def _targets(text: str) -> list[Path]:
    """Every target of a generated fragment, as make reads them (relative to the cwd)."""
    out: list[Path] = []
    for line in text.splitlines():
        if line.startswith(("\t", "#")) or ":" not in line or ":=" in line:
            continue
        head = line.split(" &: ")[0] if " &: " in line else line.split(" : ")[0]
        out += [Path(os.path.abspath(t)) for t in head.split()]
    return out


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    rings=st.lists(safe_names, min_size=1, max_size=4, unique_by=str.casefold),
    cals=st.lists(safe_names, min_size=1, max_size=3, unique_by=str.casefold),
    trials=st.lists(safe_names, min_size=1, max_size=4, unique_by=str.casefold),
    logs=st.lists(safe_names, min_size=4, max_size=4, unique_by=str.casefold),
    share=st.booleans(),
)
def test_every_output_of_an_accepted_manifest_is_inside_and_unique(
    rings: list[str], cals: list[str], trials: list[str], logs: list[str], share: bool
) -> None:
    reserved = {t.casefold() for t in INGEST_TABLES}
    rings = [r for r in rings if r.casefold() not in reserved] or ["ring1"]
    # calibration logs are cal<i>.mcap: keep the trial logs' names apart from them
    trial_logs = [f"t-{x}.mcap" for x in logs[: len(trials)]]
    if share and len(trials) > 1:
        trial_logs[1] = trial_logs[0]  # two trials of one log share its ingest folder
    with tempfile.TemporaryDirectory() as d:
        raw = Path(d) / "raw"
        raw.mkdir()
        text = manifest(rings=rings, cals=cals, trials=trials, logs=trial_logs)
        (raw / "campaign.toml").write_text(text, encoding="utf-8")
        campaign = load_campaign(raw / "campaign.toml", check_logs=False)
        processed, reports = Path(d) / "p", Path(d) / "r"
        targets = _targets(rules(campaign, processed, reports))
        p, r = Path(os.path.realpath(processed)), Path(os.path.realpath(reports))
        assert targets
        for t in targets:
            real = Path(os.path.realpath(t))
            assert p in real.parents or r in real.parents, t
        folded = [str(t).casefold() for t in targets]
        assert len(set(folded)) == len(folded)
        # every trial and calibration has its own outputs, one folder per distinct log
        assert sum(t.parent.name == "forces" and t.suffix == ".parquet" for t in targets) == len(
            trials
        )
        ingest = {t.parent for t in targets if t.parent.parent.name == "ingest"}
        assert len(ingest) == len(cals) + len(set(trial_logs))


def test_outputs_inside_the_raw_folder_are_refused(tmp_path: Path) -> None:
    campaign = load_campaign(_raw(tmp_path))
    raw = tmp_path / "raw"
    for processed, reports in [
        (raw / "p", tmp_path / "r"),
        (tmp_path / "p", raw),
        (tmp_path, tmp_path / "r"),  # RAW inside PROCESSED: make clean would empty it
    ]:
        with pytest.raises(PipelineError, match="overlap: outputs are never written"):
            rules(campaign, processed, reports)


@pytest.mark.parametrize(
    ("trials", "message"),
    [
        (("../../../x", "b"), "outside PROCESSED"),
        (("a", "A"), "are one file after normalisation and case folding"),
        (("a", "b/../a"), "are one file after normalisation and case folding"),
    ],
)
def test_outputs_that_escape_or_collide_are_refused_by_the_rules(
    tmp_path: Path, trials: tuple[str, str], message: str
) -> None:
    """Defence in depth: names that slipped past the manifest's rule (here put in directly)."""
    campaign = load_campaign(_raw(tmp_path, manifest(trials=("pid-low-1", "llff-low-1"))), False)
    bad = replace(
        campaign,
        trials=tuple(replace(t, name=n) for t, n in zip(campaign.trials, trials, strict=True)),
    )
    with pytest.raises(PipelineError, match=message):
        rules(bad, tmp_path / "p", tmp_path / "r")


def test_a_hostile_manifest_exits_2_in_one_line_and_writes_nothing(tmp_path: Path) -> None:
    raw = tmp_path / "raw"
    raw.mkdir()
    (raw / "campaign.toml").write_text(manifest(trials=("pid-low-1", "../../../x")))
    for log in ("cal0.mcap", "cal1.mcap", "t1.mcap", "t2.mcap"):
        (raw / log).write_bytes(b"")
    before = sorted(tmp_path.rglob("*"))
    out = tmp_path / "p" / ".make" / "campaign.mk"
    args = ["--campaign", raw / "campaign.toml", "--processed", tmp_path / "p"]
    args += ["--reports", tmp_path / "r", "--output", out]
    proc = subprocess.run(
        [sys.executable, "-m", "pipeline.makerules", *map(str, args)],
        capture_output=True,
        text=True,
        cwd=REPO,
    )
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert proc.stderr.startswith("llpipe: error: campaign.toml: trial[1].name: name '../../../x'")
    assert sorted(tmp_path.rglob("*")) == before
