"""Every test: the slow tests started first (``make test`` runs the suite on every core,
``-n auto --dist loadfile``; campaigns shared across workers: ``shared_fixtures.py``)."""

from __future__ import annotations

import pytest


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Slow (end-to-end) tests first: with files handed out in collection order, the longest
    ones start at once on every worker and the short ones fill the gaps at the end."""
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)
