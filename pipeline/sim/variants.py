"""Campaigns drawn from the validation priors (``pipeline/data/validation_priors.toml``).

:func:`draw` turns a seed into a :class:`Variant`: the drawn parameters (for the coverage
table's deciles) and the :class:`pipeline.sim.spec.CampaignSpec` to simulate, a short campaign
of one calibration and the three low-disturbance trials of its round (docs/validation.md).
Everything random comes from ``numpy.random.default_rng([seed, 23])``, so a seed names a
member of the ensemble. The flow physics is not changed here: only the vehicle's rings, the
tank imperfections, the noise, failures and the message format the simulator already offers.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, replace
from importlib import resources
from typing import Any

import numpy as np

from pipeline.config import Vehicle
from pipeline.sim.hydro_setup import with_hydrodynamics
from pipeline.sim.imperfections import load_imperfections
from pipeline.sim.sensors import Failure
from pipeline.sim.spec import QUIET_S, CampaignSpec, default_campaign

#: trials of the short campaign (round 0 of the default campaign with one repeat)
TRIALS = ("passive-1", "pid-low-1", "llff-low-1")


def load_priors() -> dict[str, Any]:
    """The priors table (``pipeline/data/validation_priors.toml``)."""
    text = resources.files("pipeline").joinpath("data/validation_priors.toml").read_text("utf-8")
    out: dict[str, Any] = tomllib.loads(text)
    return out


def _sample(p: dict[str, Any], rng: np.random.Generator) -> Any:
    """One draw of a prior entry (its ``kind``: uniform, loguniform, integer, choice, fixed)."""
    kind = p["kind"]
    if kind == "uniform":
        return float(rng.uniform(p["low"], p["high"]))
    if kind == "loguniform":
        return float(math.exp(rng.uniform(math.log(p["low"]), math.log(p["high"]))))
    if kind == "integer":
        return int(rng.integers(p["low"], p["high"] + 1))
    if kind == "choice":
        return str(rng.choice(p["values"], p=p["p"]))
    if kind == "fixed":
        return p["value"]
    raise ValueError(f"validation_priors.toml: unknown kind {kind!r}")


@dataclass(frozen=True)
class Variant:
    """One member of the ensemble.

    Attributes:
        seed: the member's seed (also the ``llpipe synth`` seed of its logs).
        params: drawn parameters by name (numbers or labels), for the per-decile tables.
        spec: the campaign to simulate.
        encoding: ``json`` or ``ros2``.
        ring_format: ``counts`` or ``float32-pa``.
    """

    seed: int
    params: dict[str, float | str]
    spec: CampaignSpec
    encoding: str
    ring_format: str


def uneven_angles(n: int, jitter: float, rng: np.random.Generator) -> tuple[float, ...]:
    """``n`` azimuths [rad]: the even grid turned by a uniform angle, each moved by up to
    ``jitter`` of the spacing either way, sorted into [0, 2 pi)."""
    spacing = 2 * math.pi / n
    turn = rng.uniform(0.0, spacing)
    base = turn + spacing * np.arange(n) + jitter * spacing * rng.uniform(-1.0, 1.0, n)
    return tuple(float(a) for a in np.sort(np.mod(base, 2 * math.pi)))


def _rings(vehicle: Vehicle, n: list[int], jitter: float, rng: np.random.Generator) -> Vehicle:
    rings = tuple(
        replace(r, module_angles_rad=uneven_angles(k, jitter, rng))
        for r, k in zip(vehicle.rings, n, strict=True)
    )
    return replace(vehicle, rings=rings)


def draw(seed: int, priors: dict[str, Any] | None = None) -> Variant:
    """The ensemble member ``seed`` drawn from the priors (docs/validation.md)."""
    pri = load_priors() if priors is None else priors
    rng = np.random.default_rng([seed, 23])
    scale = float(pri["campaign"]["duration_scale"])
    kind = _sample(pri["sensors"]["kind"], rng)
    fmt = _sample(pri["units"]["ring_format"], rng)
    enc = "ros2" if fmt == "float32-pa" else _sample(pri["units"]["encoding"], rng)
    hydro = _sample(pri["flow"]["hydrodynamics"], rng)
    n = [_sample(pri["rings"]["n_modules"], rng) for _ in range(2)]
    jitter = _sample(pri["rings"]["azimuth_jitter"], rng)
    p: dict[str, float | str] = {
        "sensors": kind,
        "ring_format": fmt,
        "encoding": enc,
        "hydrodynamics": hydro,
        "n_modules_ring1": n[0],
        "n_modules_ring2": n[1],
        "azimuth_jitter": jitter,
    }
    for group, key in (
        ("clock", "offset_s"),
        ("clock", "drift_ppm"),
        ("hysteresis", "full_scale_span_pa"),
        ("holds", "stir_m_s_per_rad_s"),
        ("holds", "stir_decay_s"),
        ("drift", "zero_tc_per_k"),
        ("drift", "tank_ramp_k_per_s"),
        ("drift", "hysteresis_step_pa"),
        ("noise", "adc_counts"),
        ("noise", "module_noise_log_sd"),
    ):
        p[key] = _sample(pri[group][key], rng)
    fails = bool(rng.uniform() < float(_sample(pri["failures"]["probability"], rng)))
    f_kind = _sample(pri["failures"]["kind"], rng)
    f_frac = _sample(pri["failures"]["time_fraction"], rng)
    f_ring = int(rng.integers(0, 2))
    f_module = int(rng.integers(1, n[f_ring] + 1))
    p["failure"] = f_kind if fails else "none"
    # realistic for either kind (absolute members were drawn clean until 2026-12-24: the
    # simulator had no tank imperfections for absolute modules; validation_priors.toml)
    spec = default_campaign(scale, repeats=1, clean=False, sensors=kind)
    spec = with_hydrodynamics(spec, hydro)
    w_max = float(_sample(pri["hysteresis"]["width_fraction_max"], rng))
    if spec.imperfections is not None:
        # an absolute ring's modules take their width, noise and zero coefficient from their
        # data sheet (pipeline/sim/absolute.py), not from the span, width, zero-coefficient and
        # noise draws, which are still drawn so that every other draw stays the member's
        imp = replace(
            load_imperfections(),
            clock_offset_s=float(p["offset_s"]),
            clock_drift_ppm=float(p["drift_ppm"]),
            full_scale_span_pa=float(p["full_scale_span_pa"]),
            loop_width_fraction=w_max,
            width_spread=(0.0, 1.0),
            stir_m_s_per_rad_s=float(p["stir_m_s_per_rad_s"]),
            stir_decay_s=float(p["stir_decay_s"]),
            zero_tc_per_k=float(p["zero_tc_per_k"]),
            tank_ramp_k_per_s=float(p["tank_ramp_k_per_s"]),
            module_noise_log_sd=float(p["module_noise_log_sd"]),
        )
        spec = replace(spec, imperfections=imp)
    noise = replace(
        spec.noise,
        adc_counts=float(p["adc_counts"]),
        hysteresis_step_pa=float(p["hysteresis_step_pa"]),
    )
    trials = []
    for t in spec.trials:
        if t.name not in TRIALS:
            continue
        if fails and t.name == "llff-low-1":
            ring = spec.vehicle.rings[f_ring].name
            t_fail = QUIET_S + f_frac * (t.plate.t_off_s - QUIET_S)
            t = replace(t, failures=(Failure(ring, f_module, f_kind, t_fail),))
        trials.append(t)
    spec = replace(
        spec,
        name=f"validation-{seed}",
        vehicle=_rings(spec.vehicle, n, jitter, rng),
        calibrations=spec.calibrations[:1],
        trials=tuple(trials),
        noise=noise,
    )
    return Variant(seed, p, spec, enc, fmt)
