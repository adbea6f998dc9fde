"""Every Parquet output reads the same in pandas, DuckDB and polars (docs/contracts.md,
"Missing values"): a value that is not available is NaN, never Parquet NULL, so a reader
that propagates NaN and one that skips it disagree loudly instead of silently, and the
values of invalid samples are NaN so an aggregate that forgets ``valid`` cannot average them.

The outputs are those of the real stages (synth, ingest, calibrate, dynamic, forces, flow) on a
short example campaign with one railed module.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

from pipeline.cli import main
from pipeline.config import load_campaign
from pipeline.sim.campaign import default_campaign, write_campaign

duckdb = pytest.importorskip("duckdb", reason="DuckDB is a dev dependency (make install)")
pl = pytest.importorskip("polars", reason="polars is a dev dependency (make install)")


def _run(*args: str) -> None:
    res = CliRunner().invoke(main, list(args))
    assert res.exit_code == 0, res.output


@pytest.fixture(scope="module")
def processed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """PROCESSED of a one-calibration, one-trial campaign whose trial has a railed module."""
    root = tmp_path_factory.mktemp("readers")
    spec = default_campaign(duration_scale=0.1, repeats=1)
    spec = replace(
        spec,
        calibrations=spec.calibrations[:1],
        trials=tuple(t for t in spec.trials if t.name == "llff-low-fail"),
    )
    raw, out = root / "raw", root / "processed"
    write_campaign(spec, raw, seed=7)
    manifest = raw / "campaign.toml"
    camp = load_campaign(manifest)
    for log in [c.log for c in camp.calibrations] + [t.log for t in camp.trials]:
        _run(
            "ingest",
            str(log),
            "--campaign",
            str(manifest),
            "--output",
            str(out / "ingest" / log.stem),
        )
    for c in camp.calibrations:
        _run(
            "calibrate",
            str(out / "ingest" / c.log.stem),
            "--campaign",
            str(manifest),
            "--name",
            c.name,
            "--output",
            str(out / "calibration" / f"{c.name}.json"),
        )
    for t in camp.trials:
        dyn = out / "dynamic" / f"{t.name}.parquet"
        _run(
            "dynamic",
            str(out / "ingest" / t.log.stem),
            "--campaign",
            str(manifest),
            "--calibration",
            str(out / "calibration" / f"{t.calibration}.json"),
            "--output",
            str(dyn),
            "--trial",
            t.name,
        )
        _run(
            "forces",
            str(dyn),
            "--campaign",
            str(manifest),
            "--output",
            str(out / "forces" / dyn.name),
        )
        _run(
            "flow",
            str(dyn),
            "--forces",
            str(out / "forces" / dyn.name),
            "--ingest",
            str(out / "ingest" / t.log.stem),
            "--campaign",
            str(manifest),
            "--output",
            str(out / "flow" / dyn.name),
        )
    return out


def _outputs(processed: Path) -> list[Path]:
    files = sorted(processed.rglob("*.parquet"))
    kinds = {p.parent.name if p.parent.parent.name != "ingest" else "ingest" for p in files}
    assert {"ingest", "dynamic", "forces", "flow"} <= kinds, kinds
    return files


def test_no_float_column_holds_a_null(processed: Path) -> None:
    for path in _outputs(processed):
        table = pq.read_table(path)
        for f in table.schema:
            if pa.types.is_floating(f.type):
                assert table.column(f.name).null_count == 0, f"{path.name}: {f.name} has NULLs"


def _same(a: float | None, b: float) -> bool:
    if a is None:
        return False
    return (math.isnan(a) and math.isnan(b)) or a == pytest.approx(b, rel=1e-9, abs=1e-12)


def test_duckdb_and_polars_aggregates_equal_pandas(processed: Path) -> None:
    checked = 0
    con = duckdb.connect()
    for path in _outputs(processed):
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


def test_invalid_samples_hold_no_values(processed: Path) -> None:
    """The railed module's rows are ``valid = false``; their measured values are NaN in every
    reader, so a mean that forgets the flag equals one that remembers it."""
    path = next((processed / "dynamic").glob("*.parquet"))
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
