"""The end-to-end flow test's numbers on a campaign already processed (docs/flow.md "Measured
on the example campaign"): an accuracy-check script (it reads ``truth/``).

    .venv/bin/python tests/flow_metrics.py RAW PROCESSED

Per group of trials by the plate's frequency: the ranges over trials and rings of the NRMSE,
the +-2 se coverage (both components pooled, as tests/test_end_to_end_flow.py), the share of
flagged samples more than 3 se off on a component and the largest z, for each quantity.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from test_end_to_end_flow import FREQUENCIES, collect  # noqa: E402

from pipeline.config import load_campaign  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    raw, proc = Path(args[0]), Path(args[1])
    flows = collect(load_campaign(raw / "campaign.toml"), raw, proc)
    for q in ("rel_accel", "flow_accel_world", "rel_flow", "flow_world"):
        groups: dict[float, list[tuple[float, float, float, float, int]]] = {}
        for key, est in flows.items():
            e = est[q]
            z = e.z()
            if z.size == 0:
                continue
            plate = round(FREQUENCIES[key][1], 1)
            row = (e.nrmse(), float(np.mean(z < 2)), float(np.mean(z > 3)), float(z.max()))
            groups.setdefault(plate, []).append((*row, int(e.observable.sum())))
        for f, rows in sorted(groups.items()):
            a = np.array(rows)
            print(
                f"{q} {f} Hz: NRMSE {100 * a[:, 0].min():.1f}-{100 * a[:, 0].max():.1f} % | "
                f"cov {100 * a[:, 1].min():.1f}-{100 * a[:, 1].max():.1f} % | "
                f">3se {100 * a[:, 2].min():.1f}-{100 * a[:, 2].max():.1f} % "
                f"(z <= {a[:, 3].max():.1f}) | flagged {int(a[:, 4].min())}-{int(a[:, 4].max())}"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
