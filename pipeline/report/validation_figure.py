"""The ensemble validation's figure (docs/validation.md): coverage and rank histograms."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.physics.coverage import NOMINAL
from pipeline.report.style import new_figure, save_figure


def validation_figure(table: pd.DataFrame, ranks: pd.DataFrame, base: Path) -> list[Path]:
    """Pooled coverage with Wilson intervals (left) and the rank histograms (right)."""

    pooled = table[(table["parameter"] == "pooled") & (table["n"] > 0)]
    fig, (a1, a2) = new_figure(1, 2, width_in=10.0, height_in=3.8)
    x = np.arange(len(pooled))
    for s, off, c in ((1, -0.18, "C0"), (2, 0.18, "C1")):
        y = pooled[f"cover{s}"].to_numpy(float)
        err = np.vstack([y - pooled[f"lo{s}"].to_numpy(float), pooled[f"hi{s}"] - y])
        err = np.maximum(err, 0.0)  # rounding of the Wilson ends at k = 0 or k = n
        a1.errorbar(x + off, y, yerr=err, fmt="o", color=c, label=f"+-{s} sigma")
        a1.axhline(NOMINAL[s], color=c, lw=0.8, ls="--")
    a1.set_xticks(x, list(pooled["quantity"]), rotation=40, ha="right")
    a1.set_ylim(0, 1.02)
    a1.set_ylabel("coverage (Wilson 95 %)")
    a1.legend(loc="lower left")
    u = [c for c in ranks.columns if c.startswith("u")]
    for _, r in ranks.iterrows():
        h = r[u].to_numpy(float)
        if h.sum() > 0:
            a2.step(np.arange(len(u)) + 0.5, h / h.sum() * len(u), where="mid", label=r["quantity"])
    a2.axhline(1.0, color="k", lw=0.8)
    a2.set_xlabel("bin of Phi(z)")
    a2.set_ylabel("density (uniform = 1)")
    a2.legend(fontsize=6, ncol=2)
    return save_figure(fig, base)
