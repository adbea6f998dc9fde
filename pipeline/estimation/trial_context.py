"""What a whole trial decides for each of its parts: the quantities ``forces`` takes from the
entire trial, computed once (a first pass over the table) when it works through the trial in
chunks (:mod:`pipeline.stages.forces`), so that every chunk uses the trial's value rather than
its own.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class TrialContext:
    """Trial-wide values of the forces computation.

    Attributes:
        period_ns: median spacing of the first ring's (reference) sample times [ns]: the
            "one sample period" of the time base (docs/dynamic-forces.md 2, time base).
        ring_dt_s: per ring (manifest order), the median spacing of its own samples [s]
            (the model-error moving mean's length in samples, U6).
        n_fit: per ring, the number of modes most of its samples are fitted with (the
            visibility of the unmodelled field, U6).
        ring_jitter_s: per ring, the rms jitter of its stamps from the histogram of all its
            spacings [s] (U9, :func:`pipeline.physics.uncertainty.stamp_jitter_s`; empty:
            each part's own).
    """

    period_ns: float
    ring_dt_s: tuple[float, ...]
    n_fit: tuple[int, ...]
    ring_jitter_s: tuple[float, ...] = ()
