"""How numbers are written for people: one set of rules for every HTML page and Markdown table.

Exact values stay in the machine tables (CSV, Parquet, JSON); what a person reads follows these
rules (docs/reports.md "Numbers on pages"):

- **Significant figures**: a float is written with at most :data:`SIG_FIGS` significant figures
  (``0.9991633810041194`` -> ``0.9992``, ``6.892407593`` -> ``6.892``); integers (counts,
  sample numbers) are written in full.
- **Zeros by construction**: a float whose magnitude is below :data:`ZERO_REL` times the largest
  magnitude of its column (a round-off residue such as ``2.728e-15`` next to numbers of order
  one) is written ``0``; so is one below :data:`ZERO_ABS` on its own.
- **Angles** are computed from their exact definition by :func:`degrees` (the float error of
  ``k pi / n`` in radians is dropped), so ``29.999999999999996`` never appears, not even in a CSV.
- **Timestamps** (ISO 8601 UTC) are written to the millisecond at most
  (``2019-03-01T10:04:25.000000001Z`` -> ``2019-03-01T10:04:25.000Z``).
- A missing value (NaN, None) is written ``–`` on a page and left empty in Markdown.

:data:`TABLE_CSS` is the one table style of the HTML pages: a wide table scrolls sideways inside
the page with its first column kept in view.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Sequence

#: Significant figures of a float on a page or in a Markdown table.
SIG_FIGS = 4
#: A float below this share of its column's largest magnitude is a round-off zero.
ZERO_REL = 1e-9
#: A float below this magnitude is a zero whatever its column (float64 residue of order-one sums).
ZERO_ABS = 1e-12
#: Decimals of an angle in degrees: float64 radians carry about 1e-14 deg of error, so rounding
#: to 1e-9 deg drops only that error.
ANGLE_DECIMALS = 9
#: The dash of a missing value on an HTML page.
MISSING = "–"

_ISO = re.compile(r"^(\d{4}-\d{2}-\d{2}T\d{2}:\d{2}:\d{2})(?:\.(\d+))?(Z|[+-]\d{2}:\d{2})$")
_INT = re.compile(r"^[+-]?\d+$")

TABLE_CSS = (
    "table{border-collapse:collapse;font-size:.85rem;margin:.6rem 0;display:block;"
    "overflow-x:auto;max-width:100%}"
    "td,th{border:1px solid #ddd;padding:.2rem .45rem;text-align:right;white-space:nowrap}"
    "th{background:#f5f5f5}"
    "td:first-child,th:first-child{position:sticky;left:0;background:#fff;text-align:left;"
    "box-shadow:1px 0 0 #ddd}"
    "th:first-child{background:#f5f5f5}"
)


def degrees(rad: float) -> float:
    """An angle in degrees from radians, without the float residue of the conversion.

    ``degrees(math.pi / 6)`` is ``30.0`` (``math.degrees`` gives ``29.999999999999996``).
    """
    return round(math.degrees(rad), ANGLE_DECIMALS) + 0.0  # + 0.0: no "-0.0"


def column_scale(values: Iterable[object]) -> float:
    """The largest finite float magnitude of a column (0 when it has none)."""
    mags: list[float] = []
    for v in values:
        if _is_float(v):
            x = float(v)  # type: ignore[arg-type]
            if math.isfinite(x):
                mags.append(abs(x))
    return max(mags, default=0.0)


def _is_float(v: object) -> bool:
    return isinstance(v, float) or (hasattr(v, "dtype") and getattr(v.dtype, "kind", "") == "f")


def format_float(v: float, scale: float = 0.0, sig: int = SIG_FIGS, missing: str = MISSING) -> str:
    """``v`` to ``sig`` significant figures; ``0`` when it is a round-off zero of its column.

    Args:
        v: the value.
        scale: the largest magnitude of the value's column (:func:`column_scale`); 0 for a
            value on its own.
        sig: significant figures.
        missing: the text of a NaN.
    """
    if not math.isfinite(v):
        return missing if math.isnan(v) else ("∞" if v > 0 else "−∞")
    if abs(v) < ZERO_ABS or abs(v) < ZERO_REL * scale:
        return "0"
    text = f"{v:.{sig}g}"
    if "e" in text:
        mant, exp = text.split("e")
        text = f"{mant}e{int(exp)}"
    return text


def format_timestamp(text: str) -> str:
    """An ISO 8601 time stamp cut to the millisecond; any other text unchanged."""
    m = _ISO.match(text.strip())
    if m is None:
        return text
    frac = ((m.group(2) or "") + "000")[:3]
    return f"{m.group(1)}.{frac}{m.group(3)}"


def format_cell(v: object, scale: float = 0.0, missing: str = MISSING) -> str:
    """One table cell for people: floats by :func:`format_float`, time stamps by
    :func:`format_timestamp`, numeric text as the number it is, integers and text as they are."""
    if v is None:
        return missing
    if isinstance(v, bool):
        return str(v)
    if _is_float(v):
        return format_float(float(v), scale, missing=missing)  # type: ignore[arg-type]
    if isinstance(v, str):
        s = v.strip()
        if not s:
            return ""
        if _INT.match(s):
            return s
        try:
            x = float(s)
        except ValueError:
            return format_timestamp(s)
        return format_float(x, scale, missing=missing)
    return str(v)


def text_scale(cells: Sequence[str]) -> float:
    """:func:`column_scale` of a column of CSV text (integers and words ignored)."""
    out: list[float] = []
    for c in cells:
        if _INT.match(c.strip()):
            continue
        try:
            out.append(float(c))
        except ValueError:
            continue
    return column_scale(out)


_NUMBER = re.compile(r"^[+\-−]?(\d*)\.?(\d*)(?:[eE][+\-]?\d+)?$")


def significant_digits(token: str) -> int:
    """Significant figures of a written number (``"0.0012"`` 2, ``"1.200"`` 4, ``"3e-5"`` 1).

    Leading zeros do not count; trailing zeros after a decimal point do. An integer without a
    decimal point counts its digits without trailing zeros (``"1200"`` 2)."""
    m = _NUMBER.match(token.strip())
    if m is None:
        raise ValueError(f"not a number: {token!r}")
    whole, frac = m.group(1), m.group(2)
    digits = (whole + frac).lstrip("0")
    if "." not in token and "e" not in token.lower():
        digits = digits.rstrip("0")
    return len(digits)


def format_spec(v: object, spec: str, scale: float = 0.0) -> str:
    """``v`` with the format ``spec`` (``".4f"``, ``"+.2f"``), capped at :data:`SIG_FIGS`
    significant figures and with round-off zeros written ``0`` (:func:`format_float`)."""
    if v is None or not isinstance(v, int | float) or isinstance(v, bool):
        return MISSING if v is None else str(v)
    x = float(v)
    if not math.isfinite(x):
        return format_float(x)
    if abs(x) < ZERO_ABS or abs(x) < ZERO_REL * scale:
        return "0"
    text = format(v, spec)
    if significant_digits(text.replace("−", "-")) > SIG_FIGS:
        text = format_float(x)
        if "+" in spec and x >= 0:
            text = "+" + text
    return text


#: A written decimal number (with a point or an exponent) standing on its own in a text; version
#: strings (3.11.2), hashes and time stamps are not numbers of this kind.
_DECIMAL = re.compile(r"(?<![\w.:\-])[-+−]?\d*\.\d+(?:e[-+]?\d+)?(?![\w.:])|(?<![\w.])\d+e[-+]?\d+")


def decimals_in(text: str) -> list[str]:
    """Every decimal number in the visible text of an HTML page or a Markdown file (not in
    ``<code>`` spans, styles or embedded images: file names, hashes, settings)."""
    text = re.sub(r"<(style|script)[^>]*>.*?</\1>", " ", text, flags=re.S)
    text = re.sub(r"<code>.*?</code>", " ", text, flags=re.S)
    text = re.sub(r"data:image/[^\"'\s]+", " ", text)
    text = re.sub(r"<[^>]+>", " ", text)
    return _DECIMAL.findall(text)


def over_precise(text: str, sig: int = SIG_FIGS) -> list[str]:
    """The decimal numbers of a page with more than ``sig`` significant figures (the check of
    the rule above, run by the tests on every page)."""
    return [t for t in decimals_in(text) if significant_digits(t) > sig]
