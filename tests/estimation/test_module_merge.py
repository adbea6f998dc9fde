"""One topic per module merged onto one ring time base (pipeline/estimation/module_merge.py)."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.estimation.module_merge import median_period_ns, merge_modules

P = 10_000_000  # 100 Hz [ns]


def test_jittered_stamps_group_into_one_sample_each() -> None:
    rng = np.random.default_rng(0)
    base = np.arange(200, dtype=np.int64) * P
    times = [base + rng.integers(0, P // 3, base.size) for _ in range(4)]
    values = [np.full(base.size, float(k)) for k in range(4)]
    m = merge_modules(times, values)
    assert m.t_ns.size == base.size
    # the median of the de-staggered stamps: within the jitter of the sweep's start
    stamps = np.stack(times)
    assert (m.t_ns >= stamps.min(axis=0) - P // 3).all() and (m.t_ns <= stamps.max(axis=0)).all()
    assert np.array_equal(m.values, np.tile(np.arange(4.0), (base.size, 1)))
    assert m.duplicates == (0, 0, 0, 0) and abs(m.period_ns - P) < P / 10


def test_a_missing_sample_is_nan_and_a_second_one_a_duplicate() -> None:
    base = np.arange(50, dtype=np.int64) * P
    t1 = np.delete(base, 7)  # module 1 lost sample 7
    t2 = np.sort(np.r_[base, base[20] + P // 10])  # module 2 twice in group 20
    m = merge_modules(
        [base, t1, t2], [base * 0 + 1.0, t1 * 0 + 2.0, np.arange(t2.size, dtype=float)]
    )
    assert m.t_ns.size == base.size
    assert np.isnan(m.values[7, 1]) and np.isfinite(np.delete(m.values[:, 1], 7)).all()
    assert m.duplicates == (0, 0, 1)
    assert m.values[20, 2] == 20.0 and m.values[21, 2] == 22.0  # the first kept, order kept


def test_unordered_input_and_empty_modules() -> None:
    base = np.arange(30, dtype=np.int64) * P
    shuffled = np.random.default_rng(1).permutation(base)
    m = merge_modules([shuffled, np.zeros(0, np.int64)], [shuffled.astype(float), np.zeros(0)])
    assert np.array_equal(m.t_ns, base) and np.array_equal(m.values[:, 0], base.astype(float))
    assert np.isnan(m.values[:, 1]).all()
    empty = merge_modules([np.zeros(0, np.int64)], [np.zeros(0)])
    assert empty.t_ns.size == 0 and empty.values.shape == (0, 1)
    assert median_period_ns([base, base[:1]]) == P


def test_a_fixed_stagger_gives_the_first_stamp() -> None:
    base = np.arange(100, dtype=np.int64) * P + 12_345
    stagger = [0, 230_000, 460_000, 690_000]  # [ns] one module read after the other
    times = [base + d for d in stagger]
    m = merge_modules(times, [t.astype(float) for t in times])
    assert np.array_equal(m.t_ns, base)


@settings(max_examples=60, deadline=None)
@given(
    k=st.integers(2, 8),
    stagger_ns=st.lists(st.integers(0, P // 3), min_size=8, max_size=8),
    lost=st.lists(st.tuples(st.integers(0, 79), st.integers(0, 7)), max_size=40),
    t0=st.integers(0, 10**15),
)
def test_a_sample_time_does_not_depend_on_which_modules_arrived(
    k: int, stagger_ns: list[int], lost: list[tuple[int, int]], t0: int
) -> None:
    """Issue 29: at the edge of a lost chunk one module's message is gone; the merged sample
    must keep the time it has in the complete file (the lost module's stagger was 0.23 ms)."""
    base = t0 + np.arange(80, dtype=np.int64) * P
    times = [base + stagger_ns[j] for j in range(k)]
    full = merge_modules(times, [t.astype(float) for t in times])
    gone = {(i, j % k) for i, j in lost}
    gone -= {(i, j) for i in range(80) for j in range(k) if all((i, q) in gone for q in range(k))}
    keep = [np.array([i for i in range(80) if (i, j) not in gone]) for j in range(k)]
    part = merge_modules(
        [times[j][keep[j]] for j in range(k)], [t[keep[j]] * 1.0 for j, t in enumerate(times)]
    )
    assert np.array_equal(part.t_ns, full.t_ns)
    for j in range(k):
        assert np.isnan(part.values[[i for i in range(80) if (i, j) in gone], j]).all()


def test_a_declared_stagger_puts_each_sample_at_the_sweep_start() -> None:
    """``read_stagger_s`` known: the sample is at the sweep's start, also when the first
    module's message is lost (the estimate would not know the sweep's start)."""
    sweep = np.arange(40, dtype=np.int64) * P + 5_000
    stagger = [100_000, 330_000, 560_000]  # [ns] after the sweep's start
    times = [sweep + d for d in stagger]
    times[0] = np.delete(times[0], [3, 17])
    m = merge_modules(times, [t.astype(float) for t in times], [float(d) for d in stagger])
    assert np.array_equal(m.t_ns, sweep)
    assert np.isnan(m.values[[3, 17], 0]).all()
