"""Field paths into decoded messages: ``data``, ``pressure_pa``, ``readings[].value``.

A path is dot-separated field names; a name ending in ``[]`` is an array whose elements the
rest of the path is applied to, one by one (``readings[].value`` is the list of the ``value``
of every element of ``readings``). The same path works on a JSON object (dict keys) and on a
ROS 2 message decoded by ``mcap_ros2`` (attributes), so one ``[topics.fields]`` mapping
(docs/manifest.md) serves both encodings.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\[\])?$")


class FieldPathError(Exception):
    """A path does not lead to a value in a message (``what`` says which part is missing)."""


@dataclass(frozen=True)
class FieldPath:
    """A parsed field path.

    Attributes:
        text: the path as written in the manifest.
        parts: ``(name, is_array)`` per segment.
    """

    text: str
    parts: tuple[tuple[str, bool], ...]

    @property
    def has_array(self) -> bool:
        """True when a segment iterates an array (``[]``)."""
        return any(a for _, a in self.parts)


def parse(text: str) -> FieldPath:
    """Parse ``a.b[].c``.

    Raises:
        ValueError: an empty segment or a character outside ``[A-Za-z0-9_]`` (plain words).
    """
    segs = text.split(".")
    parts = []
    for s in segs:
        if not _NAME.match(s):
            raise ValueError(
                f"{text!r} is not a field path (names of letters, digits and _, joined by '.', "
                "an array segment ending in '[]')"
            )
        parts.append((s.removesuffix("[]"), s.endswith("[]")))
    return FieldPath(text, tuple(parts))


def _child(obj: Any, name: str) -> Any:
    if isinstance(obj, dict):
        if name in obj:
            return obj[name]
        raise FieldPathError(f"field {name!r} missing")
    try:
        return getattr(obj, name)
    except AttributeError:
        raise FieldPathError(f"field {name!r} missing") from None


def get(obj: Any, path: FieldPath) -> Any:
    """The value at ``path`` in one message (a list where a segment is an array).

    Raises:
        FieldPathError: a field is missing or an array segment is not a sequence.
    """
    return _get(obj, path.parts)


def _get(obj: Any, parts: Sequence[tuple[str, bool]]) -> Any:
    cur = obj
    for i, (name, is_array) in enumerate(parts):
        cur = _child(cur, name)
        if is_array:
            if isinstance(cur, str | bytes | dict) or not isinstance(cur, Sequence):
                raise FieldPathError(f"field {name!r} is not an array")
            rest = parts[i + 1 :]
            return [_get(x, rest) for x in cur] if rest else list(cur)
    return cur
