"""Stage robustness: leave-one-out refits from a dynamic table, prediction vs observation.

The dynamic tables are built here from known Fourier coefficients in the contract's long
format (docs/contracts.md "dynamic"), so the test does not depend on the dynamic stage.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pandas as pd
import pytest
from click.testing import CliRunner

from pipeline.cli import main
from pipeline.config import load_campaign
from pipeline.errors import StageError
from pipeline.physics.flow import pressure_coefficients
from pipeline.physics.fourier import port_differences
from pipeline.stages import robustness as stage

# --- fixtures: a campaign manifest and dynamic tables built from known fields ---

#: The source's ring: six modules at odd multiples of 30 degrees, ports 60 degrees apart.
SOURCE_GAMMA = tuple(math.radians(d) for d in (30, 90, 150, 210, 270, 330))
SOURCE_ALPHA = math.radians(60.0)

CAMPAIGN = """\
name = "robustness-test"

[vehicle]
radius_m = 0.1
length_m = 1.12

[[vehicle.rings]]
name = "ring1"
segment_length_m = 0.56
port_separation_rad = {alpha!r}
module_angles_rad = {gamma}

[[vehicle.rings]]
name = "ring2"
segment_length_m = 0.56
port_separation_rad = {alpha!r}
module_angles_rad = {gamma}

[processing]
fourier_modes = 3

[[calibration]]
name = "cal-1"
log = "calibration_1.mcap"

[[trial]]
name = "pid-low-1"
log = "trial_pid_low_1.mcap"
calibration = "cal-1"
controller = "pid"
disturbance = "low"

[[trial]]
name = "llff-high-1"
log = "trial_llff_high_1.mcap"
calibration = "cal-1"
controller = "llff"
disturbance = "high"

[[trial]]
name = "llff-low-1"
log = "trial_llff_low_1.mcap"
calibration = "cal-1"
controller = "llff"
disturbance = "low"
"""


@pytest.fixture
def campaign_toml(tmp_path: Path) -> Path:
    """A manifest with two source rings and an LLFF low trial that is not the first trial."""
    raw = tmp_path / "raw"
    raw.mkdir()
    path = raw / "campaign.toml"
    path.write_text(CAMPAIGN.format(alpha=SOURCE_ALPHA, gamma=list(SOURCE_GAMMA)), encoding="utf-8")
    return path


DynamicWriter = Callable[..., Path]


def dynamic_frame(
    t_ns: npt.NDArray[np.int64],
    rings: dict[str, npt.NDArray[np.float64]],
    gamma: tuple[float, ...] = SOURCE_GAMMA,
    alpha: float = SOURCE_ALPHA,
    noise_pa: float = 0.0,
    invalid: dict[str, npt.NDArray[np.bool_]] | None = None,
    seed: int = 0,
) -> pd.DataFrame:
    """Long-format dynamic table (docs/contracts.md "dynamic") from known coefficients.

    Args:
        t_ns: sample times (T,) [ns].
        rings: ring name -> coefficients ``[a_1..a_N, b_1..b_N]`` per sample, (T, 2N) [Pa].
        gamma, alpha: geometry shared by the rings [rad].
        noise_pa: Gaussian noise added to every reading [Pa].
        invalid: ring name -> (T, K) mask of readings to mark invalid (value set to NaN).
        seed: noise seed.
    """
    rng = np.random.default_rng(seed)
    frames = []
    k = len(gamma)
    for name, coef in rings.items():
        dp = port_differences(coef, gamma, alpha) + noise_pa * rng.standard_normal((len(t_ns), k))
        bad = np.zeros_like(dp, dtype=bool) if invalid is None else invalid.get(name, False)
        bad = np.broadcast_to(bad, dp.shape)
        for j in range(k):
            frames.append(
                pd.DataFrame(
                    {
                        "t_ns": t_ns,
                        "ring": name,
                        "module": j + 1,
                        "gamma_rad": gamma[j],
                        "counts": 2048.0 + dp[:, j],
                        "dp_pa": dp[:, j],
                        "static_dp_pa": 0.0,
                        "offset_pa": 0.0,
                        "dynamic_dp_pa": np.where(bad[:, j], np.nan, dp[:, j]),
                        "valid": ~bad[:, j],
                        "failure": np.where(bad[:, j], "silent", ""),
                        "gx": 0.0,
                        "gy": 0.0,
                        "gz": 1.0,
                        "roll_rad": 0.0,
                        "pitch_rad": 0.0,
                    }
                )
            )
    df = pd.concat(frames, ignore_index=True).sort_values(["t_ns", "ring", "module"])
    return df.reset_index(drop=True)


@pytest.fixture
def write_dynamic(tmp_path: Path) -> DynamicWriter:
    """Write :func:`dynamic_frame` to ``tmp_path/processed/dynamic/<trial>.parquet``."""

    def write(trial: str, *args: object, **kwargs: object) -> Path:
        path = tmp_path / "processed" / "dynamic" / f"{trial}.parquet"
        path.parent.mkdir(parents=True, exist_ok=True)
        dynamic_frame(*args, **kwargs).to_parquet(path, index=False)  # type: ignore[arg-type]
        return path

    return write


# --- tests ---

T = 600
T_NS = (np.arange(T) * 10_000_000).astype(np.int64)  # 100 Hz, 6 s


def higher_mode_field(seed: int = 0) -> np.ndarray:
    """Coefficients [a1 a2 a3 b1 b2 b3] (T, 6) with every higher mode non-zero [Pa]."""
    rng = np.random.default_rng(seed)
    t = T_NS * 1e-9
    amp = np.array([4.0, 2.0, 1.5, 10.0, 2.5, 1.0])
    freq = rng.uniform(0.2, 1.5, 6)
    phase = rng.uniform(0, 2 * np.pi, 6)
    return amp * np.sin(2 * np.pi * freq * t[:, None] + phase)


def cross_flow_field() -> np.ndarray:
    """S(27) field of the hull in an oscillating cross flow along +y (fluid moving to +y)."""
    t = T_NS * 1e-9
    w = 2 * np.pi * 0.5
    u = 0.15 * (1 + 0.5 * np.sin(w * t))  # fluid velocity along +y [m/s], never reversing
    du = 0.15 * 0.5 * w * np.cos(w * t)
    zero = np.zeros_like(t)
    c4 = pressure_coefficients(
        np.stack([-u, zero], -1), np.stack([-du, zero], -1), 0.1, 998.0, 0.1
    )  # hull velocity relative to the fluid is -u
    c = np.zeros((t.size, 6))
    c[:, [0, 1, 3, 4]] = c4  # [a1, a2, b1, b2] into the 3-mode layout
    return c


def run_stage(
    campaign_toml: Path, path: Path, ring: str = "ring1", **kw: object
) -> stage.RobustnessResult:
    campaign = load_campaign(campaign_toml, check_logs=False)
    return stage.robustness(path, campaign, "llff-low-1", ring, **kw)  # type: ignore[arg-type]


def test_noise_free_higher_modes_predicted_bias_equals_observed(
    campaign_toml: Path, write_dynamic: DynamicWriter
) -> None:
    c = higher_mode_field()
    path = write_dynamic("llff-low-1", T_NS, {"ring1": c, "ring2": 0.5 * c})
    res = run_stage(campaign_toml, path)
    assert res.n_samples == T and res.n_excluded == 0
    assert res.full_rank == 5  # b_3 is unobservable at odd multiples of 30 deg
    for m in res.modules:
        assert m.n_modes == 2
        assert m.pred_noise_rms_n == pytest.approx(0.0, abs=1e-9 * res.force_std_n)
        assert m.pred_bias_rms_n == pytest.approx(m.rms_dev_n, rel=1e-9, abs=1e-9)
    # a_3 leaks into b_1 for the four oblique modules only (docs/robustness.md)
    oblique = [m for m in res.modules if m.module in (1, 3, 4, 6)]
    sides = [m for m in res.modules if m.module in (2, 5)]
    assert all(m.rms_dev_rel > 0.05 for m in oblique)
    assert all(m.rms_dev_n < 1e-9 and m.verdict == "negligible" for m in sides)
    assert all(m.verdict == m.pred_verdict for m in res.modules)
    assert res.sentence.startswith("Prediction and observation agree:")


def test_noise_prediction_matches_observed_deviation(
    campaign_toml: Path, write_dynamic: DynamicWriter
) -> None:
    """Pure Gaussian noise on a first-mode field: the observed RMS deviation matches the
    noise predicted from the residual-estimated sigma and the geometry (statistical)."""
    c = np.zeros((T, 6))
    c[:, 3] = 5.0 * np.sin(2 * np.pi * 0.7 * T_NS * 1e-9)
    path = write_dynamic("llff-low-1", T_NS, {"ring1": c, "ring2": c}, noise_pa=1.0, seed=5)
    res = run_stage(campaign_toml, path)
    assert res.sigma_source == "residual"
    assert res.sigma_pa == pytest.approx(1.0, rel=0.1)
    for m in res.modules:
        if m.module in (2, 5):
            assert m.rms_dev_n < 1e-9  # the +-y modules do not enter b_1
        else:
            assert m.pred_over_obs == pytest.approx(1.0, rel=0.1)
    # a given sigma replaces the estimate
    res2 = run_stage(campaign_toml, path, noise_pa=2.0)
    assert res2.sigma_source == "given"
    assert res2.modules[0].pred_noise_rms_n == pytest.approx(
        2.0 * res.modules[0].pred_noise_rms_n / res.sigma_pa
    )


def test_source_geometry_cross_flow(campaign_toml: Path, write_dynamic: DynamicWriter) -> None:
    """The source's ring in a cross flow along +y (corrected S(27)).

    The source reports top/front removals negligible and rear-stagnation/bottom unusable. Our
    analysis says otherwise: the S(27) field has modes 1 and 2 only, which the 2-mode reduced
    fit represents exactly, so without noise no removal biases the force; with noise, only
    the four oblique modules cost anything (noise gain 0.76 vs 0.58), and the +-y modules -
    the front and rear stagnation points of this flow - are exactly lossless for the sway
    force. Nothing is unusable at 5 % noise.
    """
    c = cross_flow_field()
    path = write_dynamic("llff-low-1", T_NS, {"ring1": c, "ring2": c})
    res = run_stage(campaign_toml, path)
    assert all(m.verdict == "negligible" for m in res.modules)
    assert max(m.rms_dev_rel for m in res.modules) < 1e-9
    noise = 0.05 * float(np.sqrt(np.mean(port_differences(c, SOURCE_GAMMA, SOURCE_ALPHA) ** 2)))
    path = write_dynamic("llff-low-1", T_NS, {"ring1": c, "ring2": c}, noise_pa=noise, seed=1)
    res = run_stage(campaign_toml, path)
    by_gamma = {round(math.degrees(m.gamma_rad)): m for m in res.modules}
    assert by_gamma[90].rms_dev_n < 1e-9 and by_gamma[270].rms_dev_n < 1e-9
    assert all(by_gamma[g].rms_dev_rel > 1e-3 for g in (30, 150, 210, 330))
    assert not [m for m in res.modules if m.verdict == "unusable"]
    assert all(m.verdict == m.pred_verdict for m in res.modules)


def test_invalid_samples_are_excluded(campaign_toml: Path, write_dynamic: DynamicWriter) -> None:
    c = higher_mode_field(1)
    bad = np.zeros((T, 6), dtype=bool)
    bad[100:150, 2] = True
    path = write_dynamic("llff-low-1", T_NS, {"ring1": c, "ring2": c}, invalid={"ring1": bad})
    res = run_stage(campaign_toml, path)
    assert res.n_excluded == 50 and res.n_samples == T - 50
    assert np.all(np.isnan(res.fy_all_n[100:150]))
    assert np.all(np.isnan(res.fy_removed_n[:, 100:150]))
    for m in res.modules:
        assert m.pred_bias_rms_n == pytest.approx(m.rms_dev_n, rel=1e-9, abs=1e-9)
    # a module that never answers: no full-ring sample, a clear error naming it
    bad[:, 3] = True
    path = write_dynamic("llff-low-1", T_NS, {"ring1": c}, invalid={"ring1": bad})
    with pytest.raises(StageError, match=r"never valid: module 4"):
        run_stage(campaign_toml, path)


def test_verdict_thresholds() -> None:
    assert stage.verdict(0.05) == "negligible"
    assert stage.verdict(0.1) == "degraded"
    assert stage.verdict(0.49) == "degraded"
    assert stage.verdict(0.5) == "unusable"


def test_bad_inputs_name_the_file(
    campaign_toml: Path, write_dynamic: DynamicWriter, tmp_path: Path
) -> None:
    c = higher_mode_field()
    path = write_dynamic("llff-low-1", T_NS, {"ring1": c})
    with pytest.raises(StageError, match=r"no rows for ring 'ring2'"):
        run_stage(campaign_toml, path, ring="ring2")
    df = pd.read_parquet(path)
    df.drop(columns=["valid"]).to_parquet(tmp_path / "nocol.parquet")
    with pytest.raises(
        StageError, match=r"nocol.parquet: missing column\(s\) 'valid' \(dynamic table\)"
    ):
        run_stage(campaign_toml, tmp_path / "nocol.parquet")
    shifted = df.copy()
    shifted.loc[shifted["module"] == 3, "gamma_rad"] += 0.1
    shifted.to_parquet(tmp_path / "gamma.parquet")
    with pytest.raises(StageError, match=r"gamma.parquet: ring 'ring1' module 3: gamma_rad"):
        run_stage(campaign_toml, tmp_path / "gamma.parquet")
    pd.concat([df, df.iloc[:1]]).to_parquet(tmp_path / "dup.parquet")
    with pytest.raises(StageError, match=r"duplicate module rows at t_ns=0"):
        run_stage(campaign_toml, tmp_path / "dup.parquet")
    with pytest.raises(StageError, match=r"missing.parquet: missing input file \(dynamic table\)"):
        run_stage(campaign_toml, tmp_path / "missing.parquet")


def test_cli_writes_table_json_figure(
    campaign_toml: Path, write_dynamic: DynamicWriter, tmp_path: Path
) -> None:
    c = higher_mode_field()
    write_dynamic("llff-low-1", T_NS, {"ring1": c, "ring2": c}, noise_pa=0.2)
    reports = tmp_path / "reports"
    dyn_dir = tmp_path / "processed" / "dynamic"
    # defaults: trial = first LLFF low trial (the third in the manifest), ring = ring1
    args = ["robustness", str(dyn_dir), "--campaign", str(campaign_toml.parent)]
    result = CliRunner().invoke(main, [*args, "--reports", str(reports)])
    assert result.exit_code == 0, result.output
    base = reports / "tables" / "robustness_llff-low-1_ring1"
    table = pd.read_csv(base.with_suffix(".csv"))
    assert list(table["module"]) == [1, 2, 3, 4, 5, 6]
    assert np.allclose(table["gamma_deg"], [30, 90, 150, 210, 270, 330])
    assert set(table["verdict"]) <= {"negligible", "degraded", "unusable"}
    record = json.loads(base.with_suffix(".json").read_text())
    assert record["sentence"] in result.output
    assert record["thresholds"]["negligible_below_rms_dev_rel"] == stage.NEGLIGIBLE
    assert [m["module"] for m in record["modules"]] == [1, 2, 3, 4, 5, 6]
    assert sorted(sum(record["verdicts"].values(), [])) == [1, 2, 3, 4, 5, 6]
    assert record["verdicts"]["negligible"] == [
        m for m, v in zip(table["module"], table["verdict"], strict=True) if v == "negligible"
    ]
    assert record["modules"][0]["rms_dev_n"] == pytest.approx(table["rms_dev_n"][0])
    assert "| module |" in base.with_suffix(".md").read_text()
    fig = reports / "figures" / "supp_fig3_robustness_llff-low-1_ring1"
    assert fig.with_suffix(".png").read_bytes()[:4] == b"\x89PNG"
    assert b"<svg" in fig.with_suffix(".svg").read_bytes()[:400]
    first = base.with_suffix(".json").read_bytes()
    # explicit arguments, second ring; deterministic JSON on rerun
    again = CliRunner().invoke(
        main,
        [*args, "--reports", str(reports), "--trial", "llff-low-1", "--ring", "ring1"],
    )
    assert again.exit_code == 0, again.output
    assert base.with_suffix(".json").read_bytes() == first


def test_cli_bad_input_one_line(campaign_toml: Path, tmp_path: Path) -> None:
    result = CliRunner().invoke(
        main,
        [
            "robustness",
            str(tmp_path / "none.parquet"),
            "--campaign",
            str(campaign_toml),
            "--reports",
            str(tmp_path / "r"),
        ],
    )
    assert result.exit_code == 2
    assert "none.parquet: missing input file (dynamic table)" in result.output
    result = CliRunner().invoke(
        main,
        [
            "robustness",
            str(tmp_path),
            "--campaign",
            str(campaign_toml),
            "--trial",
            "nope",
            "--reports",
            str(tmp_path / "r"),
        ],
    )
    assert result.exit_code == 2
    assert "no trial named 'nope'" in result.output
