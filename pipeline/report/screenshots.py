"""``python -m pipeline.report.screenshots``: the HTML pages of REPORTS as PNGs, in Chromium.

Every ``*.html`` under REPORTS (``index.html``, ``calibration/<name>.html``) is rendered by
headless Chromium (Debian's ``chromium``, or ``--chromium``) into
``REPORTS/screenshots/<relative path with / as __>.png``, so the pages can be looked at as a
reader sees them (``make screenshots``). Screenshots are a check for people, not an output
of the pipeline: the index does not list them.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import click
import numpy as np

from pipeline.errors import StageError
from pipeline.io.atomic import atomic_path

#: Tallest screenshot [px]: long enough for the whole index page of the example campaign.
MAX_HEIGHT = 24000

#: Chromium binaries looked for, in order, when none is given.
CANDIDATES = ("chromium", "chromium-browser", "google-chrome", "chrome")


def find_chromium(given: str | None = None) -> str | None:
    """The Chromium binary to use: ``given`` if set, else the first of :data:`CANDIDATES`."""
    if given:
        return shutil.which(given) or (given if Path(given).is_file() else None)
    for name in CANDIDATES:
        found = shutil.which(name)
        if found:
            return found
    return None


def crop_blank_bottom(png: Path, margin: int = 24) -> None:
    """Cut the rows below the page's content (rows equal to the last row), keeping ``margin``."""
    from matplotlib.image import imread, imsave

    img = imread(png)
    rows = np.flatnonzero((np.abs(img - img[-1:]) > 1e-3).any(axis=(1, 2)))
    end = min(int(rows.max()) + 1 + margin, img.shape[0]) if rows.size else img.shape[0]
    if end < img.shape[0]:
        imsave(png, img[:end])


def screenshot(
    chromium: str, page: Path, png: Path, width: int = 1280, height: int = MAX_HEIGHT
) -> Path:
    """Render ``page`` into ``png`` (``width`` [px] wide, at most ``height`` [px] tall: the
    blank below the page's end is cut off), written atomically.

    Raises:
        StageError: when Chromium fails or writes no image (its last stderr line).
    """
    with tempfile.TemporaryDirectory(prefix="llpipe-chromium-") as profile:
        out = Path(profile) / "shot.png"
        cmd = [
            chromium,
            "--headless",
            "--no-sandbox",  # root in containers; the pages are our own files
            "--disable-gpu",
            "--hide-scrollbars",
            "--no-first-run",
            f"--user-data-dir={profile}",
            f"--window-size={width},{height}",
            f"--screenshot={out}",
            page.resolve().as_uri(),
        ]
        try:
            res = subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)
        except (OSError, subprocess.TimeoutExpired) as err:
            raise StageError(f"{page}: chromium failed: {err}") from err
        if res.returncode != 0 or not out.is_file():
            last = (res.stderr.strip().splitlines() or ["no output"])[-1]
            raise StageError(f"{page}: chromium wrote no screenshot ({last})")
        crop_blank_bottom(out)
        with atomic_path(png) as tmp:
            shutil.copyfile(out, tmp)
    return png


def shoot_reports(
    reports: Path, chromium: str, width: int = 1280, height: int = MAX_HEIGHT
) -> list[Path]:
    """Screenshots of every HTML page under ``reports`` (see the module docstring)."""
    pages = sorted(
        p
        for p in reports.rglob("*.html")
        if not p.name.startswith(".") and "screenshots" not in p.relative_to(reports).parts
    )
    if not pages:
        raise StageError(f"{reports}: no HTML pages (run `llpipe report` first)")
    out = []
    for p in pages:
        name = "__".join(p.relative_to(reports).with_suffix("").parts) + ".png"
        out.append(screenshot(chromium, p, reports / "screenshots" / name, width, height))
    return out


@click.command()
@click.option(
    "--reports",
    type=click.Path(file_okay=False, path_type=Path),
    required=True,
    help="REPORTS folder holding index.html and calibration/*.html.",
)
@click.option("--chromium", default=None, help="Chromium binary (default: chromium on PATH).")
@click.option("--width", default=1280, show_default=True, help="Viewport width [px].")
@click.option(
    "--height",
    default=MAX_HEIGHT,
    show_default=True,
    help="Largest screenshot height [px]; the blank below the page is cut off.",
)
def main(reports: Path, chromium: str | None, width: int, height: int) -> None:
    """Render every HTML page under REPORTS in headless Chromium to REPORTS/screenshots/."""
    binary = find_chromium(chromium)
    if binary is None:
        click.echo(
            "error: chromium not found (Debian: apt-get install chromium; or --chromium PATH)",
            err=True,
        )
        sys.exit(2)
    try:
        for path in shoot_reports(reports, binary, width, height):
            click.echo(str(path))
    except StageError as err:
        click.echo(f"error: {err}", err=True)
        sys.exit(2)


if __name__ == "__main__":
    main()
