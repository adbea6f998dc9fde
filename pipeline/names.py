"""The one rule for every manifest name that becomes part of a file or folder name.

Campaign, ring, calibration and trial names, and the name of every log (its file name without
``.mcap``), end up in output paths (``pipeline/layout.py``):
``PROCESSED/ingest/<log>/<ring>.parquet``, ``PROCESSED/calibration/<calibration>.json``,
``PROCESSED/dynamic/<trial>.parquet``, ``REPORTS/tables/robustness_<trial>_<ring>.csv`` and so
on. A name is *safe* (docs/manifest.md
"Names") when it

- is 1 to :data:`MAX_LENGTH` characters of ASCII letters, digits, ``-``, ``_`` and ``.``;
- starts with a letter, a digit or ``_`` (a leading ``.`` hides the file, a leading ``-``
  reads as a command-line option);
- holds no ``..`` (so it is never a parent-folder step, nor one inside a longer name).

It then holds no path separator, is never absolute, ``.`` or ``..``, and every character means
the same on every file system. Within each kind (rings, calibrations, trials, logs) no two
names may be equal after case folding, so two outputs cannot share a file on a
case-insensitive file system (macOS, Windows). A ring may not be called like one of the ingest
folder's other tables (``pose``, ``plate``, ...), which sit beside the ring tables.

Stdlib only: ``make``'s rule generator loads the manifest without numpy.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterable
from typing import TYPE_CHECKING

from pipeline.errors import ConfigError

if TYPE_CHECKING:
    from pipeline.config import Campaign

#: Longest name: the longest derived file name, its atomic temporary's prefix and random tail
#: included, stays far below the 255 bytes a file name may have.
MAX_LENGTH = 64
#: The safe names; ``..`` is refused separately.
SAFE = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]*")
_CHAR = re.compile(r"[A-Za-z0-9_.-]")
#: The rule in words, quoted by every refusal.
RULE = (
    f"a name is 1-{MAX_LENGTH} ASCII letters, digits, '-', '_' or '.', starting with a letter, "
    "a digit or '_', without '..'"
)


def problem(name: str) -> str | None:
    """Why ``name`` is not a safe name (None when it is one)."""
    if not name:
        return "is empty"
    if len(name) > MAX_LENGTH:
        return f"is {len(name)} characters long"
    if ".." in name:
        return "contains '..'"
    if SAFE.fullmatch(name) is None:
        bad = next((c for c in name if _CHAR.fullmatch(c) is None), None)
        return f"contains {bad!r}" if bad is not None else f"starts with {name[0]!r}"
    return None


def check(file: str, key: str, name: str, what: str = "name") -> None:
    """Raise :class:`ConfigError` ``<file>: <key>: <what> <name!r> <problem>; <rule>`` unless
    ``name`` is safe."""
    why = problem(name)
    if why is not None:
        raise ConfigError(f"{file}: {key}: {what} {name!r} {why}; {RULE}")


def check_unique(file: str, kind: str, keyed: Iterable[tuple[str, str]]) -> None:
    """Refuse two names of one ``kind`` that are equal after case folding.

    Args:
        file: the manifest's file name (for the message).
        kind: ``ring``, ``calibration``, ``trial`` or ``log``.
        keyed: (key path, name) pairs in manifest order.
    """
    seen: dict[str, tuple[str, str]] = {}
    for key, name in keyed:
        first = seen.setdefault(name.casefold(), (key, name))
        if first[0] != key:
            raise ConfigError(
                f"{file}: {key}: {kind} name {name!r} equals {first[1]!r} ({first[0]}) after "
                "case folding; names of one kind must differ in more than case"
            )


def check_campaign(file: str, campaign: Campaign) -> None:
    """Apply the rule to every name of a loaded manifest (``pipeline.config.load_campaign``).

    Key paths are those of the manifest (``trial[3].name``, ``vehicle.rings[0].name``); a log's
    name is reported at its ``log`` key.

    Raises:
        ConfigError: the first name that breaks the rule, naming the file, the key, the name
            and the rule.
    """
    from pipeline.layout import INGEST_TABLES

    check(file, "name", campaign.name)
    rings = [(f"vehicle.rings[{i}].name", r.name) for i, r in enumerate(campaign.vehicle.rings)]
    cals = [(f"calibration[{i}].name", c.name) for i, c in enumerate(campaign.calibrations)]
    trials = [(f"trial[{i}].name", t.name) for i, t in enumerate(campaign.trials)]
    for kind, keyed in (("ring", rings), ("calibration", cals), ("trial", trials)):
        for key, name in keyed:
            check(file, key, name)
        check_unique(file, kind, keyed)
    reserved = {t.casefold() for t in INGEST_TABLES}
    for key, name in rings:
        if name.casefold() in reserved:
            raise ConfigError(
                f"{file}: {key}: ring name {name!r} is taken by the ingest table of that name "
                f"(reserved: {', '.join(INGEST_TABLES)})"
            )
    logs: dict[str, tuple[str, str]] = {}  # one entry per distinct log file
    entries = [(f"calibration[{i}].log", c.log) for i, c in enumerate(campaign.calibrations)]
    entries += [(f"trial[{i}].log", t.log) for i, t in enumerate(campaign.trials)]
    for key, path in entries:
        logs.setdefault(os.path.normpath(path), (key, campaign.log_name(path)))
    for key, name in logs.values():
        check(file, key, name, "log name")
    check_unique(file, "log", logs.values())
