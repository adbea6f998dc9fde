"""tests/schedule_order.py's order of the xdist work units names units that exist: a renamed file or
group would silently fall back to the end of the queue."""

from __future__ import annotations

from pathlib import Path

from schedule_order import COSTLIEST

REPO = Path(__file__).resolve().parents[1]


def test_every_costliest_unit_is_a_file_or_a_named_group() -> None:
    sources = "\n".join(p.read_text(encoding="utf-8") for p in (REPO / "tests").rglob("test_*.py"))
    assert len(set(COSTLIEST)) == len(COSTLIEST)
    for unit in COSTLIEST:
        if unit.endswith(".py"):
            assert (REPO / unit).is_file(), unit
            # a file whose tests name a group of their own is not a unit: the group is
            assert "xdist_group(" not in (REPO / unit).read_text(encoding="utf-8"), unit
        elif f'xdist_group("{unit}")' not in sources:
            # a group a test names: xdist_group("<unit>"), or xdist_group(f"<prefix>-{param}")
            prefix, _, param = unit.rpartition("-")
            assert f'xdist_group(f"{prefix}-' in sources and f'"{param}"' in sources, unit
