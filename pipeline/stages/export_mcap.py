"""Foxglove replay: one trial's pose, dynamic pressures and forces as an MCAP file.

Inputs (declared outputs of earlier stages):

- ``INGEST_DIR/pose.parquet`` (required): the mocap pose as logged,
- ``INGEST_DIR/plate.parquet`` (optional): the wave generator plate,
- ``DYNAMIC.parquet`` (required): the dynamic stage's long table,
- ``FORCES.parquet`` (required): the forces stage's table.

Topics written (all JSON; see :mod:`pipeline.io.foxglove`):

- ``/mocap/pose`` (``foxglove.PoseInFrame``): the rigid-body pose in the mocap frame [m].
- ``/tf`` (``foxglove.FrameTransform``): mocap frame -> ``vehicle``, the same pose, so the 3D
  panel shows the vehicle moving.
- ``/llpipe/<ring>/dynamic_pressure`` (``llpipe.RingPressure``): per module in manifest order
  ``dynamic_dp_pa``, ``dp_pa``, ``static_dp_pa``, ``offset_pa`` [Pa], ``valid``, ``module``,
  ``gamma_rad`` [rad].
- ``/llpipe/<ring>/force`` (``llpipe.RingForce``): ``fy_n``, ``fz_n`` [N], their standard
  errors ``fy_se_n``, ``fz_se_n`` [N] when the forces table has them, ``rank``, ``n_modes``,
  ``n_valid``.
- ``/llpipe/forces`` (``llpipe.VehicleForce``): ``fy_n``, ``fz_n`` (dynamic), ``fy_se_n``,
  ``fz_se_n`` when present, ``static_fy_n``, ``static_fz_n`` [N].
- ``/llpipe/plate`` (``llpipe.PlateState``): ``position_m`` [m], when the log has a plate.

Missing values, in the subset of JSON Schema Foxglove reads (no ``null``): a number that is not
available (NaN) is left out of its message, so Foxglove's plots show a gap; in the pressure
arrays ``valid[k]`` is false when module k is not usable or any of its numbers is NaN, and
those entries hold 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pandas as pd

from pipeline.errors import StageError
from pipeline.io.atomic import write_json
from pipeline.io.contracts import read_dynamic, read_forces, read_ingest_table
from pipeline.io.foxglove import (
    FRAME_TRANSFORM,
    POSE_IN_FRAME,
    JsonTopic,
    finite_fields,
    record_schema,
    timestamp,
    write_json_mcap,
)
from pipeline.io.foxglove_layout import RingLayout, layout_document
from pipeline.layout import replay_layout

#: Child frame of the ``/tf`` transform: the tracked rigid body.
VEHICLE_FRAME = "vehicle"

_PRESSURE_FIELDS = ("dynamic_dp_pa", "dp_pa", "static_dp_pa", "offset_pa")

RING_PRESSURE = record_schema(
    "llpipe.RingPressure",
    "Differential pressures of one ring's modules at one sample time, in manifest order",
    numbers={},
    arrays={
        "gamma_rad": "module azimuth from body +z towards +y [rad]",
        "dynamic_dp_pa": "dynamic pressure: calibrated - static - hysteresis offset [Pa]",
        "dp_pa": "calibrated pressure difference [Pa]",
        "static_dp_pa": "hydrostatic pressure difference from attitude [Pa]",
        "offset_pa": "hysteresis offset from the quiet window [Pa]",
    },
    integer_arrays={"module": "module number (1-based)"},
    boolean_arrays={
        "valid": "module value usable (false: failed, silent, no pose; its entries hold 0)"
    },
    strings={"ring": "ring name"},
)
RING_FORCE = record_schema(
    "llpipe.RingForce",
    "Hydrodynamic force on one ring's hull segment from the Fourier fit",
    numbers={
        "fy_n": "sway force F_y = -pi R l b_1 [N]",
        "fz_n": "heave force F_z = -pi R l a_1 [N]",
        "fy_se_n": "standard error of fy_n [N] (when the forces table has it)",
        "fz_se_n": "standard error of fz_n [N] (when the forces table has it)",
    },
    integers={
        "rank": "rank of the fit matrix",
        "n_modes": "Fourier modes fitted",
        "n_valid": "valid modules used",
    },
    strings={"ring": "ring name"},
)
VEHICLE_FORCE = record_schema(
    "llpipe.VehicleForce",
    "Vehicle force: dynamic (sum over rings, static removed) and static (buoyancy)",
    numbers={
        "fy_n": "dynamic sway force [N]",
        "fz_n": "dynamic heave force [N]",
        "fy_se_n": "standard error of fy_n [N] (when the forces table has it)",
        "fz_se_n": "standard error of fz_n [N] (when the forces table has it)",
        "static_fy_n": "static (buoyancy) sway force from attitude [N]",
        "static_fz_n": "static (buoyancy) heave force from attitude [N]",
    },
)
PLATE_STATE = record_schema(
    "llpipe.PlateState",
    "Wave generator plate root position",
    numbers={"position_m": "plate root heave position [m]"},
)


@dataclass(frozen=True)
class ExportResult:
    """What :func:`export_mcap` wrote: the file, its Foxglove layout, message count per topic."""

    output: Path
    counts: dict[str, int]
    layout: Path | None = None


def _layout(dynamic: pd.DataFrame, forces: pd.DataFrame, rings: list[str], plate: bool) -> Any:
    ring_layouts = []
    for ring in rings:
        d = dynamic[dynamic["ring"].astype(str) == ring]
        gamma = d.groupby("module")["gamma_rad"].first().sort_index()
        fields = [k for k in (*_RING_NUMBERS, *_RING_INTEGERS) if f"{ring}_{k}" in forces.columns]
        ring_layouts.append(RingLayout(ring, [float(g) for g in gamma.tolist()], fields))
    vehicle = [k for k in _VEHICLE_NUMBERS if k in forces.columns]
    return layout_document(ring_layouts, vehicle, plate, VEHICLE_FRAME)


def _read(path: Path, columns: list[str], what: str) -> pd.DataFrame:
    if not path.is_file():
        raise StageError(f"{path}: missing {what}")
    if what.startswith("dynamic"):
        return read_dynamic(path, need=columns).to_frame()
    if what.startswith("forces"):
        return read_forces(path, need=columns).to_frame()
    return read_ingest_table(path.parent, path.stem, columns).to_frame()


def _col(df: pd.DataFrame, name: str) -> list[Any]:
    return list(df[name].to_numpy(dtype=np.float64).tolist())


def _block(wide: pd.DataFrame, field: str, modules: list[int]) -> npt.NDArray[Any]:
    """The (time, module) block of one field of a pivoted table, columns in module order."""
    sub = pd.DataFrame(wide[field]).reindex(columns=modules)
    return sub.to_numpy()


def pose_topics(pose: pd.DataFrame) -> list[JsonTopic]:
    """``/mocap/pose`` (PoseInFrame) and ``/tf`` (FrameTransform) from ``pose.parquet``.

    A pose with a NaN coordinate is not written (Foxglove's pose has no missing values).
    """
    cols = ["x_m", "y_m", "z_m", "qx", "qy", "qz", "qw"]
    pose = pose[np.isfinite(pose[cols].to_numpy(dtype=np.float64)).all(axis=1)]
    t = pose["t_ns"].to_numpy(dtype=np.int64)
    frame = (
        pose["frame_id"].astype(str).tolist() if "frame_id" in pose.columns else ["world"] * len(t)
    )
    x, y, z = (_col(pose, c) for c in ("x_m", "y_m", "z_m"))
    qx, qy, qz, qw = (_col(pose, c) for c in ("qx", "qy", "qz", "qw"))
    poses, tfs = [], []
    for i, ti in enumerate(t.tolist()):
        ts = timestamp(ti)
        pos = {"x": x[i], "y": y[i], "z": z[i]}
        rot = {"x": qx[i], "y": qy[i], "z": qz[i], "w": qw[i]}
        poses.append(
            {"timestamp": ts, "frame_id": frame[i], "pose": {"position": pos, "orientation": rot}}
        )
        tfs.append(
            {
                "timestamp": ts,
                "parent_frame_id": frame[i],
                "child_frame_id": VEHICLE_FRAME,
                "translation": pos,
                "rotation": rot,
            }
        )
    return [
        JsonTopic("/mocap/pose", POSE_IN_FRAME, t, poses),
        JsonTopic("/tf", FRAME_TRANSFORM, t, tfs),
    ]


def pressure_topics(dynamic: pd.DataFrame, rings: list[str]) -> list[JsonTopic]:
    """``/llpipe/<ring>/dynamic_pressure``: one message per ring sample time."""
    out = []
    for ring in rings:
        d = dynamic[dynamic["ring"].astype(str) == ring]
        fields = [f for f in _PRESSURE_FIELDS if f in d.columns]
        modules = sorted(int(m) for m in d["module"].unique())
        gamma_by_module = d.groupby("module")["gamma_rad"].first()
        gamma = [float(gamma_by_module[m]) for m in modules]
        try:
            wide = d.pivot(index="t_ns", columns="module", values=[*fields, "valid"])
        except ValueError as err:
            raise StageError(f"dynamic table: ring {ring!r}: {err}") from err
        wide = wide.sort_index()
        t = wide.index.to_numpy(dtype=np.int64)
        blocks = {f: _block(wide, f, modules).astype(np.float64) for f in fields}
        valid_block = _block(wide, "valid", modules)
        ok = pd.notna(valid_block) & (valid_block == True)  # noqa: E712
        for blk in blocks.values():
            ok &= np.isfinite(blk)
        arrays = {f: np.where(ok, blk, 0.0).tolist() for f, blk in blocks.items()}
        valid = ok.tolist()
        msgs = []
        for i, ti in enumerate(t.tolist()):
            msg: dict[str, Any] = {
                "timestamp": timestamp(ti),
                "ring": ring,
                "module": modules,
                "gamma_rad": gamma,
            }
            for f in fields:
                msg[f] = arrays[f][i]
            msg["valid"] = valid[i]
            msgs.append(msg)
        out.append(JsonTopic(f"/llpipe/{ring}/dynamic_pressure", RING_PRESSURE, t, msgs))
    return out


_RING_NUMBERS = ("fy_n", "fz_n", "fy_se_n", "fz_se_n")
_RING_INTEGERS = ("rank", "n_modes", "n_valid")
_VEHICLE_NUMBERS = ("fy_n", "fz_n", "fy_se_n", "fz_se_n", "static_fy_n", "static_fz_n")


def _records(
    forces: pd.DataFrame, numbers: dict[str, str], integers: dict[str, str]
) -> list[dict[str, Any]]:
    """One message body per row: finite numbers, and integers that are not NaN, by field."""
    num = {k: _col(forces, c) for k, c in numbers.items()}
    ints = {k: _col(forces, c) for k, c in integers.items()}
    out = []
    for i in range(len(forces)):
        body: dict[str, Any] = finite_fields({k: v[i] for k, v in num.items()})
        for k, v in ints.items():
            if math.isfinite(v[i]):
                body[k] = int(v[i])
        out.append(body)
    return out


def force_topics(forces: pd.DataFrame, rings: list[str]) -> list[JsonTopic]:
    """``/llpipe/<ring>/force`` per ring and ``/llpipe/forces`` for the vehicle."""
    t = forces["t_ns"].to_numpy(dtype=np.int64)
    stamps = [timestamp(ti) for ti in t.tolist()]
    out = []
    for ring in rings:
        present = forces.columns
        nums = {k: f"{ring}_{k}" for k in _RING_NUMBERS if f"{ring}_{k}" in present}
        ints = {k: f"{ring}_{k}" for k in _RING_INTEGERS if f"{ring}_{k}" in present}
        bodies = _records(forces, nums, ints)
        msgs = [{"timestamp": stamps[i], "ring": ring, **b} for i, b in enumerate(bodies)]
        out.append(JsonTopic(f"/llpipe/{ring}/force", RING_FORCE, t, msgs))
    nums = {k: k for k in _VEHICLE_NUMBERS if k in forces.columns}
    bodies = _records(forces, nums, {})
    msgs = [{"timestamp": stamps[i], **b} for i, b in enumerate(bodies)]
    out.append(JsonTopic("/llpipe/forces", VEHICLE_FORCE, t, msgs))
    return out


def plate_topic(plate: pd.DataFrame) -> JsonTopic:
    """``/llpipe/plate`` from ``plate.parquet``."""
    t = plate["t_ns"].to_numpy(dtype=np.int64)
    x = _col(plate, "position_m")
    msgs = [
        {"timestamp": timestamp(ti), **finite_fields({"position_m": x[i]})}
        for i, ti in enumerate(t.tolist())
    ]
    return JsonTopic("/llpipe/plate", PLATE_STATE, t, msgs)


def export_mcap(
    ingest_dir: Path, dynamic_path: Path, forces_path: Path, output: Path, trial: str | None = None
) -> ExportResult:
    """Write a trial's replay MCAP for Foxglove (topics in the module docstring) and its
    Foxglove layout next to it (the path from :func:`pipeline.layout.replay_layout`, the
    document from :func:`pipeline.io.foxglove_layout.layout_document`).

    Args:
        ingest_dir: the trial log's ingest folder (``PROCESSED/ingest/<log>``).
        dynamic_path: ``PROCESSED/dynamic/<trial>.parquet``.
        forces_path: ``PROCESSED/forces/<trial>.parquet``.
        output: the ``.mcap`` file to write (atomically).
        trial: optional trial name recorded in the file's ``llpipe`` metadata.

    Raises:
        StageError: when an input is missing or malformed (names the file and column).
    """
    pose = _read(
        ingest_dir / "pose.parquet",
        ["t_ns", "x_m", "y_m", "z_m", "qx", "qy", "qz", "qw"],
        "pose table",
    )
    dynamic = _read(dynamic_path, ["t_ns", "ring", "module", "gamma_rad", "valid"], "dynamic table")
    forces = _read(forces_path, ["t_ns", "fy_n", "fz_n"], "forces table")
    rings = list(dict.fromkeys(dynamic["ring"].astype(str).tolist()))
    topics = pose_topics(pose) + pressure_topics(dynamic, rings) + force_topics(forces, rings)
    plate_path = ingest_dir / "plate.parquet"
    if plate_path.is_file():
        topics.append(plate_topic(_read(plate_path, ["t_ns", "position_m"], "plate table")))
    for tp in topics:
        if len(tp.t_ns) and int(np.min(tp.t_ns)) < 0:
            raise StageError(f"{tp.topic}: negative sample time; MCAP times are unsigned")
    meta = {"trial": trial or "", "dynamic": dynamic_path.name, "forces": forces_path.name}
    counts = write_json_mcap(output, topics, metadata=meta)
    has_plate = any(tp.topic == "/llpipe/plate" for tp in topics)
    layout = write_json(replay_layout(output), _layout(dynamic, forces, rings, has_plate))
    return ExportResult(Path(output), counts, layout)
