"""Buoyancy analysis, Supp. Fig. 2: the static sway force against the dynamic one.

(a) Contour of the static sway force magnitude |F_s,y| = rho g V |sin(phi) cos(theta)| [N]
    (docs/conventions.md; S(3) corrected: the source calls the heave component sway) over roll
    phi and pitch
    theta in degrees, with the operating region of all trials drawn dashed: the convex hull of
    every trial's (roll, pitch) samples inside the 0.5-99.5 % range of each angle (so that a few
    outliers, e.g. mocap glitches, do not inflate it).
(b) Probability histograms of |static sway force| (``static_fy_n``) and |dynamic sway force|
    (``fy_n``) over all samples of all trials (``PROCESSED/forces/*.parquet``), on common bins,
    with their medians: the source's point, that the static force is several times the dynamic
    one, is read off the median ratio printed on the figure.

Inputs: forces tables (docs/contracts.md "forces", with the ``roll_rad`` / ``pitch_rad``
columns the forces stage adds). Nothing is recomputed that a stage wrote; the contour is the
physics function :func:`pipeline.physics.forces.buoyancy_force` on a grid.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pandas as pd
from matplotlib.figure import Figure
from scipy.spatial import ConvexHull, QhullError

from pipeline import layout
from pipeline.config import Vehicle, load_campaign
from pipeline.errors import StageError
from pipeline.physics.attitude import gravity_from_roll_pitch
from pipeline.physics.forces import buoyancy_force
from pipeline.report.style import OKABE_ITO, new_figure, save_figure

FloatArray = npt.NDArray[np.float64]

FIG_A = "supp_fig2a_static_sway_contour"
FIG_B = "supp_fig2b_force_histograms"
ENVELOPE_PERCENT = (0.5, 99.5)


@dataclass(frozen=True)
class ForceSamples:
    """Pooled samples of all trials.

    Attributes:
        roll_rad: roll phi per sample [rad].
        pitch_rad: pitch theta per sample [rad].
        static_fy_n: static sway force [N].
        dynamic_fy_n: dynamic vehicle sway force [N].
        trials: names of the trials pooled.
    """

    roll_rad: FloatArray
    pitch_rad: FloatArray
    static_fy_n: FloatArray
    dynamic_fy_n: FloatArray
    trials: tuple[str, ...]


def load_force_samples(forces_dir: Path) -> ForceSamples:
    """Pool ``<forces_dir>/*.parquet`` (every trial's forces table)."""
    files = sorted(forces_dir.glob("*.parquet"))
    if not files:
        raise StageError(f"{forces_dir}: no forces tables (*.parquet)")
    cols = ("roll_rad", "pitch_rad", "static_fy_n", "fy_n")
    parts: list[pd.DataFrame] = []
    for f in files:
        try:
            df = pd.read_parquet(f, columns=list(cols))
        except Exception as err:
            raise StageError(f"{f}: cannot read columns {', '.join(cols)}: {err}") from err
        parts.append(df)
    all_ = pd.concat(parts, ignore_index=True)
    return ForceSamples(
        all_["roll_rad"].to_numpy(dtype=np.float64),
        all_["pitch_rad"].to_numpy(dtype=np.float64),
        all_["static_fy_n"].to_numpy(dtype=np.float64),
        all_["fy_n"].to_numpy(dtype=np.float64),
        tuple(f.stem for f in files),
    )


def static_sway_magnitude(
    vehicle: Vehicle, roll_rad: npt.ArrayLike, pitch_rad: npt.ArrayLike
) -> FloatArray:
    """|F_s,y| = |(-rho g V g_b)_y| = rho g V |sin(phi) cos(theta)| [N] (broadcast)."""
    g = gravity_from_roll_pitch(roll_rad, pitch_rad)
    f = buoyancy_force(g, vehicle.fluid_density_kg_m3, vehicle.gravity_m_s2, vehicle.volume_m3)
    return np.abs(f[..., 1])


def operating_region(roll_rad: npt.ArrayLike, pitch_rad: npt.ArrayLike) -> FloatArray | None:
    """Closed polygon (M, 2) [deg] around the trials' (roll, pitch), or None if degenerate.

    The convex hull of the samples whose roll and pitch both lie inside their
    :data:`ENVELOPE_PERCENT` percentile range.
    """
    r = np.rad2deg(np.asarray(roll_rad, dtype=np.float64))
    p = np.rad2deg(np.asarray(pitch_rad, dtype=np.float64))
    ok = np.isfinite(r) & np.isfinite(p)
    r, p = r[ok], p[ok]
    if r.size < 3:
        return None
    lo_r, hi_r = np.percentile(r, ENVELOPE_PERCENT)
    lo_p, hi_p = np.percentile(p, ENVELOPE_PERCENT)
    keep = (r >= lo_r) & (r <= hi_r) & (p >= lo_p) & (p <= hi_p)
    pts = np.column_stack([r[keep], p[keep]])
    try:
        hull = ConvexHull(pts)
    except (QhullError, ValueError):
        return None
    poly = pts[hull.vertices]
    return np.vstack([poly, poly[:1]])


def figure_contour(vehicle: Vehicle, samples: ForceSamples) -> Figure:
    """Supp. Fig. 2a: |F_s,y| over roll x pitch [deg] with the operating region dashed."""
    roll = np.linspace(-180.0, 180.0, 361)
    pitch = np.linspace(-90.0, 90.0, 181)
    rr, pp = np.meshgrid(roll, pitch)
    mag = static_sway_magnitude(vehicle, np.deg2rad(rr), np.deg2rad(pp))
    fig, ax = new_figure(width_in=6.4, height_in=4.0)
    cs = ax.contourf(rr, pp, mag, levels=np.linspace(0, mag.max(), 15), cmap="viridis")
    lines = ax.contour(rr, pp, mag, levels=[50, 100, 200, 300], colors="white", linewidths=0.6)
    ax.clabel(lines, fmt="%d N", fontsize=7)
    fig.colorbar(cs, ax=ax, label="Static sway force |F_s,y| [N]")
    poly = operating_region(samples.roll_rad, samples.pitch_rad)
    if poly is not None:
        ax.plot(
            poly[:, 0],
            poly[:, 1],
            "--",
            color=OKABE_ITO["vermillion"],
            linewidth=1.6,
            label=f"operating region ({len(samples.trials)} trials)",
        )
        ax.legend(loc="upper right", frameon=True)
    ax.set_xlabel("Roll phi [deg]")
    ax.set_ylabel("Pitch theta [deg]")
    ax.set_xticks(np.arange(-180, 181, 45))
    ax.set_yticks(np.arange(-90, 91, 30))
    ax.set_title(
        f"Static sway force rho g V |sin phi cos theta|\n(max {mag.max():.0f} N at roll +-90 deg)"
    )
    return fig


@dataclass(frozen=True)
class HistogramSummary:
    """Medians [N] of |static| and |dynamic| sway force, their ratio and the sample count."""

    median_static_n: float
    median_dynamic_n: float
    ratio: float
    n_samples: int


def summarise(samples: ForceSamples) -> HistogramSummary:
    """Medians of the pooled |static_fy_n| and |fy_n| over samples where both are finite."""
    ok = np.isfinite(samples.static_fy_n) & np.isfinite(samples.dynamic_fy_n)
    if not ok.any():
        raise StageError("forces tables: no sample with both static and dynamic sway force")
    ms = float(np.median(np.abs(samples.static_fy_n[ok])))
    md = float(np.median(np.abs(samples.dynamic_fy_n[ok])))
    return HistogramSummary(ms, md, ms / md if md > 0 else float("inf"), int(ok.sum()))


def figure_histograms(samples: ForceSamples) -> tuple[Figure, HistogramSummary]:
    """Supp. Fig. 2b: probability histograms of |static| and |dynamic| sway force."""
    s = summarise(samples)
    ok = np.isfinite(samples.static_fy_n) & np.isfinite(samples.dynamic_fy_n)
    st = np.abs(samples.static_fy_n[ok])
    dy = np.abs(samples.dynamic_fy_n[ok])
    top = float(np.percentile(np.concatenate([st, dy]), 99.9))
    bins = np.linspace(0.0, max(top, 1e-9), 60)
    weights = np.full(st.size, 1.0 / st.size)
    fig, ax = new_figure(width_in=6.4, height_in=3.6)
    ax.hist(
        st,
        bins=bins,
        weights=weights,
        alpha=0.6,
        color=OKABE_ITO["blue"],
        label="|static| (buoyancy)",
    )
    ax.hist(
        dy, bins=bins, weights=weights, alpha=0.6, color=OKABE_ITO["vermillion"], label="|dynamic|"
    )
    ax.axvline(s.median_static_n, color=OKABE_ITO["blue"], linestyle="--", linewidth=1.2)
    ax.axvline(s.median_dynamic_n, color=OKABE_ITO["vermillion"], linestyle="--", linewidth=1.2)
    ax.set_xlabel("Sway force magnitude |F_y| [N]")
    ax.set_ylabel("Probability per bin [-]")
    ax.set_title(
        f"Static vs dynamic sway force, all trials\nmedian {s.median_static_n:.1f} N vs "
        f"{s.median_dynamic_n:.1f} N: static {s.ratio:.1f}x dynamic"
    )
    ax.legend(title=f"{s.n_samples} samples, dashed: medians")
    return fig, s


def write_buoyancy_figures(
    campaign_path: str | Path, processed: str | Path, reports: str | Path
) -> tuple[list[Path], HistogramSummary]:
    """Write Supp. Fig. 2a and 2b (PNG + SVG) under ``REPORTS/figures`` from every forces table
    in ``PROCESSED/forces`` (pipeline/layout.py); return the paths and the summary."""
    campaign = load_campaign(campaign_path, check_logs=False)
    samples = load_force_samples(layout.forces_dir(Path(processed)))
    out = layout.figures_dir(Path(reports))
    paths = save_figure(figure_contour(campaign.vehicle, samples), out / FIG_A)
    fig_b, summary = figure_histograms(samples)
    paths += save_figure(fig_b, out / FIG_B)
    return paths, summary
