"""The report index: ``REPORTS/index.json`` and ``REPORTS/index.html``.

The index finds the outputs of every stage by the file names the team agreed
(listed in ``docs/reports.md``) and maps each to a stable id
(``supp-fig-2a`` ... ``supp-table-4``, ``trial-comparison``, ``robustness-table``,
``calibration-report-<name>``, and the project's own additions). It reads files only to list
and show them; it computes nothing new.

``index.json`` is a list of ``{"id", "title", "files"}`` (paths relative to REPORTS, sorted) in
a fixed order: the catalogue order below, then calibration reports by name, then any figure or
table the catalogue does not know (``extra-<stem>``). An expected item with no file is kept
with ``"files": []``: listed as missing, never silently dropped. The file holds no time stamp,
so it is byte-identical for identical inputs.

``index.html`` shows every figure (the PNG inline, a link to the SVG) and table (rendered from
its CSV, links to CSV and Markdown) with a caption saying what it shows and which supplementary
item it reproduces, links the calibration reports, lists the missing items, and ends with the
provenance (input hashes, versions, git commit) that :func:`gather_provenance` also writes to
``provenance.json``.
"""

from __future__ import annotations

import csv
import dataclasses
import html
import io
import json
import re
import subprocess
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pipeline
from pipeline.config import Campaign
from pipeline.io.atomic import write_json, write_text
from pipeline.io.numbers import TABLE_CSS, format_cell, text_scale
from pipeline.io.provenance import file_sha256, versions
from pipeline.progress import progress
from pipeline.report.markdown import inline, to_html

FIGURE = ("png", "svg")
TABLE = ("csv", "md")


@dataclass(frozen=True)
class ItemSpec:
    """One entry of the catalogue.

    Attributes:
        id: stable id in ``index.json``.
        title: short title.
        caption: what it shows and which supplementary item it reproduces (HTML caption).
        patterns: glob patterns relative to REPORTS, without the extension.
        extensions: extensions each pattern is matched with.
        expected: listed as missing when no file matches (False: shown only when present).
    """

    id: str
    title: str
    caption: str
    patterns: tuple[str, ...]
    extensions: tuple[str, ...]
    expected: bool = True


def _fig(id_: str, title: str, caption: str, *stems: str) -> ItemSpec:
    return ItemSpec(id_, title, caption, tuple(f"figures/{s}" for s in stems), FIGURE)


def _tab(id_: str, title: str, caption: str, *stems: str, expected: bool = True) -> ItemSpec:
    return ItemSpec(id_, title, caption, tuple(f"tables/{s}" for s in stems), TABLE, expected)


#: The catalogue, in index order.
CATALOGUE: tuple[ItemSpec, ...] = (
    _fig(
        "supp-fig-2a",
        "Static sway force over roll and pitch",
        "Magnitude of the buoyancy component along the body sway axis, rho g V sin(roll) "
        "cos(pitch), as a contour over roll and pitch [deg], with the attitude region visited "
        "in the trials (reproduces Supplementary Figure 2a; the source's extrema at roll "
        "+-pi are corrected to +-pi/2).",
        "supp_fig2a_static_sway_contour",
    ),
    _fig(
        "supp-fig-2b",
        "Static vs dynamic sway force histograms",
        "Probability histograms of |static sway force| (buoyancy from attitude) and "
        "|dynamic sway force| from the lateral line over all trials [N] (reproduces "
        "Supplementary Figure 2b).",
        "supp_fig2b_force_histograms",
    ),
    _fig(
        "supp-fig-3",
        "Sensor-failure robustness",
        "Ring sway force over time from all modules (N modes) and from each leave-one-module-"
        "out refit with one mode fewer, per trial and ring (reproduces Supplementary "
        "Figure 3).",
        "supp_fig3_robustness_*_*",
    ),
    _fig(
        "supp-fig-4a",
        "Closed-loop simulation, model S(29a)",
        "Simulated 1-DOF sway trajectories under the oscillating background flow for PID, "
        "LLFF, sliding-mode and adaptive sliding-mode controllers assuming linear dynamics "
        "and uniform flow, model S(29a) (reproduces Supplementary Figure 4a).",
        "supp_fig4a_control_29a",
    ),
    _fig(
        "supp-fig-4b",
        "Closed-loop simulation, model S(29b)",
        "As 4a with nonlinear vehicle dynamics and uniform flow, model S(29b) (reproduces "
        "Supplementary Figure 4b).",
        "supp_fig4b_control_29b",
    ),
    _fig(
        "supp-fig-4c",
        "Closed-loop simulation, model S(29c)",
        "As 4a with nonlinear dynamics and non-uniform flow, model S(29c) (reproduces "
        "Supplementary Figure 4c).",
        "supp_fig4c_control_29c",
    ),
    _fig(
        "supp-fig-4d",
        "LLFF vs adaptive lateral line",
        "Lateral-line feedforward against the adaptive controller that integrates the "
        "lateral-line force, S(37), at 30 % sensor noise (reproduces Supplementary "
        "Figure 4d).",
        "supp_fig4d_llff_vs_adaptive_ll",
    ),
    _fig(
        "supp-fig-5",
        "Calibration fit (ring 1, sensor 4)",
        "ADC counts against the hydrostatic pressure difference of each static hold with the "
        "fitted line counts = offset + slope dP, for ring 1 module 4, per calibration "
        "(reproduces Supplementary Figure 5).",
        "supp_fig5_*",
    ),
    _fig(
        "supp-fig-6a",
        "Total pressure during a passive trial",
        "Calibrated pressure of every module of both rings [Pa] over time; solid ring 1, "
        "dashed ring 2, colour by module position (reproduces Supplementary Figure 6a).",
        "supp_fig6a_total_pressure_*",
    ),
    _fig(
        "supp-fig-6b",
        "Pressure with the static part removed",
        "Calibrated minus hydrostatic pressure [Pa]; the offsets left at the start are "
        "sensor hysteresis (reproduces Supplementary Figure 6b).",
        "supp_fig6b_static_removed_*",
    ),
    _fig(
        "supp-fig-6c",
        "Dynamic pressure after hysteresis removal",
        "Dynamic pressure [Pa] after subtracting each module's mean over the quiet window "
        "(reproduces Supplementary Figure 6c).",
        "supp_fig6c_hysteresis_removed_*",
    ),
    ItemSpec(
        "supp-fig-7",
        "Wave generator plate frequency vs amplitude",
        "Mean plate frequency [Hz] against mean plate root amplitude [mm] per controller and "
        "disturbance condition, error bars one standard deviation over all plate cycles of "
        "the repeats; the table holds the plotted numbers (reproduces Supplementary "
        "Figure 7).",
        (
            "figures/supp_fig7_plate_frequency_amplitude",
            "tables/supp_fig7_plate_frequency_amplitude",
        ),
        FIGURE + TABLE,
    ),
    ItemSpec(
        "supp-table-1",
        "Simulated tracking error per controller",
        "Mean and RMS tracking error over D of each simulated controller per noise level "
        "(10 %, 30 %) and model form S(29a-c) (reproduces Supplementary Table 1), and the "
        "mean as a bar chart with the spread over the seeds as error bars.",
        ("tables/supp_table1_control_sim", "figures/supp_table1_control_sim"),
        TABLE + FIGURE,
    ),
    _tab(
        "supp-table-2",
        "Calibration coefficients, ring 1",
        "Per module of ring 1: azimuth gamma [deg], slope [counts/Pa], offset [counts] (a ring "
        "logged in a pressure unit: in that unit, with its gain [Pa/Pa] and offset [Pa]) and "
        "R^2 of the calibration fit, per calibration (reproduces Supplementary Table 2).",
        "supp_table2_*",
    ),
    _tab(
        "supp-table-3",
        "Calibration coefficients, ring 2",
        "As Table 2 for ring 2 (reproduces Supplementary Table 3, which the source omits).",
        "supp_table3_*",
    ),
    _tab(
        "supp-table-4",
        "Calibration hold orientations",
        "Roll and pitch [deg] of each static hold found in the calibration log (reproduces "
        "Supplementary Table 4).",
        "supp_table4_*",
    ),
    _tab(
        "trial-comparison",
        "Experimental PID vs LLFF comparison",
        "Per disturbance condition: mean and RMS of |y - y_d| / D over the disturbance window "
        "averaged over repeats for PID and LLFF, the improvement 100 (PID - LLFF) / PID [%], "
        "and passive trials for reference (the experimental comparison of the main text).",
        "trial_comparison",
    ),
    _tab(
        "trials-table",
        "Per-trial metrics",
        "One row per trial: disturbance window, tracking reference, mean and RMS error over "
        "D, plate frequency [Hz] and amplitude [m] per cycle (mean, std), dynamic and static "
        "sway force statistics [N] (project addition; the data behind trial-comparison and "
        "Supplementary Figure 7).",
        "trials",
    ),
    ItemSpec(
        "robustness-table",
        "Sensor-failure error table",
        "Per trial and ring: error of the leave-one-module-out force against the full fit "
        "for each removed module, with the prediction from the geometry (the numbers behind "
        "Supplementary Figure 3).",
        ("tables/robustness_*_*",),
        (*TABLE, "json"),
    ),
)

#: Optional project additions shown when present.
OPTIONAL: tuple[ItemSpec, ...] = (
    ItemSpec(
        "campaign-health",
        "Campaign health: module validity, clock check, calibration drift",
        "One page (`llpipe health`): per ring, which modules were valid when in every trial; "
        "each trial's own clock-offset estimate with its standard error against its "
        "calibration's; every module's slope and each calibration's clock offset over the "
        "campaign, with the trials each calibration serves (project addition).",
        ("health",),
        ("html",),
        expected=False,
    ),
    ItemSpec(
        "validation-page",
        "Validation: estimates against the campaign's truth",
        "Written only by the accuracy check `make validation-page` on a campaign that carries "
        "a truth: per trial, the force estimate against the simulated truth, its NRMSE and "
        "how often the ±1 and ±2 standard-error bands cover the truth (project addition; "
        "docs/reports.md).",
        ("validation",),
        ("html",),
        expected=False,
    ),
    ItemSpec(
        "experimental-comparison",
        "Did LLFF hold station better than PID? Every repeat, with intervals",
        "Per disturbance condition: the sway error (y - y_d) / D [-] of every repeat of "
        "passive, PID and LLFF over the disturbance window (one window rule for all), and each "
        "repeat's mean |y - y_d| / D as a dot with the mean over repeats and its 95 % t "
        "interval; the panel title gives LLFF's improvement over PID with its 95 % bootstrap "
        "interval (project addition; the numbers are in trial-comparison).",
        ("figures/controller_comparison", "figures/station_keeping_*"),
        FIGURE,
        expected=False,
    ),
    ItemSpec(
        "trial-forces",
        "Vehicle force with its uncertainty, per trial",
        "Dynamic vehicle sway and heave force [N] over each trial with the +-2 standard-error "
        "band propagated from noise, calibration and latency (project addition).",
        ("figures/trial_forces_*",),
        FIGURE,
        expected=False,
    ),
    ItemSpec(
        "bench",
        "Benchmarks",
        "`make bench`: each contender against its baseline measured in the same run "
        "(project addition).",
        ("bench",),
        ("md",),
        expected=False,
    ),
    ItemSpec(
        "foxglove-replay",
        "Foxglove replay files",
        "Per trial, an MCAP file of pose, dynamic pressures and ring/vehicle forces to scrub "
        "through in Foxglove (`llpipe export-mcap`; project addition), and its Foxglove "
        "layout (`<trial>.layout.json`: import it in Foxglove's Layouts menu).",
        ("replay/*",),
        ("mcap", "json"),
        expected=False,
    ),
    ItemSpec(
        "provenance",
        "Provenance",
        "Input hashes, package and library versions and git commit of this report "
        "(project addition).",
        ("provenance",),
        ("json",),
        expected=False,
    ),
)


@dataclass(frozen=True)
class IndexItem:
    """One resolved entry of the index."""

    id: str
    title: str
    caption: str
    files: tuple[str, ...]
    expected: bool

    @property
    def missing(self) -> bool:
        """An expected item with no file."""
        return self.expected and not self.files

    def record(self) -> dict[str, Any]:
        """The ``index.json`` record."""
        return {"id": self.id, "title": self.title, "files": list(self.files)}


def _match(reports: Path, spec: ItemSpec) -> list[str]:
    found: set[str] = set()
    for pattern in spec.patterns:
        for ext in spec.extensions:
            for p in reports.glob(f"{pattern}.{ext}"):
                if p.is_file() and not p.name.startswith("."):
                    found.add(p.relative_to(reports).as_posix())
    return sorted(found)


def scan(reports: Path, calibrations: list[str], n_rings: int = 2) -> list[IndexItem]:
    """Resolve the catalogue against the files in ``reports``.

    Args:
        reports: the REPORTS folder.
        calibrations: calibration names of the campaign; each expects
            ``calibration/<name>.html``. Reports found for other names are listed too.
        n_rings: rings of the vehicle; Supp. Table 3 (second ring) is expected only with two
            or more.
    """
    items: list[IndexItem] = []
    claimed: set[str] = set()

    def add(spec: ItemSpec) -> None:
        files = _match(reports, spec)
        claimed.update(files)
        if files or spec.expected:
            items.append(IndexItem(spec.id, spec.title, spec.caption, tuple(files), spec.expected))

    for spec in CATALOGUE:
        if spec.id == "supp-table-3" and n_rings < 2:
            spec = dataclasses.replace(spec, expected=False)
        add(spec)
    found = {p.stem for p in (reports / "calibration").glob("*.html") if not p.name.startswith(".")}
    for name in sorted(set(calibrations) | found):
        add(
            ItemSpec(
                f"calibration-report-{name}",
                f"Calibration report: {name}",
                f"One page per calibration {name!r}: per-module fits (cf. Supplementary Figure "
                "5), slope/offset/R^2 (Supplementary Tables 2, 3), hold orientations "
                "(Supplementary Table 4), poor-fit flags and the change against the previous "
                "calibration.",
                (f"calibration/{name}",),
                ("html",),
                expected=name in calibrations,
            )
        )
    for spec in OPTIONAL:
        add(spec)
    extras: dict[str, list[str]] = {}
    for folder, exts in (("figures", FIGURE), ("tables", TABLE)):
        for ext in exts:
            for p in (reports / folder).glob(f"*.{ext}"):
                rel = p.relative_to(reports).as_posix()
                if p.is_file() and not p.name.startswith(".") and rel not in claimed:
                    extras.setdefault(p.stem, []).append(rel)
    for stem in sorted(extras):
        slug = re.sub(r"[^a-z0-9]+", "-", stem.lower()).strip("-")
        items.append(
            IndexItem(
                f"extra-{slug}",
                stem,
                "An output not in the agreed catalogue (see docs/reports.md).",
                tuple(sorted(extras[stem])),
                False,
            )
        )
    return items


# --------------------------------------------------------------------------------------------
# Provenance
# --------------------------------------------------------------------------------------------


def git_commit(repo: Path | None = None) -> str | None:
    """``git rev-parse HEAD`` of the package's repository, or None when there is none."""
    here = repo or Path(pipeline.__file__).resolve().parent.parent
    try:
        out = subprocess.run(
            ["git", "-C", str(here), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=10,
            check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    sha = out.stdout.strip()
    return sha if out.returncode == 0 and re.fullmatch(r"[0-9a-f]{40}", sha) else None


def gather_provenance(campaign: Campaign, processed: Path | None = None) -> dict[str, Any]:
    """Hashes of the manifest and every log it names, versions, and the git commit.

    With ``processed``, also says per log whether ``ingest/<log>/ingest.json`` was built from
    the same bytes (``input_sha256``): ``"same"``, ``"differs"`` or ``"not ingested"``.
    """
    raw = campaign.raw_dir
    named = [campaign.manifest_path] + [c.log for c in campaign.calibrations]
    named += [t.log for t in campaign.trials]
    seen: list[Path] = []
    for p in named:
        if p not in seen:
            seen.append(p)
    inputs = []
    for p in progress(seen, "hashing inputs", length=len(seen)):
        rel = p.resolve().relative_to(raw.resolve()).as_posix()
        entry: dict[str, Any] = {"path": rel, "sha256": file_sha256(p)}
        if processed is not None and p != campaign.manifest_path:
            entry["ingest"] = _ingest_state(processed, campaign.log_name(p), entry["sha256"])
        inputs.append(entry)
    prov: dict[str, Any] = {
        "campaign": campaign.name,
        "inputs": inputs,
        "versions": versions(),
    }
    sha = git_commit()
    if sha is not None:
        prov["git_commit"] = sha
    return prov


def _ingest_state(processed: Path, log: str, sha: str) -> str:
    path = processed / "ingest" / log / "ingest.json"
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return "not ingested"
    return "same" if isinstance(doc, dict) and doc.get("input_sha256") == sha else "differs"


# --------------------------------------------------------------------------------------------
# HTML
# --------------------------------------------------------------------------------------------

_CSS = (
    """
body{font-family:system-ui,sans-serif;max-width:72rem;margin:2rem auto;padding:0 1rem;
color:#222;line-height:1.45}
h1{font-size:1.6rem}h2{font-size:1.2rem;margin-top:2.2rem;border-bottom:1px solid #ddd}
figure{margin:1rem 0}img{max-width:100%;border:1px solid #eee}
figcaption,.caption{color:#444;font-size:.92rem}
.missing{color:#b00}.id{color:#888;
font-family:monospace;font-size:.85rem}code{font-size:.85rem}nav li{margin:.1rem 0}
td code{white-space:normal;overflow-wrap:anywhere}
"""
    + TABLE_CSS
)


def csv_to_html(text: str, max_rows: int = 200) -> str:
    """An HTML table of CSV text, its numbers by the page rules (pipeline/io/numbers.py:
    4 significant figures, round-off zeros as 0, time stamps to the ms), at most ``max_rows``
    rows."""
    rows = list(csv.reader(io.StringIO(text)))
    if not rows:
        return "<p>(empty table)</p>"
    head = "".join(f"<th>{html.escape(c)}</th>" for c in rows[0])
    shown = rows[1 : max_rows + 1]
    scales = [text_scale([r[j] for r in shown if j < len(r)]) for j in range(len(rows[0]))]
    body = []
    for r in shown:
        cells = (
            format_cell(c, scales[j] if j < len(scales) else 0.0, missing="")
            for j, c in enumerate(r)
        )
        body.append("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in cells) + "</tr>")
    more = len(rows) - 1 - max_rows
    tail = f"<p>... {more} more rows in the CSV.</p>" if more > 0 else ""
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>{tail}"


def _item_html(reports: Path, item: IndexItem) -> str:
    e = html.escape
    out = [
        f'<section id="{e(item.id)}"><h2>{e(item.title)} <span class="id">{e(item.id)}</span></h2>'
    ]
    out.append(f'<p class="caption">{inline(item.caption)}</p>')
    if item.missing:
        out.append('<p class="missing">Missing: no file of this item was found.</p>')
    files = set(item.files)
    for f in item.files:
        p = Path(f)
        name = e(p.stem)
        if p.suffix == ".png":
            svg = p.with_suffix(".svg").as_posix()
            link = f' &middot; <a href="{e(svg)}">SVG</a>' if svg in files else ""
            out.append(
                f'<figure><img src="{e(f)}" alt="{name}"><figcaption><code>{name}</code>'
                f"{link}</figcaption></figure>"
            )
        elif p.suffix == ".svg" and p.with_suffix(".png").as_posix() not in files:
            out.append(
                f'<figure><img src="{e(f)}" alt="{name}"><figcaption><code>{name}'
                "</code></figcaption></figure>"
            )
        elif p.suffix == ".csv":
            md = p.with_suffix(".md").as_posix()
            link = f' &middot; <a href="{e(md)}">Markdown</a>' if md in files else ""
            text = (reports / f).read_text(encoding="utf-8")
            out.append(
                f'<p><code>{name}</code>: <a href="{e(f)}">CSV</a>{link}</p>{csv_to_html(text)}'
            )
        elif p.suffix == ".md" and p.with_suffix(".csv").as_posix() not in files:
            text = (reports / f).read_text(encoding="utf-8")
            out.append(
                f'<p><a href="{e(f)}"><code>{e(f)}</code></a></p>'
                + to_html(text, drop_heading=item.title)
            )
        elif p.suffix not in (".svg", ".md"):
            out.append(f'<p><a href="{e(f)}">{e(f)}</a></p>')
    out.append("</section>")
    return "\n".join(out)


def _provenance_html(prov: dict[str, Any]) -> str:
    e = html.escape
    rows = "".join(
        f"<tr><td><code>{e(str(i['path']))}</code></td><td><code>{e(str(i['sha256']))}</code>"
        f"</td><td>{e(str(i.get('ingest', '')))}</td></tr>"
        for i in prov["inputs"]
    )
    # each value in <code>: a hash is not a number (a hex run such as 1234e314 would read as one)
    vers = ", ".join(
        f"{e(k)} <code>{e(str(v))}</code>" for k, v in sorted(prov["versions"].items())
    )
    commit = prov.get("git_commit")
    git = f"<p>Git commit: <code>{e(commit)}</code></p>" if commit else ""
    return (
        '<section id="provenance"><h2>Provenance</h2>'
        f"<p>Campaign <code>{e(str(prov['campaign']))}</code>. SHA-256 of the manifest and of "
        "every log it names (ingest: whether PROCESSED was built from the same bytes).</p>"
        f"<table><thead><tr><th>input</th><th>sha256</th><th>ingest</th></tr></thead>"
        f"<tbody>{rows}</tbody></table><p>Versions: {vers}.</p>{git}"
        '<p>Also in <a href="provenance.json">provenance.json</a>.</p></section>'
    )


def render_html(reports: Path, items: list[IndexItem], prov: dict[str, Any]) -> str:
    """The whole ``index.html`` page (no time stamp: identical inputs give identical bytes)."""
    e = html.escape
    missing = [i for i in items if i.missing]
    nav = "".join(
        f'<li><a href="#{e(i.id)}">{e(i.title)}</a> <span class="id">{e(i.id)}</span>'
        + (' <span class="missing">(missing)</span>' if i.missing else "")
        + "</li>"
        for i in items
    )
    cal_links = "".join(
        f'<li><a href="{e(f)}">{e(i.title)}</a></li>'
        for i in items
        if i.id.startswith("calibration-report-") or i.id in ("campaign-health", "validation-page")
        for f in i.files
    )
    miss = (
        '<p class="missing">Missing items: '
        + ", ".join(f'<a href="#{e(i.id)}">{e(i.id)}</a>' for i in missing)
        + "</p>"
        if missing
        else "<p>Every expected item is present.</p>"
    )
    # the provenance item is the page's closing section (one heading, the nav links to it)
    body = "\n".join(_item_html(reports, i) for i in items if i.id != "provenance")
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>llpipe report: {e(str(prov['campaign']))}</title><style>{_CSS}</style></head>"
        f"<body><h1>Lateral-line pipeline report: {e(str(prov['campaign']))}</h1>"
        "<p>Every figure and table of this reproduction of the supplementary material of "
        "Krieg, Nelson and Mohseni (Nature Machine Intelligence, 2019), with what each shows. "
        "How to read them: <code>docs/reports.md</code>. Machine-readable list: "
        f'<a href="index.json">index.json</a>.</p>{miss}'
        f"<h2>Contents</h2><nav><ul>{nav}</ul></nav>"
        f"<h2>Campaign and calibration pages</h2><ul>{cal_links or '<li>none found</li>'}</ul>"
        f"{body}\n{_provenance_html(prov)}"
        f"<footer><p>llpipe {e(pipeline.__version__)}</p></footer></body></html>\n"
    )


@dataclass(frozen=True)
class ReportResult:
    """What :func:`build_report` wrote and found."""

    items: tuple[IndexItem, ...]
    written: tuple[Path, ...]

    @property
    def missing(self) -> list[str]:
        """Ids of the expected items with no file."""
        return [i.id for i in self.items if i.missing]


def build_report(campaign: Campaign, reports: Path, processed: Path | None = None) -> ReportResult:
    """Write ``provenance.json``, ``index.json`` and ``index.html`` into ``reports``.

    Args:
        campaign: the loaded manifest (its logs are hashed; its calibrations are expected to
            have a report page).
        reports: the REPORTS folder to index.
        processed: optional PROCESSED folder, to check the ingest outputs against the logs.
    """
    reports.mkdir(parents=True, exist_ok=True)
    prov = gather_provenance(campaign, processed)
    written = [write_json(reports / "provenance.json", prov)]
    items = scan(reports, [c.name for c in campaign.calibrations], len(campaign.vehicle.rings))
    written.append(write_json(reports / "index.json", [i.record() for i in items]))
    written.append(write_text(reports / "index.html", render_html(reports, items, prov)))
    return ReportResult(tuple(items), tuple(written))
