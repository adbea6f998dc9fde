"""Replaying example trials through pipeline.online gives the offline forces (issue 26,
docs/online.md "Against the offline stages").

Three short campaigns (``--repeats 1``, seed 0, every trial kind: passive, PID and LLFF at
both wave frequencies and the LLFF trial with a failing module): the realistic default (rings
in counts; the session's short example, ``--duration-scale 0.1``, tests/conftest.py), the
realistic one with rings in a pressure unit (float32 Pa over ROS 2, ``--duration-scale 0.1``)
and the clean one with absolute rings (which low-passes at 10 Hz; ``--duration-scale 0.2``,
tests/test_end_to_end_absolute.py's).

- The shared maths: with the offline stages run on the corrections the online form computes
  exactly (no play compensation, no drift line, no low-pass: the three non-causal steps) and
  the same quiet window, each trial replayed up to 5 s after its disturbance (the estimator
  is causal: the samples before a time give the whole replay's values there; the settled
  end of a realistic trial, over half of it, took half the test's time and holds no step
  the replayed part lacks), the first ring's forces agree to rounding (within 1e-4 of their
  spread over the whole trial, measured at most 8.1e-5 on the 0.1 campaigns: the look-back
  t - c in float64 ns) and
  the other ring's (own electronics, own stamps, interpolated onto the first ring's as
  offline) within 3 % of the force's std at every sample.
- The whole offline result (the forces stage's files): the vehicle force's NRMSE against the
  offline one within the bar stated per campaign (docs/online.md gives the measured values).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import subprocess
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader
from shared_fixtures import ABSOLUTE_CLEAN_ARGS, SHORT_EXAMPLE_ARGS, shared_campaign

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

#: each campaign's ``llpipe synth`` options (``None``: a copy of the session's short example,
#: tests/conftest.py ``short_example_raw``, the same options) and the make goal it is processed
#: to: the absolute one is tests/test_end_to_end_absolute.py's (``make all``, built once for
#: both by the worker that runs their common xdist group)
CAMPAIGNS: dict[str, tuple[tuple[str, ...] | None, str]] = {
    "counts": (None, "forces"),
    "float32": (
        (*SHORT_EXAMPLE_ARGS, "--encoding", "ros2", "--ring-format", "float32-pa"),
        "forces",
    ),
    "absolute": (ABSOLUTE_CLEAN_ARGS, "all"),
}

#: vehicle-force NRMSE bars against the forces stage's files, per campaign [-], outside the
#: first stuck_window_s of a failure; measured on seed 0 (docs/online.md): counts and float32
#: (--duration-scale 0.1) F_y 3.0-8.9 %, F_z 1.9-10.2 %; absolute (its causal low-pass) F_y
#: 15.7-19.5 %, F_z 19.6-36.9 % (F_y 28-58 % as measured last round, before the low-pass ran
#: from the first sample; not measured apart from the other changes since)
WHOLE_BARS = {"counts": 0.20, "float32": 0.20, "absolute": 0.70}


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
    synth_args, goal = CAMPAIGNS[kind]
    source = request.getfixturevalue("short_example_raw") if synth_args is None else synth_args
    # the key is the group's name: the absolute one is shared_fixtures.ABSOLUTE_CLEAN's
    root = shared_campaign(tmp_path_factory, f"online-{kind}", source, goal)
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
        rings, events = read_ingest(root / "processed" / "ingest" / tr.log.stem, camp)
        rate = 1e9 / float(np.median(np.diff(rings[0].t_ns)))
        calp = root / "processed" / "calibration" / f"{tr.calibration}.json"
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
    sidecar = layout.dynamic_sidecar(root / "processed" / "dynamic" / f"{trial}.parquet")
    doc = json.loads(sidecar.read_text(encoding="utf-8"))
    late = np.zeros(t.size, dtype=bool)
    for f in doc["failures"]:
        t0 = int(f["t_start_ns"])
        late |= (t >= t0) & (t <= t0 + int((camp.processing.stuck_window_s + 0.05) * 1e9))
    return late


#: the shared-maths replay stops this long after the wave maker stops [s]: the estimator is
#: causal, so a replay of the samples up to a time gives the whole replay's values there, and
#: the settled end of a realistic trial (24.5 s of its 42 s at --duration-scale 0.1; the
#: replayed part after the quiet window 0.303 of the trial's, the test's floor 0.3) holds no
#: step the part before lacks
REPLAY_AFTER_DISTURBANCE_S = 5.0


def _until(rings: Any, t_end_ns: int) -> list[Any]:
    """Each ring's samples up to ``t_end_ns`` (every per-sample array of its ``RingData``)."""
    out = []
    for rd in rings:
        k = int(np.searchsorted(rd.t_ns, t_end_ns, side="right"))
        cut = {
            f.name: getattr(rd, f.name)[:k]
            for f in dataclasses.fields(rd)
            if isinstance(getattr(rd, f.name), np.ndarray)
            and len(getattr(rd, f.name)) == rd.t_ns.size
        }
        out.append(dataclasses.replace(rd, **cut))
    return out


def test_the_shared_maths_gives_the_offline_forces(campaign: Any) -> None:
    """Every trial up to REPLAY_AFTER_DISTURBANCE_S after its disturbance (the quiet window,
    the forced part, a failure); the offline forces of the whole trial, and their spread
    over the whole trial after the window the scale of the bars."""
    kind, root, camp = campaign
    exact = dataclasses.replace(camp.processing, lowpass_hz=None)
    camp = dataclasses.replace(camp, processing=exact)
    assert len(camp.trials) == 7
    other_ring = 0.0  # worst difference of the rings after the first, in their force's std
    for tr in camp.trials:
        rings, events = read_ingest(root / "processed" / "ingest" / tr.log.stem, camp)
        calp = root / "processed" / "calibration" / f"{tr.calibration}.json"
        corr = dataclasses.replace(read_corrections(calp, camp), widths_pa={}, drift="none")
        cal = read_calibration(calp)
        off = compute_dynamic(camp, rings, cal, tr.name, events, tr.quiet_window_s, corr)
        tab = off.table
        forces = compute_forces(camp, [ring_pressures(tab, r) for r in camp.vehicle.rings])
        window = (off.window.t_start_ns, off.window.t_end_ns)
        rate = 1e9 / float(np.median(np.diff(rings[0].t_ns)))
        est = OnlineEstimator(camp, cal, corr, None, rate, quiet_window_ns=window)
        truth = json.loads((root / "raw" / "truth" / tr.log.stem / "summary.json").read_text())
        t_end = int(truth["disturbance_end_ns"] + REPLAY_AFTER_DISTURBANCE_S * 1e9)
        # the other rings one second further: their nearest sample may lie after t_end
        got = replay(est, _until(rings, t_end + 10**9), _events(events)).columns
        t = rings[0].t_ns
        replayed = t <= t_end
        assert replayed[window[1] < t].sum() > 0.3 * (t > window[1]).sum(), (kind, tr.name)
        for r, ring in enumerate(camp.vehicle.rings):
            for c in (f"{ring.name}_fy_n", f"{ring.name}_fz_n"):
                b = forces.table[c]
                a = np.full(t.size, np.nan)
                a[: got[c].size] = got[c]
                after = t > window[1]
                both = after & np.isfinite(b) & ~_detecting(root, tr.name, t, camp)
                assert both.sum() > 0.5 * after.sum(), (kind, tr.name, c)
                scale = np.std(b[both])
                both &= replayed
                # the online form is valid wherever the offline one is, after the window
                assert np.isfinite(a[both]).all(), (kind, tr.name, c)
                # rounding: the look-back t - c in float64 ns (about 256 ns at today's epoch)
                err = np.abs(a[both] - b[both]).max() / scale
                if r == 0:
                    assert err <= 1e-4, (kind, tr.name, c, err)
                else:
                    other_ring = max(other_ring, float(err))
    # The other rings: the offline forces interpolate them onto the first ring's times
    # (estimation.forces.onto_reference, issue 29), the online estimator too, two reference
    # updates late (docs/online.md). Measured on seed 0 at most 2.3e-4 of the force's std
    # (counts and float32 at --duration-scale 0.1; 1.5e-4 on counts at 0.2; 0.20 at a log's
    # last sample before the replay gave the other ring's next sample before the flush,
    # 0.30-0.36 with the nearest sample).
    assert other_ring <= 0.03, (kind, other_ring)


def test_the_whole_offline_result_within_the_stated_bar(
    campaign: Any, replayed: Callable[[str], Replayed]
) -> None:
    kind, root, camp = campaign
    worst = 0.0
    for tr in camp.trials:
        r = replayed(tr.name)
        rings, got = r.rings, r.columns
        want = read_forces(root / "processed" / "forces" / f"{tr.name}.parquet").to_frame()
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
        layout.dynamic_sidecar(root / "processed" / "dynamic" / f"{tr.name}.parquet").read_text(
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
    calp = root / "processed" / "calibration" / f"{tr.calibration}.json"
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
