"""A small reader for the YAML that ``ros2 bag record`` writes (a rosbag2 ``metadata.yaml``).

Not a YAML implementation: block mappings (``key: value``, ``key:`` with a more-indented
block), block sequences (``- item``, ``- key: value`` starting a mapping), flow ``[a, b]`` /
``{}`` of plain scalars, plain, single- and double-quoted scalars, block scalars (``|``,
``>``, kept as text), comments and a ``---`` start. Scalars are int, float, bool, null or str
(YAML 1.2 core schema). Anything else raises :class:`YamlError` with its line number, so a
file outside the subset is one clear error, never a wrong value. PyYAML is not a dependency
of the package for this one file (docs/ingest.md "rosbag2 directories").
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

_INT = re.compile(r"^[-+]?(0|[1-9][0-9]*)$")
_FLOAT = re.compile(r"^[-+]?(\.[0-9]+|[0-9]+(\.[0-9]*)?)([eE][-+]?[0-9]+)?$")
_KEY = re.compile(r"^(?P<key>\"(?:[^\"\\]|\\.)*\"|'(?:[^']|'')*'|[^\s#'\"\[\]{},][^#]*?)\s*:(\s|$)")


class YamlError(ValueError):
    """The text is outside the subset this reader understands (``line`` is 1-based)."""

    def __init__(self, line: int, what: str) -> None:
        super().__init__(f"line {line}: {what}")
        self.line = line


@dataclass(frozen=True)
class _Line:
    no: int  # 1-based
    indent: int
    text: str  # without the indent and without a trailing comment


def _strip_comment(s: str) -> str:
    """``s`` without a ``#`` comment outside quotes."""
    quote = ""
    i = 0
    while i < len(s):
        c = s[i]
        if quote:
            if c == "\\" and quote == '"':
                i += 1
            elif c == quote:
                quote = ""
        elif c in "'\"" and (i == 0 or s[i - 1] in " \t:-[{,"):
            quote = c
        elif c == "#" and (i == 0 or s[i - 1] in " \t"):
            return s[:i].rstrip()
        i += 1
    return s.rstrip()


def _lines(text: str) -> list[_Line]:
    out = []
    for no, raw in enumerate(text.splitlines(), 1):
        if "\t" in raw[: len(raw) - len(raw.lstrip())]:
            raise YamlError(no, "a tab in the indentation")
        body = _strip_comment(raw)
        if not body.strip() or body.strip() in ("---", "..."):
            continue
        stripped = body.lstrip(" ")
        out.append(_Line(no, len(body) - len(stripped), stripped))
    return out


def scalar(s: str, no: int = 0) -> Any:
    """One scalar (plain, quoted or a flow ``[...]`` / ``{}``)."""
    s = s.strip()
    if s.startswith('"'):
        if len(s) < 2 or not s.endswith('"'):
            raise YamlError(no, "unterminated double-quoted string")
        body = s[1:-1]
        try:
            text = body.encode("latin-1", "backslashreplace").decode("unicode_escape")
            # a pair of \u surrogate escapes (as JSON writes them) is one character
            return text.encode("utf-16", "surrogatepass").decode("utf-16")
        except UnicodeError as err:
            raise YamlError(no, f"bad escape in a string: {err}") from None
    if s.startswith("'"):
        if len(s) < 2 or not s.endswith("'"):
            raise YamlError(no, "unterminated single-quoted string")
        return s[1:-1].replace("''", "'")
    if s.startswith("["):
        if not s.endswith("]"):
            raise YamlError(no, "a flow sequence must end on its line")
        inner = s[1:-1].strip()
        return [scalar(x, no) for x in inner.split(",")] if inner else []
    if s.startswith("{"):
        if s.replace(" ", "") != "{}":
            raise YamlError(no, "only the empty flow mapping {} is read")
        return {}
    if s in ("", "~", "null", "Null", "NULL"):
        return None
    if s in ("true", "True", "TRUE"):
        return True
    if s in ("false", "False", "FALSE"):
        return False
    if _INT.match(s):
        return int(s)
    if _FLOAT.match(s):
        return float(s)
    if s[0] in "&*!|>%@`":
        raise YamlError(no, f"unsupported YAML construct {s[:12]!r}")
    return s


def _key(text: str, no: int) -> tuple[str, str] | None:
    """(key, rest) of a ``key: rest`` line, or None when the line is no mapping entry."""
    m = _KEY.match(text)
    if m is None:
        return None
    k = m.group("key").strip()
    key = scalar(k, no) if k[0] in "'\"" else k
    return str(key), text[m.end() :].strip()


class _Parser:
    def __init__(self, text: str) -> None:
        self.lines = _lines(text)
        self.i = 0

    def block(self, indent: int) -> Any:
        """The block starting at the current line, whose lines are indented ``indent``."""
        if self.i >= len(self.lines):
            return None
        first = self.lines[self.i]
        if first.text == "-" or first.text.startswith("- "):
            return self._sequence(first.indent)
        return self._mapping(first.indent)

    def _value(self, rest: str, parent: int, no: int) -> Any:
        """The value after ``key:`` or ``-``: inline, a block scalar, or a nested block."""
        if rest in ("|", ">", "|-", ">-", "|+", ">+"):
            parts = []
            while self.i < len(self.lines) and self.lines[self.i].indent > parent:
                parts.append(self.lines[self.i].text)
                self.i += 1
            return ("\n" if rest[0] == "|" else " ").join(parts)
        if rest:
            return scalar(rest, no)
        if self.i < len(self.lines):
            nxt = self.lines[self.i]
            is_seq = nxt.text == "-" or nxt.text.startswith("- ")
            if nxt.indent > parent or (is_seq and nxt.indent == parent):
                return self.block(nxt.indent)
        return None

    def _mapping(self, indent: int) -> dict[str, Any]:
        out: dict[str, Any] = {}
        while self.i < len(self.lines):
            ln = self.lines[self.i]
            if ln.indent < indent:
                break
            if ln.indent > indent:
                raise YamlError(ln.no, "unexpected indentation")
            kv = _key(ln.text, ln.no)
            if kv is None:
                raise YamlError(ln.no, f"expected 'key: value', got {ln.text[:40]!r}")
            key, rest = kv
            if key in out:
                raise YamlError(ln.no, f"duplicate key {key!r}")
            self.i += 1
            out[key] = self._value(rest, indent, ln.no)
        return out

    def _sequence(self, indent: int) -> list[Any]:
        out: list[Any] = []
        while self.i < len(self.lines):
            ln = self.lines[self.i]
            if ln.indent < indent:
                break
            if ln.indent > indent or not (ln.text == "-" or ln.text.startswith("- ")):
                if ln.indent == indent:
                    break  # the mapping this sequence is a value of goes on
                raise YamlError(ln.no, "unexpected indentation")
            rest = ln.text[1:].strip()
            if rest and _key(rest, ln.no) is not None:  # "- key: value ..." starts a mapping
                self.lines[self.i] = _Line(ln.no, indent + 1 + (len(ln.text) - 1 - len(rest)), rest)
                out.append(self._mapping(self.lines[self.i].indent))
            else:
                self.i += 1
                out.append(self._value(rest, indent, ln.no))
        return out


def load(text: str) -> Any:
    """The document in ``text`` (dicts, lists and scalars).

    Raises:
        YamlError: the text is outside the subset (module docstring), with its line.
    """
    p = _Parser(text)
    doc = p.block(0)
    if p.i < len(p.lines):
        ln = p.lines[p.i]
        raise YamlError(ln.no, f"unexpected {ln.text[:40]!r}")
    return doc
