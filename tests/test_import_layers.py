"""The package's layers import one way: stages -> estimation -> physics (issue 26).

- No stage imports another stage: a stage is a module of ``pipeline/stages`` or one of its
  packages (``pipeline/stages/ingest/``: ingest and its dry run, inspect); the algorithms they
  share live in ``pipeline/estimation``.
- The estimation core (``pipeline/estimation``) reads and writes no files: it imports no
  stage, command, report, simulator or ``pipeline.io`` module, except the in-memory tables of
  :data:`ESTIMATION_IO_ALLOWED`.
- Physics (``pipeline/physics``) imports neither the core nor anything above it.

Walks the syntax tree of every module, so imports inside functions, ``from pipeline import x``
and relative imports count too.
"""

from __future__ import annotations

import ast
from pathlib import Path

PIPELINE = Path(__file__).resolve().parents[1] / "pipeline"

#: (importing module, imported name) pairs the estimation core may take from ``pipeline.io``:
#: the in-memory column tables (no file access), and one reader that waits on another branch.
ESTIMATION_IO_ALLOWED = {
    ("pipeline.estimation.dynamic", "pipeline.io.contracts.Columns"),
    ("pipeline.estimation.dynamic", "pipeline.io.contracts.DynamicTable"),
    ("pipeline.estimation.dynamic", "pipeline.io.labels.Labels"),
    ("pipeline.estimation.forces", "pipeline.io.contracts.Columns"),
    ("pipeline.estimation.forces", "pipeline.io.contracts.DynamicTable"),
    ("pipeline.estimation.uncertainty", "pipeline.io.contracts.DynamicTable"),
    ("pipeline.estimation.latency", "pipeline.io.contracts.Columns"),
    ("pipeline.estimation.dynamic_chunked", "pipeline.io.contracts.Columns"),
    # pose_track reads pose.parquet for calibrate_timing, whose signature (an ingest folder)
    # another branch is editing; it moves to the calibrate stage once that has merged
    ("pipeline.estimation.latency", "pipeline.io.contracts.read_ingest_table"),
}

ABOVE_ESTIMATION = ("stages", "cli", "report", "sim", "online", "bench", "validation")


def module_name(path: Path, root: Path = PIPELINE) -> str:
    """Dotted name of a module file under ``root`` (a ``pipeline/`` folder)."""
    parts = list(path.relative_to(root.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imported(source: str, module: str, is_package: bool = False) -> list[str]:
    """Every ``pipeline`` name a module's source imports, as absolute dotted names: the module
    and, for ``from m import a``, ``m.a`` too (``a`` may be a submodule)."""
    package = module.split(".") if is_package else module.split(".")[:-1]
    found: list[str] = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            found.append(mod)
            found += [f"{mod}.{a.name}" for a in node.names]
    return [n for n in found if n == "pipeline" or n.startswith("pipeline.")]


def stage_of(name: str) -> str | None:
    """The stage a dotted name belongs to (``pipeline.stages.<stage>...``), else None."""
    parts = name.split(".")
    return parts[2] if len(parts) > 2 and parts[:2] == ["pipeline", "stages"] else None


def layer_of(name: str) -> str | None:
    parts = name.split(".")
    return parts[1] if len(parts) > 1 else None


def io_allowed(me: str, name: str) -> bool:
    """Whether :data:`ESTIMATION_IO_ALLOWED` lets ``me`` import ``name`` (or its module)."""
    return any(
        a == me and (n == name or n.startswith(name + ".")) for a, n in ESTIMATION_IO_ALLOWED
    )


def violations(root: Path = PIPELINE) -> list[str]:
    """One line per import under ``root`` that breaks a rule of the module docstring."""
    out: list[str] = []
    for path in sorted(root.rglob("*.py")):
        me = module_name(path, root)
        names = imported(path.read_text(encoding="utf-8"), me, path.name == "__init__.py")
        layer = layer_of(me)
        for n in names:
            to = layer_of(n)
            if layer == "stages":
                mine, theirs = stage_of(me), stage_of(n)
                if mine is not None and theirs is not None and theirs != mine:
                    out.append(f"{me} imports stage {n}")
            elif layer == "estimation":
                if to in ABOVE_ESTIMATION or (to == "io" and not io_allowed(me, n)):
                    out.append(f"{me} imports {n}")
            elif layer == "physics" and to in (*ABOVE_ESTIMATION, "estimation", "io"):
                out.append(f"{me} imports {n}")
    return out


def test_the_walk_finds_every_spelling() -> None:
    source = (
        "import pipeline.stages.forces\n"
        "def f():\n"
        "    from pipeline.stages.dynamic import run_dynamic\n"
        "    from pipeline import stages\n"
        "    from ..forces import compute\n"
        "from . import stats\n"
        "import numpy\n"
    )
    got = imported(source, "pipeline.stages.ingest", is_package=True)
    assert sorted(got) == sorted(
        [
            "pipeline.stages.forces",
            "pipeline.stages.dynamic",
            "pipeline.stages.dynamic.run_dynamic",
            "pipeline",
            "pipeline.stages",
            "pipeline.stages.forces",
            "pipeline.stages.forces.compute",
            "pipeline.stages.ingest",
            "pipeline.stages.ingest.stats",
        ]
    )
    assert stage_of("pipeline.stages.ingest.stats") == "ingest"
    assert stage_of("pipeline.stages") is None


def test_each_rule_catches_its_breach(tmp_path: Path) -> None:
    root = tmp_path / "pipeline"
    files = {
        "stages/flow.py": "def f():\n    from pipeline.stages.forces import run_forces\n",
        "stages/forces.py": "from pipeline.estimation import forces\n",
        "stages/ingest/inspect.py": "from pipeline.stages.ingest import stats\n",
        "stages/ingest/__init__.py": "from . import stats\n",
        "estimation/forces.py": "from pipeline.physics import fourier\n",
        "estimation/quiet.py": "from pipeline import io\n",
        "estimation/holds.py": "from pipeline.stages import calibrate\n",
        "physics/fourier.py": "from pipeline.estimation.forces import compute_forces\n",
    }
    for rel, text in files.items():
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text(text, encoding="utf-8")
    assert sorted(violations(root)) == [
        "pipeline.estimation.holds imports pipeline.stages",
        "pipeline.estimation.holds imports pipeline.stages.calibrate",
        "pipeline.estimation.quiet imports pipeline.io",
        "pipeline.physics.fourier imports pipeline.estimation.forces",
        "pipeline.physics.fourier imports pipeline.estimation.forces.compute_forces",
        "pipeline.stages.flow imports stage pipeline.stages.forces",
        "pipeline.stages.flow imports stage pipeline.stages.forces.run_forces",
    ]


def test_the_layers_import_one_way() -> None:
    assert len(list((PIPELINE / "estimation").glob("*.py"))) > 5
    assert violations() == []


def test_every_allowed_exception_is_still_needed() -> None:
    """An allowance nobody uses any more is removed (the list only shrinks)."""
    used = set()
    for path in sorted((PIPELINE / "estimation").glob("*.py")):
        me = module_name(path)
        for n in imported(path.read_text(encoding="utf-8"), me):
            if (me, n) in ESTIMATION_IO_ALLOWED:
                used.add((me, n))
    assert used == ESTIMATION_IO_ALLOWED
