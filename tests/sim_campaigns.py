"""The simulator tests' short campaigns (tests/sim/conftest.py), and the ROS 2 one that
tests/io/test_foxglove_schema.py reads too: built once per test run for every worker and
every file that asks (``shared_fixtures.shared_path``)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest
from shared_fixtures import shared_path

from pipeline.sim.campaign import CampaignSpec, default_campaign, write_campaign

SEED = 7


def short_campaign(clean: bool = True) -> CampaignSpec:
    """The default campaign with short holds and trials and one repeat per case.

    Clean (no tank imperfections) unless ``clean`` is false: the tight physics checks need it.
    """
    return default_campaign(duration_scale=0.1, repeats=1, clean=clean)


def tiny_campaign() -> CampaignSpec:
    """One calibration and one LLFF trial with a failure: for byte-level checks."""
    spec = short_campaign()
    trials = tuple(t for t in spec.trials if t.name == "llff-low-fail")
    return replace(spec, calibrations=spec.calibrations[:1], trials=trials)


def ros2_tiny(factory: pytest.TempPathFactory) -> Path:
    """Raw folder with the tiny campaign in ROS 2 CDR encoding (seed :data:`SEED`)."""
    return shared_path(
        factory,
        "sim-ros2",
        lambda out: write_campaign(tiny_campaign(), out, SEED, encoding="ros2"),
    )
