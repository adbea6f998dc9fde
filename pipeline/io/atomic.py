"""Atomic outputs: nothing half-written is ever left behind.

Every file is written to a temporary sibling and renamed into place; a folder is built as a
temporary sibling folder and renamed at the end. On any error the temporary is removed, and so
are the parent folders that were created for it (a failed stage leaves no empty folders).

A writer killed outright (SIGKILL, a power cut) cannot clean up, so every temporary is named
``.<target name>.llpipe-tmp.<pid>.<random>[suffix]``: hidden, never an output's name, and
carrying the writer's process id. The next write of the same target removes the temporaries
of writers that are no longer alive (:func:`sweep_siblings`), and ``make`` sweeps whole
output trees before it runs (``python3 pipeline/io/atomic.py --sweep DIR...``, stdlib only).
Limitation: the liveness test is by process id on this machine; a folder written from two
machines at once (a network share) must not be swept while the other machine writes.

A write that fails for want of room or permission (``ENOSPC``, ``EFBIG``, ``EDQUOT``,
``EROFS``, ``EACCES``, ``EPERM``) raises :class:`pipeline.errors.OutputError` naming the
target; the previous output, if any, is untouched.

Confinement (defence in depth against names that would leave the output folders, issue 30):
inside :func:`confined`, every write of this module resolves its target (symbolic links and
``..`` followed, the file itself not; a write into a staging folder, :func:`staging`, where
it will land) and raises :class:`~pipeline.errors.OutputError` before
touching anything when the target is not inside one of the folders the command was given, or
lies inside a folder it must never write to (the campaign's raw folder). Every ``llpipe``
command that writes runs its stage inside one (``pipeline.cli.writes_inside``).
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import re
import shutil
import sys
import tempfile
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any, TypeVar

try:
    from pipeline.errors import OutputError
except ImportError:  # run as a script by make (python3 pipeline/io/atomic.py --sweep)

    class OutputError(Exception):  # type: ignore[no-redef]
        """Stand-in when run without the package."""


T = TypeVar("T")

#: marks a temporary of this module; followed by the writer's process id
TMP_TAG = ".llpipe-tmp."
_TMP_RE = re.compile(r"^\..*\.llpipe-tmp\.(\d+)\.")
#: errors that mean "the output cannot be written here", reported as OutputError
_OUTPUT_ERRNOS = {errno.ENOSPC, errno.EFBIG, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EPERM}
_OUTPUT_WORDS = (
    "No space left",
    "File too large",
    "Disk quota",
    "Read-only file system",
    "Permission denied",
)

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


def _alive(pid: int) -> bool:
    """Whether process ``pid`` is running on this machine (a zombie counts as dead)."""
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:  # Linux: a killed process not yet reaped is a zombie ("Z"), dead for our purpose
        stat = Path(f"/proc/{pid}/stat").read_text()
        return stat[stat.rfind(")") + 2 :][:1] not in ("Z", "X")
    except OSError:
        return True


def is_stale(name: str) -> bool:
    """Whether ``name`` is a temporary of this module whose writer is no longer alive."""
    m = _TMP_RE.match(name)
    return m is not None and not _alive(int(m.group(1)))


def _remove(p: Path) -> None:
    if p.is_dir() and not p.is_symlink():
        shutil.rmtree(p, ignore_errors=True)
    else:
        p.unlink(missing_ok=True)


def sweep_siblings(target: Path) -> int:
    """Remove stale temporaries of ``target`` (same folder, same name); return how many."""
    n = 0
    with contextlib.suppress(OSError):
        for p in target.parent.glob(f".{glob_escape(target.name)}{TMP_TAG}*"):
            if is_stale(p.name):
                _remove(p)
                n += 1
    return n


def glob_escape(name: str) -> str:
    """``name`` with glob metacharacters escaped."""
    return re.sub(r"([*?\[])", r"[\1]", name)


def sweep(roots: Iterable[str | Path]) -> list[Path]:
    """Remove every stale temporary below ``roots`` (missing roots are skipped); return them."""
    removed: list[Path] = []
    for root in roots:
        for folder, dirs, files in os.walk(root):
            for name in list(dirs) + files:
                if is_stale(name):
                    p = Path(folder) / name
                    _remove(p)
                    removed.append(p)
            dirs[:] = [d for d in dirs if (Path(folder) / d).exists()]
    return removed


#: the confinements in force (innermost last): (folders to write in, folders never to write in)
_CONFINED: list[tuple[tuple[Path, ...], tuple[Path, ...]]] = []
#: the temporary folder of each open :func:`atomic_dir` -> its target (resolved): a write into
#: the temporary is judged where it will land, in the target
_STAND_INS: dict[Path, Path] = {}


def landing(path: str | Path) -> Path:
    """Where a write to ``path`` lands: its folder resolved, its own name kept (a symbolic link
    as the target itself is replaced, not followed, by :func:`os.replace`)."""
    path = Path(path)
    if path.name in ("", ".", ".."):
        return Path(os.path.realpath(path))
    return Path(os.path.realpath(path.parent)) / path.name


def within(path: Path, folder: Path) -> bool:
    """Whether resolved ``path`` is resolved ``folder`` or lies below it."""
    return path == folder or folder in path.parents


def check_confined(target: str | Path) -> None:
    """Raise :class:`OutputError` if ``target`` breaks a confinement of :func:`confined`."""
    target = Path(target)
    real = landing(target)
    for tmp, final in _STAND_INS.items():
        if within(real, tmp):
            real = final / real.relative_to(tmp)
    for inside, never in _CONFINED:
        if inside and not any(within(real, f) for f in inside):
            where = " or ".join(str(f) for f in inside)
            raise OutputError(f"{target}: refused: resolves to {real}, outside {where}")
        for f in never:
            if within(real, f):
                raise OutputError(f"{target}: refused: inside the raw folder {f}")


@contextlib.contextmanager
def confined(inside: Iterable[str | Path], never: Iterable[str | Path] = ()) -> Iterator[None]:
    """Within the block, every write of this module must land inside one of the folders
    ``inside`` (all allowed when empty) and inside none of ``never``; the folders are resolved
    once, on entry. Nested blocks must all be satisfied."""
    entry = (
        tuple(Path(os.path.realpath(f)) for f in inside),
        tuple(Path(os.path.realpath(f)) for f in never),
    )
    _CONFINED.append(entry)
    try:
        yield
    finally:
        _CONFINED.remove(entry)


@contextlib.contextmanager
def staging(tmp: str | Path, target: str | Path) -> Iterator[None]:
    """Within the block, a write below the folder ``tmp`` is judged by :func:`check_confined`
    where it will land once ``tmp`` is renamed onto ``target`` (``atomic_dir``, ``synth``)."""
    key = Path(os.path.realpath(tmp))
    _STAND_INS[key] = landing(target)
    try:
        yield
    finally:
        _STAND_INS.pop(key, None)


def _tmp_prefix(target: Path) -> str:
    return f".{target.name}{TMP_TAG}{os.getpid()}."


def output_error(target: Path, err: OSError) -> OutputError | None:
    """An :class:`OutputError` naming ``target`` if ``err`` means it cannot be written."""
    text = str(err)
    if (
        err.errno in (errno.EACCES, errno.EPERM)
        and err.filename
        and not str(err.filename).startswith(str(target.parent))
    ):
        return None  # an input that cannot be read is not an output error
    if err.errno in _OUTPUT_ERRNOS or (err.errno is None and any(w in text for w in _OUTPUT_WORDS)):
        why = os.strerror(err.errno) if err.errno else text
        return OutputError(f"{target}: cannot write: {why}")
    return None


@contextlib.contextmanager
def _as_output_errors(target: Path) -> Iterator[None]:
    try:
        yield
    except OSError as err:
        out = output_error(target, err)
        if out is None:
            raise
        raise out from err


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
    check_confined(target)
    with _as_output_errors(target):
        created = _make_parents(target.parent)
        sweep_siblings(target)
        fd, tmp = _retry_if_parent_vanished(
            target.parent,
            lambda: tempfile.mkstemp(
                prefix=_tmp_prefix(target), suffix=suffix or target.suffix, dir=target.parent
            ),
        )
        os.close(fd)
    tmp_path = Path(tmp)
    os.chmod(tmp_path, 0o666 & ~_UMASK)  # mkstemp creates 0600; outputs get the usual mode
    try:
        with _as_output_errors(target):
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
    check_confined(target)
    with _as_output_errors(target):
        created = _make_parents(target.parent)
        sweep_siblings(target)
        tmp = Path(
            _retry_if_parent_vanished(
                target.parent,
                lambda: tempfile.mkdtemp(prefix=_tmp_prefix(target), dir=target.parent),
            )
        )
    os.chmod(tmp, 0o777 & ~_UMASK)
    try:
        with _as_output_errors(target), staging(tmp, target):
            yield tmp
            if target.exists():
                old = Path(tempfile.mkdtemp(prefix=_tmp_prefix(target) + "old.", dir=target.parent))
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


def main(argv: list[str]) -> int:
    """``python3 pipeline/io/atomic.py --sweep DIR...``: remove stale temporaries (for make)."""
    if not argv or argv[0] != "--sweep":
        print("usage: atomic.py --sweep DIR...", file=sys.stderr)
        return 2
    for p in sweep(argv[1:]):
        print(f"llpipe: removed the temporary {p} of a writer that was killed", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
