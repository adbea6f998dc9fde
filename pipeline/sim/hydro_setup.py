"""The example campaign under each hydrodynamics setting: the flow transfer the model implies.

The flow at the hull was never measured in the source; what was measured is the force the
lateral line saw (Supp. Fig. 2b, Supp. Discussion: "the vast majority of dynamic forces below
18 N") and the roll operating region (Supp. Fig. 2a: up to about 30 degrees). The
plate-to-hull velocity transfer G (:class:`pipeline.sim.wavegen.TankGeometry`) is therefore
inferred from the force level *through the hull-flow model and the whole flow* (wave, bound
harmonic, tank turbulence), by a stated rule (``pipeline/data/hydrodynamics.toml`` [transfer]):

    the 90th percentile of |F_y| over the held-hull samples of the campaign equals 18 N,

where the held-hull samples are those of the LLFF trials (they hold the hull within a few
millimetres, so it feels the whole inertial forcing (rho V + m_a) dU/dt; a free hull, passive
or PID, moves with the water and feels only a small part), from the flow's arrival plus the
plate's ramp to the plate stop, the force being the pressure force the lateral line sees
(:meth:`pipeline.physics.hydro.HullFlow.pressure_force`, no skin friction) on the upright,
held hull, summed over the rings (:func:`held_force_samples`, :func:`transfer_for_force_rule`;
a test recomputes the default and checks the rule on a generated campaign's truth).

With the ``source`` setting the transfer stays 4.3 (the campaign before the correction). The
roll and pitch gains, set to reach the roll operating region with G = 4.3, scale with 1 / G
so that the attitude seen is the same.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from scipy.optimize import brentq

from pipeline.physics.hydro import (
    MEASURED,
    SOURCE,
    HullFlow,
    data_section,
    keulegan_carpenter,
)
from pipeline.sim.field import ring_flow_model
from pipeline.sim.motion import AttitudeModel
from pipeline.sim.spec import RING_X_M, CampaignSpec, default_campaign
from pipeline.sim.wavegen import TankGeometry, arrival_time_s, flow_and_rate, plate_flow

#: Nominal plate runs (amplitude [m], frequency [Hz]) of the two disturbances.
NOMINAL_RUNS = ((0.05, 0.3), (0.022, 0.6))
#: The source setting's transfer and attitude gains (the campaign before the correction).
SOURCE_TRANSFER, SOURCE_ROLL_GAIN, SOURCE_PITCH_GAIN = 4.3, 1.35, 4.0
#: The source setting's vertical/horizontal orbital ratio (fixed by hand).
SOURCE_VERTICAL_RATIO = 0.55


def held_rms_force_n(
    kind: str, transfer: float, amplitude_m: float, frequency_hz: float,
    radius_m: float = 0.1, length_m: float = 1.12, density_kg_m3: float = 998.0,
) -> float:  # fmt: skip
    """RMS sway force [N] on the held hull in the uniform flow G A omega sin(omega t)."""
    w = 2 * math.pi * frequency_hz
    u_m = transfer * amplitude_m * w
    kc = keulegan_carpenter(u_m, frequency_hz, 2 * radius_m)
    m = HullFlow.build(kind, radius_m, length_m, density_kg_m3, kc=kc)
    t = np.linspace(0.0, 1.0 / frequency_hz, 4001)
    u, du = u_m * np.sin(w * t), u_m * w * np.cos(w * t)
    f = m.flow_inertia_kg() * du + m.velocity_force(np.stack([-u, 0 * u], -1), length_m)[:, 0]
    return float(np.sqrt(np.mean(f[:-1] ** 2)))


def transfer_for_rms_force(kind: str, rms_n: float) -> float:
    """G whose largest held-hull RMS force over :data:`NOMINAL_RUNS` is ``rms_n`` [N]."""

    def excess(g: float) -> float:
        return max(held_rms_force_n(kind, g, a, f) for a, f in NOMINAL_RUNS) - rms_n

    return float(brentq(excess, 0.05, 20.0, xtol=1e-6))


def source_rms_force_n() -> float:
    """The source setting's largest held-hull RMS force with its G = 4.3 [N]."""
    return max(held_rms_force_n(SOURCE, SOURCE_TRANSFER, a, f) for a, f in NOMINAL_RUNS)


#: Sample rate of the held-hull force samples of the rule [Hz].
RULE_RATE_HZ = 50.0


def held_force_samples(
    spec: CampaignSpec, transfer: float, kind: str = MEASURED, seed: int = 24
) -> np.ndarray:
    """|F_y| [N] of the held, upright hull over the LLFF trials of ``spec`` (module docstring).

    Each trial's flow at each ring is :func:`pipeline.sim.wavegen.plate_flow` with the given
    transfer (turbulence drawn from ``seed``), sampled at :data:`RULE_RATE_HZ` from the flow's
    arrival plus the ramp to the plate stop; the force is the sum over the rings of the
    strip's pressure force for v = 0: v_rel = -U, dv_rel = -dU/dt (body y = world y, body z
    down).
    """
    tank = replace(spec.tank, transfer=transfer)
    rng = np.random.default_rng(seed)
    v = spec.vehicle
    out: list[np.ndarray] = []
    for tr in spec.trials:
        if tr.controller != "llff":
            continue
        t_rng = np.random.default_rng(rng.integers(2**63))
        start = max(arrival_time_s(tr.plate, tank, x) for x in RING_X_M) + tr.plate.ramp_s
        t = np.arange(start, tr.plate.t_off_s, 1.0 / RULE_RATE_HZ)
        total = np.zeros(t.size)
        for ring, x in zip(v.rings, RING_X_M, strict=True):
            u, du = flow_and_rate(plate_flow(tr.plate, tank, x, t_rng), t)
            body_u = np.stack([u[:, 0], -u[:, 1]], -1)
            body_du = np.stack([du[:, 0], -du[:, 1]], -1)
            m = ring_flow_model(kind, v, tank, tr.plate, x, ring.radius_m)
            f = m.pressure_force(-body_u, -body_du, body_du, ring.segment_length_m)
            total += f[:, 0]
        out.append(np.abs(total))
    return np.concatenate(out) if out else np.zeros(0)


def force_rule() -> tuple[float, float]:
    """(force [N], quantile [-]) of the packaged [transfer] rule."""
    d = data_section("transfer")
    return float(d["force_n"]), float(d["quantile"])


def transfer_for_force_rule(spec: CampaignSpec | None = None, kind: str = MEASURED) -> float:
    """G whose held-hull force quantile over ``spec`` (default campaign) meets the rule."""
    sp = default_campaign(1.0) if spec is None else spec
    force, q = force_rule()

    def excess(g: float) -> float:
        return float(np.quantile(held_force_samples(sp, g, kind), q)) - force

    return float(brentq(excess, 0.05, 20.0, xtol=1e-4))


def with_hydrodynamics(spec: CampaignSpec, hydrodynamics: str) -> CampaignSpec:
    """The campaign under a hydrodynamics setting, with the tank transfer and gains it implies.

    ``measured`` keeps the defaults (G = 0.991, linear-wave orbital ratios); ``source``
    restores the campaign as it was before the correction (G = 4.3, r_v = 0.55, the old
    attitude gains).
    """
    if hydrodynamics == MEASURED:
        return replace(spec, hydrodynamics=MEASURED)
    if hydrodynamics != SOURCE:
        raise ValueError(f"unknown hydrodynamics {hydrodynamics!r}")
    tank: TankGeometry = replace(
        spec.tank, transfer=SOURCE_TRANSFER, vertical_ratio=SOURCE_VERTICAL_RATIO
    )
    att: AttitudeModel = replace(
        spec.attitude, roll_gain=SOURCE_ROLL_GAIN, pitch_gain=SOURCE_PITCH_GAIN
    )
    return replace(spec, hydrodynamics=SOURCE, tank=tank, attitude=att)
