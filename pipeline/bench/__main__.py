"""``python -m pipeline.bench``: run every benchmark module, print ratios, write bench.md.

Each module of this package (other than this runner) defines ``run(workdir) -> list[Result]``.
Contender and baseline are measured in the same run, on the same machine and inputs.
"""

from __future__ import annotations

import dataclasses
import importlib
import json
import math
import os
import pkgutil
import subprocess
import sys
import tempfile
from pathlib import Path

import click

import pipeline.bench as bench_pkg
from pipeline.bench import Result
from pipeline.io.atomic import write_text


def _fmt(value: float, unit: str) -> str:
    if math.isnan(value):
        return "-"
    if unit == "s":
        return f"{value:.3f} s"
    return f"{value:.4g} {unit}"


def line(r: Result) -> str:
    """One printed line: contender, baseline and their ratio."""
    text = f"{r.name}: {r.contender} {_fmt(r.contender_value, r.unit)}"
    if r.baseline:
        text += f" vs {r.baseline} {_fmt(r.baseline_value, r.unit)} -> ratio {r.ratio:.1f}x"
    if r.note:
        text += f" ({r.note})"
    return text


def markdown(results: list[Result]) -> str:
    """The results as a Markdown table."""
    rows = [
        "# Benchmarks",
        "",
        "Measured by `make bench` here; each contender and its baseline in the same run.",
        "",
        "| benchmark | contender | value | baseline | value | ratio | note |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in results:
        ratio = f"{r.ratio:.1f}x" if r.baseline else ""
        base = _fmt(r.baseline_value, r.unit) if r.baseline else ""
        rows.append(
            f"| {r.name} | {r.contender} | {_fmt(r.contender_value, r.unit)} | {r.baseline} "
            f"| {base} | {ratio} | {r.note} |"
        )
    return "\n".join(rows) + "\n"


def run_module(name: str, env: dict[str, str] | None = None) -> list[Result]:
    """Run one benchmark module in a fresh process, so that no benchmark's memory or warm
    caches distort another's (peak RSS in particular).

    ``name`` is a module of this package, or a dotted module name importable in ``env``.
    """
    with tempfile.TemporaryDirectory(prefix=f"llpipe-bench-{name}-") as tmp:
        proc = subprocess.run(
            [sys.executable, "-m", "pipeline.bench", "--child", name, "--workdir", tmp],
            stdout=subprocess.PIPE,
            text=True,
            check=False,
            env=env,
        )
    if proc.returncode != 0:
        raise RuntimeError(f"exit status {proc.returncode}")
    return [Result(**json.loads(x)) for x in proc.stdout.splitlines() if x.startswith('{"name"')]


@click.command()
@click.option(
    "--reports",
    type=click.Path(path_type=Path),
    default=Path("reports"),
    show_default=True,
    help="Folder for bench.md.",
)
@click.option("--only", multiple=True, help="Run only these benchmark modules (repeatable).")
@click.option(
    "--long",
    "long_",
    is_flag=True,
    help="Also the long measurements (ingest peak RSS at 10 M messages, about 4 min); same as "
    "LLPIPE_BENCH_INGEST_10M=1.",
)
@click.option("--child", hidden=True, help="Internal: run one module, print JSON results.")
@click.option("--workdir", hidden=True, type=click.Path(path_type=Path))
def main(
    reports: Path, only: tuple[str, ...], long_: bool, child: str | None, workdir: Path | None
) -> None:
    """Run every benchmark, each in its own process, and write REPORTS/bench.md."""
    if long_:
        os.environ["LLPIPE_BENCH_INGEST_10M"] = "1"  # inherited by the child processes
    if child:
        module = importlib.import_module(child if "." in child else f"pipeline.bench.{child}")
        for r in module.run(workdir or Path(tempfile.mkdtemp())):
            click.echo(json.dumps(dataclasses.asdict(r)))
        return
    names = sorted(
        m.name
        for m in pkgutil.iter_modules(bench_pkg.__path__)
        if not m.name.startswith("_") and (not only or m.name in only)
    )
    results: list[Result] = []
    for name in names:
        click.echo(f"== {name}", err=True)
        try:
            out = run_module(name)
        except Exception as err:  # a failed benchmark is reported, the others still run
            click.echo(f"{name}: FAILED: {type(err).__name__}: {err}")
            continue
        for r in out:
            click.echo(line(r))
            sys.stdout.flush()
        results.extend(out)
    write_text(reports / "bench.md", markdown(results))
    click.echo(f"wrote {reports / 'bench.md'}", err=True)


if __name__ == "__main__":
    main()
