"""The example campaign: manifest, logs, truth, physics consistency, closed loop, rules."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from pipeline.config import load_campaign
from pipeline.physics.attitude import gravity_body, normalize_quaternions
from pipeline.physics.fourier import field
from pipeline.physics.hydrostatics import static_dp
from pipeline.physics.sensor import dp_from_counts
from pipeline.sim.campaign import CampaignSpec, SynthError, default_campaign, write_campaign

REPO = Path(__file__).resolve().parents[2]


def _read_json_log(path: Path) -> dict[str, list[tuple[int, dict[str, Any]]]]:
    """Each topic's (log time, message) in the order the file holds them (not re-sorted by
    log time, which cost half the read: the tests' checks of increasing stamps then also
    hold the writer to writing each topic in time order)."""
    out: dict[str, list[tuple[int, dict[str, Any]]]] = {}
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        for _, channel, message in reader.iter_messages(log_time_order=False):
            out.setdefault(channel.topic, []).append((message.log_time, json.loads(message.data)))
    return out


def _stamp(m: dict[str, Any]) -> int:
    return int(m["timestamp"]["sec"]) * 1_000_000_000 + int(m["timestamp"]["nsec"])


@pytest.fixture(scope="module")
def logs(campaign_dir: Path) -> dict[str, dict[str, list[tuple[int, dict[str, Any]]]]]:
    return {p.stem: _read_json_log(p) for p in sorted(campaign_dir.glob("*.mcap"))}


def _truth(campaign_dir: Path, log: str, ring: str) -> pd.DataFrame:
    return pd.read_parquet(campaign_dir / "truth" / log / f"{ring}.parquet")


def _summary(campaign_dir: Path, log: str) -> dict[str, Any]:
    return dict(json.loads((campaign_dir / "truth" / log / "summary.json").read_text()))


def test_manifest_loads_and_lists_the_campaign(campaign_dir: Path) -> None:
    c = load_campaign(campaign_dir / "campaign.toml")
    assert [x.name for x in c.calibrations] == ["cal-1", "cal-2"]
    names = [t.name for t in c.trials]
    for expected in ("passive-1", "pid-low-1", "llff-low-1", "llff-low-fail", "pid-high-1"):
        assert expected in names
    assert {t.controller for t in c.trials} == {"passive", "pid", "llff"}
    assert {t.disturbance for t in c.trials} == {"low", "high"}
    assert c.vehicle.body_in_rigid_body == (0.0, 0.0, 0.0, 1.0)
    assert c.vehicle.world_up == (0.0, 0.0, 1.0)
    assert "body_in_rigid_body" not in (campaign_dir / "campaign.toml").read_text()
    assert all(t.calibration in ("cal-1", "cal-2") for t in c.trials)
    assert abs(c.vehicle.fluid_density_kg_m3 * 9.81 * c.vehicle.volume_m3 - 345) < 2
    # a manifest quiet window lies inside the true one
    stated = [t for t in c.trials if t.quiet_window_s is not None]
    assert stated
    for t in stated:
        s = _summary(campaign_dir, t.log.stem)
        df = _truth(campaign_dir, t.log.stem, "ring1")
        df2 = _truth(campaign_dir, t.log.stem, "ring2")
        first = min(int(df["t_ns"].iloc[0]), int(df2["t_ns"].iloc[0]))
        a, b = (first + np.asarray(t.quiet_window_s) * 1e9).astype(np.int64)
        assert s["quiet_window"]["t_start_ns"] <= a < b <= s["quiet_window"]["t_end_ns"]


def test_every_log_opens_with_crc_validation_and_has_the_streams(
    campaign_dir: Path, logs: dict[str, Any]
) -> None:
    c = load_campaign(campaign_dir / "campaign.toml")
    with_events = 0
    for log in [x.log for x in c.calibrations] + [t.log for t in c.trials]:
        topics = logs[log.stem]
        for ring in c.vehicle.rings:
            msgs = topics[ring.topic]
            assert all(len(m["counts"]) == ring.n_modules for _, m in msgs)
            t = np.array([_stamp(m) for _, m in msgs])
            assert np.all(np.diff(t) > 0)
            assert np.all(t == np.array([lt for lt, _ in msgs]))  # log_time = sample time
            rate = (len(t) - 1) / ((t[-1] - t[0]) / 1e9)
            assert 190 < rate < 210
        pose_t = np.array([_stamp(m) for _, m in topics["/mocap/pose"]])
        rate = (len(pose_t) - 1) / ((pose_t[-1] - pose_t[0]) / 1e9)
        assert 105 < rate < 125
        dt = np.diff(pose_t) / 1e9
        assert dt.std() > 1e-4  # jitter
        starts = {min(_stamp(m) for _, m in msgs) for msgs in topics.values() if len(msgs) > 10}
        assert len(starts) == len([1 for msgs in topics.values() if len(msgs) > 10])
        with_events += "/events" in topics
        if log in [t.log for t in c.trials]:
            ctrl = topics["/controller/state"]
            ct = np.array([_stamp(m) for _, m in ctrl])
            assert 48 < (len(ct) - 1) / ((ct[-1] - ct[0]) / 1e9) < 52
            pt = np.array([_stamp(m) for _, m in topics["/wave_generator/plate"]])
            assert 95 < (len(pt) - 1) / ((pt[-1] - pt[0]) / 1e9) < 105
    assert 0 < with_events < len(c.calibrations) + len(c.trials)


def test_truth_tables_follow_the_contract(campaign_dir: Path, logs: dict[str, Any]) -> None:
    c = load_campaign(campaign_dir / "campaign.toml")
    for log in [x.log for x in c.calibrations] + [t.log for t in c.trials]:
        s = _summary(campaign_dir, log.stem)
        assert {"sensors", "holds", "quiet_window", "disturbance_start_ns", "failures"} <= set(s)
        assert len(s["sensors"]) == sum(r.n_modules for r in c.vehicle.rings)
        for ring in c.vehicle.rings:
            df = _truth(campaign_dir, log.stem, ring.name)
            required = ["t_ns", "fy_n", "fz_n", "a1", "a2", "a3", "b1", "b2", "b3"]
            for k in range(1, ring.n_modules + 1):
                required += [f"m{k}_dynamic_pa", f"m{k}_static_pa", f"m{k}_offset_pa"]
            required += ["roll_rad", "pitch_rad", "gx", "gy", "gz", "y_m"]
            assert set(required) <= set(df.columns)
            assert df["t_ns"].dtype == np.int64
            logged = np.array([_stamp(m) for _, m in logs[log.stem][ring.topic]])
            np.testing.assert_array_equal(df["t_ns"].to_numpy(), logged)


def test_truth_field_integrates_to_the_ring_force(campaign_dir: Path) -> None:
    c = load_campaign(campaign_dir / "campaign.toml")
    n = 2048
    g = (np.arange(n) + 0.5) * 2 * np.pi / n
    for ring in c.vehicle.rings:
        df = _truth(campaign_dir, "trial_llff_high_1", ring.name)
        coef = df[["a1", "a2", "a3", "b1", "b2", "b3"]].to_numpy()[::7]
        p = field(coef, g)
        k = -ring.segment_length_m * c.vehicle.radius_m * 2 * np.pi / n
        fy = k * (p * np.sin(g)).sum(axis=1)
        fz = k * (p * np.cos(g)).sum(axis=1)
        np.testing.assert_allclose(fy, df["fy_n"].to_numpy()[::7], atol=1e-9)
        np.testing.assert_allclose(fz, df["fz_n"].to_numpy()[::7], atol=1e-9)
        assert np.abs(df["fy_n"]).max() > 2.0  # a real disturbance, not zeros
        # higher modes present (at the campaign's KC of 0.6-1.3 mostly the force-free mode 2)
        assert np.abs(df[["a2", "b2", "a3", "b3"]].to_numpy()).max() > 0.5


def test_forces_are_in_the_source_regime(campaign_dir: Path) -> None:
    c = load_campaign(campaign_dir / "campaign.toml")
    dyn, stat = [], []
    for t in c.trials:
        s = _summary(campaign_dir, t.log.stem)
        r1 = _truth(campaign_dir, t.log.stem, "ring1")
        r2 = _truth(campaign_dir, t.log.stem, "ring2")
        tt = r1["t_ns"].to_numpy()
        fy = r1["fy_n"].to_numpy() + np.interp(tt, r2["t_ns"], r2["fy_n"])
        d = tt >= s["disturbance_start_ns"]
        dyn.append(np.abs(fy[d]))
        stat.append(345 * np.abs(r1["gy"].to_numpy()[d]))
        roll = np.degrees(np.abs(r1["roll_rad"].to_numpy()))
        assert roll.max() < 35
    dyn_all, stat_all = np.concatenate(dyn), np.concatenate(stat)
    assert np.percentile(dyn_all, 90) < 18  # "vast majority of dynamic forces below 18 N"
    assert np.percentile(dyn_all, 75) > 2
    assert stat_all.max() > 100  # static sway forces reach 100+ N


def test_counts_follow_the_sensor_model(campaign_dir: Path, logs: dict[str, Any]) -> None:
    """(counts - offset)/slope = static + dynamic + hysteresis, up to noise and quantisation."""
    log = "trial_pid_low_1"
    s = _summary(campaign_dir, log)
    for ring in ("ring1", "ring2"):
        df = _truth(campaign_dir, log, ring)
        counts = np.array([m["counts"] for _, m in logs[log][f"/lateral_line/{ring}"]], float)
        sens = [x for x in s["sensors"] if x["ring"] == ring]
        slope = np.array([x["slope_counts_per_pa"] for x in sens])
        off = np.array([x["offset_counts"] for x in sens])
        hyst = np.array([x["hysteresis_pa"] for x in sens])
        dp = dp_from_counts(counts, slope, off)
        model = np.stack(
            [df[f"m{k}_static_pa"] + df[f"m{k}_dynamic_pa"] for k in range(1, 7)], axis=1
        )
        resid = (dp - model - hyst) * slope  # [counts]
        np.testing.assert_allclose(resid.mean(axis=0), 0.0, atol=0.1)
        noise = sens[0]["noise_counts"]
        assert 0.5 <= noise <= 2.0  # "a few counts" of noise, plus quantisation (1/12)
        np.testing.assert_allclose(resid.std(axis=0), np.sqrt(noise**2 + 1 / 12), rtol=0.1)
        # the offset the quiet-window zeroing should find is relative to the calibration's
        cal = _summary(campaign_dir, "calibration_1")
        h_cal = np.array([x["hysteresis_pa"] for x in cal["sensors"] if x["ring"] == ring])
        np.testing.assert_allclose(
            df[[f"m{k}_offset_pa" for k in range(1, 7)]].iloc[0], hyst - h_cal
        )


def test_static_part_from_logged_attitude_matches(campaign_dir: Path, logs: dict[str, Any]) -> None:
    """Static dP from the noisy, jittered mocap attitude matches the generator's.

    Expected accuracy: mocap angle noise 0.02 deg rms -> rho g R * 3.5e-4 ~ 0.3 Pa rms per
    module; linear interpolation of 120 Hz poses adds less than that at 30 deg/s.
    """
    c = load_campaign(campaign_dir / "campaign.toml")
    v = c.vehicle
    for log in ("trial_llff_high_1", "calibration_1"):
        pose = logs[log]["/mocap/pose"]
        tp = np.array([_stamp(m) for _, m in pose])
        q = np.array([[m["pose"]["orientation"][k] for k in "xyzw"] for _, m in pose])
        for ring in v.rings:
            df = _truth(campaign_dir, log, ring.name)
            t = df["t_ns"].to_numpy()
            inside = (t > tp[0]) & (t < tp[-1])
            qi = np.stack([np.interp(t[inside], tp, q[:, i]) for i in range(4)], axis=-1)
            g_b = gravity_body(normalize_quaternions(qi), v.world_up)
            sdp = static_dp(
                g_b,
                ring.gamma,
                ring.port_separation_rad,
                v.fluid_density_kg_m3,
                v.gravity_m_s2,
                v.radius_m,
            )
            truth = df[[f"m{k}_static_pa" for k in range(1, 7)]].to_numpy()[inside]
            err = sdp - truth
            assert np.sqrt(np.mean(err**2)) < 1.0, log
            assert np.percentile(np.abs(err), 99.9) < 4.0, log
            assert np.ptp(truth) > 300  # the static part is large and varies


def test_quiet_window_is_quiet_and_long_enough(campaign_dir: Path) -> None:
    c = load_campaign(campaign_dir / "campaign.toml")
    for t in c.trials:
        s = _summary(campaign_dir, t.log.stem)
        q = s["quiet_window"]
        assert q["t_end_ns"] - q["t_start_ns"] >= 5e9
        assert s["disturbance_start_ns"] > q["t_end_ns"]
        df = _truth(campaign_dir, t.log.stem, "ring1")
        tt = df["t_ns"].to_numpy()
        quiet = (tt >= q["t_start_ns"]) & (tt < q["t_end_ns"])
        dyn = df[[f"m{k}_dynamic_pa" for k in range(1, 7)]].to_numpy()
        # only the controller's dither on sensor noise: below one ADC count (~1.7 Pa); with the
        # potential-flow added mass (10x the source's m_a) the dither's added-mass pressure
        # reaches about 1.2 Pa (it was 0.5 with the source setting); its mean, what the
        # quiet-window zeroing sees, must stay negligible
        assert np.abs(dyn[quiet]).max() < 1.5
        # (0.09 Pa with the potential-flow added mass, 0.01 with the source's: a force bias of
        # about 0.015 N after zeroing, 0.2 % of the disturbance's RMS force)
        assert np.abs(dyn[quiet].mean(axis=0)).max() < 0.15
        assert np.abs(dyn[tt > s["disturbance_start_ns"] + 2e9]).max() > 5


def test_calibration_holds_cover_table_4(campaign_dir: Path, logs: dict[str, Any]) -> None:
    s = _summary(campaign_dir, "calibration_1")
    assert len(s["holds"]) == 7
    rolls = np.degrees([h["roll_rad"] for h in s["holds"]])
    pitches = np.degrees([h["pitch_rad"] for h in s["holds"]])
    np.testing.assert_allclose(rolls, [-0.1, 30.0, -58.6, -84.0, 51.7, 84.3, 0.1], atol=4)
    np.testing.assert_allclose(pitches, [0.7, 4.6, 0.9, 5.7, 2.5, 30.7, -19.4], atol=4)
    assert all(h["t_end_ns"] - h["t_start_ns"] >= 8e9 for h in s["holds"])
    labels = [m["label"] for _, m in logs["calibration_1"]["/events"]]
    assert labels.count("hold_start") == 7 and labels.count("hold_end") == 7
    assert "/events" not in logs["calibration_2"]


def test_failed_module_reads_the_rail_from_its_failure_time(
    campaign_dir: Path, logs: dict[str, Any]
) -> None:
    s = _summary(campaign_dir, "trial_llff_low_fail")
    (f,) = s["failures"]
    msgs = logs["trial_llff_low_fail"][f"/lateral_line/{f['ring']}"]
    t = np.array([_stamp(m) for _, m in msgs])
    col = np.array([m["counts"][f["module"] - 1] for _, m in msgs], float)
    assert np.all(col[t >= f["t_start_ns"]] == 4095)
    assert np.all(col[t < f["t_start_ns"]] < 0.95 * 4095 + 1)


def _position_error(logs: dict[str, Any], log: str, start_ns: int) -> float:
    pose = logs[log]["/mocap/pose"]
    ctrl = logs[log]["/controller/state"]
    t = np.array([_stamp(m) for _, m in pose])
    y = np.array([m["pose"]["position"]["y"] for _, m in pose])
    sp = ctrl[0][1]["setpoint_y_m"]
    d = t >= start_ns
    return float(np.sqrt(np.mean((y[d] - sp) ** 2)))


@pytest.mark.parametrize("dist", ["low", "high"])
def test_llff_tracks_better_than_pid(campaign_dir: Path, logs: dict[str, Any], dist: str) -> None:
    err = {}
    for ctrl in ("pid", "llff", "passive"):
        name = (
            f"trial_{ctrl}_{dist}_1"
            if ctrl != "passive"
            else ("trial_passive_1" if dist == "low" else "trial_passive_2")
        )
        s = _summary(campaign_dir, name)
        err[ctrl] = _position_error(logs, name, s["disturbance_start_ns"])
    # LLFF holds station better than PID and than no control. PID is not asserted to beat
    # passive: with the Froude-Krylov and potential-flow added-mass forces a free neutrally
    # buoyant hull moves with the water, and PID at K_p = K_d = 90 cannot hold it against the
    # inertial forcing at 0.3-0.6 Hz (|y / xi| ~ 1 for the flow displacement xi; docs/synth.md)
    assert err["llff"] < err["pid"]
    assert err["llff"] < err["passive"]


def test_same_seed_same_bytes_and_other_seed_differs(
    tmp_path: Path, tiny_spec: CampaignSpec, seed: int
) -> None:
    spec = tiny_spec
    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    write_campaign(spec, a, seed=seed)
    write_campaign(spec, b, seed=seed)
    write_campaign(spec, c, seed=seed + 1)
    files = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    assert len(files) >= 2 + 2 * 3
    for f in files:
        assert (a / f).read_bytes() == (b / f).read_bytes(), f
    assert (a / "trial_llff_low_fail.mcap").read_bytes() != (
        c / "trial_llff_low_fail.mcap"
    ).read_bytes()


def test_refuses_to_overwrite_without_force(tmp_path: Path, tiny_spec: CampaignSpec) -> None:
    spec = replace(tiny_spec, trials=())
    out = tmp_path / "raw"
    write_campaign(spec, out, seed=1)
    before = (out / "calibration_1.mcap").read_bytes()
    with pytest.raises(SynthError, match="campaign.toml exists"):
        write_campaign(spec, out, seed=2)
    assert (out / "calibration_1.mcap").read_bytes() == before
    write_campaign(spec, out, seed=2, force=True)
    assert (out / "calibration_1.mcap").read_bytes() != before
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporaries left


def test_bad_options_are_one_line_errors(tiny_spec: CampaignSpec) -> None:
    with pytest.raises(SynthError, match="duration-scale"):
        default_campaign(duration_scale=0.0)
    with pytest.raises(SynthError, match="encoding"):
        write_campaign(tiny_spec, "/nonexistent/x", encoding="xml")


def test_ros2_logs_decode_with_mcap_ros2(ros2_dir: Path) -> None:
    c = load_campaign(ros2_dir / "campaign.toml")
    for log in [x.log for x in c.calibrations] + [t.log for t in c.trials]:
        seen: dict[str, int] = {}
        with open(log, "rb") as f:
            reader = make_reader(f, validate_crcs=True, decoder_factories=[DecoderFactory()])
            for schema, channel, message, msg in reader.iter_decoded_messages():
                assert schema is not None and schema.encoding == "ros2msg"
                assert channel.message_encoding == "cdr"
                seen[schema.name] = seen.get(schema.name, 0) + 1
                if schema.name == "lateral_line_msgs/msg/RingSample":
                    assert len(msg.counts) == len(msg.valid) == 6
                    st = msg.header.stamp
                    assert st.sec * 1_000_000_000 + st.nanosec == message.log_time
                if schema.name == "geometry_msgs/msg/PoseStamped":
                    q = msg.pose.orientation
                    assert abs(q.x**2 + q.y**2 + q.z**2 + q.w**2 - 1) < 1e-9
        assert seen["lateral_line_msgs/msg/RingSample"] > 1000
        assert seen["geometry_msgs/msg/PoseStamped"] > 500


def test_hysteresis_walks_and_electronics_drift_between_rounds(campaign_dir: Path) -> None:
    c = load_campaign(campaign_dir / "campaign.toml")
    order = ["calibration_1"] + [t.log.stem for t in c.trials if t.calibration == "cal-1"]
    h = np.array(
        [[x["hysteresis_pa"] for x in _summary(campaign_dir, log)["sensors"]] for log in order]
    )
    steps = np.diff(h, axis=0)
    assert 2.0 < steps.std() < 10.0  # a random walk of a few Pa per log
    assert np.all(np.abs(steps) > 0)
    s1 = _summary(campaign_dir, "calibration_1")["sensors"]
    s2 = _summary(campaign_dir, "calibration_2")["sensors"]
    slopes1 = np.array([x["slope_counts_per_pa"] for x in s1])
    slopes2 = np.array([x["slope_counts_per_pa"] for x in s2])
    assert 0 < np.abs(slopes2 / slopes1 - 1).max() < 0.05
    ring1 = [x for x in s1 if x["ring"] == "ring1"]
    np.testing.assert_allclose(
        [x["slope_counts_per_pa"] for x in ring1], [0.6040, 0.6640, 0.5580, 0.5936, 0.6557, 0.5758]
    )
