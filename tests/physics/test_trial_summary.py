"""SE of a trial's mean and RMS force (pipeline/physics/trial_summary.py, U7), by Monte Carlo."""

from __future__ import annotations

import numpy as np

from pipeline.physics.trial_summary import summary_se


def test_constant_errors_do_not_average_away_and_the_se_covers() -> None:
    """Force = truth + c g(t) (a constant-parameter error c ~ N(0, 1) times a known
    sensitivity g) + white noise: over 2000 simulated trials the stated +-2 SE of the mean
    and of the RMS hold 93-99 % of the errors; the mean's SE with the constant part summed as
    if independent (var / n) holds far fewer."""
    rng = np.random.default_rng(7)
    n = 2000
    t = np.linspace(0.0, 40.0, n)
    truth = 8.0 * np.sin(2 * np.pi * 0.3 * t) + 1.5
    g = 0.6 + 0.2 * np.sin(2 * np.pi * 0.05 * t)  # sensitivity [N per unit c]
    white = 0.5
    inside_mean = inside_rms = inside_naive = 0
    trials = 2000
    for _ in range(trials):
        c = rng.normal()
        f = truth + c * g + rng.normal(0.0, white, n)
        s = summary_se(f, np.full(n, white**2), g, np.zeros(n), 1.0)
        inside_mean += abs(s["mean_n"] - truth.mean()) <= 2 * s["mean_se_n"]
        rms_true = float(np.sqrt(np.mean(truth**2)))
        inside_rms += abs(s["rms_n"] - rms_true) <= 2 * s["rms_se_n"]
        naive = np.sqrt((white**2 + g**2).sum() / n**2)
        inside_naive += abs(s["mean_n"] - truth.mean()) <= 2 * naive
    assert 0.93 <= inside_mean / trials <= 0.99
    assert 0.93 <= inside_rms / trials <= 1.0
    assert inside_naive / trials < 0.2


def test_no_samples_give_nan() -> None:
    s = summary_se([np.nan], [1.0], [1.0], [1.0], 1.0)
    assert all(np.isnan(v) for v in s.values())


def test_the_summary_of_parts_is_the_summary_of_the_whole() -> None:
    """SummarySums is additive: a trial summed in uneven parts (as ``forces`` in chunks adds
    it) gives the one-call summary within rounding; the one call is summary_se itself; NaN
    samples are left out of both."""
    from pipeline.physics.trial_summary import SummarySums

    rng = np.random.default_rng(3)
    n = 5000
    f = rng.normal(2.0, 3.0, n)
    f[rng.random(n) < 0.05] = np.nan
    vw, vs = (rng.uniform(0.01, 0.5, n) for _ in range(2))
    sc = rng.normal(0.0, 0.4, (n, 3))  # three constant parameters' signed sensitivities
    vc = vs * rng.uniform(0.0, 1.0, n)  # the coherent part of the slow kind (U7''')
    whole = summary_se(f, vw, sc, vs, 12.0, coherent_var=vc)
    sums = SummarySums()
    for a, b in [(0, 7), (7, 1500), (1500, 1501), (1501, n)]:
        sums.add(f[a:b], vw[a:b], sc[a:b], vs[a:b], vc[a:b])
    parts = sums.result(12.0)
    assert parts.keys() == whole.keys()
    for k in whole:
        assert np.isclose(parts[k], whole[k], rtol=1e-12, atol=0.0), k
    direct_mean = float(np.nanmean(f))
    assert np.isclose(whole["mean_n"], direct_mean, rtol=1e-12)
    assert np.isnan(SummarySums().result(1.0)["mean_n"])


def test_a_constant_error_whose_sensitivity_swings_averages_out_of_the_mean() -> None:
    """U7': force = truth + c1 g1(t) + c2 g2(t) + white noise, c ~ N(0, I) once per trial, g1
    swinging with the wave (a slope error times the pressure's swing: mean near 0), g2 of one
    sign. Over 2000 simulated trials the stated +-1 / +-2 SE of the mean and of the RMS hold
    60-76 % / 93-98 % of the errors (nominal 68.3 / 95.4); the per-sample SEs taken at one sign
    (the bound, as before) hold more than 99 % at +-2 SE of the mean."""
    rng = np.random.default_rng(11)
    n = 2000
    t = np.linspace(0.0, 40.0, n)
    truth = 8.0 * np.sin(2 * np.pi * 0.3 * t) + 1.5
    g1 = 1.2 * np.sin(2 * np.pi * 0.3 * t + 0.4)
    g2 = 0.2 + 0.1 * np.sin(2 * np.pi * 0.05 * t)
    sens = np.stack([g1, g2], axis=1)
    white = 0.5
    trials = 2000
    rms_true = float(np.sqrt(np.mean(truth**2)))
    hits = {"mean1": 0, "mean2": 0, "rms1": 0, "rms2": 0, "bound2": 0}
    for _ in range(trials):
        c = rng.normal(size=2)
        f = truth + sens @ c + rng.normal(0.0, white, n)
        s = summary_se(f, np.full(n, white**2), sens, np.zeros(n), 1.0)
        e_mean, e_rms = s["mean_n"] - truth.mean(), s["rms_n"] - rms_true
        for k in (1, 2):
            hits[f"mean{k}"] += abs(e_mean) <= k * s["mean_se_n"]
            hits[f"rms{k}"] += abs(e_rms) <= k * s["rms_se_n"]
        bound = np.sqrt(white**2 / n + np.sqrt(np.sum(sens**2, axis=1)).mean() ** 2)
        hits["bound2"] += abs(e_mean) <= 2 * bound
    share = {k: v / trials for k, v in hits.items()}
    for q in ("mean", "rms"):
        assert 0.60 <= share[f"{q}1"] <= 0.76, share
        assert 0.93 <= share[f"{q}2"] <= 0.98, share
    assert share["bound2"] > 0.99, share


def test_a_field_error_coherent_with_the_force_is_in_the_rms_se() -> None:
    """U7''': force = truth + z k truth (an aliased mode of the flow that drives F, z ~ N(0, 1)
    once per trial: per-sample variance v_t = k^2 truth_t^2) + a slowly varying part
    independent between 2 s blocks + white noise. Over 2000 simulated trials the RMS's stated
    +-1 / +-2 SE hold 60-76 % / 93-98.5 % of its errors with the model term passed as coherent;
    with the same variance taken as independent between the 20 blocks (as before) the +-2 SE
    holds under 80 % (0.67 measured). The mean's SE is the same either way."""
    rng = np.random.default_rng(5)
    n, n_b = 2000, 20
    t = np.linspace(0.0, 40.0, n)
    truth = 8.0 * np.sin(2 * np.pi * 0.3 * t) + 1.5
    k, slow_sd, white = 0.03, 0.3, 0.5
    v_coh = (k * truth) ** 2
    slow = v_coh + slow_sd**2
    rms_true = float(np.sqrt(np.mean(truth**2)))
    trials = 2000
    hits = {"with1": 0, "with2": 0, "without2": 0}
    for _ in range(trials):
        blocks = np.repeat(rng.normal(0.0, slow_sd, n_b), n // n_b)
        f = truth * (1.0 + k * rng.normal()) + blocks + rng.normal(0.0, white, n)
        args = (f, np.full(n, white**2), np.zeros(n), slow, float(n_b))
        s = summary_se(*args, coherent_var=v_coh)
        before = summary_se(*args)
        assert np.isclose(s["mean_se_n"], before["mean_se_n"], rtol=1e-12)
        err = abs(s["rms_n"] - rms_true)
        hits["with1"] += err <= s["rms_se_n"]
        hits["with2"] += err <= 2 * s["rms_se_n"]
        hits["without2"] += err <= 2 * before["rms_se_n"]
    share = {key: v / trials for key, v in hits.items()}
    assert 0.60 <= share["with1"] <= 0.76, share
    assert 0.93 <= share["with2"] <= 0.985, share
    assert share["without2"] < 0.8, share


def test_the_coherent_term_is_at_most_the_mean_model_variance() -> None:
    """U7''': the coherent part's RMS variance (mean |F| sqrt(v))^2 / F_rms^2 never exceeds
    mean v (Cauchy-Schwarz) and equals it when sqrt(v) is proportional to |F|; checked
    against the RMS SE's change on random forces (white, constant and other slow terms
    zero, so only the coherent part and the second order, which is the same both ways, move
    it)."""
    rng = np.random.default_rng(9)
    for _ in range(50):
        n = int(rng.integers(50, 500))
        f = rng.normal(rng.normal(), 2.0, n)
        v = rng.uniform(0.0, 0.2, n)
        z = np.zeros(n)
        with_c = summary_se(f, z, z, v, 10.0, coherent_var=v)
        without = summary_se(f, z, z, v, 10.0)
        rms = float(np.sqrt(np.mean(f**2)))
        first_blocks = float(np.mean(f**2 * v)) / 10.0 / rms**2
        coh = float(np.mean(np.abs(f) * np.sqrt(v))) ** 2 / rms**2
        change = with_c["rms_se_n"] ** 2 - without["rms_se_n"] ** 2
        assert np.isclose(change, coh - first_blocks, rtol=1e-9, atol=1e-15)
        assert coh <= float(np.mean(v)) * (1 + 1e-12)
    f = rng.normal(0.0, 1.0, 300)
    v = (0.1 * f) ** 2
    s = summary_se(f, np.zeros(300), np.zeros(300), v, 1.0, coherent_var=v)
    q_bias = (float(np.mean(v)) / 2.0) ** 2  # the second order: no constant parameters
    rms = float(np.sqrt(np.mean(f**2)))
    assert np.isclose(s["rms_se_n"] ** 2, float(np.mean(v)) + q_bias / rms**2, rtol=1e-9)
