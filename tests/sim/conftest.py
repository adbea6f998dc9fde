"""Shared fixtures: the short example campaigns (tests/sim_campaigns.py), generated once per test
run."""

from __future__ import annotations

from pathlib import Path

import pytest
from shared_fixtures import shared_path
from sim_campaigns import SEED, ros2_tiny, short_campaign, tiny_campaign

from pipeline.sim.campaign import CampaignSpec, write_campaign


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
    return ros2_tiny(tmp_path_factory)
