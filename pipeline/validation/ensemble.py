"""Ensemble validation of the stated uncertainties (docs/validation.md, issue 23).

``llpipe validate`` draws short example campaigns from the priors of
``pipeline/data/validation_priors.toml`` (:mod:`pipeline.sim.variants`), one per seed, runs the
pipeline on each (``make forces`` into the member's own folders) and compares every stated
standard error with the member's ``truth/`` (validation may read it; stages may not):

- clock offset: ``clock_offset_s`` +- ``clock_offset_se_s`` of the calibration against the
  true mean offset over the log;
- slope and offset of each module (``slope_se_counts_per_pa``, ``offset_se_counts``);
- hysteresis loop width of each module (``hysteresis_width_se_pa``; where the calibration says
  "not identified", the width compensated is 0 and its stated error the root of E[w^2] of
  the missed width N+(c, se) that the forces use, docs/dynamic-forces.md U5''', c recovered
  from the bound ``hysteresis_width_bound_pa``; before, the bound was the stated 2 sigma);
- the per-sample ring and vehicle F_y (``<ring>_fy_se_n``, ``fy_se_n``) in the disturbance
  window, thinned to one sample per :data:`THIN_S` (neighbouring samples share their errors,
  so the binomial interval over all of them would be far too narrow);
- a trial's mean and RMS F_y over the disturbance window, where the forces sidecar states
  their standard errors (``trial_summary``).

The coverage of +-1 and +-2 sigma with Wilson intervals (:mod:`pipeline.physics.coverage`),
pooled and per tercile (per decile from 30 members on) of each drawn parameter, and the rank
histogram go to ``<output>/coverage.{csv,md}``, ``validation_ranks.{csv,md}``,
``validation.md`` (the summary),
``validation_z.csv`` (every standardised error with its member's parameters); the CLI draws
``validation.{png,svg}`` from the tables (:mod:`pipeline.report.validation_figure`).
"""

from __future__ import annotations

import json
import math
import os
import subprocess
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from pipeline.errors import StageError
from pipeline.estimation.uncertainty import missed_width_moments
from pipeline.io.atomic import write_text
from pipeline.io.tables import to_markdown, write_table
from pipeline.physics.coverage import NOMINAL, coverage, rank_histogram, standardised, wilson

#: one per-sample force error kept per this many seconds (C1's binomial needs independence)
THIN_S = 0.5
#: the quantities, in table order
QUANTITIES = (
    "clock_offset",
    "slope",
    "offset",
    "width",
    "ring_fy",
    "vehicle_fy",
    "trial_mean_fy",
    "trial_rms_fy",
)


#: per calibration quantity: the JSON's estimate and SE keys, the truth's key for a ring in
#: counts and for one in a pressure unit
CALIBRATION_KEYS = (
    (
        "slope",
        "slope_counts_per_pa",
        "slope_se_counts_per_pa",
        "slope_counts_per_pa",
        "slope_pa_per_pa",
    ),
    (
        "offset",
        "offset_counts",
        "offset_se_counts",
        "calibration_offset_counts",
        "calibration_offset_pa",
    ),
)


@dataclass(frozen=True)
class Member:
    """One ensemble member's folders."""

    seed: int
    raw: Path
    processed: Path
    reports: Path


def _quiet(message: str) -> None:
    """The default log: nothing (a module function, so a worker process can be given it)."""


def repo_root() -> Path:
    """The checkout holding the Makefile the members run with."""
    root = Path(__file__).resolve().parents[2]
    if not (root / "Makefile").exists():
        raise StageError(f"{root}: no Makefile; llpipe validate runs from a source checkout")
    return root


def run_member(seed: int, work: Path, log: Callable[[str], None] = _quiet) -> Member:
    """Write member ``seed``'s campaign (unless its raw folder has one) and ``make forces``."""
    from pipeline.sim.campaign import write_campaign
    from pipeline.sim.variants import draw

    base = work / f"member-{seed}"
    m = Member(seed, base / "raw", base / "processed", base / "reports")
    if not (m.raw / "campaign.toml").exists():
        v = draw(seed)
        log(f"validate: member {seed}: writing its campaign ({v.params['sensors']} rings)")
        write_campaign(v.spec, m.raw, seed=seed, encoding=v.encoding, ring_format=v.ring_format)
    env = {k: v for k, v in os.environ.items() if not k.startswith("MAKE")}
    log(f"validate: member {seed}: make forces")
    res = subprocess.run(
        [
            "make",
            "-C",
            str(repo_root()),
            "forces",
            f"RAW={m.raw}",
            f"PROCESSED={m.processed}",
            f"REPORTS={m.reports}",
        ],
        capture_output=True,
        text=True,
        env=env,
        check=False,
    )
    if res.returncode != 0:
        tail = (res.stdout + res.stderr).strip().splitlines()[-1:] or ["(no output)"]
        raise StageError(f"validate: member {seed} ({m.raw}): make forces failed: {tail[0]}")
    return m


def _json(path: Path) -> dict[str, Any]:
    try:
        doc: dict[str, Any] = json.loads(path.read_text("utf-8"))
    except (OSError, ValueError) as err:
        raise StageError(f"{path}: cannot read: {err}") from err
    return doc


def _num(x: Any) -> float:
    return float(x) if isinstance(x, int | float) and x is not None else math.nan


def width_row(sensor: dict[str, Any]) -> tuple[float, float]:
    """The width row's estimate and stated SE [Pa] of one calibration ``sensor`` (its JSON
    entry): an identified width and its SE; a width "not identified" is compensated as 0 and
    the missed width is N(c, se^2) on w >= 0 (docs/dynamic-forces.md U5'''), so its stated
    error is what the forces use, the root of E[w^2] (before: the bound B as the stated
    2 sigma)."""
    w, w_se = _num(sensor.get("hysteresis_width_pa")), _num(sensor.get("hysteresis_width_se_pa"))
    moments = missed_width_moments(w_se, _num(sensor.get("hysteresis_width_bound_pa")))
    if sensor.get("hysteresis_width_status") == "not identified" and moments is not None:
        return 0.0, math.sqrt(moments[1])
    return w, w_se


def member_errors(m: Member) -> list[dict[str, Any]]:
    """Every standardised error of member ``m`` (one dict per comparison)."""
    from pipeline.config import load_campaign
    from pipeline.sim.variants import draw

    params = draw(m.seed).params
    camp = load_campaign(m.raw / "campaign.toml")
    rows: list[dict[str, Any]] = []

    def add(q: str, est: float, truth: float, se: float, **extra: Any) -> None:
        z = float(standardised(est, truth, se))
        rows.append({"seed": m.seed, "quantity": q, "z": z} | params | extra)

    for cal in camp.calibrations:
        doc = _json(m.processed / "calibration" / f"{cal.name}.json")
        truth = _json(m.raw / "truth" / cal.log.stem / "summary.json")
        add(
            "clock_offset",
            _num(doc.get("clock_offset_s")),
            truth["clock_offset_mean_s"],
            _num(doc.get("clock_offset_se_s")),
        )
        true_s = {(s["ring"], s["module"]): s for s in truth["sensors"]}
        for s in doc["sensors"]:
            t = true_s[(s["ring"], s["module"])]
            if s.get("failed"):
                continue
            w_true = _num(t.get("hysteresis_width_pa"))
            # a ring in a pressure unit: the JSON's slope and offset are in that unit
            in_pa = t.get("unit", "counts") != "counts"
            for q, est, se_key, true_counts, true_pa in CALIBRATION_KEYS:
                true_key = true_pa if in_pa else true_counts
                add(q, _num(s[est]), t[true_key], _num(s[se_key]), true_width_pa=w_true)
            # a module without play (an absolute module: the data sheet's "very low
            # hysteresis") states only "not identified, below B", which its true 0 meets at
            # z = 0 whatever B is: counted apart (`width_absent`), not in the width's coverage
            if math.isfinite(w_true) and w_true == 0.0:
                w = _num(s.get("hysteresis_width_pa"))
                add(
                    "width_absent",
                    w if math.isfinite(w) else 0.0,
                    0.0,
                    _num(s.get("hysteresis_width_se_pa")),
                    true_width_pa=w_true,
                )
            elif math.isfinite(w_true):
                w, w_se = width_row(s)
                add("width", w, w_true, w_se, true_width_pa=w_true)
    for trial in camp.trials:
        rows += _force_errors(m, trial.name, trial.log.stem, [r.name for r in camp.vehicle.rings])
    return rows


def _force_errors(m: Member, trial: str, stem: str, rings: Sequence[str]) -> list[dict[str, Any]]:
    params = draw_params(m.seed)
    forces = pd.read_parquet(m.processed / "forces" / f"{trial}.parquet")
    summary = _json(m.raw / "truth" / stem / "summary.json")
    t = forces["t_ns"].to_numpy()
    start = summary["disturbance_start_ns"]
    end = summary.get("disturbance_end_ns") or t[-1]
    window = (t >= start) & (t <= end)
    dt = float(np.median(np.diff(t))) * 1e-9 if t.size > 1 else 1.0
    step = max(int(round(THIN_S / max(dt, 1e-6))), 1)
    keep = np.zeros(t.size, dtype=bool)
    keep[np.flatnonzero(window)[::step]] = True
    total = np.zeros(t.size)
    out: list[dict[str, Any]] = []
    base = {"seed": m.seed, "trial": trial} | params
    for ring in rings:
        tr = pd.read_parquet(m.raw / "truth" / stem / f"{ring}.parquet", columns=["t_ns", "fy_n"])
        truth = np.interp(t, tr["t_ns"].to_numpy(), tr["fy_n"].to_numpy())
        total += truth
        z = standardised(forces[f"{ring}_fy_n"].to_numpy(), truth, forces[f"{ring}_fy_se_n"])
        out += [base | {"quantity": "ring_fy", "z": float(v), "ring": ring} for v in z[keep]]
    est = forces["fy_n"].to_numpy()
    z = standardised(est, total, forces["fy_se_n"].to_numpy())
    out += [base | {"quantity": "vehicle_fy", "z": float(v)} for v in z[keep]]
    side = m.processed / "forces" / f"{trial}.forces.json"
    stated = (_json(side).get("trial_summary") or {}).get("fy") if side.exists() else None
    if stated:  # the stated window (the disturbed part between the quiet windows)
        sel = (t >= stated["t_start_ns"]) & (t <= stated["t_end_ns"]) & np.isfinite(est)
        for q, f in (("trial_mean_fy", np.mean), ("trial_rms_fy", _rms)):
            key = q.removeprefix("trial_").removesuffix("_fy")
            true_q = float(f(total[sel])) if sel.any() else math.nan
            zq = float(standardised(_num(stated[f"{key}_n"]), true_q, _num(stated[f"{key}_se_n"])))
            out.append(base | {"quantity": q, "z": zq})
    return out


def _rms(x: np.ndarray[Any, Any]) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def draw_params(seed: int) -> dict[str, float | str]:
    """The drawn parameters of member ``seed``."""
    from pipeline.sim.variants import draw

    return draw(seed).params


def _bins(values: pd.Series, n_bins: int) -> pd.Series:
    """Labels of the member-level bins of one parameter (quantile bins of numbers, else the
    values themselves)."""
    num = pd.to_numeric(values, errors="coerce")
    if num.notna().all() and num.nunique() > n_bins:
        ranks = num.rank(method="dense")
        cut = pd.qcut(ranks, n_bins, labels=False, duplicates="drop")
        lo = num.groupby(cut).min()
        hi = num.groupby(cut).max()
        return cut.map(lambda c: f"{lo[c]:.4g}..{hi[c]:.4g}")
    return values.astype(str)


def _cover_row(z: np.ndarray[Any, Any]) -> dict[str, Any]:
    row: dict[str, Any] = {}
    for s in (1, 2):
        k, n = coverage(z, s)
        lo, hi = wilson(k, n)
        row |= {f"cover{s}": k / n if n else math.nan, f"lo{s}": lo, f"hi{s}": hi}
        row["n"] = n
    return row


def coverage_table(z: pd.DataFrame, params: Sequence[str]) -> pd.DataFrame:
    """Pooled and per-bin coverage of every quantity (columns quantity, parameter, bin, n,
    cover1, lo1, hi1, cover2, lo2, hi2)."""
    n_members = z["seed"].nunique()
    n_bins = 10 if n_members >= 30 else 3
    rows = []
    for q in QUANTITIES:
        d = z[z["quantity"] == q]
        if d.empty or not np.isfinite(d["z"]).any():
            rows.append({"quantity": q, "parameter": "pooled", "bin": "", "n": 0})
            continue
        rows.append(
            {"quantity": q, "parameter": "pooled", "bin": ""}
            | _cover_row(d["z"].to_numpy(dtype=float))
        )
        for p in params:
            if p not in d.columns or d[p].isna().all():
                continue
            labels = _bins(d[p], n_bins)
            for label, g in d.groupby(labels, sort=True):
                rows.append(
                    {"quantity": q, "parameter": p, "bin": str(label)}
                    | _cover_row(g["z"].to_numpy(dtype=float))
                )
    cols = ["quantity", "parameter", "bin", "n", "cover1", "lo1", "hi1", "cover2", "lo2", "hi2"]
    return pd.DataFrame(rows).reindex(columns=cols)


def ranks_table(z: pd.DataFrame, bins: int = 10) -> pd.DataFrame:
    """Rank histogram (C3) per quantity: one column per bin of Phi(z)."""
    rows = []
    for q in QUANTITIES:
        h = rank_histogram(z.loc[z["quantity"] == q, "z"].to_numpy(dtype=float), bins)
        rows.append({"quantity": q} | {f"u{i}": int(c) for i, c in enumerate(h)})
    return pd.DataFrame(rows)


def summary_markdown(table: pd.DataFrame, ranks: pd.DataFrame, seeds: Sequence[int]) -> str:
    """The report: pooled coverage, the worst bins (lowest +-2 sigma coverage) and the ranks."""
    pooled = table[table["parameter"] == "pooled"].drop(columns=["parameter", "bin"])
    multi = table.groupby(["quantity", "parameter"])["bin"].transform("nunique") > 1
    binned = table[(table["parameter"] != "pooled") & (table["n"] >= 5) & multi]
    worst = binned.sort_values("cover2").groupby("quantity", sort=False).head(2)
    nom = f"nominal {NOMINAL[1]:.3f} / {NOMINAL[2]:.3f}"
    return (
        f"# Ensemble validation: seeds {', '.join(str(s) for s in seeds)}\n\n"
        f"## Pooled coverage of +-1 / +-2 sigma ({nom}; Wilson 95 % intervals)\n\n"
        + to_markdown(pooled.reset_index(drop=True))
        + "\n## Worst bins of the drawn parameters (+-2 sigma, bins with n >= 5)\n\n"
        + to_markdown(worst.reset_index(drop=True))
        + "\n## Rank histograms (counts of Phi(z) in ten bins)\n\n"
        + to_markdown(ranks)
    )


def run_validate(
    seeds: Sequence[int],
    output: Path,
    work: Path,
    log: Callable[[str], None] = _quiet,
    jobs: int = 1,
) -> list[Path]:
    """Run the members ``seeds``, ``jobs`` at once (:func:`_run_parallel`), and write the
    coverage outputs into ``output``."""
    if not seeds:
        raise StageError("validate: no seeds")
    if jobs < 1:
        raise StageError(f"validate: --jobs must be at least 1, got {jobs}")
    rows: list[dict[str, Any]] = []
    if jobs == 1 or len(seeds) == 1:
        for seed in seeds:
            rows += member_errors(run_member(seed, work, log))
    else:
        rows = _run_parallel(seeds, work, min(jobs, len(seeds)), log)
    return write_outputs(pd.DataFrame(rows), seeds, output)


def _member_rows(seed: int, work: Path, log: Callable[[str], None]) -> list[dict[str, Any]]:
    """One member run and compared (a worker's whole job: picklable arguments only)."""
    return member_errors(run_member(seed, work, log))


def _run_parallel(
    seeds: Sequence[int], work: Path, jobs: int, log: Callable[[str], None]
) -> list[dict[str, Any]]:
    """Members ``seeds`` on ``jobs`` worker processes, the rows in seed order.

    Each member is one ``write_campaign`` (Python, in the worker) and one ``make forces`` (a
    sub-make of its own, on its own folders), so members share nothing but the checkout; one
    BLAS thread per worker keeps ``jobs`` workers on ``jobs`` cores. A member that fails stops
    the run with its error (the members already finished keep their folders, so a rerun only
    redoes the rest)."""
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing import get_context

    with ProcessPoolExecutor(
        max_workers=jobs, mp_context=get_context("spawn"), initializer=_one_thread
    ) as pool:
        futures = [pool.submit(_member_rows, seed, work, log) for seed in seeds]
        rows: list[dict[str, Any]] = []
        for fut in futures:
            rows += fut.result()
    return rows


def _one_thread() -> None:
    """Worker start: one BLAS/OpenMP thread (the members are the parallelism), inherited by
    the member's make and its stages."""
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = "1"


def write_outputs(z: pd.DataFrame, seeds: Sequence[int], output: Path) -> list[Path]:
    """The coverage tables, rank histograms and figure of the standardised errors ``z``."""
    params = [p for p in draw_params(seeds[0]) if p in z.columns] + ["true_width_pa"]
    table = coverage_table(z, params)
    ranks = ranks_table(z)
    output.mkdir(parents=True, exist_ok=True)
    written = write_table(table, output / "coverage")
    written += write_table(ranks, output / "validation_ranks")
    written.append(
        write_text(output / "validation_z.csv", z.to_csv(index=False, lineterminator="\n"))
    )
    written.append(write_text(output / "validation.md", summary_markdown(table, ranks, seeds)))
    return written
