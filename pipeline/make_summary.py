"""The lines ``make all`` ends with: what was built and how long it took, the warnings left in
the sidecars, which calibrations need a look and why, and where the index is (docs/cli.md
"What make prints").

``python -m pipeline.make_summary --processed P --reports R`` reads what the recipes of the
current ``make`` left (:data:`pipeline.makeguard.BUILT_LOG`, :data:`pipeline.makeguard.STARTED`)
and the stages' sidecars; it writes nothing. Standard library only, no campaign needed.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import re
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any

from pipeline.makeguard import BUILT_LOG, STARTED
from pipeline.notices import counts, is_minor


def _read_json(path: Path) -> dict[str, Any] | None:
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) else None


def _duration(seconds: float) -> str:
    m, s = divmod(round(seconds), 60)
    return f"{m} min {s:02d} s" if m else f"{seconds:.1f} s"


def sidecar_warnings(processed: Path) -> list[str]:
    """Every warning the stages kept in their sidecars under ``processed``."""
    out: list[str] = []
    for p in sorted(processed.glob("ingest/*/ingest.json")):
        doc = _read_json(p) or {}
        out += [*doc.get("problems", []), *doc.get("warnings", [])]
    for pattern in ("calibration/*.json", "dynamic/*.offsets.json", "forces/*.forces.json"):
        for p in sorted(processed.glob(pattern)):
            out += (_read_json(p) or {}).get("warnings", [])
    return [w for w in out if isinstance(w, str)]


def calibration_lines(processed: Path, reports: Path) -> list[str]:
    """One line per calibration: how many modules its fit flags, and which flags; the drift
    against the previous calibration and its cost in newtons are judged on its page
    (docs/calibration.md), which the line names."""
    lines = []
    for p in sorted(processed.glob("calibration/*.json")):
        doc = _read_json(p)
        if doc is None or "sensors" not in doc:
            continue
        flagged = [s for s in doc["sensors"] if s.get("flags")]
        name = doc.get("calibration", p.stem)
        page = reports / "calibration" / f"{name}.html"
        where = f"; its page {page} weighs the drift since the previous calibration"
        where = where if page.is_file() else ""
        if not flagged:
            lines.append(f"calibration {name}: its fit flags no module{where}")
            continue
        why = Counter(re.split(r"[\d:(=]", f)[0].strip() for s in flagged for f in s["flags"])
        reasons = ", ".join(f"{k} x{n}" if n > 1 else k for k, n in why.most_common())
        lines.append(
            f"calibration {name}: its fit flags {len(flagged)} of {len(doc['sensors'])} modules "
            f"({reasons}){where}"
        )
    return lines


def _seconds(line: str) -> float:
    """The duration [s] of one :data:`BUILT_LOG` line (``stage  what  1.2 s``)."""
    return float(line.rsplit(None, 2)[-2])


def summary(processed: Path, reports: Path, now: float | None = None) -> list[str]:
    """The summary lines (module docstring)."""
    make_dir = processed / ".make"
    built: list[str] = []
    with contextlib.suppress(OSError):
        built = (make_dir / BUILT_LOG).read_text(encoding="utf-8").splitlines()
    started: float | None
    try:
        started = float((make_dir / STARTED).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        started = None
    failed = [b for b in built if "failed (exit" in b]
    stages = Counter(b.split()[0] for b in built if b.strip())
    lines = []
    if built:
        took = "" if started is None else f" in {_duration((now or time.time()) - started)}"
        per = ", ".join(f"{n} {s}" for s, n in stages.items())
        lines.append(f"built {len(built)} outputs{took} ({per})")
        slow = sorted((b for b in built if "failed" not in b), key=_seconds, reverse=True)
        lines.append("slowest: " + "; ".join(" ".join(b.split()) for b in slow[:3]))
    else:
        lines.append("everything was up to date")
    if failed:
        lines.append(f"{len(failed)} recipes failed: {'; '.join(f.split()[1] for f in failed)}")
    warnings = sidecar_warnings(processed)
    minor = Counter(counts(warnings))
    shown = len([w for w in warnings if not is_minor(w)])
    if warnings:
        top = "; ".join(f"{n} x '{k}'" for k, n in minor.most_common(2))
        lines.append(
            f"warnings: {shown} printed above, {sum(minor.values())} minor ones (at most 1 % of "
            f"a stream's samples, absent optional topics) kept in the sidecars"
            + (f", most often {top}" if top else "")
        )
    lines += calibration_lines(processed, reports)
    index = reports / "index.html"
    if index.is_file():
        lines.append(f"index: {index}")
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--processed", type=Path, required=True)
    parser.add_argument("--reports", type=Path, required=True)
    args = parser.parse_args(argv)
    lines = summary(args.processed, args.reports)
    if sys.stdout.isatty():  # clear the last progress line of the recipes
        lines[0] = f"\033[K{lines[0]}"
    for line in lines:
        print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
