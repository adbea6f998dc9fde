"""The layers run one way: no module of ``pipeline/stages`` imports ``pipeline.report``.

Report code sits on top (it draws what the stages wrote); a stage that imports it pulls
matplotlib into the hot path and ties a computation to its figure. Walks the syntax tree of
every stage module, so imports inside functions and ``from pipeline import report`` count too.
"""

from __future__ import annotations

import ast
from pathlib import Path

STAGES = Path(__file__).resolve().parents[2] / "pipeline" / "stages"


def report_imports(source: str) -> list[str]:
    """The ``pipeline.report`` imports of a module's source, as written (any depth)."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found += [a.name for a in node.names if a.name.startswith("pipeline.report")]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            if node.module == "pipeline.report" or node.module.startswith("pipeline.report."):
                found.append(node.module)
            elif node.module == "pipeline":
                found += [f"pipeline.{a.name}" for a in node.names if a.name == "report"]
        elif isinstance(node, ast.ImportFrom) and node.level > 0:
            name = node.module or ""
            if node.level >= 2 and (name == "report" or name.startswith("report.")):
                found.append("." * node.level + name)
    return found


def test_the_walk_finds_every_spelling() -> None:
    source = (
        "import pipeline.report.style\n"
        "def f():\n"
        "    from pipeline.report.trial_figures import plot\n"
        "    from pipeline import report\n"
        "    from ..report import index\n"
        "from pipeline.reporting import x\n"
        "from pipeline import layout\n"
    )
    assert report_imports(source) == [
        "pipeline.report.style",
        "pipeline.report.trial_figures",
        "pipeline.report",
        "..report",
    ]


def test_no_stage_imports_report() -> None:
    files = sorted(STAGES.rglob("*.py"))
    assert len(files) > 5
    offenders = {
        str(p.relative_to(STAGES)): hits
        for p in files
        if (hits := report_imports(p.read_text(encoding="utf-8")))
    }
    assert not offenders, offenders
