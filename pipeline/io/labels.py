"""A string column of few distinct values as integer codes into its labels.

The ``ring`` and ``failure`` columns of the dynamic table (docs/contracts.md "dynamic") hold a
handful of strings over hundreds of thousands of rows. :class:`Labels` keeps them as codes,
so that a stage builds, writes (:func:`pipeline.io.parquet.write_columns`) and reads
(:mod:`pipeline.io.contracts`, from Parquet's dictionary pages) them without one Python string
per row; :meth:`Labels.decode` gives the object array when a consumer wants the strings.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt


@dataclass(frozen=True)
class Labels:
    """A string column: row i is ``labels[codes[i]]``.

    Attributes:
        codes: shape (T,), integers in ``0 .. len(labels) - 1``.
        labels: the distinct strings (unused ones allowed).
    """

    codes: npt.NDArray[np.integer[Any]]
    labels: tuple[str, ...]

    def __len__(self) -> int:
        return int(self.codes.size)

    def decode(self) -> npt.NDArray[np.object_]:
        """The column as an object array of ``str``, shape (T,)."""
        table = np.empty(len(self.labels), dtype=object)
        table[:] = list(self.labels)
        out: npt.NDArray[np.object_] = table[self.codes]
        return out

    def code(self, label: str) -> int:
        """The code of ``label``, -1 when the column has no such label."""
        return self.labels.index(label) if label in self.labels else -1
