"""The metadata.yaml reader (pipeline/io/yaml_subset.py): documents built by an emitter written
here (block style, the subset) read back as built, and text outside the subset is one error
naming its line."""

from __future__ import annotations

import json
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.io.yaml_subset import YamlError, load

_PLAIN = st.from_regex(r"\A[A-Za-z_/][A-Za-z0-9_/.\-]{0,12}\Z").filter(
    lambda s: s not in {"true", "false", "null", "True", "False", "Null", "NULL", "TRUE", "FALSE"}
)
_SCALARS = (
    st.integers(-(2**63), 2**64)
    | st.booleans()
    | st.none()
    | _PLAIN
    | st.text(st.characters(codec="utf-8", exclude_categories=["Cs"]), max_size=12)
)
_DOCS = st.recursive(
    _SCALARS,
    lambda inner: (
        st.lists(inner, min_size=1, max_size=4)
        | st.dictionaries(_PLAIN, inner, min_size=1, max_size=4)
    ),
    max_leaves=20,
)


def _scalar(v: Any) -> str:
    if v is None:
        return "~"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    return json.dumps(v)  # a JSON string is a YAML double-quoted scalar


def _emit(v: Any, indent: int) -> list[str]:
    """Block-style YAML of ``v`` (a mapping or a sequence) at ``indent`` spaces."""
    pad = " " * indent
    out = []
    items = v.items() if isinstance(v, dict) else [(None, x) for x in v]
    for k, x in items:
        head = f"{pad}{k}:" if k is not None else f"{pad}-"
        if isinstance(x, dict | list):
            out.append(head)
            out += _emit(x, indent + 2)
        else:
            out.append(f"{head} {_scalar(x)}")
    return out


@settings(max_examples=200, deadline=None)
@given(doc=st.dictionaries(_PLAIN, _DOCS, min_size=1, max_size=5))
def test_block_documents_read_back_as_built(doc: dict[str, Any]) -> None:
    assert load("\n".join(_emit(doc, 0)) + "\n") == doc


def test_compact_sequences_flow_and_comments() -> None:
    text = (
        "# a comment\n---\na:\n- x: 1  # trailing\n  y: 'it''s'\n- [1, two, 3.5]\n"
        'b: {}\nc: []\nd: |\n  line one\n  line two\ne: "tab\\tq\\""\n'
    )
    assert load(text) == {
        "a": [{"x": 1, "y": "it's"}, [1, "two", 3.5]],
        "b": {},
        "c": [],
        "d": "line one\nline two",
        "e": 'tab\tq"',
    }


@pytest.mark.parametrize(
    ("text", "line"),
    [
        ("a: 1\na: 2\n", 2),  # duplicate key
        ("a:\n  b: 1\n   c: 2\n", 3),  # indentation
        ("a: [1, 2\n", 1),
        ("a: &anchor 1\n", 1),
        ("a: 1\nnot a mapping\n", 2),
        ('a: "open\n', 1),
        ("a:\n\t- 1\n", 2),
    ],
)
def test_text_outside_the_subset_is_an_error_naming_its_line(text: str, line: int) -> None:
    with pytest.raises(YamlError) as err:
        load(text)
    assert err.value.line == line and str(err.value).startswith(f"line {line}: ")
