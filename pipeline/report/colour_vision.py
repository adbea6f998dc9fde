"""How a colour looks to a colour-blind reader, and how far apart two colours look.

- :func:`simulate`: the colour a dichromat sees (Machado, Oliveira & Fernandes 2009, the
  matrices of ``pipeline/data/colour_vision.toml``), applied in linear RGB.
- :func:`srgb_to_lab`: CIE L*a*b* (D65 white) of an sRGB colour (IEC 61966-2-1 transfer
  function, the sRGB-to-XYZ matrix of the same standard).
- :func:`delta_e_2000`: the CIEDE2000 colour difference (Sharma, Wu & Dalal, "The CIEDE2000
  color-difference formula: implementation notes, supplementary test data, and mathematical
  observations", Color Res. Appl. 30(1), 21-30, 2005, Eqs. 1-22). About 1 is just noticeable;
  figure colours that must be told apart at a glance want 10 or more.

Used by the palette test (tests/report/test_palette.py) on the palette of
:mod:`pipeline.report.style`.
"""

from __future__ import annotations

import math
import tomllib
from functools import cache
from importlib import resources

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]

#: The dichromacies of the data file.
KINDS = ("protanopia", "deuteranopia", "tritanopia")

#: sRGB (linear) to CIE XYZ, D65 (IEC 61966-2-1).
_RGB_TO_XYZ = np.array(
    [
        [0.4124564, 0.3575761, 0.1804375],
        [0.2126729, 0.7151522, 0.0721750],
        [0.0193339, 0.1191920, 0.9503041],
    ]
)
#: D65 reference white (X, Y, Z) with Y = 1.
_WHITE = _RGB_TO_XYZ @ np.ones(3)


@cache
def _matrices() -> dict[str, FloatArray]:
    path = resources.files("pipeline") / "data" / "colour_vision.toml"
    doc = tomllib.loads(path.read_text(encoding="utf-8"))
    return {k: np.asarray(doc[k]["matrix"], dtype=np.float64) for k in KINDS}


def hex_to_rgb(colour: str) -> FloatArray:
    """``"#rrggbb"`` as sRGB components in [0, 1]."""
    h = colour.lstrip("#")
    if len(h) != 6:
        raise ValueError(f"not a #rrggbb colour: {colour!r}")
    return np.array([int(h[i : i + 2], 16) / 255.0 for i in (0, 2, 4)])


def to_linear(rgb: FloatArray) -> FloatArray:
    """sRGB components [0, 1] to linear light (IEC 61966-2-1)."""
    rgb = np.asarray(rgb, dtype=np.float64)
    return np.where(rgb <= 0.04045, rgb / 12.92, ((rgb + 0.055) / 1.055) ** 2.4)


def from_linear(lin: FloatArray) -> FloatArray:
    """Linear light to sRGB components, clipped to [0, 1]."""
    lin = np.clip(np.asarray(lin, dtype=np.float64), 0.0, 1.0)
    return np.where(lin <= 0.0031308, 12.92 * lin, 1.055 * lin ** (1 / 2.4) - 0.055)


def simulate(rgb: FloatArray, kind: str) -> FloatArray:
    """The sRGB colour a reader with dichromacy ``kind`` sees for ``rgb`` (Machado et al.
    2009, severity 1)."""
    return from_linear(_matrices()[kind] @ to_linear(rgb))


def srgb_to_lab(rgb: FloatArray) -> FloatArray:
    """CIE L*a*b* (D65) of sRGB components [0, 1] (CIE 15:2004)."""
    xyz = _RGB_TO_XYZ @ to_linear(rgb) / _WHITE
    eps = (6 / 29) ** 3
    f = np.where(xyz > eps, np.cbrt(xyz), xyz / (3 * (6 / 29) ** 2) + 4 / 29)
    return np.array([116 * f[1] - 16, 500 * (f[0] - f[1]), 200 * (f[1] - f[2])])


def delta_e_2000(lab1: FloatArray, lab2: FloatArray) -> float:
    """CIEDE2000 difference of two L*a*b* colours (Sharma et al. 2005, Eqs. 1-22; k_L = k_C =
    k_H = 1)."""
    l1, a1, b1 = (float(x) for x in lab1)
    l2, a2, b2 = (float(x) for x in lab2)
    c_bar = (math.hypot(a1, b1) + math.hypot(a2, b2)) / 2
    g = 0.5 * (1 - math.sqrt(c_bar**7 / (c_bar**7 + 25.0**7)))
    a1p, a2p = (1 + g) * a1, (1 + g) * a2
    c1p, c2p = math.hypot(a1p, b1), math.hypot(a2p, b2)
    h1p = math.degrees(math.atan2(b1, a1p)) % 360 if c1p else 0.0
    h2p = math.degrees(math.atan2(b2, a2p)) % 360 if c2p else 0.0
    dlp, dcp = l2 - l1, c2p - c1p
    if c1p * c2p == 0:
        dhp = 0.0
    elif abs(h2p - h1p) <= 180:
        dhp = h2p - h1p
    else:
        dhp = h2p - h1p - 360 if h2p > h1p else h2p - h1p + 360
    d_hp = 2 * math.sqrt(c1p * c2p) * math.sin(math.radians(dhp / 2))
    lbp, cbp = (l1 + l2) / 2, (c1p + c2p) / 2
    if c1p * c2p == 0:
        hbp = h1p + h2p
    elif abs(h1p - h2p) <= 180:
        hbp = (h1p + h2p) / 2
    else:
        hbp = (h1p + h2p + 360) / 2 if h1p + h2p < 360 else (h1p + h2p - 360) / 2
    t = (
        1
        - 0.17 * math.cos(math.radians(hbp - 30))
        + 0.24 * math.cos(math.radians(2 * hbp))
        + 0.32 * math.cos(math.radians(3 * hbp + 6))
        - 0.20 * math.cos(math.radians(4 * hbp - 63))
    )
    d_theta = 30 * math.exp(-(((hbp - 275) / 25) ** 2))
    r_c = 2 * math.sqrt(cbp**7 / (cbp**7 + 25.0**7))
    s_l = 1 + 0.015 * (lbp - 50) ** 2 / math.sqrt(20 + (lbp - 50) ** 2)
    s_c = 1 + 0.045 * cbp
    s_h = 1 + 0.015 * cbp * t
    r_t = -math.sin(math.radians(2 * d_theta)) * r_c
    return math.sqrt(
        (dlp / s_l) ** 2 + (dcp / s_c) ** 2 + (d_hp / s_h) ** 2 + r_t * (dcp / s_c) * (d_hp / s_h)
    )


def seen_difference(c1: str, c2: str, kind: str | None = None) -> float:
    """CIEDE2000 between two ``#rrggbb`` colours as seen with normal vision (``kind`` None)
    or with the dichromacy ``kind``."""
    rgb1, rgb2 = hex_to_rgb(c1), hex_to_rgb(c2)
    if kind is not None:
        rgb1, rgb2 = simulate(rgb1, kind), simulate(rgb2, kind)
    return delta_e_2000(srgb_to_lab(rgb1), srgb_to_lab(rgb2))


def min_difference(colours: list[str], kind: str | None = None) -> float:
    """The smallest :func:`seen_difference` between any two of ``colours`` (inf for fewer
    than two)."""
    return min(
        (seen_difference(a, b, kind) for i, a in enumerate(colours) for b in colours[i + 1 :]),
        default=math.inf,
    )


def lab_to_srgb(lab: FloatArray) -> FloatArray:
    """sRGB components [0, 1] of a CIE L*a*b* (D65) colour, clipped to the gamut (the inverse
    of :func:`srgb_to_lab`)."""
    lum, a, b = (float(x) for x in lab)
    fy = (lum + 16) / 116
    f = np.array([fy + a / 500, fy, fy - b / 200])
    eps = 6 / 29
    xyz = np.where(f > eps, f**3, 3 * eps**2 * (f - 4 / 29)) * _WHITE
    return from_linear(np.linalg.solve(_RGB_TO_XYZ, xyz))


def rgb_to_hex(rgb: FloatArray) -> str:
    """sRGB components [0, 1] as ``"#rrggbb"``."""
    return "#" + "".join(f"{round(255 * float(x)):02x}" for x in np.clip(rgb, 0.0, 1.0))
