"""Which warnings a person must read, and which are only counted (docs/cli.md "Warnings").

A stage's warnings are one line each. Printed one by one they bury the one that matters under
benign edge effects repeated for every log (a few pressure samples at a log's ends outside
the pose stream, an optional topic a calibration log does not carry). So:

* a warning is *minor* when it says "A of B" samples with ``A / B <= MINOR_FRACTION``
  (1 %, :func:`fraction`), or that an optional topic is absent; minor warnings are kept in
  the stage's sidecar with their counts (:func:`counts`) and not printed;
* every other warning is printed, one line per kind (:func:`kind`: the text with its numbers
  and quoted names taken out), the first of them in full, with how many more of that kind
  there were.

Standard library only: the make summary (:mod:`pipeline.make_summary`) uses it too.
"""

from __future__ import annotations

import re
from collections import Counter
from collections.abc import Iterable

#: Largest share of a stream's samples that a warning may concern and still be minor.
MINOR_FRACTION = 0.01

_OF = re.compile(r"\b(\d+) of (\d+)\b")
#: a number standing on its own: not the digits of a name such as ``ring2`` or ``cal-1``
_NUMBER = re.compile(r"(?<![\w/.-])[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?(?![\w])")
_QUOTED = re.compile(r"'[^']*'")
_ABSENT = re.compile(r"optional topic \S+ \(\w+\) is absent")


def fraction(message: str) -> float | None:
    """The share A / B of the first "A of B" in ``message`` (None when there is none)."""
    m = _OF.search(message)
    if m is None or int(m.group(2)) == 0:
        return None
    return int(m.group(1)) / int(m.group(2))


def is_minor(message: str) -> bool:
    """True for a warning that is counted but not printed (module docstring)."""
    if _ABSENT.search(message):
        return True
    f = fraction(message)
    return f is not None and f <= MINOR_FRACTION


def kind(message: str) -> str:
    """The kind of a warning: its text with its numbers as ``#`` (not the digits of a name:
    ``ring1`` and ``ring2`` are two kinds, modules 3 and 5 of a ring one) and quoted names as
    ``'…'``, and the log it names first (``log.mcap: ``) left out."""
    text = message.split(": ", 1)[1] if re.match(r"^\S+\.mcap: ", message) else message
    return _NUMBER.sub("#", _QUOTED.sub("'…'", text))


def counts(messages: Iterable[str]) -> dict[str, int]:
    """``{kind: number of warnings}`` of the minor ones among ``messages``, sorted by kind."""
    c = Counter(kind(m) for m in messages if is_minor(m))
    return dict(sorted(c.items()))


def to_print(messages: Iterable[str]) -> list[str]:
    """The lines to print of ``messages``: the first of each kind that is not minor, with
    ``(and N more like it)`` when the kind repeats; in the order the kinds first appear."""
    first: dict[str, str] = {}
    n: Counter[str] = Counter()
    for m in messages:
        if is_minor(m):
            continue
        k = kind(m)
        first.setdefault(k, m)
        n[k] += 1
    return [m if n[k] == 1 else f"{m} (and {n[k] - 1} more like it)" for k, m in first.items()]
