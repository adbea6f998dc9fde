"""The report index lists every agreed item with the right id and reports missing ones."""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path

from click.testing import CliRunner

from pipeline.cli import main
from pipeline.config import load_campaign
from pipeline.io.numbers import over_precise
from pipeline.report.index import build_report, csv_to_html, git_commit

EXPECTED_IDS = [
    "supp-fig-2a",
    "supp-fig-2b",
    "supp-fig-3",
    "supp-fig-4a",
    "supp-fig-4b",
    "supp-fig-4c",
    "supp-fig-4d",
    "supp-fig-5",
    "supp-fig-6a",
    "supp-fig-6b",
    "supp-fig-6c",
    "supp-fig-7",
    "supp-table-1",
    "supp-table-2",
    "supp-table-3",
    "supp-table-4",
    "trial-comparison",
    "trials-table",
    "robustness-table",
    "calibration-report-cal-1",
    "calibration-report-cal-2",
]


def _index(reports: Path) -> list[dict[str, object]]:
    doc = json.loads((reports / "index.json").read_text())
    assert isinstance(doc, list)
    return doc


def test_every_present_item_has_its_id_and_files(report_case) -> None:  # type: ignore[no-untyped-def]
    case = report_case(True)
    result = build_report(load_campaign(case.manifest), case.reports)
    assert result.missing == []
    doc = _index(case.reports)
    ids = [e["id"] for e in doc]
    assert ids == EXPECTED_IDS + ["provenance"]
    for e in doc:
        assert set(e) == {"id", "title", "files"}
        assert isinstance(e["title"], str) and e["title"]
        files = e["files"]
        assert isinstance(files, list) and files == sorted(files) and files
        for f in files:
            assert not Path(f).is_absolute() and (case.reports / f).is_file()
    by_id = {e["id"]: e["files"] for e in doc}
    assert by_id["supp-fig-3"] == [
        "figures/supp_fig3_robustness_llff-low-1_ring1.png",
        "figures/supp_fig3_robustness_llff-low-1_ring1.svg",
        "figures/supp_fig3_robustness_llff-low-1_ring2.png",
        "figures/supp_fig3_robustness_llff-low-1_ring2.svg",
    ]
    assert by_id["supp-fig-7"] == [
        "figures/supp_fig7_plate_frequency_amplitude.png",
        "figures/supp_fig7_plate_frequency_amplitude.svg",
        "tables/supp_fig7_plate_frequency_amplitude.csv",
        "tables/supp_fig7_plate_frequency_amplitude.md",
    ]
    assert by_id["supp-table-2"] == ["tables/supp_table2_cal-1.csv", "tables/supp_table2_cal-1.md"]
    assert by_id["calibration-report-cal-2"] == ["calibration/cal-2.html"]
    assert by_id["trial-comparison"] == [
        "tables/trial_comparison.csv",
        "tables/trial_comparison.md",
    ]


def test_missing_items_are_listed_not_skipped(report_case) -> None:  # type: ignore[no-untyped-def]
    case = report_case(True)
    for ext in ("png", "svg"):
        (case.reports / "figures" / f"supp_fig4b_control_29b.{ext}").unlink()
    (case.reports / "calibration" / "cal-2.html").unlink()
    for p in (case.reports / "tables").glob("robustness_*"):
        p.unlink()
    result = build_report(load_campaign(case.manifest), case.reports)
    assert result.missing == ["supp-fig-4b", "robustness-table", "calibration-report-cal-2"]
    by_id = {e["id"]: e["files"] for e in _index(case.reports)}
    assert by_id["supp-fig-4b"] == [] and by_id["calibration-report-cal-2"] == []
    page = (case.reports / "index.html").read_text()
    section = page.split('<section id="supp-fig-4b">')[1].split("</section>")[0]
    assert "Missing" in section and "Supplementary Figure 4b" in section


def test_empty_reports_lists_everything_as_missing(report_case) -> None:  # type: ignore[no-untyped-def]
    case = report_case(False)
    result = build_report(load_campaign(case.manifest), case.reports)
    assert result.missing == EXPECTED_IDS
    runner = CliRunner()
    args = ["report", "--campaign", str(case.manifest), "--reports", str(case.reports)]
    res = runner.invoke(main, args)
    assert res.exit_code == 0 and "missing report items: supp-fig-2a" in res.output
    res = runner.invoke(main, [*args, "--strict"])
    assert res.exit_code == 2 and "llpipe: error:" in res.output


def test_unknown_outputs_become_extra_items_and_temporaries_are_ignored(report_case) -> None:  # type: ignore[no-untyped-def]
    case = report_case(True)
    (case.reports / "figures" / "my_new_plot.png").write_bytes(b"x")
    (case.reports / "figures" / ".supp_fig2a_static_sway_contour.abc.png").write_bytes(b"x")
    (case.reports / "bench.md").write_text(
        "# Benchmarks\n\nMeasured by `make bench`.\n\n| a | b |\n|---|---|\n| 1 | 2 |\n"
    )
    (case.reports / "replay").mkdir()
    (case.reports / "replay" / "pid-low-1.mcap").write_bytes(b"x")
    (case.reports / "replay" / "pid-low-1.layout.json").write_text("{}")
    build_report(load_campaign(case.manifest), case.reports)
    by_id = {e["id"]: e["files"] for e in _index(case.reports)}
    assert by_id["extra-my-new-plot"] == ["figures/my_new_plot.png"]
    assert by_id["bench"] == ["bench.md"]
    assert by_id["foxglove-replay"] == ["replay/pid-low-1.layout.json", "replay/pid-low-1.mcap"]
    page = (case.reports / "index.html").read_text()
    assert '<a href="replay/pid-low-1.mcap">' in page
    assert '<a href="replay/pid-low-1.layout.json">' in page
    # the Markdown is rendered: a table, inline code, its title heading not repeated
    assert "<td>1</td><td>2</td>" in page and "<code>make bench</code>" in page
    assert "| a |" not in page and "<h3>Benchmarks</h3>" not in page
    assert all(not Path(f).name.startswith(".") for fs in by_id.values() for f in fs)


def test_html_shows_figures_tables_captions_and_provenance(report_case) -> None:  # type: ignore[no-untyped-def]
    case = report_case(True)
    build_report(load_campaign(case.manifest), case.reports)
    page = (case.reports / "index.html").read_text()
    assert '<img src="figures/supp_fig2a_static_sway_contour.png"' in page
    assert '<a href="figures/supp_fig2a_static_sway_contour.svg">SVG</a>' in page
    assert '<a href="calibration/cal-1.html">' in page
    assert "reproduces Supplementary Table 1" in page
    assert "&lt;ring1&gt;" in page and "1.235" in page  # escaped and rounded CSV cells
    assert over_precise(page) == []
    for log in ("campaign.toml", "cal-1.mcap", "pid-low-1.mcap"):
        sha = hashlib.sha256((case.raw / log).read_bytes()).hexdigest()
        assert sha in page
    prov = json.loads((case.reports / "provenance.json").read_text())
    assert [i["path"] for i in prov["inputs"]] == [
        "campaign.toml",
        "cal-1.mcap",
        "cal-2.mcap",
        "pid-low-1.mcap",
        "llff-low-1.mcap",
    ]
    assert prov["versions"]["llpipe"] in page
    if "git_commit" in prov:
        assert re.fullmatch(r"[0-9a-f]{40}", prov["git_commit"]) and prov["git_commit"] in page


def test_output_is_deterministic(report_case) -> None:  # type: ignore[no-untyped-def]
    case = report_case(True)
    c = load_campaign(case.manifest)
    build_report(c, case.reports)
    first = [(case.reports / n).read_bytes() for n in ("index.json", "index.html")]
    build_report(c, case.reports)
    assert [(case.reports / n).read_bytes() for n in ("index.json", "index.html")] == first


def test_ingest_state_against_processed(report_case, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    case = report_case(True)
    processed = tmp_path / "processed"
    good = processed / "ingest" / "cal-1"
    good.mkdir(parents=True)
    sha = hashlib.sha256((case.raw / "cal-1.mcap").read_bytes()).hexdigest()
    (good / "ingest.json").write_text(json.dumps({"input_sha256": sha}))
    stale = processed / "ingest" / "pid-low-1"
    stale.mkdir(parents=True)
    (stale / "ingest.json").write_text(json.dumps({"input_sha256": "0" * 64}))
    build_report(load_campaign(case.manifest), case.reports, processed)
    prov = json.loads((case.reports / "provenance.json").read_text())
    state = {i["path"]: i.get("ingest") for i in prov["inputs"]}
    assert state == {
        "campaign.toml": None,
        "cal-1.mcap": "same",
        "cal-2.mcap": "not ingested",
        "pid-low-1.mcap": "differs",
        "llff-low-1.mcap": "not ingested",
    }


def test_git_commit_outside_a_repository(tmp_path: Path) -> None:
    assert git_commit(tmp_path) is None


def test_csv_to_html_truncates_long_tables() -> None:
    text = "a,b\n" + "".join(f"{i},x\n" for i in range(10))
    out = csv_to_html(text, max_rows=3)
    assert out.count("<tr>") == 4 and "7 more rows" in out


def test_second_ring_table_not_expected_for_one_ring(report_case) -> None:  # type: ignore[no-untyped-def]
    case = report_case(False)
    from pipeline.report.index import scan

    ids_one = [i.id for i in scan(case.reports, ["cal-1"], n_rings=1) if i.missing]
    ids_two = [i.id for i in scan(case.reports, ["cal-1"], n_rings=2) if i.missing]
    assert "supp-table-3" not in ids_one and "supp-table-3" in ids_two
    assert set(ids_two) - set(ids_one) == {"supp-table-3"}


def _headings(page: str) -> list[str]:
    return [re.sub(r"<[^>]+>", "", h) for h in re.findall(r"<h[1-6][^>]*>(.*?)</h[1-6]>", page)]


def test_page_has_unique_headings_and_no_raw_markdown(report_case) -> None:  # type: ignore[no-untyped-def]
    case = report_case(True)
    (case.reports / "bench.md").write_text("# Benchmarks\n\n| a | b |\n|---|---|\n| 1 | 2 |\n")
    build_report(load_campaign(case.manifest), case.reports)
    page = (case.reports / "index.html").read_text()
    heads = _headings(page)
    assert "Provenance" in heads and "Contents" in heads
    dupes = sorted({h for h in heads if heads.count(h) > 1})
    assert dupes == [], dupes
    text = re.sub(r"<code>.*?</code>", "", page)  # code spans may hold anything
    assert "`" not in text, text[text.index("`") - 80 : text.index("`") + 80]
    assert "<code>llpipe export-mcap</code>" in page or "foxglove-replay" not in page
    assert "<code>make bench</code>" in page
    # the contents list links the provenance to its one section
    assert '<a href="#provenance">' in page and '<section id="provenance">' in page


def test_inline_markdown_is_escaped() -> None:
    from pipeline.report.markdown import inline, to_html

    assert inline("run `a<b` & go") == "run <code>a&lt;b</code> &amp; go"
    assert to_html("<script>x</script>") == "<p>&lt;script&gt;x&lt;/script&gt;</p>"
    assert to_html("- one\n- `two`") == "<ul><li>one</li><li><code>two</code></li></ul>"
    assert to_html("## T\nbody", drop_heading="T") == "<p>body</p>"
    assert to_html("# A") == "<h3>A</h3>"


def test_campaign_pages_are_linked_at_the_top(report_case) -> None:  # type: ignore[no-untyped-def]
    case = report_case()
    build_report(load_campaign(case.manifest), case.reports)
    page = (case.reports / "index.html").read_text(encoding="utf-8")
    assert 'href="health.html"' not in page and 'href="validation.html"' not in page
    for name in ("health", "validation"):
        (case.reports / f"{name}.html").write_text(f"<html>{name}</html>")
    result = build_report(load_campaign(case.manifest), case.reports)
    assert {"campaign-health", "validation-page"} <= {i.id for i in result.items}
    page = (case.reports / "index.html").read_text(encoding="utf-8")
    top = page[page.index("<h2>Campaign and calibration pages</h2>") :]
    top = top[: top.index("</ul>")]
    for link in ("health.html", "validation.html", "calibration/cal-1.html"):
        assert f'href="{link}"' in top
    assert not result.missing  # optional pages: never missing


def test_a_hash_in_the_versions_is_not_read_as_a_number() -> None:
    """The source and lock hashes are hex: a run like ``7756875516e314`` once read as an
    over-precise number, so the check failed or passed with the code's hash. Versions are
    shown as code."""
    from pipeline.report.index import _provenance_html

    prov = {
        "campaign": "campaign.toml",
        "inputs": [],
        "versions": {"llpipe_source": "a7756875516e314f", "numpy": "2.4.6"},
    }
    page = _provenance_html(prov)
    assert "<code>a7756875516e314f</code>" in page
    assert over_precise(page) == []
