"""Stage ``robustness``: leave-one-sensor-out refits of a ring's sway force (Supp. Fig. 3).

Declared input: ``PROCESSED/dynamic/<trial>.parquet`` (docs/contracts.md "dynamic": long
format, one row per sample and module with ``t_ns``, ``ring``, ``module``, ``gamma_rad``,
``dynamic_dp_pa``, ``valid``) and the campaign manifest (ring geometry, hull radius,
``processing.fourier_modes`` and ``min_modules``).

Worker: the all-module force F_y = -pi R l b_1 per sample from
:func:`pipeline.physics.fourier.batch_fit` with N modes, then, for every module j, the same
batch fit with module j masked out and M = min(N - 1, floor((K - 1) / 2)) modes
(:func:`pipeline.physics.robustness.reduced_modes`). Per removed module it reports the RMS and
maximum deviation from the all-module force [N] and relative to that force's standard
deviation, their correlation, a verdict, and beside them the prediction from the geometry
(noise gain of b_1, bias leaked from the modes the reduced fit cannot represent, see
docs/robustness.md). Only samples at which every module of the ring is valid are compared.

Outputs (under REPORTS): ``tables/robustness_<trial>_<ring>.{csv,md,json}``; the figure is
drawn by :mod:`pipeline.report.robustness_figure`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd

from pipeline import layout
from pipeline.config import Campaign, Ring
from pipeline.errors import StageError
from pipeline.io.atomic import write_json
from pipeline.io.contracts import read_dynamic_ring
from pipeline.io.numbers import degrees
from pipeline.io.provenance import file_sha256
from pipeline.io.tables import write_table
from pipeline.physics import robustness as rob
from pipeline.physics.forces import ring_force
from pipeline.physics.fourier import batch_fit

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
IntArray = npt.NDArray[np.int64]

#: Verdict thresholds on the RMS deviation relative to the all-module force's std [-]:
#: below NEGLIGIBLE the loss is within the 10 % NRMSE the project accepts for a force; from
#: DEGRADED on, the error is half the signal (correlation about 0.9 at best) and the force
#: no longer serves feed-forward control.
NEGLIGIBLE = 0.1
DEGRADED = 0.5

#: Prediction and observation "agree" when their RMS deviations differ by less than this factor.
AGREEMENT_FACTOR = 1.25

#: Deviations below this fraction of the force's std are round-off: an exact zero [-].
ZERO_DEVIATION = 1e-9

REQUIRED_COLUMNS = ("t_ns", "ring", "module", "gamma_rad", "dynamic_dp_pa", "valid")

#: Tolerance on module angles between the dynamic table and the manifest [rad].
GAMMA_TOLERANCE_RAD = 1e-6


def verdict(relative_rms: float) -> str:
    """``negligible`` (< NEGLIGIBLE), ``degraded`` (< DEGRADED) or ``unusable``."""
    if relative_rms < NEGLIGIBLE:
        return "negligible"
    if relative_rms < DEGRADED:
        return "degraded"
    return "unusable"


@dataclass(frozen=True)
class RingSamples:
    """One ring's dynamic pressures as a wide table.

    Attributes:
        t_ns: sample times, shape (T,) [ns].
        dp: dynamic pressure difference per module, shape (T, K) [Pa] (NaN where absent).
        valid: usable reading per module, shape (T, K).
    """

    t_ns: IntArray
    dp: FloatArray
    valid: BoolArray


@dataclass(frozen=True)
class ModuleResult:
    """Leave-one-out result for one removed module (one table row).

    Forces and deviations in N; ``*_rel`` relative to the all-module force's std [-].
    """

    module: int
    gamma_rad: float
    n_modes: int
    rank: int
    condition: float
    rms_dev_n: float
    max_dev_n: float
    rms_dev_rel: float
    max_dev_rel: float
    correlation: float
    verdict: str
    noise_gain_b1: float
    noise_gain_a1: float
    noise_gain_fy_n_per_pa: float
    residual_gain_b1: float
    pred_bias_rms_n: float
    pred_noise_rms_n: float
    pred_rms_n: float
    pred_rms_rel: float
    pred_verdict: str
    pred_over_obs: float
    b1_leak: tuple[float, ...]


@dataclass(frozen=True)
class RobustnessResult:
    """Leave-one-out analysis of one ring in one trial.

    Attributes:
        trial, ring: names.
        n_modes: configured modes N; ``full_modes`` those used with all K modules.
        full_rank, full_condition: of the all-module design matrix.
        full_noise_gain_b1: ||p|| of the all-module fit [-].
        sigma_pa: module noise used for the predicted noise term [Pa] (NaN if unknown).
        sigma_source: ``residual`` (from the all-module residuals), ``given`` or ``none``.
        force_std_n: std of the all-module sway force over the compared samples [N].
        n_samples: samples compared (every module valid); ``n_excluded``: samples left out.
        t_ns: times of all samples [ns]; ``fy_all_n`` the all-module force and ``fy_removed_n``
            (K, T) the force without each module [N], NaN where not compared.
        modules: one :class:`ModuleResult` per removed module.
        sentence: how well prediction and observation agree.
    """

    trial: str
    ring: str
    n_modes: int
    full_modes: int
    full_rank: int
    full_condition: float
    full_noise_gain_b1: float
    sigma_pa: float
    sigma_source: str
    force_std_n: float
    n_samples: int
    n_excluded: int
    t_ns: IntArray
    fy_all_n: FloatArray
    fy_removed_n: FloatArray
    modules: tuple[ModuleResult, ...]
    sentence: str


# --------------------------------------------------------------------------------------------
# Inputs
# --------------------------------------------------------------------------------------------


def default_trial(campaign: Campaign) -> str:
    """The default trial of Supp. Fig. 3 (:func:`pipeline.layout.default_robustness_trial`)."""
    name = layout.default_robustness_trial(campaign)
    if name is None:
        raise StageError(f"{campaign.manifest_path.name}: the campaign has no trials")
    return name


def read_ring(path: Path, ring: Ring) -> RingSamples:
    """Read one ring of a dynamic table into wide arrays, checking it against the manifest.

    Reads through :func:`pipeline.io.contracts.read_dynamic_ring` (only
    :data:`REQUIRED_COLUMNS`; every module 1..K, no sample twice); a reading is valid where
    ``valid`` is true and ``dynamic_dp_pa`` finite.

    Raises:
        StageError: missing file or column, unknown ring, modules or angles that do not match
            the manifest, duplicate samples (names the file and the contract).
    """
    k = ring.n_modules
    table = read_dynamic_ring(path, ring.name, k, REQUIRED_COLUMNS)
    rows = table.rows(ring.name)
    module = np.asarray(table["module"][rows], dtype=np.int64)
    gamma = np.asarray(table["gamma_rad"][rows], dtype=np.float64)
    diff = np.abs(np.angle(np.exp(1j * (gamma - ring.gamma[module - 1]))))
    if np.any(diff > GAMMA_TOLERANCE_RAD):
        bad = int(module[np.argmax(diff)])
        raise StageError(
            f"{path}: ring {ring.name!r} module {bad}: gamma_rad differs from the manifest's "
            f"module_angles_rad ({ring.gamma[bad - 1]:.6f} rad) (dynamic table)"
        )
    times = table.ring_index(ring.name)[0]
    dp = table.matrix(ring.name, k, "dynamic_dp_pa")
    valid = table.matrix(ring.name, k, "valid", fill=0.0) == 1.0
    return RingSamples(times, dp, valid & np.isfinite(dp))


# --------------------------------------------------------------------------------------------
# Worker
# --------------------------------------------------------------------------------------------


def _rms(x: FloatArray) -> float:
    return float(np.sqrt(np.mean(x * x)))


def _correlation(a: FloatArray, b: FloatArray) -> float:
    if np.std(a) == 0 or np.std(b) == 0:
        return float("nan")
    return float(np.corrcoef(a, b)[0, 1])


def _ratio(pred: float, obs: float, scale: float) -> float:
    """pred / obs; 1 when both are round-off (below ZERO_DEVIATION of ``scale``)."""
    if pred <= ZERO_DEVIATION * scale and obs <= ZERO_DEVIATION * scale:
        return 1.0
    if obs == 0:
        return float("inf")
    return pred / obs


def analyse(
    samples: RingSamples,
    ring: Ring,
    radius_m: float,
    n_modes: int,
    min_modules: int = 3,
    noise_pa: float | None = None,
    trial: str = "",
) -> RobustnessResult:
    """Leave-one-out refits and their prediction from the geometry, for one ring.

    Args:
        samples: the ring's dynamic pressures.
        ring: its geometry (angles, port separation, segment length).
        radius_m: hull radius R at this ring [m] (``ring.radius_m`` on a vehicle).
        n_modes: configured Fourier modes N.
        min_modules: fewest valid modules that give a fit.
        noise_pa: module noise sigma [Pa] for the predicted noise term; None estimates it from
            the all-module fit's residuals (:func:`pipeline.physics.robustness.residual_noise`).
        trial: trial name, for the record.

    Raises:
        StageError: too few modules, no sample with every module valid, a constant force.
    """
    k = ring.n_modules
    gamma, alpha, seg = ring.gamma, ring.port_separation_rad, ring.segment_length_m
    ab = ring.absolute  # one-port modules: every fit has the a_0 column too
    m_red = rob.reduced_modes(k, n_modes, ab)
    if k - 1 < max(min_modules, 2) or m_red < 1:
        raise StageError(
            f"ring {ring.name!r}: {k} modules; leaving one out needs at least "
            f"{max(min_modules, 2) + 1} modules"
        )
    gain = rob.force_gain(radius_m, seg)
    full = batch_fit(
        samples.dp,
        samples.valid,
        gamma,
        alpha,
        n_modes,
        min_modules,
        mode_rule="count",
        absolute=ab,
    )
    full_c = np.c_[full.coefficients, full.a0] if ab else full.coefficients
    fy_all = ring_force(full.coefficients, radius_m, seg)[0]
    ok = (samples.valid.sum(axis=1) == k) & np.isfinite(fy_all)
    n_ok = int(ok.sum())
    if n_ok < 2:
        never = [str(j + 1) for j in range(k) if not samples.valid[:, j].any()]
        why = f" (never valid: module {', '.join(never)})" if never else ""
        raise StageError(
            f"trial {trial!r} ring {ring.name!r}: fewer than 2 samples with every module "
            f"valid{why}; the leave-one-out comparison needs the full ring"
        )
    f_all = fy_all[ok]
    f_std = float(np.std(f_all))
    if f_std == 0:
        raise StageError(f"trial {trial!r} ring {ring.name!r}: the all-module force is constant")
    geo_full = rob.full_fit(gamma, alpha, n_modes, ab)
    if noise_pa is None:
        sigma = rob.residual_noise(samples.dp[ok], full_c[ok], gamma, alpha, geo_full.rank, ab)
        source = "residual" if math.isfinite(sigma) else "none"
    else:
        sigma, source = float(noise_pa), "given"

    fy_removed = np.full((k, samples.t_ns.size), np.nan)
    results = []
    for j in range(k):
        mask = samples.valid.copy()
        mask[:, j] = False
        red = batch_fit(
            samples.dp,
            mask,
            gamma,
            alpha,
            max(n_modes - 1, 1),
            min_modules,
            mode_rule="count",
            absolute=ab,
        )
        fy_j = ring_force(red.coefficients, radius_m, seg)[0]
        geo = rob.removal(gamma, alpha, n_modes, j, ab)
        assert np.all(red.n_modes[ok] == geo.n_modes)  # batch_fit applies (R1) too
        fy_removed[j, ok] = fy_j[ok]
        dev = fy_j[ok] - f_all
        # (R3): bias of b_1 from the all-module coefficients, as force
        bias_n = gain * rob.predicted_bias(geo, full_c[ok])
        pred_bias = _rms(bias_n)
        pred_noise = gain * sigma * geo.residual_gain_b1 if math.isfinite(sigma) else 0.0
        pred = math.hypot(pred_bias, pred_noise)
        obs = _rms(dev)
        results.append(
            ModuleResult(
                module=j + 1,
                gamma_rad=float(gamma[j]),
                n_modes=geo.n_modes,
                rank=geo.rank,
                condition=geo.condition,
                rms_dev_n=obs,
                max_dev_n=float(np.max(np.abs(dev))),
                rms_dev_rel=obs / f_std,
                max_dev_rel=float(np.max(np.abs(dev))) / f_std,
                correlation=_correlation(fy_j[ok], f_all),
                verdict=verdict(obs / f_std),
                noise_gain_b1=geo.noise_gain_b1,
                noise_gain_a1=geo.noise_gain_a1,
                noise_gain_fy_n_per_pa=gain * geo.noise_gain_b1,
                residual_gain_b1=geo.residual_gain_b1,
                pred_bias_rms_n=pred_bias,
                pred_noise_rms_n=pred_noise,
                pred_rms_n=pred,
                pred_rms_rel=pred / f_std,
                pred_verdict=verdict(pred / f_std),
                pred_over_obs=_ratio(pred, obs, f_std),
                b1_leak=tuple(float(x) for x in geo.b1_leak),
            )
        )
    mods = tuple(results)
    return RobustnessResult(
        trial=trial,
        ring=ring.name,
        n_modes=n_modes,
        full_modes=geo_full.n_modes,
        full_rank=geo_full.rank,
        full_condition=geo_full.condition,
        full_noise_gain_b1=geo_full.noise_gain_b1,
        sigma_pa=sigma,
        sigma_source=source,
        force_std_n=f_std,
        n_samples=n_ok,
        n_excluded=int(samples.t_ns.size - n_ok),
        t_ns=samples.t_ns,
        fy_all_n=np.where(ok, fy_all, np.nan),
        fy_removed_n=fy_removed,
        modules=mods,
        sentence=agreement_sentence(mods, source),
    )


def _log_distance(ratio: float) -> float:
    return abs(math.log(ratio)) if 0 < ratio < math.inf else math.inf


def _label(m: ModuleResult) -> str:
    return f"m{m.module} ({degrees(m.gamma_rad):.0f} deg)"


def agreement_sentence(modules: tuple[ModuleResult, ...], sigma_source: str) -> str:
    """One sentence on how well the predicted RMS deviations match the observed ones."""
    k = len(modules)
    close = [m for m in modules if 1 / AGREEMENT_FACTOR <= m.pred_over_obs <= AGREEMENT_FACTOR]
    same = sum(m.verdict == m.pred_verdict for m in modules)
    ratios = [m.pred_over_obs for m in modules]
    unusable = [_label(m) for m in modules if m.verdict == "unusable"]
    worst = max(modules, key=lambda m: _log_distance(m.pred_over_obs))
    head = (
        "Prediction and observation agree"
        if len(close) == k
        else "Prediction and observation agree in part"
        if close
        else "Prediction and observation disagree"
    )
    noise = {
        "residual": "noise from the all-module residuals",
        "given": "the given module noise",
        "none": "no noise term (no residual degrees of freedom)",
    }[sigma_source]
    text = (
        f"{head}: the predicted RMS deviation (bias leaked from the unrepresented modes plus "
        f"{noise}) is within a factor {AGREEMENT_FACTOR:g} of the observed one for "
        f"{len(close)} of {k} removals (predicted/observed {min(ratios):.3g} to "
        f"{max(ratios):.3g}; furthest {_label(worst)} at {worst.pred_over_obs:.3g}), and the "
        f"predicted verdict matches the observed one for {same} of {k}."
    )
    text += f" Unusable without: {', '.join(unusable)}." if unusable else " No removal is unusable."
    return text


# --------------------------------------------------------------------------------------------
# Outputs
# --------------------------------------------------------------------------------------------


def output_base(reports: Path, kind: str, trial: str, ring: str) -> Path:
    """``REPORTS/tables/robustness_<trial>_<ring>`` or ``figures/supp_fig3_robustness_...``."""
    return layout.robustness_base(Path(reports), kind, trial, ring)


def table(result: RobustnessResult) -> pd.DataFrame:
    """The ``robustness-table``: one row per removed module (angles in degrees)."""
    rows = []
    for m in result.modules:
        rows.append(
            {
                "module": m.module,
                "gamma_deg": degrees(m.gamma_rad),
                "modes": m.n_modes,
                "rank": m.rank,
                "rms_dev_n": m.rms_dev_n,
                "max_dev_n": m.max_dev_n,
                "rms_dev_rel": m.rms_dev_rel,
                "max_dev_rel": m.max_dev_rel,
                "correlation": m.correlation,
                "verdict": m.verdict,
                "noise_gain_b1": m.noise_gain_b1,
                "noise_gain_fy_n_per_pa": m.noise_gain_fy_n_per_pa,
                "pred_bias_rms_n": m.pred_bias_rms_n,
                "pred_noise_rms_n": m.pred_noise_rms_n,
                "pred_rms_n": m.pred_rms_n,
                "pred_rms_rel": m.pred_rms_rel,
                "pred_verdict": m.pred_verdict,
                "pred_over_obs": m.pred_over_obs,
            }
        )
    return pd.DataFrame(rows)


def _finite(x: float) -> float | None:
    return x if math.isfinite(x) else None


def summary(result: RobustnessResult, n_modes: int) -> dict[str, Any]:
    """The JSON record: numbers per removed module, thresholds and the agreement sentence."""
    names = [f"a{n}" for n in range(1, n_modes + 1)] + [f"b{n}" for n in range(1, n_modes + 1)]
    if result.modules and len(result.modules[0].b1_leak) == 2 * n_modes + 1:
        names.append("a0")  # absolute modules: the a_0 column, last (never leaks into b_1)
    return {
        "trial": result.trial,
        "ring": result.ring,
        "n_modes": result.n_modes,
        "full_fit": {
            "modes": result.full_modes,
            "rank": result.full_rank,
            "condition": _finite(result.full_condition),
            "noise_gain_b1": result.full_noise_gain_b1,
        },
        "sigma_pa": _finite(result.sigma_pa),
        "sigma_source": result.sigma_source,
        "force_std_n": result.force_std_n,
        "n_samples": result.n_samples,
        "n_excluded": result.n_excluded,
        "thresholds": {
            "negligible_below_rms_dev_rel": NEGLIGIBLE,
            "degraded_below_rms_dev_rel": DEGRADED,
            "agreement_factor": AGREEMENT_FACTOR,
        },
        "modules": [
            {
                **{
                    k: (_finite(v) if isinstance(v, float) else v)
                    for k, v in dataclasses.asdict(m).items()
                    if k != "b1_leak"
                },
                "gamma_deg": degrees(m.gamma_rad),
                "b1_leak": dict(zip(names, m.b1_leak, strict=True)),
            }
            for m in result.modules
        ],
        "verdicts": {
            v: [m.module for m in result.modules if m.verdict == v]
            for v in ("negligible", "degraded", "unusable")
        },
        "sentence": result.sentence,
    }


def write_outputs(result: RobustnessResult, reports: Path, source: Path) -> list[Path]:
    """Write the table (CSV + Markdown) and the JSON record; returns the paths written."""
    base = output_base(reports, "table", result.trial, result.ring)
    paths = write_table(table(result), base)
    record = summary(result, result.n_modes)
    record["input"] = {"file": source.name, "sha256": file_sha256(source)}
    paths.append(write_json(base.with_suffix(".json"), record))
    return paths


def robustness(
    dynamic_path: Path,
    campaign: Campaign,
    trial: str,
    ring_name: str,
    noise_pa: float | None = None,
) -> RobustnessResult:
    """Read one ring of a trial's dynamic table and run :func:`analyse` on it."""
    ring = campaign.vehicle.ring(ring_name)
    samples = read_ring(Path(dynamic_path), ring)
    return analyse(
        samples,
        ring,
        ring.radius_m,
        campaign.processing.fourier_modes,
        campaign.processing.min_modules,
        noise_pa,
        trial,
    )


@dataclass(frozen=True)
class RobustnessRun:
    """What :func:`run_robustness` computed and wrote, and what it has to say.

    Attributes:
        result: the analysis of the ring.
        source: the dynamic table read.
        written: the table (CSV, Markdown) and JSON record written.
        warnings: one line each (a file name that does not match the trial, samples left out).
    """

    result: RobustnessResult
    source: Path
    written: tuple[Path, ...]
    warnings: tuple[str, ...]


def run_robustness(
    dynamic: Path,
    campaign: Campaign,
    reports: Path,
    trial: str | None = None,
    ring: str | None = None,
    noise_pa: float | None = None,
) -> RobustnessRun:
    """The stage: find the trial's dynamic table, analyse one ring, write the table and record.

    Args:
        dynamic: ``PROCESSED/dynamic/<trial>.parquet``, or the ``PROCESSED/dynamic`` folder
            (then ``<trial>.parquet`` in it).
        campaign: the loaded manifest.
        reports: the REPORTS folder; writes under ``tables/`` (pipeline/layout.py).
        trial: the trial (default: :func:`default_trial`); must be a trial of the manifest.
        ring: the ring (default: the manifest's first ring).
        noise_pa: module noise sigma [Pa] (default: estimated from the all-module fit).

    Raises:
        StageError: when the dynamic table is missing or malformed (names the file and the
            contract, :func:`read_ring`).
    """
    name = trial or default_trial(campaign)
    if trial is not None:
        campaign.trial(name)  # must be a trial of the manifest
    ring_name = ring or campaign.vehicle.ring_names[0]
    path = dynamic / f"{name}.parquet" if dynamic.is_dir() else dynamic
    warnings: list[str] = []
    if path.stem != name:
        warnings.append(f"{path.name}: file name does not match trial {name!r}")
    result = robustness(path, campaign, name, ring_name, noise_pa)
    if result.n_excluded:
        warnings.append(
            f"{path.name}: ring {ring_name}: {result.n_excluded} of "
            f"{result.n_excluded + result.n_samples} samples left out (a module not valid)"
        )
    written = write_outputs(result, reports, path)
    return RobustnessRun(result, path, tuple(written), tuple(warnings))
