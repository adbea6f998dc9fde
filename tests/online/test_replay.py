"""Replaying example trials through pipeline.online gives the offline forces (issue 26,
docs/online.md "Against the offline stages").

Three short campaigns (``--duration-scale 0.2 --repeats 1``, seed 0, every trial kind:
passive, PID and LLFF at both wave frequencies and the LLFF trial with a failing module):
the realistic default (rings in counts), the realistic one with rings in a pressure unit
(float32 Pa over ROS 2) and the clean one with absolute rings (which low-passes at 10 Hz).

- The shared maths: with the offline stages run on the corrections the online form computes
  exactly (no play compensation, no drift line, no low-pass: the three non-causal steps) and
  the same quiet window, the first ring's forces agree to rounding (within 1e-4 of their
  spread, measured at most 8e-6: the look-back t - c in float64 ns) and the other ring's
  (own electronics, own stamps, interpolated onto the first ring's as offline) within 3 %
  of the force's std at every sample.
- The whole offline result (the forces stage's files): the vehicle force's NRMSE against the
  offline one within the bar stated per campaign (docs/online.md gives the measured values).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import os
import subprocess
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader
from shared_fixtures import shared_path

from pipeline import layout
from pipeline.config import load_campaign
from pipeline.estimation.dynamic import compute_dynamic
from pipeline.estimation.forces import compute_forces, ring_pressures
from pipeline.io.contracts import read_forces
from pipeline.io.ingest_rings import read_ingest
from pipeline.io.sidecars import read_calibration, read_corrections
from pipeline.metrics import nrmse
from pipeline.online import OnlineEstimator
from pipeline.online.replay import replay

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[2]
LLPIPE = REPO / ".venv" / "bin" / "llpipe"

CAMPAIGNS = {
    "counts": [],
    "float32": ["--encoding", "ros2", "--ring-format", "float32-pa"],
    "absolute": ["--clean", "--sensors", "absolute"],
}

#: vehicle-force NRMSE bars against the forces stage's files, per campaign [-], outside the
#: first stuck_window_s of a failure; measured on seed 0 (docs/online.md): counts and float32
#: F_y 1.8-14.6 %, F_z 3.4-17.5 %; absolute (its causal low-pass) F_y 15.7-19.5 %, F_z
#: 19.6-36.9 % (F_y 28-58 % as measured last round, before the low-pass ran from the first
#: sample; not measured apart from the other changes since)
WHOLE_BARS = {"counts": 0.20, "float32": 0.20, "absolute": 0.70}


def _build(kind: str) -> Any:
    def build(root: Path) -> None:
        raw = root / "raw"
        args = ["synth", "--output", str(raw), "--duration-scale", "0.2", "--repeats", "1"]
        subprocess.run([str(LLPIPE), *args, *CAMPAIGNS[kind]], check=True, capture_output=True)
        env = {k: v for k, v in os.environ.items() if not k.startswith("MAKE")}
        out = subprocess.run(
            ["make", "-C", str(REPO), "forces", f"RAW={raw}", f"PROCESSED={root / 'proc'}"]
            + [f"REPORTS={root / 'rep'}"],
            capture_output=True,
            text=True,
            env=env,
        )
        assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]

    return build


@pytest.fixture(
    scope="module",
    # each campaign's tests a work unit of its own (tests/conftest.py): the three on both cores
    params=[
        pytest.param(k, marks=pytest.mark.xdist_group(f"online-{k}")) for k in sorted(CAMPAIGNS)
    ],
)
def campaign(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Any:
    if not LLPIPE.exists():
        pytest.skip("needs the project's .venv (make install)")
    kind = str(request.param)
    root = shared_path(tmp_path_factory, f"online-{kind}", _build(kind))
    return kind, root, load_campaign(root / "raw" / "campaign.toml", check_logs=False)


@dataclasses.dataclass(frozen=True)
class Replayed:
    """A trial's ingest, replayed through ``OnlineEstimator.from_files`` (the estimator as
    ``llpipe replay`` builds it): its rings, the replay's columns and each estimate's number
    of valid modules."""

    rings: Any
    columns: dict[str, np.ndarray]
    n_valid: np.ndarray


@pytest.fixture(scope="module")
def replayed(campaign: Any) -> Callable[[str], Replayed]:
    """Each trial's :class:`Replayed`, computed once per campaign for the tests that read it
    (a replay costs seconds: the estimator updates sample by sample)."""
    kind, root, camp = campaign

    @functools.cache
    def get(trial: str) -> Replayed:
        tr = camp.trial(trial)
        rings, events = read_ingest(root / "proc" / "ingest" / tr.log.stem, camp)
        rate = 1e9 / float(np.median(np.diff(rings[0].t_ns)))
        calp = root / "proc" / "calibration" / f"{tr.calibration}.json"
        est = OnlineEstimator.from_files(calp, camp, rate, quiet_window_s=tr.quiet_window_s)
        n_valid: list[int] = []
        got = replay(
            est, rings, _events(events), each=lambda e: n_valid.append(int(e.ring_n_valid.sum()))
        ).columns
        return Replayed(rings, got, np.array(n_valid))

    return get


def _events(events: Any) -> tuple[np.ndarray, list[str]] | None:
    if events is None:
        return None
    return np.asarray(events["t_ns"], dtype=np.int64), [str(x) for x in events["label"]]


def _detecting(root: Path, trial: str, t: np.ndarray, camp: Any) -> np.ndarray:
    """Samples within stuck_window_s after a failure starts: a frozen output is known as
    stuck only once it has stayed so long (docs/online.md), so these are left out."""
    sidecar = layout.dynamic_sidecar(root / "proc" / "dynamic" / f"{trial}.parquet")
    doc = json.loads(sidecar.read_text(encoding="utf-8"))
    late = np.zeros(t.size, dtype=bool)
    for f in doc["failures"]:
        t0 = int(f["t_start_ns"])
        late |= (t >= t0) & (t <= t0 + int((camp.processing.stuck_window_s + 0.05) * 1e9))
    return late


def test_the_shared_maths_gives_the_offline_forces(campaign: Any) -> None:
    kind, root, camp = campaign
    exact = dataclasses.replace(camp.processing, lowpass_hz=None)
    camp = dataclasses.replace(camp, processing=exact)
    assert len(camp.trials) == 7
    other_ring = 0.0  # worst difference of the rings after the first, in their force's std
    for tr in camp.trials:
        rings, events = read_ingest(root / "proc" / "ingest" / tr.log.stem, camp)
        calp = root / "proc" / "calibration" / f"{tr.calibration}.json"
        corr = dataclasses.replace(read_corrections(calp, camp), widths_pa={}, drift="none")
        cal = read_calibration(calp)
        off = compute_dynamic(camp, rings, cal, tr.name, events, tr.quiet_window_s, corr)
        tab = off.table
        forces = compute_forces(camp, [ring_pressures(tab, r) for r in camp.vehicle.rings])
        window = (off.window.t_start_ns, off.window.t_end_ns)
        rate = 1e9 / float(np.median(np.diff(rings[0].t_ns)))
        est = OnlineEstimator(camp, cal, corr, None, rate, quiet_window_ns=window)
        got = replay(est, rings, _events(events)).columns
        for r, ring in enumerate(camp.vehicle.rings):
            for c in (f"{ring.name}_fy_n", f"{ring.name}_fz_n"):
                a, b = got[c], forces.table[c]
                after = rings[0].t_ns > window[1]
                both = after & np.isfinite(b) & ~_detecting(root, tr.name, rings[0].t_ns, camp)
                assert both.sum() > 0.5 * after.sum(), (kind, tr.name, c)
                # the online form is valid wherever the offline one is, after the window
                assert np.isfinite(a[both]).all(), (kind, tr.name, c)
                # rounding: the look-back t - c in float64 ns (about 256 ns at today's epoch)
                err = np.abs(a[both] - b[both]).max() / np.std(b[both])
                if r == 0:
                    assert err <= 1e-4, (kind, tr.name, c, err)
                else:
                    other_ring = max(other_ring, float(err))
    # The other rings: the offline forces interpolate them onto the first ring's times
    # (estimation.forces.onto_reference, issue 29), the online estimator too, two reference
    # updates late (docs/online.md). Measured on seed 0 at most 1.5e-4 of the force's std
    # (counts; 0.20 at a log's last sample before the replay gave the other ring's next
    # sample before the flush, 0.30-0.36 with the nearest sample).
    assert other_ring <= 0.03, (kind, other_ring)


def test_the_whole_offline_result_within_the_stated_bar(
    campaign: Any, replayed: Callable[[str], Replayed]
) -> None:
    kind, root, camp = campaign
    worst = 0.0
    for tr in camp.trials:
        r = replayed(tr.name)
        rings, got = r.rings, r.columns
        want = read_forces(root / "proc" / "forces" / f"{tr.name}.parquet").to_frame()
        late = _detecting(root, tr.name, rings[0].t_ns, camp)
        for c in ("fy_n", "fz_n"):
            b = want[c].to_numpy()
            both = np.isfinite(got[c]) & np.isfinite(b) & ~late
            assert both.sum() > 0.6 * np.isfinite(b).sum(), (kind, tr.name, c)
            worst = max(worst, nrmse(got[c][both], b[both]))
        se = got["fy_se_n"] / want["fy_se_n"].to_numpy()
        # the online standard error leaves out the unmodelled-field and alignment terms; its
        # noise term is the covariance of the readings after the causal low-pass, as offline
        # after the zero-phase one (the raw readings' made it 1.69 on absolute passive-1)
        ratio = float(np.nanmedian(se))
        assert 0.5 < ratio < 1.5, (kind, tr.name, ratio)
    assert worst <= WHOLE_BARS[kind], (kind, worst)


def test_the_failing_module_is_dropped_online(
    campaign: Any, replayed: Callable[[str], Replayed]
) -> None:
    kind, root, camp = campaign
    tr = next(t for t in camp.trials if "fail" in t.name)
    rep = replayed(tr.name)
    rings, counts = rep.rings, rep.n_valid
    full = sum(r.n_modules for r in camp.vehicle.rings)
    # (no module is valid before the attitude history reaches back by the clock offset)
    start = int(np.argmax(counts == full))
    assert counts[start] == full, kind
    first = start + int(np.argmax(counts[start:] < full))
    assert counts[first] < full, kind
    # it drops out when the offline stage says the failure starts (a rail at once, a frozen
    # output after stuck_window_s), and stays out
    doc = json.loads(
        layout.dynamic_sidecar(root / "proc" / "dynamic" / f"{tr.name}.parquet").read_text(
            encoding="utf-8"
        )
    )
    t_fail = min(int(f["t_start_ns"]) for f in doc["failures"])
    lag_s = (int(rings[0].t_ns[first]) - t_fail) * 1e-9
    assert -0.05 <= lag_s <= camp.processing.stuck_window_s + 0.05, (kind, lag_s)
    assert (counts[first:] < full).all(), kind


def test_llpipe_replay_writes_what_the_estimator_returns(
    campaign: Any, replayed: Callable[[str], Replayed], tmp_path: Path
) -> None:
    kind, root, camp = campaign
    tr = next(t for t in camp.trials if t.controller == "llff")
    calp = root / "proc" / "calibration" / f"{tr.calibration}.json"
    out = tmp_path / "online.mcap"
    args = [str(LLPIPE), "replay", str(tr.log), "--campaign", str(root / "raw")]
    res = subprocess.run(
        [*args, "--calibration", str(calp), "--output", str(out)], capture_output=True, text=True
    )
    assert res.returncode == 0, res.stderr
    assert "over the 10000 us budget" in res.stdout
    r = replayed(tr.name)
    rings, want = r.rings, r.columns
    got = []
    with out.open("rb") as f:
        for _, _, message in make_reader(f).iter_messages():
            got.append(json.loads(message.data))
    assert len(got) == rings[0].t_ns.size
    fy = np.array([m.get("fy_n", np.nan) for m in got])
    np.testing.assert_array_equal(np.isfinite(fy), np.isfinite(want["fy_n"]))
    ok = np.isfinite(fy)
    np.testing.assert_allclose(fy[ok], want["fy_n"][ok], rtol=1e-12)
    # a calibration log has no forces: one line, exit status 2
    cal_log = next(c.log for c in camp.calibrations)
    res = subprocess.run(
        [*args[:2], str(cal_log), *args[3:], "--calibration", str(calp)],
        capture_output=True,
        text=True,
    )
    assert res.returncode == 2 and res.stderr.count("\n") == 1, res.stderr
    assert "not the log of any trial" in res.stderr
