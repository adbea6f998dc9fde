"""aligned.parquet: one ring's pressure samples streamed through the alignment of
:mod:`pipeline.estimation.align` (pose, plate and controller state interpolated onto the
pressure stamps) into the ingest folder's aligned table (docs/ingest.md, docs/contracts.md
"ingest"). The interpolation rules are the estimation core's; this module reads the sorted
stream files batch by batch and writes the rows, so memory does not grow with the log's length.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from pipeline.config import Vehicle
from pipeline.estimation.align import (
    StreamCursor,
    bracket,
    hold_previous,
    in_spans,
    interpolate_linear,
    pose_window_filter,
    slerp,
)
from pipeline.io.parquet import BatchReader, RowGroupWriter, iter_batches
from pipeline.physics import attitude

#: pressure samples aligned per step (bounds the transient arrays of the alignment)
ALIGN_BATCH = 16384


_FLOAT = pa.float64()


_STR = pa.string()


#: aligned.parquet (docs/contracts.md "ingest", plus ``controller_valid``)
ALIGNED_SCHEMA = pa.schema(
    [("ring", _STR), ("t_ns", pa.int64()), ("pose_valid", pa.bool_())]
    + [(c, _FLOAT) for c in ("x_m", "y_m", "z_m", "qx", "qy", "qz", "qw", "gx", "gy", "gz")]
    + [("roll_rad", _FLOAT), ("pitch_rad", _FLOAT)]
    + [("plate_position_m", _FLOAT), ("plate_valid", pa.bool_())]
    + [("controller_mode", _STR), ("setpoint_y_m", _FLOAT), ("command_force_n", _FLOAT)]
    + [("controller_valid", pa.bool_())]
)


def align_ring(
    ring_name: str,
    ring_path: Path,
    pose_path: Path,
    plate_path: Path,
    controller_path: Path,
    vehicle: Vehicle,
    max_gap_ns: int,
    out: RowGroupWriter,
    ambiguous: Mapping[str, Sequence[tuple[int, int]]] | None = None,
    read: BatchReader = iter_batches,
) -> int:
    """Append one ring's aligned rows (:data:`ALIGNED_SCHEMA`) to ``out``, streaming.

    Args:
        ring_name: value of the ``ring`` column.
        ring_path, pose_path, plate_path, controller_path: the sorted stream files written by
            ingest (the optional ones may be empty).
        vehicle: ``world_up`` and ``body_in_rigid_body`` come from here.
        max_gap_ns: longest source gap interpolated across [ns].
        out: the aligned.parquet writer.
        ambiguous: time spans [ns] (closed, sorted) where a stream's clock stepped back, so
            two stretches of it share those times, keyed ``pose`` (this ring's or the pose
            stream's: no valid pose there), ``plate`` and ``controller``; rows inside are
            invalid for that role.
        read: reads the stream files batch by batch (:func:`iter_batches`; ingest passes
            one that serves the streams it holds in memory, the same batches).

    Returns:
        The number of pressure samples without a valid pose.
    """
    veh = vehicle
    amb = ambiguous or {}
    pose_cols = ["t_ns", "x_m", "y_m", "z_m", "qx", "qy", "qz", "qw"]
    bs = ALIGN_BATCH
    pose = StreamCursor(read(pose_path, pose_cols, bs), pose_window_filter)
    plate = StreamCursor(read(plate_path, None, bs))
    ctrl = StreamCursor(read(controller_path, None, bs))
    n_invalid = 0
    for b in read(ring_path, ["t_ns"], bs):
        t = b["t_ns"].astype(np.int64)
        if t.size == 0:
            continue
        a, z = int(t[0]), int(t[-1])
        cols: dict[str, Any] = {"ring": np.full(t.size, ring_name, dtype=object), "t_ns": t}
        w = pose.window(a, z)
        if w is None:
            w = {k: np.empty(0) for k in ("t_ns", "x_m", "y_m", "z_m", "qx", "qy", "qz", "qw")}
        i, u, ok = bracket(w["t_ns"].astype(np.int64), t, max_gap_ns)
        ok &= ~in_spans(t, amb.get("pose", ()))
        pos = np.stack([w["x_m"], w["y_m"], w["z_m"]], axis=1).astype(np.float64)
        q_src = np.stack([w["qx"], w["qy"], w["qz"], w["qw"]], axis=1).astype(np.float64)
        p = interpolate_linear(pos, i, u, ok)
        q_rb = slerp(q_src, i, u, ok)
        q_b = attitude.body_quaternions(q_rb, veh.body_in_rigid_body)
        g = attitude.gravity_body(q_b, veh.world_up)
        roll, pitch = attitude.roll_pitch(g)
        cols["pose_valid"] = ok
        for j, c in enumerate(("x_m", "y_m", "z_m")):
            cols[c] = p[:, j]
        for j, c in enumerate(("qx", "qy", "qz", "qw")):
            cols[c] = q_b[:, j]
        for j, c in enumerate(("gx", "gy", "gz")):
            cols[c] = g[:, j]
        cols["roll_rad"], cols["pitch_rad"] = roll, pitch
        n_invalid += int(np.count_nonzero(~ok))

        w = plate.window(a, z)
        if w is None:
            cols["plate_position_m"] = np.full(t.size, np.nan)
            cols["plate_valid"] = np.zeros(t.size, bool)
        else:
            i, u, ok = bracket(w["t_ns"].astype(np.int64), t, max_gap_ns)
            ok &= ~in_spans(t, amb.get("plate", ()))
            v = interpolate_linear(w["position_m"].astype(np.float64), i, u, ok)
            cols["plate_position_m"] = v
            cols["plate_valid"] = ok & np.isfinite(v)

        w = ctrl.window(a, z)
        if w is None:
            cols["controller_mode"] = np.full(t.size, "", dtype=object)
            cols["setpoint_y_m"] = np.full(t.size, np.nan)
            cols["command_force_n"] = np.full(t.size, np.nan)
            cols["controller_valid"] = np.zeros(t.size, bool)
        else:
            i, u, ok = bracket(w["t_ns"].astype(np.int64), t, max_gap_ns)
            ok &= ~in_spans(t, amb.get("controller", ()))
            cols["controller_mode"] = hold_previous(w["mode"], i, u, ok)
            for c in ("setpoint_y_m", "command_force_n"):
                cols[c] = interpolate_linear(w[c].astype(np.float64), i, u, ok)
            cols["controller_valid"] = ok
        out.write(cols)
    return n_invalid
