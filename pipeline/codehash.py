"""The hash of the installed pipeline's source, so that outputs follow the code that wrote them.

``python -m pipeline.codehash`` prints :func:`source_hash` of the package folder. The Makefile
names a stamp file after it (``PROCESSED/.make/code-<hash>.stamp``) that every rule depends on:
a change of any source file, packaged data file or ``pyproject.toml`` gives a new stamp, newer
than every output, so ``make all`` rebuilds what the old code wrote instead of keeping it
silently. The provenance of every report records the same hash
(:func:`pipeline.io.provenance.versions`).

Standard library only: the Makefile runs it with the system Python before ``.venv`` exists.
"""

from __future__ import annotations

import hashlib
import sys
from pathlib import Path

#: The package folder whose source is hashed.
PACKAGE_DIR = Path(__file__).resolve().parent

#: File name endings that belong to the source (code and packaged data).
SOURCE_SUFFIXES = (".py", ".toml", ".json", ".csv", ".typed")


#: The lock file beside the package folder in a checkout (docs/install.md).
LOCK_NAME = "requirements.lock"


def lock_hash(root: Path = PACKAGE_DIR, length: int = 16) -> str:
    """The first ``length`` hex digits of the SHA-256 of the lock the environment was installed
    from (``requirements.lock`` beside ``root``), or ``"none"`` outside a checkout (a package
    installed into someone's own environment, from pyproject.toml's ranges)."""
    lock = root.parent / LOCK_NAME
    if not lock.is_file():
        return "none"
    return hashlib.sha256(lock.read_bytes()).hexdigest()[:length]


def source_files(root: Path = PACKAGE_DIR) -> list[Path]:
    """Every source file under ``root`` (caches excluded), sorted by relative path."""
    return sorted(
        p
        for p in root.rglob("*")
        if p.is_file() and p.suffix in SOURCE_SUFFIXES and "__pycache__" not in p.parts
    )


def source_hash(root: Path = PACKAGE_DIR, length: int = 16) -> str:
    """The first ``length`` hex digits of a SHA-256 over ``root``'s source files.

    Each file contributes its path relative to ``root`` and its bytes, so a rename, an added or
    a removed file changes the hash as well as an edit. ``pyproject.toml`` beside the package
    folder (the dependencies) and the lock beside it (``requirements.lock``, the exact versions
    :func:`lock_hash` names) are included when present.
    """
    h = hashlib.sha256()
    files = [(p.relative_to(root).as_posix(), p) for p in source_files(root)]
    for name in ("pyproject.toml", LOCK_NAME):
        extra = root.parent / name
        if extra.is_file():
            files.append((f"../{name}", extra))
    for rel, path in files:
        h.update(rel.encode("utf-8") + b"\0")
        h.update(path.read_bytes())
        h.update(b"\0")
    return h.hexdigest()[:length]


if __name__ == "__main__":
    root = Path(sys.argv[1]) if len(sys.argv) > 1 else PACKAGE_DIR
    print(source_hash(root))
