"""The control study's lateral line as a vehicle has it: counts through the online estimator.

With ``mode = "estimator"`` (``[sensing]`` of ``pipeline/data/control_sim.toml``,
docs/control-sim.md "Sensing"), each LLFF and adaptive-lateral-line cell carries a simulated
vehicle's electronics and its own :class:`pipeline.online.OnlineEstimator`. At every control
update the module pressures the ideal sensor would use, dP [Pa] (the hull-flow field plus the
study's noise of ``noise x mean |dP|``), become ADC codes with the example campaign's sensor
model (:mod:`pipeline.sim.sensors`, docs/synth.md "Tank imperfections"):

    m = H[dP + dP_static]                     (play model H1, the module's loop width)
    counts = round(clamp(offset + slope m + n_k xi))                              [counts]

(``dP_static`` the level hull's hydrostatic reading,
:func:`pipeline.physics.hydrostatics.ring_static_reading`; ``n_k`` the module's ADC noise).
The estimator is built from a calibration whose slopes, offsets and loop widths carry a
calibration's errors, drawn from its stated standard errors (``slope_rel_se``,
``offset_se_counts``, ``width_rel_se``): it converts the codes back to Pa, compensates the
play, removes the static reading and the quiet-window offset and fits the ring forces (the
offline stages' code in causal form, docs/online.md). It zeroes on a quiet pre-roll
(``processing.quiet_min_duration_s`` of the hull at rest in still water, before the flow
starts), so its force is valid from the first control update. LLFF feeds forward the vehicle
F_y it returns; a sample the estimator marks invalid holds the last valid force (0 before the
first). The estimator runs at the control rate, one sample per update.

Random numbers: a cell's electronics, loop widths, per-module noise levels, calibration errors
and ADC noise come from ``default_rng([seed, SENSING_STREAM])``, so every cell of a seed sees the
same vehicle and the same ADC noise (common random numbers, as for the study's other draws).
The online estimator is per vehicle and not vectorised: these cells run in a Python loop at each
control update (``make bench`` measures the cost, pipeline/bench/control.py).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import numpy.typing as npt

from pipeline.config import Campaign, Processing, Ring, Topics, Vehicle
from pipeline.estimation.dynamic import Corrections, SensorCalibration
from pipeline.estimation.uncertainty import CalibrationErrors
from pipeline.online import OnlineEstimator
from pipeline.physics import hysteresis
from pipeline.physics.hydrostatics import ring_static_reading
from pipeline.physics.sensor import counts_from_dp, quantise
from pipeline.sim.sensing import Sensing
from pipeline.sim.sensors import TABLE2_OFFSETS, TABLE2_SLOPES, RingElectronics, plausible_ring

FloatArray = npt.NDArray[np.float64]

#: second element of the sensing generator's seed, [seed, SENSING_STREAM] (issue 26)
SENSING_STREAM = 26
#: body-frame gravity direction of the level hull (FRD: gravity along body +z)
LEVEL_G_B = (0.0, 0.0, 1.0)


def study_campaign(vehicle: Vehicle, processing: Processing) -> Campaign:
    """The campaign the control study's estimators are built from: its vehicle, no logs."""
    return Campaign(
        name="control-sim",
        manifest_path=Path("control_sim.toml"),
        raw_dir=Path("."),
        vehicle=vehicle,
        topics=Topics("/pose", "/plate", "/controller", "/events"),
        processing=processing,
        calibrations=(),
    )


def _electronics(rings: tuple[Ring, ...], rng: np.random.Generator) -> list[RingElectronics]:
    """Ring 1 of six modules: Supp. Table 2 (as the example campaign); the others plausible."""
    out = []
    for i, ring in enumerate(rings):
        if i == 0 and ring.n_modules == len(TABLE2_SLOPES):
            out.append(RingElectronics(TABLE2_SLOPES, TABLE2_OFFSETS, 0.0))
        else:
            out.append(plausible_ring(rng, ring.n_modules, 0.0))
    return out


class VehicleSensor:
    """One simulated vehicle's rings and the online estimator it runs.

    Args:
        vehicle: the study's vehicle (rings, radius, density, ADC bits).
        sensing: the sensor and calibration-error parameters.
        seed: the cell's seed (the draws of :data:`SENSING_STREAM`).
        rate_hz: the sample (= control) rate [Hz].
    """

    def __init__(self, vehicle: Vehicle, sensing: Sensing, seed: int, rate_hz: float) -> None:
        self.vehicle = vehicle
        self.sensing = sensing
        self.rate_hz = float(rate_hz)
        rng = np.random.default_rng([seed, SENSING_STREAM])
        rings = vehicle.rings
        el = _electronics(rings, rng)
        s = sensing
        self.slope = [np.asarray(e.slope_counts_per_pa) for e in el]
        self.offset = [np.asarray(e.offset_counts) for e in el]
        self.width = [s.loop_width_pa * rng.uniform(*s.width_spread, r.n_modules) for r in rings]
        self.noise = [
            s.adc_noise_counts * np.exp(rng.normal(0.0, s.module_noise_log_sd, r.n_modules))
            for r in rings
        ]
        g_b = np.asarray(LEVEL_G_B)[None, :]
        self.static = [ring_static_reading(g_b, None, r, vehicle)[0] for r in rings]
        self._half = [hysteresis.half_width(w, s.play_weight) for w in self.width]
        self._play: list[FloatArray] | None = None
        calibration: dict[tuple[str, int], SensorCalibration] = {}
        widths: dict[tuple[str, int], float] = {}
        rel_se: dict[tuple[str, int], float] = {}
        width_se: dict[tuple[str, int], tuple[float, float]] = {}
        for r, ring in enumerate(rings):
            xi = rng.standard_normal((3, ring.n_modules))
            for k in range(ring.n_modules):
                key = (ring.name, k + 1)
                calibration[key] = SensorCalibration(
                    float(self.slope[r][k] * (1.0 + s.slope_rel_se * xi[0, k])),
                    float(self.offset[r][k] + s.offset_se_counts * xi[1, k]),
                    False,
                )
                w_hat = float(max(self.width[r][k] * (1.0 + s.width_rel_se * xi[2, k]), 0.0))
                widths[key] = w_hat
                rel_se[key] = s.slope_rel_se
                width_se[key] = (w_hat, s.width_rel_se * w_hat)
        self.calibration = calibration
        corrections = Corrections(widths_pa=widths, play_weight=s.play_weight, drift="none")
        errors = CalibrationErrors(slope_rel_se=rel_se, hysteresis_width=width_se)
        self.estimator = OnlineEstimator(
            study_campaign(vehicle, s.processing),
            calibration,
            corrections,
            errors,
            sample_rate_hz=self.rate_hz,
        )
        self._rng = rng
        self._g_b = np.asarray(LEVEL_G_B)
        self._k0 = 0
        self.last_valid_n = 0.0
        self.n_invalid = 0

    def counts(self, dp_pa: FloatArray) -> list[FloatArray]:
        """ADC codes of every ring for module pressures ``dp_pa`` (R, K) [Pa] (one sample)."""
        rings = self.vehicle.rings
        x = [
            np.asarray(dp_pa[r, : ring.n_modules]) + self.static[r] for r, ring in enumerate(rings)
        ]
        if self._play is None:  # relaxed start (docs/synth.md): the play sits on x(0)
            self._play = [xr.copy() for xr in x]
        out = []
        b = self.sensing.play_weight
        for r, ring in enumerate(rings):
            # the play (H2) one sample on, then the reading (H1): hysteresis.reading in
            # streaming form (a test checks the two agree on a random history)
            p = np.minimum(x[r] + self._half[r], np.maximum(x[r] - self._half[r], self._play[r]))
            self._play[r] = p
            m = x[r] + b * (p - x[r])
            ideal = counts_from_dp(m, self.slope[r], self.offset[r])
            noisy = ideal + self._rng.standard_normal(ring.n_modules) * self.noise[r]
            out.append(quantise(noisy, ring.adc_bits))
        return out

    def pre_roll(self, dp_rest_pa: FloatArray) -> None:
        """Zero the estimator: the hull at rest in still water (module pressures
        ``dp_rest_pa`` (R, K), 0 for a hull held in still water) for the quiet window."""
        n = int(np.ceil(self.sensing.processing.quiet_min_duration_s * self.rate_hz)) + 1
        for i in range(n):
            self._update(i, dp_rest_pa)
        self._k0 = n
        self.n_invalid = 0  # the zeroing samples have no force by design

    def _update(self, i: int, dp_pa: FloatArray) -> float:
        t_ns = int(round(i * 1e9 / self.rate_hz))
        e = self.estimator.update(t_ns, self.counts(dp_pa), self._g_b)
        if e.valid:
            self.last_valid_n = float(e.fy_n)
        else:
            self.n_invalid += 1
        return self.last_valid_n

    def force(self, k: int, dp_pa: FloatArray) -> float:
        """The vehicle F_y [N] the estimator returns at control update ``k`` for module
        pressures ``dp_pa`` (R, K) [Pa]; the last valid force where the sample is invalid."""
        return self._update(self._k0 + k, dp_pa)
