"""One topic per module merged onto one ring time base (pipeline/stages/module_merge.py)."""

import numpy as np

from pipeline.stages.module_merge import median_period_ns, merge_modules

P = 10_000_000  # 100 Hz [ns]


def test_jittered_stamps_group_into_one_sample_each() -> None:
    rng = np.random.default_rng(0)
    base = np.arange(200, dtype=np.int64) * P
    times = [base + rng.integers(0, P // 3, base.size) for _ in range(4)]
    values = [np.full(base.size, float(k)) for k in range(4)]
    m = merge_modules(times, values)
    assert m.t_ns.size == base.size
    assert np.array_equal(m.t_ns, np.min(np.stack(times), axis=0))  # the group's first stamp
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
