"""Shared fixtures: a short example campaign, generated once per test session."""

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


@pytest.fixture(scope="session")
def seed() -> int:
    """Seed of the session's campaigns."""
    return SEED


@pytest.fixture(scope="session")
def tiny_spec() -> CampaignSpec:
    """See :func:`tiny_campaign`."""
    return tiny_campaign()


@pytest.fixture(scope="session")
def campaign_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Raw folder with the short campaign (JSON encoding)."""
    return shared_path(
        tmp_path_factory, "sim-campaign", lambda out: write_campaign(short_campaign(), out, SEED)
    )


@pytest.fixture(scope="session")
def real_campaign_dir(short_example_raw: Path) -> Path:
    """Raw folder with the short campaign, realistic (tank imperfections on): the session's
    short example (tests/conftest.py ``short_example_raw``: ``short_campaign(clean=False)``
    as ``llpipe synth`` writes it, seed 0), which other files build anyway, instead of one of
    its own."""
    return short_example_raw


@pytest.fixture(scope="session")
def ros2_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Raw folder with the tiny campaign in ROS 2 CDR encoding."""
    return shared_path(
        tmp_path_factory,
        "sim-ros2",
        lambda out: write_campaign(tiny_campaign(), out, SEED, encoding="ros2"),
    )
