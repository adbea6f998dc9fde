"""Provenance: hashes of inputs and the versions that produced an output."""

from __future__ import annotations

import hashlib
import platform
from pathlib import Path

import pipeline
from pipeline.codehash import lock_hash, source_hash


def file_sha256(path: str | Path, chunk: int = 1 << 20) -> str:
    """SHA-256 hex digest of a file, read in chunks."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            h.update(block)
    return h.hexdigest()


def versions() -> dict[str, str]:
    """Versions of the package, its source hash, Python and the main libraries.

    ``llpipe_source`` is :func:`pipeline.codehash.source_hash`, the hash the Makefile's code
    stamp is named after: two outputs with the same value were written by the same code.
    ``requirements_lock`` is :func:`pipeline.codehash.lock_hash`, the hash of the lock file
    ``make install`` installed the libraries from (docs/install.md).
    """
    import matplotlib
    import mcap
    import numpy
    import pandas
    import pyarrow
    import scipy

    return {
        "llpipe": pipeline.__version__,
        "llpipe_source": source_hash(),
        "requirements_lock": lock_hash(),
        "python": platform.python_version(),
        "numpy": numpy.__version__,
        "scipy": scipy.__version__,
        "pandas": pandas.__version__,
        "pyarrow": pyarrow.__version__,
        "mcap": getattr(mcap, "__version__", "unknown"),
        "matplotlib": matplotlib.__version__,
    }
