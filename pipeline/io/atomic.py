"""Atomic outputs: nothing half-written is ever left behind.

Every file is written to a temporary sibling and renamed into place; a folder is built as a
temporary sibling folder and renamed at the end. On any error the temporary is removed, and so
are the parent folders that were created for it (a failed stage leaves no empty folders).
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, TypeVar

T = TypeVar("T")

_UMASK = os.umask(0)
os.umask(_UMASK)


def _make_parents(folder: Path) -> list[Path]:
    """Create ``folder`` and its missing ancestors; return the ones created, outermost first."""
    missing: list[Path] = []
    p = folder
    while not p.exists() and p != p.parent:
        missing.append(p)
        p = p.parent
    folder.mkdir(parents=True, exist_ok=True)
    return missing[::-1]


def _remove_created(created: list[Path]) -> None:
    """Remove folders made by :func:`_make_parents` again, innermost first, if still empty."""
    for p in reversed(created):
        try:
            p.rmdir()
        except OSError:  # not empty (another writer used it) or already gone
            return


def _retry_if_parent_vanished(folder: Path, make: Callable[[], T]) -> T:
    """``make()``, once more after re-creating ``folder`` if a failing parallel writer has just
    removed it (:func:`_remove_created`)."""
    try:
        return make()
    except FileNotFoundError:
        folder.mkdir(parents=True, exist_ok=True)
        return make()


@contextlib.contextmanager
def atomic_path(target: str | Path, suffix: str = "") -> Iterator[Path]:
    """Yield a temporary path beside ``target``; rename it onto ``target`` on success.

    The temporary keeps ``target``'s suffix (or ``suffix``) so writers that look at the
    extension (matplotlib, pyarrow) behave.
    """
    target = Path(target)
    created = _make_parents(target.parent)
    fd, tmp = _retry_if_parent_vanished(
        target.parent,
        lambda: tempfile.mkstemp(
            prefix=f".{target.name}.", suffix=suffix or target.suffix, dir=target.parent
        ),
    )
    os.close(fd)
    tmp_path = Path(tmp)
    os.chmod(tmp_path, 0o666 & ~_UMASK)  # mkstemp creates 0600; outputs get the usual mode
    try:
        yield tmp_path
        os.replace(tmp_path, target)
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        _remove_created(created)
        raise


@contextlib.contextmanager
def atomic_dir(target: str | Path) -> Iterator[Path]:
    """Yield a temporary folder beside ``target``; on success it replaces ``target`` whole."""
    target = Path(target)
    created = _make_parents(target.parent)
    tmp = Path(
        _retry_if_parent_vanished(
            target.parent, lambda: tempfile.mkdtemp(prefix=f".{target.name}.", dir=target.parent)
        )
    )
    os.chmod(tmp, 0o777 & ~_UMASK)
    try:
        yield tmp
        if target.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{target.name}.old.", dir=target.parent))
            os.replace(target, old / "x")
            os.replace(tmp, target)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, target)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        _remove_created(created)
        raise


def write_text(target: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) atomically to ``target``."""
    with atomic_path(target) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(target)


def write_bytes(target: str | Path, data: bytes) -> Path:
    """Write ``data`` atomically to ``target``."""
    with atomic_path(target) as tmp:
        tmp.write_bytes(data)
    return Path(target)


def write_json(target: str | Path, obj: Any) -> Path:
    """Write ``obj`` as indented, key-sorted JSON (deterministic bytes) atomically."""
    return write_text(target, json.dumps(obj, indent=2, sort_keys=True, allow_nan=False) + "\n")
