"""An ingest folder's rings as arrays (docs/contracts.md "ingest"): each ring's counts with the
attitude aligned onto its samples, and the events table; read by the dynamic stage and by the
online estimator's replay (:mod:`pipeline.online.replay`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import numpy.typing as npt

from pipeline.config import Campaign
from pipeline.errors import StageError
from pipeline.estimation.dynamic import RingData
from pipeline.io.contracts import Columns, read_ingest_table
from pipeline.io.parquet import release_arrow_memory
from pipeline.physics.hydrostatics import height_m

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


#: Columns of ``aligned.parquet`` that ``dynamic`` reads (docs/contracts.md "ingest"); the
#: position only for absolute rings.
ALIGNED_COLUMNS = (
    "ring",
    "t_ns",
    "pose_valid",
    "gx",
    "gy",
    "gz",
    "roll_rad",
    "pitch_rad",
    "plate_position_m",
    "plate_valid",
)


def read_ingest(ingest_dir: Path, campaign: Campaign) -> tuple[list[RingData], Columns | None]:
    """Read every ring of an ingest folder, and its events table if there is one (the caller
    may hand the aligned table's memory back, :func:`pipeline.io.parquet.release_arrow_memory`,
    once this returns)."""
    absolute = any(r.absolute for r in campaign.vehicle.rings)
    aligned = read_ingest_table(
        ingest_dir,
        "aligned",
        ("ring", "t_ns", "pose_valid", "gx", "gy", "gz"),
        [*ALIGNED_COLUMNS, *(("x_m", "y_m", "z_m") if absolute else ())],
        copy=False,  # every column is copied below
    )
    aligned_path = aligned.path
    ring_labels = aligned.labels("ring")
    t_aligned = aligned["t_ns"]
    rings: list[RingData] = []
    for ring in campaign.vehicle.rings:
        cols = [f"m{k + 1}_counts" for k in range(ring.n_modules)]
        # the counts are stacked into one array and the times copied, so that nothing holds
        # on to what pyarrow read (a view of its times would keep its whole table alive)
        df = read_ingest_table(ingest_dir, ring.name, ["t_ns", *cols], copy=False)
        rows = np.flatnonzero(ring_labels.codes == ring_labels.code(ring.name))
        t = np.array(df["t_ns"], dtype=np.int64)
        if rows.size != len(df) or not np.array_equal(t_aligned[rows], t):
            raise StageError(
                f"{aligned_path}: rows of ring {ring.name!r} do not match {df.path.name} "
                f"({rows.size} vs {len(df)} samples)"
            )
        if rows.size and rows[-1] - rows[0] + 1 == rows.size:
            rows_ix: IntArray | slice = slice(int(rows[0]), int(rows[-1]) + 1)  # one block
        else:
            rows_ix = rows

        def al(name: str, rows: IntArray | slice = rows_ix) -> FloatArray:
            return np.array(aligned[name][rows], dtype=np.float64)

        g = np.column_stack([al("gx"), al("gy"), al("gz")])
        pose_valid = aligned["pose_valid"][rows_ix].astype(bool) & np.isfinite(g).all(axis=1)
        roll = al("roll_rad") if "roll_rad" in aligned else np.arctan2(g[:, 1], g[:, 2])
        pitch = (
            al("pitch_rad")
            if "pitch_rad" in aligned
            else np.arctan2(-g[:, 0], np.hypot(g[:, 1], g[:, 2]))
        )
        plate: FloatArray | None = None
        if "plate_position_m" in aligned:
            plate = al("plate_position_m")
            if "plate_valid" in aligned:
                plate[~aligned["plate_valid"][rows_ix].astype(bool)] = np.nan
            if not np.isfinite(plate).any():
                plate = None
        height = None
        if ring.absolute:
            missing = [c for c in ("x_m", "y_m", "z_m") if c not in aligned]
            if missing:
                raise StageError(
                    f"{aligned_path}: missing column(s) {', '.join(missing)} (ingest folder; "
                    f"needed for the absolute ring {ring.name!r})"
                )
            pos = np.column_stack([al("x_m"), al("y_m"), al("z_m")])
            height = np.where(pose_valid, height_m(pos, campaign.vehicle.world_up), np.nan)
        rings.append(
            RingData(
                ring=ring,
                t_ns=t,
                counts=np.column_stack([np.asarray(df[c], dtype=np.float64) for c in cols]),
                g_b=g,
                pose_valid=pose_valid,
                roll_rad=roll,
                pitch_rad=pitch,
                plate_position_m=plate,
                height_m=height,
            )
        )
        del df
        release_arrow_memory()  # the ring's table, read and copied
    events: Columns | None = None
    if (ingest_dir / "events.parquet").is_file():
        events = read_ingest_table(ingest_dir, "events", ("t_ns", "label"))
    return rings, events
