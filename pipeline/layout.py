"""Where every stage output lives, and the campaign's default choices: one place for both.

The folder layout under PROCESSED and REPORTS is a contract (``docs/contracts.md``): the
Makefile's generated rules (:mod:`pipeline.makerules`), the stages and the report index all
name outputs through this module, so a file is named in exactly one place. Every function
returns paths only; nothing here reads or writes a file.

Defaults a campaign does not state itself:

- the robustness trial (Supp. Fig. 3): the first trial with controller ``llff`` and
  disturbance ``low``, else the first trial;
- the pressure-figure trial (Supp. Fig. 6): the first passive trial, else the first trial;
- the control study's configuration: the packaged ``pipeline/data/control_sim.toml``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from pipeline.config import Campaign

#: Default configuration of the closed-loop control study (packaged with the code).
CONTROL_SIM_CONFIG = Path(__file__).resolve().parent / "data" / "control_sim.toml"

#: The extensions every figure is written with (``report.style.save_figure``).
FIGURE_EXTENSIONS = ("png", "svg")
#: The extensions every table is written with (``io.tables.write_table``).
TABLE_EXTENSIONS = ("csv", "md")

#: Tables of one log's ingest folder besides the rings (docs/contracts.md "ingest").
INGEST_TABLES = ("pose", "plate", "controller", "events", "aligned")

#: Supp. Fig. 4 panels of the control study, by file base name.
CONTROL_FIGURES = (
    "supp_fig4a_control_29a",
    "supp_fig4b_control_29b",
    "supp_fig4c_control_29c",
    "supp_fig4d_llff_vs_adaptive_ll",
)
#: Supp. Fig. 6 panels, by file base name before ``_<trial>``.
PRESSURE_FIGURES = (
    "supp_fig6a_total_pressure",
    "supp_fig6b_static_removed",
    "supp_fig6c_hysteresis_removed",
)
#: Supp. Fig. 2 panels (the buoyancy stage).
BUOYANCY_FIGURES = ("supp_fig2a_static_sway_contour", "supp_fig2b_force_histograms")
#: Tables of the trials stage; the plate table also has a figure of the same name.
TRIAL_TABLES = ("trials", "trial_comparison", "supp_fig7_plate_frequency_amplitude")
TRIAL_FIGURES = ("supp_fig7_plate_frequency_amplitude",)


def default_robustness_trial(campaign: Campaign) -> str | None:
    """The source's choice for Supp. Fig. 3: the first LLFF low-frequency trial (else any)."""
    for t in campaign.trials:
        if t.controller.lower() == "llff" and t.disturbance.lower() == "low":
            return t.name
    return campaign.trials[0].name if campaign.trials else None


def default_pressure_trial(campaign: Campaign) -> str | None:
    """The trial of Supp. Fig. 6: the first passive trial (else the first trial)."""
    for t in campaign.trials:
        if t.controller.lower() == "passive":
            return t.name
    return campaign.trials[0].name if campaign.trials else None


def figure_files(base: Path) -> list[Path]:
    """``<base>.png`` and ``<base>.svg``."""
    return [base.with_name(f"{base.name}.{ext}") for ext in FIGURE_EXTENSIONS]


def table_files(base: Path) -> list[Path]:
    """``<base>.csv`` and ``<base>.md``."""
    return [base.with_name(f"{base.name}.{ext}") for ext in TABLE_EXTENSIONS]


# ------------------------------------------------------------------------------------------
# PROCESSED
# ------------------------------------------------------------------------------------------


def ingest_dir(processed: Path, log_name: str) -> Path:
    """``PROCESSED/ingest/<log>/``: one folder per log, written as a whole."""
    return processed / "ingest" / log_name


def ingest_files(processed: Path, log_name: str, ring_names: Sequence[str]) -> list[Path]:
    """Every file of one log's ingest folder, ``ingest.json`` first."""
    d = ingest_dir(processed, log_name)
    tables = [*ring_names, *INGEST_TABLES]
    return [d / "ingest.json", *(d / f"{t}.parquet" for t in tables)]


def calibration_json(processed: Path, name: str) -> Path:
    """``PROCESSED/calibration/<name>.json``."""
    return processed / "calibration" / f"{name}.json"


def dynamic_table(processed: Path, trial: str) -> Path:
    """``PROCESSED/dynamic/<trial>.parquet``."""
    return processed / "dynamic" / f"{trial}.parquet"


def dynamic_sidecar(table: Path) -> Path:
    """The sidecar of a dynamic table: ``<trial>.offsets.json`` beside ``<trial>.parquet``."""
    return table.with_name(f"{table.stem}.offsets.json")


def dynamic_files(processed: Path, trial: str) -> list[Path]:
    """The dynamic table and its sidecar."""
    table = dynamic_table(processed, trial)
    return [table, dynamic_sidecar(table)]


def forces_dir(processed: Path) -> Path:
    """``PROCESSED/forces/``: every trial's forces table and sidecar."""
    return processed / "forces"


def forces_table(processed: Path, trial: str) -> Path:
    """``PROCESSED/forces/<trial>.parquet``."""
    return forces_dir(processed) / f"{trial}.parquet"


def forces_sidecar(table: Path) -> Path:
    """The forces table's sidecar: ``<trial>.forces.json`` beside ``<trial>.parquet``."""
    return table.with_name(f"{table.stem}.forces.json")


def forces_files(processed: Path, trial: str) -> list[Path]:
    """The forces table and its sidecar (error budget, model-violation monitor)."""
    table = forces_table(processed, trial)
    return [table, forces_sidecar(table)]


def flow_dir(processed: Path) -> Path:
    """``PROCESSED/flow/``: every trial's flow table and sidecar."""
    return processed / "flow"


def flow_table(processed: Path, trial: str) -> Path:
    """``PROCESSED/flow/<trial>.parquet``."""
    return flow_dir(processed) / f"{trial}.parquet"


def flow_sidecar(table: Path) -> Path:
    """The flow table's sidecar: ``<trial>.flow.json`` beside ``<trial>.parquet``."""
    return table.with_name(f"{table.stem}.flow.json")


def flow_files(processed: Path, trial: str) -> list[Path]:
    """The flow table and its sidecar (per-ring summary)."""
    table = flow_table(processed, trial)
    return [table, flow_sidecar(table)]


# ------------------------------------------------------------------------------------------
# REPORTS
# ------------------------------------------------------------------------------------------


def figures_dir(reports: Path) -> Path:
    """``REPORTS/figures/``: every figure, as PNG and SVG."""
    return reports / "figures"


def calibration_page(reports: Path, name: str) -> Path:
    """``REPORTS/calibration/<name>.html``."""
    return reports / "calibration" / f"{name}.html"


def calibration_report_files(reports: Path, name: str, n_rings: int) -> list[Path]:
    """The calibration page, its Supp. Fig. 5, its Supp. Tables 2 and 3 (the first two rings;
    further rings are on the page only) and its Supp. Table 4 (the holds)."""
    files = [calibration_page(reports, name)]
    files += figure_files(reports / "figures" / f"supp_fig5_{name}")
    for i in range(min(n_rings, 2)):
        files += table_files(reports / "tables" / f"supp_table{2 + i}_{name}")
    files += table_files(reports / "tables" / f"supp_table4_{name}")
    return files


def robustness_base(reports: Path, kind: str, trial: str, ring: str) -> Path:
    """``REPORTS/tables/robustness_<trial>_<ring>`` (kind "table") or the Supp. Fig. 3 base."""
    if kind == "table":
        return reports / "tables" / f"robustness_{trial}_{ring}"
    return reports / "figures" / f"supp_fig3_robustness_{trial}_{ring}"


def robustness_files(reports: Path, trial: str, ring: str) -> list[Path]:
    """Supp. Fig. 3 for one ring and its table (CSV, Markdown and JSON)."""
    table = robustness_base(reports, "table", trial, ring)
    return [
        *figure_files(robustness_base(reports, "figure", trial, ring)),
        *table_files(table),
        table.with_name(f"{table.name}.json"),
    ]


def pressure_figure_files(reports: Path, trial: str) -> list[Path]:
    """Supp. Fig. 6 a-c of one trial."""
    out: list[Path] = []
    for base in PRESSURE_FIGURES:
        out += figure_files(reports / "figures" / f"{base}_{trial}")
    return out


def buoyancy_files(reports: Path) -> list[Path]:
    """Supp. Fig. 2 a and b."""
    out: list[Path] = []
    for base in BUOYANCY_FIGURES:
        out += figure_files(reports / "figures" / base)
    return out


def trial_table(reports: Path, name: str) -> Path:
    """The base of one of the trials stage's tables (``name`` one of :data:`TRIAL_TABLES`)."""
    return reports / "tables" / name


def trial_forces_figure(reports: Path, trial: str) -> Path:
    """The base of one trial's force figure with its uncertainty bands."""
    return reports / "figures" / f"trial_forces_{trial}"


def trials_files(reports: Path) -> list[Path]:
    """The trials stage's tables: trials, trial_comparison and the data of Supp. Fig. 7."""
    out: list[Path] = []
    for base in TRIAL_TABLES:
        out += table_files(trial_table(reports, base))
    return out


def comparison_figure(reports: Path) -> Path:
    """The base of the controller comparison figure (repeats, intervals)."""
    return reports / "figures" / "controller_comparison"


def station_keeping_figure(reports: Path, disturbance: str) -> Path:
    """The base of the station-keeping figure of one disturbance condition."""
    return reports / "figures" / f"station_keeping_{disturbance}"


def trial_figure_files(
    reports: Path, trials: Sequence[str], disturbances: Sequence[str] = ()
) -> list[Path]:
    """Supp. Fig. 7, the force figure of each of ``trials`` and, when ``disturbances`` are
    given, the controller comparison and each condition's station-keeping figure
    (``llpipe trial-figures``)."""
    out: list[Path] = []
    for base in TRIAL_FIGURES:
        out += figure_files(reports / "figures" / base)
    for trial in trials:
        out += figure_files(trial_forces_figure(reports, trial))
    if disturbances:
        out += figure_files(comparison_figure(reports))
        for d in sorted(set(disturbances)):
            out += figure_files(station_keeping_figure(reports, d))
    return out


def control_sim_files(reports: Path) -> list[Path]:
    """Supp. Table 1 and Supp. Fig. 4 a-d of the control study."""
    out = table_files(reports / "tables" / "supp_table1_control_sim")
    for base in CONTROL_FIGURES:
        out += figure_files(reports / "figures" / base)
    return out


def replay_files(reports: Path, trial: str) -> list[Path]:
    """``REPORTS/replay/<trial>.mcap`` and the Foxglove layout beside it."""
    replay = reports / "replay" / f"{trial}.mcap"
    return [replay, replay_layout(replay)]


def replay_layout(replay: Path) -> Path:
    """The Foxglove layout written next to a replay: ``<trial>.layout.json``."""
    return replay.with_suffix(".layout.json")


def index_files(reports: Path) -> list[Path]:
    """The index page, its JSON and the provenance record."""
    return [reports / "index.html", reports / "index.json", reports / "provenance.json"]
