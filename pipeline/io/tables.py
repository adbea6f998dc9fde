"""Tables as CSV (full precision, for machines) and Markdown (for people), written atomically."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from pipeline.io.atomic import write_text
from pipeline.io.numbers import column_scale, format_cell


def to_markdown(df: pd.DataFrame) -> str:
    """A GitHub-flavoured Markdown table of ``df``, its numbers by the page rules
    (:mod:`pipeline.io.numbers`: significant figures, round-off zeros, time stamps to the
    ms; a missing value is an empty cell)."""
    cols = [str(c) for c in df.columns]
    scales = [column_scale(df.iloc[:, j].tolist()) for j in range(df.shape[1])]
    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join("---" for _ in cols) + "|"]
    for row in df.itertuples(index=False):
        cells = (format_cell(v, scales[j], missing="") for j, v in enumerate(row))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_table(df: pd.DataFrame, base: str | Path) -> list[Path]:
    """Write ``<base>.csv`` (full precision) and ``<base>.md`` (for people) atomically."""
    base = Path(base)
    csv = write_text(base.with_suffix(".csv"), df.to_csv(index=False, lineterminator="\n"))
    md = write_text(base.with_suffix(".md"), to_markdown(df))
    return [csv, md]
