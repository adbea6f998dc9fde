"""The flow's +-2 se coverage across the members of a validation ensemble (docs/flow.md "The
budget of the stated SE"): an accuracy-check script (it reads each member's ``truth/``).

    .venv/bin/python tests/flow_ensemble.py ENSEMBLE_MEMBERS FLOW_ROOT

``ENSEMBLE_MEMBERS`` holds ``member-<seed>/raw`` (``llpipe validate``'s layout); ``FLOW_ROOT``
holds ``member-<seed>/`` with the member's ``ingest`` and a ``flow/`` folder the flow stage
wrote (any member without one is skipped). A term with one draw per calibration (the clock
offset, a width not identified) is one draw per member: the per-trial band covers near 0 or
100 % of a trial's samples, and the coverage that tests its SE is the one pooled over members.
Per quantity and component: the pooled coverage (each member weighted by its samples and,
second, each member equally), and the spread of the per-trial coverages.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from test_end_to_end_flow import collect  # noqa: E402

from pipeline.config import load_campaign  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    members, root = Path(args[0]), Path(args[1])
    pooled: dict[tuple[str, str], list[tuple[int, float, float]]] = {}
    trials: dict[tuple[str, str], list[float]] = {}
    for flow_dir in sorted(root.glob("member-*/flow")):
        member = flow_dir.parent.name
        raw = members / member / "raw"
        try:
            flows = collect(load_campaign(raw / "campaign.toml"), raw, flow_dir.parent)
        except FileNotFoundError as err:
            print(f"{member}: skipped ({err})")
            continue
        for q in ("rel_accel", "rel_flow"):
            for j, c in enumerate("yz"):
                z = [
                    np.abs(e[q].value[e[q]._sel(), j] - e[q].truth[e[q]._sel(), j])
                    / e[q].se[e[q]._sel(), j]
                    for e in flows.values()
                ]
                z = [x for x in z if x.size]
                if not z:
                    continue
                trials.setdefault((q, c), []).extend(float(np.mean(x < 2)) for x in z)
                allz = np.concatenate(z)
                pooled.setdefault((q, c), []).append(
                    (allz.size, float(np.mean(allz < 2)), float(np.mean(allz > 3)))
                )
    for key, rows in sorted(pooled.items()):
        a = np.array(rows)
        by_samples = float(np.sum(a[:, 0] * a[:, 1]) / np.sum(a[:, 0]))
        by_member = float(np.mean(a[:, 1]))
        beyond = float(np.sum(a[:, 0] * a[:, 2]) / np.sum(a[:, 0]))
        t = np.array(trials[key])
        print(
            f"{key[0]} {key[1]}: {len(rows)} members, pooled +-2 se {100 * by_samples:.1f} % "
            f"(members equal {100 * by_member:.1f} %), > 3 se {100 * beyond:.2f} %; per trial "
            f"{100 * t.min():.1f}-{100 * t.max():.1f} %, {np.mean(t > 0.99) * 100:.0f} % of "
            f"trials above 99 %, {np.mean(t < 0.85) * 100:.0f} % below 85 %"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
