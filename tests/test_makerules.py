"""The generated make rules cover every stage and have the right dependencies."""

from pathlib import Path

from test_config import GOOD, write

from pipeline.cli import COMMANDS
from pipeline.config import load_campaign
from pipeline.makerules import rules


def test_every_stage_command_is_in_the_rules(tmp_path: Path) -> None:
    campaign = load_campaign(write(tmp_path, GOOD))
    text = rules(campaign, tmp_path / "p", tmp_path / "r")
    not_in_make = {"synth", "inspect"}  # synth is in the Makefile itself
    for name in COMMANDS:
        if name not in not_in_make:
            assert f"$(LLPIPE) {name} " in text, name


def test_trial_outputs_depend_on_their_own_log_not_on_other_trials(tmp_path: Path) -> None:
    campaign = load_campaign(write(tmp_path, GOOD))
    text = rules(campaign, tmp_path / "p", tmp_path / "r")
    lines = text.splitlines()
    dyn_rule = next(x for x in lines if x.split(":")[0].endswith("dynamic/pid-low-1.parquet"))
    assert "ingest/t1/ingest.json" in dyn_rule and "calibration/cal-1.json" in dyn_rule
    cal_rule = next(x for x in lines if x.split(":")[0].endswith("calibration/cal-1.json"))
    assert "t1" not in cal_rule  # touching a trial log never rebuilds the calibration
