"""A campaign folder and a REPORTS folder filled with the agreed file names."""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest
from matplotlib.figure import Figure

#: A unit in brackets, as every axis label writes it.
UNIT = re.compile(r"\[[^\]]+\]")

CALIBRATIONS = ("cal-1", "cal-2")
TRIALS = ("pid-low-1", "llff-low-1")

#: Every file the other stages agreed to write (layout.md), for this campaign.
AGREED = [
    "figures/supp_fig2a_static_sway_contour",
    "figures/supp_fig2b_force_histograms",
    "figures/supp_fig3_robustness_llff-low-1_ring1",
    "figures/supp_fig3_robustness_llff-low-1_ring2",
    "figures/supp_fig4a_control_29a",
    "figures/supp_fig4b_control_29b",
    "figures/supp_fig4c_control_29c",
    "figures/supp_fig4d_llff_vs_adaptive_ll",
    "figures/supp_fig5_cal-1",
    "figures/supp_fig5_cal-2",
    "figures/supp_fig6a_total_pressure_passive-none-1",
    "figures/supp_fig6b_static_removed_passive-none-1",
    "figures/supp_fig6c_hysteresis_removed_passive-none-1",
    "figures/supp_fig7_plate_frequency_amplitude",
    "tables/supp_fig7_plate_frequency_amplitude",
    "tables/supp_table1_control_sim",
    "tables/supp_table2_cal-1",
    "tables/supp_table3_cal-1",
    "tables/supp_table4_cal-1",
    "tables/trial_comparison",
    "tables/trials",
    "tables/robustness_llff-low-1_ring1",
]


@dataclass
class ReportCase:
    """A manifest and a REPORTS folder."""

    manifest: Path
    reports: Path
    raw: Path


def fill_reports(reports: Path) -> None:
    """Write every agreed file (figures as PNG + SVG, tables as CSV + MD, calibration pages)."""
    for stem in AGREED:
        p = reports / stem
        p.parent.mkdir(parents=True, exist_ok=True)
        if stem.startswith("figures/"):
            p.with_suffix(".png").write_bytes(b"\x89PNG\r\n\x1a\n" + stem.encode())
            p.with_suffix(".svg").write_text(f"<svg><text>{stem}</text></svg>")
        else:
            p.with_suffix(".csv").write_text("name,value_n,count\n<ring1>,1.234567,3\nb,2.5,4\n")
            p.with_suffix(".md").write_text("| name | value_n |\n|---|---|\n| a | 1.23 |\n")
    (reports / "calibration").mkdir(parents=True, exist_ok=True)
    for c in CALIBRATIONS:
        (reports / "calibration" / f"{c}.html").write_text(f"<html>{c}</html>")


@pytest.fixture
def report_case(tmp_path: Path) -> Callable[[bool], ReportCase]:
    """Factory: a raw folder with manifest and logs; REPORTS filled when asked."""

    def make(filled: bool = True) -> ReportCase:
        raw = tmp_path / "raw"
        raw.mkdir(exist_ok=True)
        text = 'name = "index-test"\n\n[vehicle]\nradius_m = 0.1\nlength_m = 1.12\n'
        for ring in ("ring1", "ring2"):
            text += f'\n[[vehicle.rings]]\nname = "{ring}"\nsegment_length_m = 0.56\n'
            text += "port_separation_rad = 1.0\nmodule_angles_rad = [0.5, 1.5, 2.5, 3.5, 4.5]\n"
        for c in CALIBRATIONS:
            (raw / f"{c}.mcap").write_bytes(f"log {c}".encode())
            text += f'\n[[calibration]]\nname = "{c}"\nlog = "{c}.mcap"\n'
        for t in TRIALS:
            (raw / f"{t}.mcap").write_bytes(f"log {t}".encode())
            text += (
                f'\n[[trial]]\nname = "{t}"\nlog = "{t}.mcap"\ncalibration = "cal-1"\n'
                'controller = "pid"\ndisturbance = "low"\n'
            )
        (raw / "campaign.toml").write_text(text)
        reports = tmp_path / "reports"
        reports.mkdir(exist_ok=True)
        if filled:
            fill_reports(reports)
        return ReportCase(raw / "campaign.toml", reports, raw)

    return make


def axes_without_units(fig: Figure) -> list[str]:
    """The labels of ``fig``'s axes that carry no unit in brackets (``[N]``, ``[-]``, ...):
    every x and y label of an axes that draws something must name one."""
    bad = []
    for ax in fig.get_axes():
        if not ax.get_visible() or not (ax.lines or ax.collections or ax.patches or ax.images):
            continue
        for label in (ax.get_xlabel(), ax.get_ylabel()):
            if label and not UNIT.search(label):
                bad.append(label)
            if not label and ax.get_label() != "<colorbar>":
                bad.append(f"(empty label on {ax.get_title() or 'an axes'})")
    return bad


@pytest.fixture
def no_unitless_axes() -> Callable[[Figure], None]:
    """Assert that every drawing axes of a figure has a unit on both its axes."""

    def check(fig: Figure) -> None:
        assert axes_without_units(fig) == []

    return check
