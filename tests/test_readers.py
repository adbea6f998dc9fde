"""Every Parquet output reads the same in pandas, DuckDB and polars (docs/contracts.md,
"Missing values"): a value that is not available is NaN, never Parquet NULL, so a reader
that propagates NaN and one that skips it disagree loudly instead of silently, and the
values of invalid samples are NaN so an aggregate that forgets ``valid`` cannot average them.

The outputs are those of the real stages (synth, ingest, calibrate, dynamic, forces, flow) on
the session's short example campaign (tests/conftest.py ``short_example_raw``): one calibration
and its trial with a railed module, read from the ``make forces`` run tests/online/test_replay.py
shares (so marked slow like it: it runs the example campaign).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner
from shared_fixtures import shared_campaign

from pipeline.cli import main
from pipeline.config import load_campaign

duckdb = pytest.importorskip("duckdb", reason="DuckDB is a dev dependency (make install)")
pl = pytest.importorskip("polars", reason="polars is a dev dependency (make install)")

pytestmark = pytest.mark.slow


def _run(*args: str) -> None:
    res = CliRunner().invoke(main, list(args))
    assert res.exit_code == 0, res.output


#: the online-counts campaign's trial with a railed module (and its calibration's log)
TRIAL = "llff-low-fail"


@pytest.fixture(scope="module")
def outputs(
    short_example_raw: Path, tmp_path_factory: pytest.TempPathFactory
) -> tuple[Path, list[Path]]:
    """The processed folder of the session's short example through ``make forces`` (the
    campaign tests/online/test_replay.py replays, built once per run for every worker,
    tests/shared_fixtures.py), and the Parquet outputs of its trial with a railed module:
    the ingest tables of that trial and of its calibration, its dynamic and forces tables and
    its flow table (``llpipe flow`` on those, written here: ``make forces`` does not run flow
    and the shared folder is read-only)."""
    root = shared_campaign(tmp_path_factory, "online-counts", short_example_raw, "forces")
    processed = root / "processed"
    manifest = root / "raw" / "campaign.toml"
    camp = load_campaign(manifest, check_logs=False)
    trial = camp.trial(TRIAL)
    cal = next(c for c in camp.calibrations if c.name == trial.calibration)
    dyn = processed / "dynamic" / f"{TRIAL}.parquet"
    flow = tmp_path_factory.mktemp("readers") / "flow" / dyn.name
    _run(
        "flow",
        str(dyn),
        "--forces",
        str(processed / "forces" / dyn.name),
        "--ingest",
        str(processed / "ingest" / trial.log.stem),
        "--campaign",
        str(manifest),
        "--output",
        str(flow),
    )
    files = [
        *sorted((processed / "ingest" / cal.log.stem).glob("*.parquet")),
        *sorted((processed / "ingest" / trial.log.stem).glob("*.parquet")),
        dyn,
        processed / "forces" / dyn.name,
        flow,
    ]
    return processed, files


def _outputs(outputs: tuple[Path, list[Path]]) -> list[Path]:
    files = outputs[1]
    kinds = {p.parent.name if p.parent.parent.name != "ingest" else "ingest" for p in files}
    assert {"ingest", "dynamic", "forces", "flow"} <= kinds, kinds
    return files


def test_no_float_column_holds_a_null(outputs: tuple[Path, list[Path]]) -> None:
    for path in _outputs(outputs):
        table = pq.read_table(path)
        for f in table.schema:
            if pa.types.is_floating(f.type):
                assert table.column(f.name).null_count == 0, f"{path.name}: {f.name} has NULLs"


def _same(a: float | None, b: float) -> bool:
    if a is None:
        return False
    return (math.isnan(a) and math.isnan(b)) or a == pytest.approx(b, rel=1e-9, abs=1e-12)


def test_duckdb_and_polars_aggregates_equal_pandas(outputs: tuple[Path, list[Path]]) -> None:
    checked = 0
    con = duckdb.connect()
    for path in _outputs(outputs):
        df = pd.read_parquet(path)
        pdf = pl.read_parquet(path)
        assert len(pdf) == len(df)
        for c in df.columns:
            if not pd.api.types.is_float_dtype(df[c]):
                continue
            x = df[c].to_numpy(dtype=np.float64)
            if x.size == 0:  # an optional stream the log does not have: nothing to compare
                continue
            want_all = float(np.mean(x))  # NaN propagates
            finite = x[~np.isnan(x)]
            want = float(np.mean(finite)) if finite.size else math.nan
            n_nan = int(np.isnan(x).sum())
            q = f'"{c}"'
            d_all, d_fin, d_nan, d_cnt = con.execute(
                f"select avg({q}), avg({q}) filter (where not isnan({q})), "
                f"count(*) filter (where isnan({q})), count({q}) from read_parquet(?)",
                [str(path)],
            ).fetchone()
            where = f"{path.parent.name}/{path.name}:{c}"
            assert d_cnt == len(df), f"{where}: DuckDB sees NULLs"
            assert d_nan == n_nan, where
            assert _same(d_all, want_all), (where, d_all, want_all)
            assert (d_fin is None and not finite.size) or _same(d_fin, want), (where, d_fin, want)
            col = pdf[c]
            assert col.null_count() == 0, f"{where}: polars sees nulls"
            assert int(col.is_nan().sum()) == n_nan, where
            assert _same(col.mean(), want_all), where
            p_fin = col.fill_nan(None).mean()
            assert (p_fin is None and not finite.size) or _same(p_fin, want), where
            checked += 1
    assert checked > 50


def test_invalid_samples_hold_no_values(outputs: tuple[Path, list[Path]]) -> None:
    """The railed module's rows are ``valid = false``; their measured values are NaN in every
    reader, so a mean that forgets the flag equals one that remembers it."""
    processed = outputs[0]
    path = processed / "dynamic" / f"{TRIAL}.parquet"
    con = duckdb.connect()
    n_invalid, leaked = con.execute(
        "select count(*) filter (where not valid), "
        "count(*) filter (where not valid and not (isnan(dynamic_dp_pa) and isnan(dp_pa) "
        "and isnan(counts))) from read_parquet(?)",
        [str(path)],
    ).fetchone()
    assert n_invalid > 1000 and leaked == 0
    rail = con.execute(
        "select count(*) from read_parquet(?) where failure = 'rail'", [str(path)]
    ).fetchone()
    assert rail is not None and rail[0] > 0
    forgot, remembered = con.execute(
        "select avg(dynamic_dp_pa) filter (where not isnan(dynamic_dp_pa)), "
        "avg(dynamic_dp_pa) filter (where valid) from read_parquet(?)",
        [str(path)],
    ).fetchone()
    assert forgot == pytest.approx(remembered, rel=1e-12)
    # the raw counts of those samples stay in the ingest tables
    ring = pd.read_parquet(processed / "ingest" / "trial_llff_low_fail" / "ring1.parquet")
    assert np.isfinite(ring.filter(like="_counts").to_numpy()).mean() > 0.9
