"""`make flow` on a short example campaign against the flow its simulator knows (docs/flow.md).

The truth's flow velocity at each ring (`flow_x_m_s`, `flow_y_m_s`, `flow_z_m_s`, world x, y
and up) is differentiated for the acceleration, the hull's `y_m` twice for its motion; with
the mocap attitude at the sample's instant the truth is taken into body axes for the relative
outputs and, for the world outputs, projected onto the ring plane. The acceleration's truth is
what the ring sees, the oblique wave's axial flow (world x) through pitch and yaw included
(tests/flow_truth.py), and so is the velocity's (the integral takes the manifest's
`processing.flow_axial_ratio`, docs/flow.md F3). Bars of issue 28: relative-flow acceleration
NRMSE <= 10 % per trial and ring, velocity <= 20 % where flagged observable, +-2 se coverage
85-99 %, no flagged sample more than 3 se off. Those that do not hold on this campaign are
strict xfails with the measured numbers (docs/flow.md "What is not yet right"), so that a fix
shows.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from flow_truth import ring_plane

from pipeline.config import Campaign
from pipeline.estimation.flow import interp_quaternions, to_world
from pipeline.physics.attitude import rotation_matrices

# the example campaign end to end: `make test` runs it; tests/test_end_to_end.py's campaign
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("e2e-clean")]


@dataclass(frozen=True)
class Estimate:
    """One quantity of one trial and ring: estimate, standard error, flag and truth (world)."""

    value: np.ndarray
    se: np.ndarray
    observable: np.ndarray
    truth: np.ndarray

    def _sel(self) -> np.ndarray:
        return self.observable & np.isfinite(self.value).all(1) & np.isfinite(self.truth).all(1)

    def nrmse(self) -> float:
        s = self._sel()
        err = np.sum((self.value[s] - self.truth[s]) ** 2, axis=1)
        return float(np.sqrt(np.mean(err) / np.mean(np.sum(self.truth[s] ** 2, axis=1))))

    def z(self) -> np.ndarray:
        s = self._sel()
        return np.asarray(np.abs(self.value[s] - self.truth[s]) / self.se[s])


@pytest.fixture(scope="module")
def flows(e2e_clean_run):  # type: ignore[no-untyped-def]
    """{(trial, ring): {quantity: Estimate}} over the disturbed part of each trial, on
    tests/test_end_to_end.py's campaign (``--duration-scale 0.3 --clean``, seed 0, ``make all``:
    the session fixture ``e2e_clean_run``, one xdist group with that file; every test here has
    the outcome it had on the 0.2 campaign the file built before)."""
    run = e2e_clean_run
    return collect(run.campaign, run.raw, run.processed)


#: (trial, ring) -> (the flow sidecar's dominant frequency, the plate's) [Hz]
FREQUENCIES: dict[tuple[str, str], tuple[float, float]] = {}


def collect(
    campaign: Campaign, raw: Path, proc: Path
) -> dict[tuple[str, str], dict[str, Estimate]]:
    out: dict[tuple[str, str], dict[str, Estimate]] = {}
    for trial in campaign.trials:
        log = campaign.log_name(trial.log)
        f = pd.read_parquet(proc / "flow" / f"{trial.name}.parquet")
        side = json.loads((proc / "flow" / f"{trial.name}.flow.json").read_text())
        summary = json.loads((raw / "truth" / log / "summary.json").read_text())
        for ring in campaign.vehicle.ring_names:
            FREQUENCIES[(trial.name, ring)] = (
                side["rings"][ring]["dominant_frequency_hz"],
                summary["plate"]["frequency_hz"],
            )
        al = pd.read_parquet(proc / "ingest" / log / "aligned.parquet")
        al = al[(al["ring"] == campaign.vehicle.rings[0].name) & np.isfinite(al["qw"])]
        tq = f["t_ns"].to_numpy()
        win = (tq >= summary["disturbance_start_ns"]) & (
            tq <= (summary.get("disturbance_end_ns") or tq[-1])
        )
        for ring in campaign.vehicle.ring_names:
            tr = pd.read_parquet(raw / "truth" / log / f"{ring}.parquet")
            ts = tr["t_ns"].to_numpy().astype(float)
            tm = (tr["t_mocap_ns"] if "t_mocap_ns" in tr else tr["t_ns"]).to_numpy()
            tt = tm * 1e-9
            u = tr[["flow_x_m_s", "flow_y_m_s", "flow_z_m_s"]].to_numpy()  # world x, y, up
            du = np.gradient(u, tt, axis=0)
            yv = np.gradient(tr["y_m"].to_numpy(), tt)
            ya = np.gradient(yv, tt)

            def at(x: np.ndarray, tq: np.ndarray = tq, ts: np.ndarray = ts) -> np.ndarray:
                x2 = x.reshape(len(x), -1)
                return np.stack([np.interp(tq, ts, x2[:, j]) for j in range(x2.shape[1])], -1)

            zero = 0 * yv
            hull_v, hull_a = at(np.stack([zero, yv, zero], -1)), at(np.stack([zero, ya, zero], -1))
            t_m = at(tm.astype(float))[:, 0]
            q = interp_quaternions(
                (t_m - tm[0]) * 1e-9,
                (al["t_ns"].to_numpy() - tm[0]) * 1e-9,
                al[["qx", "qy", "qz", "qw"]].to_numpy(),
            )
            rot = rotation_matrices(np.nan_to_num(q, nan=0.5))
            # the ring sees the ring-plane part of the flow, the axial component included
            # (tests/flow_truth.py): the truth in body axes, and its ring-plane projection
            # R (0, b_y, b_z) for the world outputs; the velocity's integral takes the
            # manifest's axial ratio (docs/flow.md F3), so its truth is the whole ring-plane
            # relative velocity too
            rel_u = at(u) - hull_v
            truth = {
                "rel_accel": ring_plane(rot, at(du) - hull_a),
                "rel_flow": ring_plane(rot, rel_u),
                "flow_accel_world": to_world(rot, ring_plane(rot, at(du))),
                "flow_world": to_world(rot, ring_plane(rot, rel_u)) + hull_v[:, 1:],
            }
            est: dict[str, Estimate] = {}
            for name, unit in (
                ("rel_accel", "m_s2"),
                ("rel_flow", "m_s"),
                ("flow_accel_world", "m_s2"),
                ("flow_world", "m_s"),
            ):
                p = f"{ring}_{name}"
                x = f[[f"{p}_y_{unit}", f"{p}_z_{unit}"]].to_numpy()
                se = f[[f"{p}_y_se_{unit}", f"{p}_z_se_{unit}"]].to_numpy()
                ok = f[f"{p}_observable"].to_numpy() & win
                est[name] = Estimate(x, se, ok, truth[name])
            out[(trial.name, ring)] = est
    return out


def test_relative_flow_acceleration_within_10_percent(flows) -> None:  # type: ignore[no-untyped-def]
    errors = {k: round(v["rel_accel"].nrmse(), 3) for k, v in flows.items()}
    assert max(errors.values()) <= 0.10, errors
    ambient = {k: round(v["flow_accel_world"].nrmse(), 3) for k, v in flows.items()}
    assert max(ambient.values()) <= 0.10, ambient


def test_velocity_within_20_percent_where_observable(flows) -> None:  # type: ignore[no-untyped-def]
    for q in ("rel_flow", "flow_world"):
        errors = {k: round(v[q].nrmse(), 3) for k, v in flows.items()}
        assert max(errors.values()) <= 0.20, (q, errors)
        # observable on a real share of the disturbed part, not on a handful of samples
        share = {k: int(v[q].observable.sum()) for k, v in flows.items()}
        assert min(share.values()) > 400, (q, share)


def _coverage(flows, q: str) -> dict[tuple[str, str], float]:  # type: ignore[no-untyped-def]
    """Share of the flagged samples within +-2 se, per component (each has its own se)."""
    return {k: round(float(np.mean(v[q].z() < 2)), 3) for k, v in flows.items()}


def test_acceleration_two_se_coverage_at_least_85_percent(flows) -> None:  # type: ignore[no-untyped-def]
    for q in ("rel_accel", "flow_accel_world"):
        cov = _coverage(flows, q)
        assert min(cov.values()) >= 0.85, (q, cov)


@pytest.mark.xfail(
    strict=True,
    reason="docs/flow.md 'The budget of the stated SE': relative 96.1-99.9 %, ambient 96.2-100 "
    "% per trial and ring on this campaign (--clean --duration-scale 0.3, seed 0; 5 and 12 of "
    "30 above 99 %): the forces' clock-offset term (latency), one draw per calibration, leads "
    "the stated variance (0.51-0.95 of the vehicle F_y variance) and is realised as exactly 0 "
    "in --clean; the unidentified-width term, 0.02-0.16 of it with the uniform prior of U5' "
    "(coverage then 97.6-100 % and 98.4-100 %, 18 and 27 of 30 above 99 %), is 0.004-0.04 "
    "of it with the fit's truncated normal (docs/dynamic-forces.md U5''')",
)
def test_acceleration_two_se_coverage_at_most_99_percent(flows) -> None:  # type: ignore[no-untyped-def]
    for q in ("rel_accel", "flow_accel_world"):
        cov = _coverage(flows, q)
        assert max(cov.values()) <= 0.99, (q, cov)


def test_velocity_two_se_coverage_at_least_85_percent(flows) -> None:  # type: ignore[no-untyped-def]
    """100 % in every trial of this campaign (and of the 0.2 one before) since the forces' U5''
    (99.5 % at worst with V8 before it, docs/flow.md; 94.7 % on seed 7, whose 0.3 Hz PID trials
    V8 had left at 81.1 %); 93.7 % before V8, 87.2 % before V7, 65.4 % before the high-pass of
    F3 and V6 (those on the 0.2 campaign)."""
    cov = _coverage(flows, "rel_flow")
    assert min(cov.values()) >= 0.85, cov


@pytest.mark.xfail(
    strict=True,
    reason="docs/flow.md 'The budget of the stated SE': 100 % in every trial (0.3 and 0.2 "
    "campaigns; also with the unidentified widths as the fit's truncated normal, U5''', which "
    "halves the forces' width term): V3 of the forces' clock-offset and unidentified-width "
    "terms (0.70-0.97 of the variance on the 0.2 campaign with U5', one draw "
    "per calibration, exactly 0 in --clean; err/se 0.07-0.51); where realised (default "
    "campaign, err/se 0.41-1.09) a coherent error within 1.4 SE still covers 100 %",
)
def test_velocity_two_se_coverage_at_most_99_percent(flows) -> None:  # type: ignore[no-untyped-def]
    cov = _coverage(flows, "rel_flow")
    assert max(cov.values()) <= 0.99, cov


@pytest.mark.xfail(
    strict=True,
    reason="docs/flow.md 'The 3-SE rule on the test's 0.3 campaign': 41 of 206,772 flagged "
    "acceleration samples and components more than 3 se off (0.02 %, 11 episodes, worst "
    "pid-low-1 ring2 heave, z 3.33); the velocity none (z <= 1.15). 37 heave: the Gaussian tail "
    "of the mocap's and the ports' noise at its stated size (realised 0.62-0.94 of the se, "
    "where --clean zeroes the forces' hysteresis and latency terms: 33.5 expected, 7.9 "
    "episodes); 4 sway from LLFF feed-forward ticks the mocap cannot resolve (0.6 expected). "
    "Nothing in the data marks the heave ones: no honest flag or fix makes 'never' hold",
)
def test_flag_never_set_where_more_than_3_se_off(flows) -> None:  # type: ignore[no-untyped-def]
    for q in ("rel_accel", "rel_flow"):
        worst = {k: round(float(np.max(v[q].z())), 2) for k, v in flows.items()}
        assert max(worst.values()) <= 3.0, (q, worst)


def test_dominant_frequency_is_the_plates(flows) -> None:  # type: ignore[no-untyped-def]
    """The summary's dominant frequency is the plate's for every trial and ring (within the
    periodogram's resolution of a short log)."""
    off = {k: round(abs(f - plate) / plate, 3) for k, (f, plate) in FREQUENCIES.items()}
    assert len(off) == len(flows) and max(off.values()) <= 0.10, off
