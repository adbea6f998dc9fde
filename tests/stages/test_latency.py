"""The offset search's block residuals (pipeline.stages.latency) against a per-module line fit."""

from __future__ import annotations

import numpy as np

from pipeline.stages import latency


def _naive_block_rss(x, y, use, blocks, n_b):  # type: ignore[no-untyped-def]
    """One lag: per module a least-squares line over the used samples, residuals per block."""
    out = np.zeros(n_b)
    for k in range(x.shape[1]):
        u = use[:, k]
        if u.sum() < 3:
            continue
        s, o = np.polyfit(x[u, k], y[u, k], 1)
        e = y[u, k] - o - s * x[u, k]
        out += np.bincount(blocks[u], weights=e * e, minlength=n_b)
    return out


def test_block_rss_equals_per_module_line_fits_for_every_lag() -> None:
    rng = np.random.default_rng(11)
    n_l, n_t, n_k, n_b = 3, 800, 4, 5
    x = rng.normal(size=(n_l, n_t, n_k)) * 300.0
    y = 2.0e6 + 40.0 * x[0] + rng.normal(size=(n_t, n_k)) * 3.0
    use = rng.random((n_l, n_t, n_k)) > 0.05
    use[2, :, 1] = False  # a module without samples at one lag adds nothing
    use[1, 3:, 2] = False  # nor one with fewer than 3
    x[~use] = np.nan
    blocks = np.sort(rng.integers(0, n_b, n_t))
    got = latency._block_rss(x, y, use, blocks, n_b)
    for j in range(n_l):
        np.testing.assert_allclose(
            got[j], _naive_block_rss(x[j], y, use[j], blocks, n_b), rtol=1e-9
        )
