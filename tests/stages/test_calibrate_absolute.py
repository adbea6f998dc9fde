"""Calibration abscissa of absolute modules: the head of each module's depth per hold (H1)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipeline.config import load_campaign
from pipeline.estimation.holds import Hold
from pipeline.stages.calibrate import IngestData, hold_samples, module_range_pa

MANIFEST = """
name = "abs"
[vehicle]
radius_m = 0.1
length_m = 1.0
[[vehicle.rings]]
name = "r"
ports = 1
radius_m = 0.08
x_m = 0.3
adc_bits = 17
segment_length_m = 1.0
module_angles_rad = [0.0, 1.5707963267948966, 3.141592653589793, 4.71238898038469]
"""

RHO, G = 998.0, 9.81


def test_hold_abscissa_is_the_head_at_the_hold_mean_depth(tmp_path: Path) -> None:
    (tmp_path / "campaign.toml").write_text(MANIFEST)
    v = load_campaign(tmp_path / "campaign.toml", check_logs=False).vehicle
    ring = v.rings[0]
    t = np.arange(0, 400, dtype=np.int64) * 10_000_000
    # two holds: upright at z = -0.6 m, then nose up 30 deg at z = -0.9 m
    g1 = np.array([0.0, 0.0, 1.0])
    th = np.radians(30.0)
    g2 = np.array([-np.sin(th), 0.0, np.cos(th)])
    second = t >= 2_000_000_000
    g = np.where(second[:, None], g2, g1)
    z = np.where(second, -0.9, -0.6)
    aligned = pd.DataFrame(
        {
            "ring": "r",
            "t_ns": t,
            "pose_valid": True,
            "x_m": 1.0,
            "y_m": 2.0,
            "z_m": z,
            "gx": g[:, 0],
            "gy": g[:, 1],
            "gz": g[:, 2],
        }
    )
    counts = pd.DataFrame({"t_ns": t} | {f"m{k + 1}_counts": 1e5 for k in range(4)})
    data = IngestData(tmp_path, "x.mcap", "", aligned, {"r": counts}, None, [])
    holds = (
        Hold(0, 1_900_000_000, 0, tuple(g1), 0.0, 0.0, 190, "detected"),
        Hold(2_100_000_000, 3_900_000_000, 2_100_000_000, tuple(g2), 0.0, th, 180, "detected"),
    )
    s = hold_samples(data, ring, v, holds)
    # independently: depth of each module = -(z + world z of R_wb r_k); pitch-up rotation
    gamma = ring.gamma
    r_b = np.stack([np.full(4, 0.3), 0.08 * np.sin(gamma), 0.08 * np.cos(gamma)], -1)
    upright = np.diag([1.0, -1.0, -1.0])  # FRD body in a Z-up world, level
    c, sn = np.cos(th), np.sin(th)
    pitch = np.array([[c, 0, sn], [0, 1, 0], [-sn, 0, c]])  # about body y, nose up
    for h, (zz, rot) in enumerate([(-0.6, upright), (-0.9, upright @ pitch)]):
        world_z = (rot @ r_b.T)[2]
        want = RHO * G * -(zz + world_z)
        np.testing.assert_allclose(s.hold_dp_s_pa[:, h], want, rtol=1e-9)
    # the keel module: 0.3 m deeper, raised 0.3 sin(th) by the nose-up ring position, and its
    # 0.08 m below the axis shortened to 0.08 cos(th)
    assert s.hold_dp_s_pa[0, 1] - s.hold_dp_s_pa[0, 0] == pytest.approx(
        RHO * G * (0.3 - 0.3 * np.sin(th) + 0.08 * (np.cos(th) - 1)), rel=1e-9
    )
    assert module_range_pa(ring, v) == pytest.approx(2 * RHO * G * 0.08)
