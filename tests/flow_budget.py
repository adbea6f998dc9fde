"""The stated standard error's budget against the realised error (docs/flow.md "The budget of
the stated SE"): an accuracy-check script (it reads the example campaign's ``truth/``, which no
stage or report may).

    .venv/bin/python tests/flow_budget.py RAW PROCESSED [--terms 3]

Per trial, ring, quantity (``rel_accel``, ``flow_accel_world``, ``rel_flow``) and component,
over the flagged samples of the disturbed part (as tests/test_end_to_end_flow.py takes them):
the +-2 se coverage, the realised RMS error over the stated RMS SE, the largest terms of the
stated variance (the flow sidecar's ``se_budget``: each term's share of the mean variance), and
the tail: the share beyond 3 se of the samples thinned to one per correlation time of err / se
(the lag where its autocorrelation first falls below 1 / e) with its 95 % Clopper-Pearson
interval, against the Gaussian 0.27 %.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from scipy import stats

sys.path.insert(0, str(Path(__file__).resolve().parent))

from test_end_to_end_flow import collect  # noqa: E402

from pipeline.config import load_campaign  # noqa: E402

GAUSS_3SE = 2 * stats.norm.sf(3.0)  # 0.27 %


def correlation_samples(z: np.ndarray) -> int:
    """Lag [samples] where the autocorrelation of ``z`` (contiguous) first falls below 1/e."""
    x = z - z.mean()
    n = x.size
    spec = np.fft.rfft(x, 2 * n)
    ac = np.fft.irfft(np.abs(spec) ** 2)[:n]
    ac = ac / ac[0] if ac[0] > 0 else ac
    below = np.flatnonzero(ac < np.exp(-1))
    return int(below[0]) if below.size else n


def clopper_pearson(k: int, n: int) -> tuple[float, float]:
    lo = stats.beta.ppf(0.025, k, n - k + 1) if k > 0 else 0.0
    hi = stats.beta.ppf(0.975, k + 1, n - k) if k < n else 1.0
    return float(lo), float(hi)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("raw", type=Path)
    p.add_argument("processed", type=Path)
    p.add_argument("--terms", type=int, default=3, help="largest terms listed")
    a = p.parse_args(argv)
    flows = collect(load_campaign(a.raw / "campaign.toml"), a.raw, a.processed)
    print("trial ring q c | cov2 | err/se | k>3se/n thinned (95% CI) | lag | largest terms")
    for (trial, ring), est in sorted(flows.items()):
        side = json.loads((a.processed / "flow" / f"{trial}.flow.json").read_text())
        budget = side["rings"][ring].get("se_budget", {})
        for q in ("rel_accel", "flow_accel_world", "rel_flow"):
            e = est[q]
            s = e._sel()
            for j, c in enumerate("yz"):
                err = (e.value[s, j] - e.truth[s, j]) / e.se[s, j]
                if err.size < 10:
                    continue
                cov = float(np.mean(np.abs(err) < 2))
                ratio = float(np.sqrt(np.mean((e.value[s, j] - e.truth[s, j]) ** 2)))
                ratio /= float(np.sqrt(np.mean(e.se[s, j] ** 2)))
                lag = max(1, correlation_samples(err))
                thin = np.abs(err[::lag])
                k, n = int(np.sum(thin > 3)), thin.size
                lo, hi = clopper_pearson(k, n)
                rec = (budget.get(q) or {}).get(c) or {}
                ranked = sorted(((v, t) for t, v in rec.items() if t != "se_rms"), reverse=True)
                top = ranked[: a.terms]
                terms = ", ".join(f"{t} {v:.2f}" for v, t in top)
                print(
                    f"{trial} {ring} {q} {c} | {100 * cov:.1f} | {ratio:.2f} | "
                    f"{k}/{n} = {100 * k / n:.2f} % ({100 * lo:.2f}-{100 * hi:.2f}) | "
                    f"{lag} | {terms}"
                )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
