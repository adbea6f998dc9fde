"""How the control study's LLFF and adaptive lateral line sense the force (``[sensing]``).

``ideal``: the hull-flow model's module readings plus the study's noise, fitted directly
(:mod:`pipeline.sim.lateral_line`). ``estimator``: the same readings as a vehicle's ADC codes
through :class:`pipeline.online.OnlineEstimator` (:mod:`pipeline.sim.vehicle_sensor`,
docs/control-sim.md "Sensing"). This module holds the parameters only, so reading the
configuration imports no estimator.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

from pipeline.config import Processing
from pipeline.physics import hysteresis
from pipeline.sim.imperfections import load_imperfections

#: the two ways LLFF and the adaptive lateral line get their force
IDEAL, ESTIMATOR = "ideal", "estimator"
SENSING_MODES = (IDEAL, ESTIMATOR)


@dataclass(frozen=True)
class Sensing:
    """How LLFF and the adaptive lateral line sense the force (``[sensing]``).

    Attributes:
        mode: ``ideal`` (the model's readings plus the study's noise, fitted directly) or
            ``estimator`` (those readings as counts through :class:`OnlineEstimator`).
        slope_rel_se: relative standard error of a calibrated slope [-].
        offset_se_counts: standard error of a calibrated offset [counts].
        width_rel_se: relative standard error of a calibrated loop width [-].
        adc_noise_counts: the ring's rms ADC noise [counts] (docs/synth.md).
        module_noise_log_sd: log-normal spread of the per-module noise [-].
        loop_width_pa: nominal hysteresis loop width [Pa] (0: no hysteresis).
        width_spread: per-module factor range of the loop width [-].
        play_weight: weight b of the play model (H1) [-].
        processing: the estimator's processing settings (the manifest defaults).
    """

    mode: str = IDEAL
    slope_rel_se: float = 0.0
    offset_se_counts: float = 0.0
    width_rel_se: float = 0.0
    adc_noise_counts: float = 0.0
    module_noise_log_sd: float = 0.0
    loop_width_pa: float = 0.0
    width_spread: tuple[float, float] = (1.0, 1.0)
    play_weight: float = hysteresis.PLAY_WEIGHT
    processing: Processing = field(default_factory=Processing)

    @classmethod
    def tank(
        cls,
        mode: str,
        adc_noise_counts: float,
        slope_rel_se: float,
        offset_se_counts: float,
        width_rel_se: float,
    ) -> Sensing:
        """The example campaign's sensor (the loop widths, play weight and noise spread of
        ``pipeline/data/tank_imperfections.toml``) with the given ADC noise and calibration
        errors."""
        imp = load_imperfections()
        return cls(
            mode=mode,
            slope_rel_se=slope_rel_se,
            offset_se_counts=offset_se_counts,
            width_rel_se=width_rel_se,
            adc_noise_counts=adc_noise_counts,
            module_noise_log_sd=imp.module_noise_log_sd,
            loop_width_pa=imp.loop_width_pa,
            width_spread=imp.width_spread,
            play_weight=imp.play_weight,
        )

    def exact(self) -> Sensing:
        """The same sensor without noise, hysteresis or calibration errors (a test's
        reference: only the quantisation is left)."""
        return replace(
            self,
            slope_rel_se=0.0,
            offset_se_counts=0.0,
            width_rel_se=0.0,
            adc_noise_counts=0.0,
            loop_width_pa=0.0,
        )
