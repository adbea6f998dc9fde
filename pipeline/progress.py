"""Progress bars on a terminal, silence in logs.

A stage that takes more than about a second wraps its main loop in :func:`progress`. When
standard error is a terminal a click progress bar is drawn there; otherwise (CI, ``make`` output
redirected to a file, a pipe) nothing at all is printed.
"""

from __future__ import annotations

import sys
from collections.abc import Iterable, Iterator
from typing import TypeVar

import click

T = TypeVar("T")


def interactive() -> bool:
    """True when standard error is an interactive terminal."""
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


def progress(items: Iterable[T], label: str, length: int | None = None) -> Iterator[T]:
    """Yield ``items`` unchanged, drawing a progress bar on an interactive stderr only."""
    if not interactive():
        yield from items
        return
    with click.progressbar(items, length=length, label=label, file=sys.stderr) as bar:
        yield from bar
