"""The intervals of the controller comparison (pipeline/estimation/repeat_stats.py)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.estimation import repeat_stats
from pipeline.estimation.repeat_stats import improvement_interval, resample_means, t_interval


def test_t_interval_covers_the_true_mean_95_percent_of_the_time() -> None:
    """Coverage by simulation (independent of the quantile formula): normal repeats, n = 3."""
    rng = np.random.default_rng(3)
    draws = rng.normal(0.1, 0.02, size=(20_000, 3))
    hits = 0
    for d in draws:
        lo, hi = t_interval(d)
        hits += lo <= 0.1 <= hi
    assert hits / draws.shape[0] == pytest.approx(0.95, abs=0.006)


def test_t_interval_needs_two_repeats() -> None:
    assert all(math.isnan(x) for x in t_interval([0.1]))
    assert all(math.isnan(x) for x in t_interval([0.1, math.nan]))
    lo, hi = t_interval([1.0, 1.0, 1.0])
    assert lo == hi == 1.0


def _brute_force(pid: list[float], llff: list[float], level: float) -> tuple[float, float]:
    """Every pair of resamples written out with explicit loops."""
    out = []
    for ip in itertools.product(range(len(pid)), repeat=len(pid)):
        p = sum(pid[i] for i in ip) / len(pid)
        for iq in itertools.product(range(len(llff)), repeat=len(llff)):
            q = sum(llff[i] for i in iq) / len(llff)
            out.append(100 * (p - q) / p)
    lo, hi = np.quantile(out, [0.5 - level / 2, 0.5 + level / 2])
    return float(lo), float(hi)


@settings(max_examples=20, deadline=None)
@given(
    st.lists(st.floats(0.01, 1.0), min_size=2, max_size=3),
    st.lists(st.floats(0.001, 1.0), min_size=2, max_size=3),
)
def test_the_exact_bootstrap_is_every_resample(pid: list[float], llff: list[float]) -> None:
    assert improvement_interval(pid, llff) == pytest.approx(_brute_force(pid, llff, 0.95))


def test_random_resampling_agrees_with_the_exact_distribution(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    pid, llff = [0.10, 0.13, 0.09, 0.12], [0.02, 0.015, 0.03, 0.01]
    exact = improvement_interval(pid, llff)
    monkeypatch.setattr(repeat_stats, "MAX_EXACT", 0)
    drawn = improvement_interval(pid, llff)
    assert drawn == pytest.approx(exact, abs=1.0)  # percent points


def test_improvement_of_identical_repeats_is_a_point() -> None:
    assert improvement_interval([0.2, 0.2, 0.2], [0.05, 0.05]) == pytest.approx((75.0, 75.0))
    assert all(math.isnan(x) for x in improvement_interval([0.2], [0.05, 0.06]))


def test_resample_means_counts() -> None:
    v = np.array([1.0, 2.0, 4.0])
    means = resample_means(v, True, np.random.default_rng(0))
    assert means.size == 27 and means.min() == 1.0 and means.max() == 4.0
    assert np.mean(means) == pytest.approx(np.mean(v))
