"""``processing.lowpass_hz`` in the dynamic stage: off by default, filtered noise, honest SEs."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from pipeline.errors import StageError
from pipeline.physics.lowpass import noise_gain
from pipeline.stages.dynamic import offsets_path, run_dynamic
from pipeline.stages.forces import run_forces

Built = Any  # tests/stages/conftest.py:Built


def _with_lowpass(b: Built, hz: float) -> None:
    with Path(b.campaign_path).open("a", encoding="utf-8") as fh:
        fh.write(f"\n[processing]\nlowpass_hz = {hz!r}\n")


def _dynamic(b: Built, name: str = "trial-a") -> tuple[pd.DataFrame, dict[str, Any], Path]:
    out = Path(b.ingest_dir).parent.parent / "dynamic" / f"{name}.parquet"
    run_dynamic(b.ingest_dir, b.campaign_path, b.calibration_path, out)
    return pd.read_parquet(out), json.loads(offsets_path(out).read_text()), out


def test_without_the_key_nothing_is_filtered(builder: Callable[..., Built]) -> None:
    b = builder(noise_counts=2.0, seed=4)
    table, side, _ = _dynamic(b)
    assert side["lowpass_hz"] is None
    # the unfiltered definition, sample by sample (docs/dynamic-forces.md)
    ok = table["valid"].to_numpy()
    expect = table["dp_pa"] - table["static_dp_pa"] - table["offset_pa"]
    np.testing.assert_array_equal(table["dynamic_dp_pa"].to_numpy()[ok], expect.to_numpy()[ok])


def test_the_filter_removes_noise_and_keeps_the_field(builder: Callable[..., Built]) -> None:
    plain = builder(noise_counts=2.0, seed=4)
    filt = builder(noise_counts=2.0, seed=4)
    _with_lowpass(filt, 10.0)
    t0, _, _ = _dynamic(plain)
    t1, side, _ = _dynamic(filt)
    assert side["lowpass_hz"] == 10.0
    for ring in ("ring1", "ring2"):
        truth = plain.truth_dynamic_pa[ring].reshape(-1)
        e0 = t0.loc[t0["ring"] == ring, "dynamic_dp_pa"].to_numpy() - truth
        e1 = t1.loc[t1["ring"] == ring, "dynamic_dp_pa"].to_numpy() - truth
        # white noise keeps about g of its variance (offset error and quantisation aside)
        ratio = float(np.nanvar(e1) / np.nanvar(e0))
        assert ratio < 2.5 * noise_gain(10.0, 200.0), ring
    assert np.isnan(t1["dynamic_dp_pa"].to_numpy()[~t1["valid"].to_numpy()]).all()


def test_standard_errors_stay_honest_after_filtering(builder: Callable[..., Built]) -> None:
    """The +-2 sigma band still holds 90-98 % of the disturbed samples, the SE shrinks."""
    ses = []
    for hz in (None, 10.0):
        b = builder(noise_counts=2.0, seed=5)
        if hz is not None:
            _with_lowpass(b, hz)
        _, _, dyn = _dynamic(b)
        root = Path(b.ingest_dir).parent.parent
        f = run_forces(dyn, b.campaign_path, root / "forces" / "t.parquet", b.calibration_path)
        m = b.disturbance()
        e = f.table["fy_n"] - b.truth_vehicle_fy
        s = f.table["fy_se_n"]
        use = m & np.isfinite(e) & np.isfinite(s)
        cover = float(np.mean(np.abs(e[use]) <= 2 * s[use]))
        assert 0.90 <= cover <= 0.98, (hz, cover)
        ses.append(float(np.median(s[use])))
    assert ses[1] < 0.6 * ses[0]


@pytest.mark.parametrize("hz", [100.0, 250.0])
def test_cutoff_at_or_above_nyquist_names_file_and_key(
    builder: Callable[..., Built], hz: float
) -> None:
    b = builder()
    _with_lowpass(b, hz)
    with pytest.raises(StageError) as err:
        _dynamic(b)
    msg = str(err.value)
    assert msg.startswith(f"{b.campaign_path}: key 'processing.lowpass_hz': ")
    assert "Nyquist frequency 100 Hz" in msg and "trial 'trial-a'" in msg
