"""The control study: reference vs fast path, determinism, config rules, table and CLI."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from pipeline.cli import main
from pipeline.sim.control_config import default_config_path, load_config
from pipeline.sim.control_study import (
    ADAPTIVE,
    ADAPTIVE_LL,
    CONTROLLERS,
    LLFF,
    PID,
    SLIDING,
    build_cells,
    design,
    flow_estimates,
    make_draws,
    run_study,
    simulate,
)
from pipeline.sim.sliding import FORM_29B, FORM_29C, lyapunov, sliding_state

SHORT = replace(load_config(), duration_s=3.0, seeds=(7,))


def test_fast_path_agrees_with_the_solve_ivp_reference() -> None:
    cells = build_cells(SHORT)
    pick = [
        int(np.flatnonzero((cells.controller == c) & (cells.form == f) & (cells.noise == 0.3))[0])
        for c, f in [
            (PID, -1),
            (LLFF, -1),
            (SLIDING, FORM_29B),
            (ADAPTIVE, FORM_29C),
            (ADAPTIVE_LL, 3),
        ]
    ]
    sub = cells.subset(pick)
    d, dr = design(SHORT), make_draws(SHORT)
    fast = simulate(SHORT, sub, "rk4", dr, d)
    ref = simulate(SHORT, sub, "ivp", dr, d)
    diff = np.max(np.abs(fast.y_m - ref.y_m)) / SHORT.hull.diameter_m
    assert diff < 1e-3
    assert np.max(np.abs(ref.y_m)) > 1e-4  # the cells actually move


def test_deterministic_for_the_seeds_and_seeds_matter() -> None:
    a = run_study(SHORT).table
    b = run_study(SHORT).table
    pd.testing.assert_frame_equal(a, b)
    c = run_study(replace(SHORT, seeds=(8,))).table
    llff = (a.controller == "llff") & (a.noise == 0.3)
    assert not np.allclose(a[llff].mean_error_over_d, c[llff].mean_error_over_d)


def test_table_has_the_agreed_shape() -> None:
    cfg = replace(SHORT, seeds=(1, 2))
    table = run_study(cfg).table
    for col in [
        "model",
        "controller",
        "noise",
        "mean_error_over_d",
        "rms_error_over_d",
        "seeds",
        "mean_error_over_d_std",
    ]:
        assert col in table.columns
    assert set(table.model) == {"29a", "29b", "29c", "37"}
    assert set(table.controller) == set(CONTROLLERS)
    assert set(table[table.model == "37"].controller) == {"adaptive_ll"}
    assert (table.seeds == 2).all()
    assert len(table) == (3 * 4 + 1) * 2
    pid = table[table.controller == "pid"]
    assert pid.mean_error_over_d.nunique() == 1  # one PID run, listed under every form
    assert (table.rms_error_over_d >= table.mean_error_over_d).all()


def test_flow_estimate_noise_is_at_the_stated_level() -> None:
    d = design(SHORT)
    rng = np.random.default_rng(0)
    for level in (0.1, 0.3):
        u_hat, du_hat = flow_estimates(
            0.0, 0.0, level, d, rng.standard_normal(20000), rng.standard_normal(20000)
        )
        assert np.std(u_hat) / d.u_rms_m_s == pytest.approx(level, rel=0.03)
        assert np.std(du_hat) / d.du_rms_m_s2 == pytest.approx(level, rel=0.03)


def test_cli_writes_table_and_figures(tmp_path: Path) -> None:
    text = default_config_path().read_text()
    text = text.replace("duration_s = 60.0", "duration_s = 2.0").replace(
        "seeds = [1, 2, 3, 4, 5]", "seeds = [3]"
    )
    cfg = tmp_path / "small.toml"
    cfg.write_text(text)
    out = tmp_path / "reports"
    result = CliRunner().invoke(main, ["control-sim", "--config", str(cfg), "--reports", str(out)])
    assert result.exit_code == 0, result.output
    table = pd.read_csv(out / "tables" / "supp_table1_control_sim.csv")
    assert len(table) == 26 and np.isfinite(table.mean_error_over_d).all()
    assert (out / "tables" / "supp_table1_control_sim.md").read_text().startswith("| model |")
    for name in [
        "supp_fig4a_control_29a",
        "supp_fig4b_control_29b",
        "supp_fig4c_control_29c",
        "supp_fig4d_llff_vs_adaptive_ll",
    ]:
        assert (out / "figures" / f"{name}.png").stat().st_size > 10_000
        assert "Time t [s]" in (out / "figures" / f"{name}.svg").read_text()
    # Supp. Table 1 as a bar chart beside the table
    assert "mean |y − y_d| / D [-]" in (out / "figures" / "supp_table1_control_sim.svg").read_text()


def test_sliding_lyapunov_falls_along_the_study_trajectory() -> None:
    # nominal: no model error, exact U; the hull starts 0.1 m off the set point; thrust not
    # limited (with the measured hydrodynamics the 0.2 m/s flow's inertial force, about 45 N,
    # exceeds the study's 40 N, and a saturated law cannot keep V falling: docs/control-sim.md)
    cfg = replace(SHORT, noise_levels=(0.0,), initial_offset_m=0.1, f_max_n=1e3)
    cells = build_cells(cfg)
    sub = cells.subset(np.flatnonzero(cells.controller == SLIDING))
    traj = simulate(cfg, sub)
    gains = design(cfg).sliding
    inertia = cfg.hull.mass_kg + cfg.hull.added_mass_kg
    for i in range(sub.n):
        s = sliding_state(traj.y_m[i], traj.v_m_s[i], gains.lambda_rad_s).s
        v_lyap = lyapunov(s, inertia)
        # where k_s tanh(|s| / eps) exceeds the disturbance bound (k_s = margin x bound):
        # |s| > eps atanh(1 / margin) = 1.52 eps; just outside eps the switching term is only
        # 0.76 k_s, less than the 29c law's unmodelled force at its peak
        layer = gains.epsilon_m_s * np.arctanh(1.0 / cfg.switching_margin)
        outside = np.abs(s[:-1]) > 1.1 * layer
        assert outside.sum() > 5
        assert np.all(np.diff(v_lyap)[outside] < 0)
        assert np.max(np.abs(s[len(s) // 2 :])) < 1.1 * layer  # reached the layer
