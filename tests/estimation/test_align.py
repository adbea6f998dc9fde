"""Alignment primitives: brackets, slerp, hold, quaternion cleaning, the streaming cursor."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.estimation import align


def _axis_angle(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    axis = axis / np.linalg.norm(axis)
    return np.concatenate([np.sin(angle / 2)[:, None] * axis, np.cos(angle / 2)[:, None]], 1)


def test_bracket_never_extrapolates_nor_bridges_long_gaps() -> None:
    t = np.array([10, 20, 30, 100, 110], dtype=np.int64)
    q = np.array([5, 10, 15, 20, 25, 30, 60, 100, 110, 111], dtype=np.int64)
    i, u, ok = align.bracket(t, q, max_gap_ns=15)
    assert ok.tolist() == [False, True, True, True, True, True, False, True, True, False]
    assert i[2] == 0 and u[2] == 0.5


def test_bracket_single_and_empty_source() -> None:
    t1 = np.array([10], dtype=np.int64)
    _, _, ok = align.bracket(t1, np.array([9, 10, 11], dtype=np.int64), 5)
    assert ok.tolist() == [False, True, False]
    _, _, ok = align.bracket(np.empty(0, np.int64), np.array([1], dtype=np.int64), 5)
    assert not ok.any()


@settings(max_examples=50, deadline=None)
@given(
    st.floats(-3.0, 3.0),
    st.floats(-3.0, 3.0),
    st.floats(0.0, 1.0),
    st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(0.1, 1)),
    st.booleans(),
)
def test_slerp_follows_a_constant_rate_rotation(a0, a1, frac, axis, negate) -> None:
    ax = np.asarray(axis)
    q = _axis_angle(ax, np.array([a0, a1]))
    if negate:  # the same rotation with the opposite sign: the short arc must still be taken
        q[1] *= -1
    t = np.array([0, 1_000_000], dtype=np.int64)
    tq = np.array([int(frac * 1_000_000)], dtype=np.int64)
    i, u, ok = align.bracket(t, tq, 2_000_000)
    got = align.slerp(q, i, u, ok)[0]
    # shortest-arc angle between the two, walked at constant rate
    d = (a1 - a0 + 2 * np.pi) % (4 * np.pi) - 2 * np.pi  # wrap to [-2pi, 2pi)
    d = d if abs(d) <= np.pi else d - np.sign(d) * 2 * np.pi
    want = _axis_angle(ax, np.array([a0 + u[0] * d]))[0]
    assert abs(abs(float(got @ want)) - 1.0) < 1e-9


def test_interpolate_linear_and_hold() -> None:
    t = np.array([0, 10, 20], dtype=np.int64)
    tq = np.array([5, 10, 15, 25], dtype=np.int64)
    i, u, ok = align.bracket(t, tq, 100)
    v = align.interpolate_linear(np.array([0.0, 1.0, 3.0]), i, u, ok)
    np.testing.assert_allclose(v[:3], [0.5, 1.0, 2.0])
    assert np.isnan(v[3])
    modes = align.hold_previous(np.array(["a", "b", "c"], dtype=object), i, u, ok)
    assert modes.tolist() == ["a", "b", "b", ""]


def test_clean_quaternions() -> None:
    q = np.array([[0, 0, 0, 1.05], [0, 0, 0, 0], [np.nan, 0, 0, 1], [0, 0, 0, 3.0]])
    out, ok = align.clean_quaternions(q)
    assert ok.tolist() == [True, False, False, False]
    np.testing.assert_allclose(out[0], [0, 0, 0, 1])
    assert np.isnan(out[1:]).all()


def test_cursor_window_covers_each_batch() -> None:
    t = np.arange(0, 1000, 7, dtype=np.int64)
    batches = ({"t_ns": t[i : i + 10], "v": t[i : i + 10] * 2.0} for i in range(0, t.size, 10))
    cur = align.StreamCursor(batches)
    for a in range(0, 990, 37):
        w = cur.window(a, a + 30)
        assert w is not None
        assert w["t_ns"][0] <= max(a, 0) and (w["t_ns"][-1] > a + 30 or w["t_ns"][-1] == t[-1])
        i, u, ok = align.bracket(w["t_ns"], np.arange(a, a + 31, dtype=np.int64), 10)
        v = align.interpolate_linear(w["v"], i, u, ok)
        np.testing.assert_allclose(v[ok], 2.0 * np.arange(a, a + 31)[ok])
        assert ok.all() or a + 30 > t[-1]


def test_shift_onto_clock_takes_the_value_at_t_minus_offset() -> None:
    t = np.cumsum(np.full(400, 5_000_000, dtype=np.int64))  # 200 Hz [ns]
    ts = t * 1e-9
    vals = np.stack([np.sin(2 * ts), ts**2], axis=1)
    valid = np.ones(t.size, bool)
    valid[200] = False
    out, ok = align.shift_onto_clock(t, vals, valid, 0.0123e9)
    expect = np.stack([np.sin(2 * (ts - 0.0123)), (ts - 0.0123) ** 2], axis=1)
    # before the first sample and next to the invalid one: invalid, never extrapolated
    assert not ok[:3].any() and ok[3] and not ok[202] and not ok[203]
    np.testing.assert_allclose(out[ok], expect[ok], atol=2e-5)
    assert np.isnan(out[~ok]).all()
    same, ok0 = align.shift_onto_clock(t, vals, valid, 0.0)
    np.testing.assert_array_equal(same, vals)
    np.testing.assert_array_equal(ok0, valid)
