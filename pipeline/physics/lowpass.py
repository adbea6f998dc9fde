"""Optional zero-phase low-pass of the dynamic pressure (docs/dynamic-forces.md "Low-pass").

A Butterworth low-pass of order :data:`ORDER` (cutoff f_c [Hz], second-order sections) run
forward and backward (``scipy.signal.sosfiltfilt``): zero phase, magnitude response

    |H(f)|^2 = 1 / (1 + (f / f_c)^(2 n)),  n = ORDER,

i.e. -6 dB at f_c, and white noise of variance sigma^2 sampled at f_s leaves with variance

    sigma_f^2 = sigma^2 g,  g = (2 f_c / f_s) int_0^inf (1 + x^(2 n))^-2 dx   (:func:`noise_gain`)

It runs per module on each contiguous stretch of valid samples (a run of ``ok`` samples without
a time gap above :data:`GAP_FACTOR` sampling intervals), so a failure or a gap never smears into
its neighbours; a stretch no longer than the filter's pad length (:func:`pad_length`, 15 samples
for order 4) is left unfiltered. Samples that are not ``ok`` (and NaN) are returned unchanged.
``scipy.signal`` is imported only when a filter is built, so a stage without one starts fast.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

#: Butterworth order n: the forward-backward pass squares the magnitude response, 12 n dB per
#: octave above f_c (48 dB for n = 4), flat to within 1e-3 below 0.42 f_c.
ORDER = 4

#: A time step above this many median sampling intervals ends a stretch.
GAP_FACTOR = 1.5


def sos(cutoff_hz: float, fs_hz: float) -> FloatArray:
    """Second-order sections of the Butterworth low-pass (order :data:`ORDER`).

    Raises:
        ValueError: ``cutoff_hz`` not positive, or not below the Nyquist frequency fs/2 [Hz].
    """
    nyquist = 0.5 * fs_hz
    if not cutoff_hz > 0:
        raise ValueError(f"must be positive, got {cutoff_hz!r} Hz")
    if not cutoff_hz < nyquist:
        raise ValueError(
            f"{cutoff_hz:g} Hz is not below the Nyquist frequency {nyquist:g} Hz "
            f"of the {fs_hz:g} Hz pressure samples"
        )
    from scipy import signal

    out: FloatArray = signal.butter(ORDER, cutoff_hz, btype="low", output="sos", fs=fs_hz)
    return out


def pad_length(sections: FloatArray) -> int:
    """The pad length ``sosfiltfilt`` uses by default: a stretch must be longer than this."""
    n = sections.shape[0]
    zeros = min(int((sections[:, 2] == 0).sum()), int((sections[:, 5] == 0).sum()))
    return int(3 * (2 * n + 1 - zeros))


def noise_gain(cutoff_hz: float, fs_hz: float, order: int = ORDER) -> float:
    """Variance ratio g of white noise through the forward-backward filter (module docstring).

    int_0^inf (1 + x^(2n))^-2 dx = (1 - 1/(2n)) pi / (2n sin(pi / (2n))) (Beta function).
    """
    m = 2 * order
    integral = (1 - 1 / m) * math.pi / (m * math.sin(math.pi / m))
    return 2 * cutoff_hz / fs_hz * integral


def stretches(ok: BoolArray, t_ns: npt.NDArray[np.int64]) -> list[tuple[int, int]]:
    """Half-open index ranges [i, j) of contiguous ``ok`` samples without a time gap."""
    if ok.size == 0:
        return []
    breaks = ~ok
    if t_ns.size > 1:
        dt = np.diff(t_ns)
        gap = dt > GAP_FACTOR * float(np.median(dt))
    else:
        gap = np.zeros(0, dtype=bool)
    out: list[tuple[int, int]] = []
    start: int | None = None
    for i in range(ok.size):
        if breaks[i]:
            if start is not None:
                out.append((start, i))
            start = None
            continue
        if start is not None and gap[i - 1]:
            out.append((start, i))
            start = None
        if start is None:
            start = i
    if start is not None:
        out.append((start, ok.size))
    return out


def lowpass(
    values: FloatArray, ok: BoolArray, t_ns: npt.NDArray[np.int64], cutoff_hz: float
) -> FloatArray:
    """Zero-phase low-pass of each column of ``values`` (T, K) [Pa] over its valid stretches.

    Args:
        values: readings, shape (T, K) or (T,) [Pa].
        ok: samples to filter, same shape (NaN values count as not ok).
        t_ns: sample times, shape (T,) [ns]; f_s = 1 / median step.
        cutoff_hz: f_c [Hz], below f_s / 2.

    Returns:
        A new array: filtered where ``ok`` (stretches longer than :func:`pad_length`), the
        input elsewhere.

    Raises:
        ValueError: a cutoff that is not positive or not below the Nyquist frequency.
    """
    from scipy import signal

    v = np.array(values, dtype=np.float64)
    one_d = v.ndim == 1
    v2 = v[:, None] if one_d else v
    ok2 = (np.asarray(ok, dtype=bool).reshape(v2.shape)) & np.isfinite(v2)
    if t_ns.size < 2:
        return v
    fs = 1e9 / float(np.median(np.diff(t_ns)))
    sections = sos(cutoff_hz, fs)
    pad = pad_length(sections)
    for k in range(v2.shape[1]):
        for i, j in stretches(ok2[:, k], t_ns):
            if j - i > pad:
                v2[i:j, k] = signal.sosfiltfilt(sections, v2[i:j, k])
    return v2[:, 0] if one_d else v2
