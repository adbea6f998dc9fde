"""A ring's per-sample Fourier fit with the campaign's settings, and the mode count its
samples are mostly fitted with: the one place the ``forces`` computation, its budget and its
chunked first pass take them from (docs/dynamic-forces.md 2, S(23)).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from pipeline.config import Processing, Ring
from pipeline.physics.fourier import BatchFit, batch_fit


def ring_fit(
    ring: Ring,
    processing: Processing,
    dp: npt.NDArray[np.float64],
    valid: npt.NDArray[np.bool_],
) -> BatchFit:
    """The pseudo-inverse fit of ``dp`` (T, K) [Pa] per validity pattern of ``valid`` (T, K)
    with the ring's geometry and the campaign's ``fourier_modes``, ``min_modules`` and
    ``mode_rule`` (an a_0 column for absolute rings): S(23),
    :func:`pipeline.physics.fourier.batch_fit`."""
    return batch_fit(
        dp,
        valid,
        ring.gamma,
        ring.port_separation_rad,
        processing.fourier_modes,
        processing.min_modules,
        mode_rule=processing.mode_rule,
        absolute=ring.absolute,
    )


def fitted_modes(fit: BatchFit, weights: npt.ArrayLike | None = None) -> int:
    """The number of modes most samples of ``fit`` are fitted with (each sample counted with
    its ``weights``, default 1: a pattern's sample count when ``fit`` is a fit of distinct
    patterns); samples without a fit (0 modes) do not count; 0 when no sample has a fit.
    The visibility of the unmodelled field (U6) is taken at this count."""
    tally = np.bincount(fit.n_modes, weights=weights, minlength=1)
    tally[0] = 0
    return int(tally.argmax()) if tally[1:].any() else 0
