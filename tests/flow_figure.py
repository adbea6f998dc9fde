"""The estimate-vs-truth figure of docs/flow.md: an accuracy-check script (it reads the example
campaign's ``truth/``, which no stage or report may).

    .venv/bin/python tests/flow_figure.py RAW PROCESSED TRIAL OUTPUT.png [--ring ring1]
        [--window START END]

Four panels over a window of the trial (seconds from its first sample): the relative-flow
acceleration and velocity, sway (y) and heave (z) in body axes, the estimate with its +-2 se
band where flagged observable, and the truth taken as tests/test_end_to_end_flow.py takes it.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent))

from test_end_to_end_flow import collect  # noqa: E402

from pipeline.config import load_campaign  # noqa: E402
from pipeline.io.atomic import write_bytes  # noqa: E402
from pipeline.report.style import OKABE_ITO, figure_bytes, new_figure  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("raw", type=Path)
    p.add_argument("processed", type=Path)
    p.add_argument("trial")
    p.add_argument("output", type=Path)
    p.add_argument("--ring", default="ring1")
    p.add_argument("--window", type=float, nargs=2, default=None, metavar=("START", "END"))
    a = p.parse_args(argv)
    est = collect(load_campaign(a.raw / "campaign.toml"), a.raw, a.processed)[(a.trial, a.ring)]
    t_ns = pd.read_parquet(a.processed / "flow" / f"{a.trial}.parquet", columns=["t_ns"])
    t = (t_ns["t_ns"].to_numpy() - int(t_ns["t_ns"].iloc[0])) * 1e-9
    flagged = est["rel_flow"].observable
    if a.window is None:
        mid = t[flagged][len(t[flagged]) // 2] if flagged.any() else t[len(t) // 2]
        a.window = (mid - 4.0, mid + 4.0)
    sel = (t >= a.window[0]) & (t <= a.window[1])
    fig, axes = new_figure(2, 2, width_in=8.0, height_in=5.0, sharex=True)
    rows = (("rel_accel", "relative-flow acceleration", "m/s$^2$"),
            ("rel_flow", "relative-flow velocity", "m/s"))  # fmt: skip
    for i, (q, title, unit) in enumerate(rows):
        e = est[q]
        for j, axis in enumerate(("sway y", "heave z")):
            ax = axes[i, j]
            ok = e.observable[sel]
            x, s, tr = e.value[sel, j], e.se[sel, j], e.truth[sel, j]
            ax.plot(
                t[sel], np.where(ok, x, np.nan), color=OKABE_ITO["blue"], lw=2.0, label="estimate"
            )
            ax.plot(t[sel], tr, color="black", lw=0.8, ls="--", label="truth", zorder=3)
            ax.fill_between(
                t[sel], np.where(ok, x - 2 * s, np.nan), np.where(ok, x + 2 * s, np.nan),
                color=OKABE_ITO["blue"], alpha=0.3, lw=0, label="$\\pm 2$ se",
            )  # fmt: skip
            ax.set_title(f"{title}, {axis}", fontsize=9)
            ax.set_ylabel(f"{q.replace('_', ' ')} {axis[-1]} [{unit}]")
            if i == 1:
                ax.set_xlabel("time from the trial's first sample [s]")
    axes[0, 0].legend(loc="upper right")
    fig.suptitle(f"{a.trial}, {a.ring}: estimate against the simulator's truth", fontsize=10)
    write_bytes(a.output, figure_bytes(fig, "png"))
    print(a.output)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
