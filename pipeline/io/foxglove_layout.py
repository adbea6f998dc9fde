"""A Foxglove layout for a replay file: the panels to open it with (``docs/reports.md``).

Foxglove imports a layout from a JSON file (Layouts menu, "Import from file"): ``configById``
holds each panel's settings by panel id (``<PanelType>!<name>``), ``layout`` the mosaic tree
that places them (``first`` / ``second`` / ``direction`` / ``splitPercentage``). The layout of a
replay has

- a 3D panel following the ``vehicle`` frame of ``/tf``, with the ``/mocap/pose`` arrow,
- a Plot of the vehicle force (dynamic ``fy_n``, ``fz_n`` and static ``static_fy_n``) and,
  when the forces table has them, a Plot of their standard errors (``fy_se_n``, ``fz_se_n``)
  next to each ring's,
- one Plot per ring of every module's ``dynamic_dp_pa`` [Pa] (labelled with its azimuth),
- a Plot of the plate position when the replay has a plate topic.

Message paths are ``<topic>.<field>`` (``[k]`` for an array entry), x axis the message
timestamp. The file holds no wall-clock time: the same replay gives the same bytes.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class RingLayout:
    """What the layout shows of one ring.

    Attributes:
        name: ring name (topics ``/llpipe/<name>/...``).
        gamma_rad: azimuth of each module in module order [rad].
        force_fields: fields of ``/llpipe/<name>/force`` the replay has (``fy_n``, ``fy_se_n``...).
    """

    name: str
    gamma_rad: Sequence[float]
    force_fields: Sequence[str]


def _series(path: str, label: str) -> dict[str, Any]:
    return {"value": path, "enabled": True, "timestampMethod": "receiveTime", "label": label}


def _plot(title: str, series: list[dict[str, Any]], y_label: str) -> dict[str, Any]:
    return {
        "title": title,
        "paths": series,
        "showXAxisLabels": True,
        "showYAxisLabels": True,
        "showLegend": True,
        "legendDisplay": "top",
        "showPlotValuesInLegend": True,
        "isSynced": True,
        "xAxisVal": "timestamp",
        "yAxisLabel": y_label,
        "sidebarDimension": 240,
    }


def _mosaic(ids: list[str], direction: str = "column") -> Any:
    """A balanced mosaic tree of the panel ids (alternating split directions)."""
    if len(ids) == 1:
        return ids[0]
    half = (len(ids) + 1) // 2
    other = "row" if direction == "column" else "column"
    return {
        "first": _mosaic(ids[:half], other),
        "second": _mosaic(ids[half:], other),
        "direction": direction,
        "splitPercentage": round(100 * half / len(ids), 1),
    }


def layout_document(
    rings: Sequence[RingLayout],
    vehicle_fields: Sequence[str],
    has_plate: bool,
    vehicle_frame: str = "vehicle",
) -> dict[str, Any]:
    """The Foxglove layout (a JSON object) of a replay with these topics and fields.

    Args:
        rings: the rings, in manifest order.
        vehicle_fields: fields of ``/llpipe/forces`` the replay has.
        has_plate: the replay has ``/llpipe/plate``.
        vehicle_frame: child frame of ``/tf`` that the 3D panel follows.
    """
    config: dict[str, Any] = {
        "3D!pose": {
            "followTf": vehicle_frame,
            "followMode": "follow-pose",
            "topics": {
                "/mocap/pose": {"visible": True, "type": "arrow"},
                "/tf": {"visible": True},
            },
            "transforms": {f"frame:{vehicle_frame}": {"visible": True}},
            "layers": {
                "grid": {"layerId": "foxglove.Grid", "visible": True, "size": 10, "divisions": 20}
            },
            "scene": {"transforms": {"showLabel": True, "axisScale": 1}},
        }
    }
    force = [
        _series(f"/llpipe/forces.{f}", label)
        for f, label in (
            ("fy_n", "F_y dynamic [N]"),
            ("fz_n", "F_z dynamic [N]"),
            ("static_fy_n", "F_y static [N]"),
        )
        if f in vehicle_fields
    ]
    config["Plot!vehicle-force"] = _plot("Vehicle force (dynamic and static)", force, "force [N]")
    se = [
        _series(f"/llpipe/forces.{f}", f"vehicle {f} [N]")
        for f in ("fy_se_n", "fz_se_n")
        if f in vehicle_fields
    ]
    for r in rings:
        se += [
            _series(f"/llpipe/{r.name}/force.{f}", f"{r.name} {f} [N]")
            for f in ("fy_se_n", "fz_se_n")
            if f in r.force_fields
        ]
    if se:
        config["Plot!force-uncertainty"] = _plot("Force standard errors", se, "standard error [N]")
    for r in rings:
        series = [
            _series(
                f"/llpipe/{r.name}/dynamic_pressure.dynamic_dp_pa[{k}]",
                f"m{k + 1} ({math.degrees(g):.0f} deg)",
            )
            for k, g in enumerate(r.gamma_rad)
        ]
        config[f"Plot!{r.name}-pressure"] = _plot(
            f"{r.name}: dynamic pressure per module", series, "pressure [Pa]"
        )
    if has_plate:
        config["Plot!plate"] = _plot(
            "Wave generator plate",
            [_series("/llpipe/plate.position_m", "plate position [m]")],
            "position [m]",
        )
    plots = [k for k in config if k != "3D!pose"]
    return {
        "configById": config,
        "globalVariables": {},
        "userNodes": {},
        "playbackConfig": {"speed": 1},
        "layout": {
            "first": "3D!pose",
            "second": _mosaic(plots),
            "direction": "row",
            "splitPercentage": 35,
        },
    }


def layout_paths(layout: Mapping[str, Any]) -> list[str]:
    """Every message path the layout's plots read (for checks against the replay)."""
    return [
        str(s["value"]) for panel in layout["configById"].values() for s in panel.get("paths", [])
    ]
