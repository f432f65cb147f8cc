"""Uncertain parameters (`jd.Uncertainty`): samples reproducible by seed, a draw's first n
equal to a smaller draw, the marginals those of the scipy distributions, the copula's
correlation, clear errors; Sobol' indices (`jaxdrill.analysis.sobol_estimate`) on the
Ishigami function against its analytic indices."""

import math

import numpy as np
import pytest
from scipy import stats

import jaxdrill as jd
from _figures import assert_readable
from jaxdrill.analysis.sobol import sobol_estimate


def _u(**kw):
    return jd.Uncertainty(mu_e=stats.uniform(0.30, 0.10), s_o=stats.lognorm(0.3, scale=1e-3),
                          k_c=stats.norm(2.5e7, 2.5e6), **kw)


@pytest.mark.parametrize("sampler", ["sobol", "lhs"])
def test_samples_are_reproducible_and_have_the_marginals(sampler):
    u = _u(sampler=sampler)
    a, b = u.samples(512, seed=3), u.samples(512, seed=3)
    for k in u.names:
        np.testing.assert_array_equal(a[k], b[k])
    assert not np.array_equal(a["mu_e"], u.samples(512, seed=4)["mu_e"])
    if sampler == "sobol":  # a smaller draw is the start of a larger one
        np.testing.assert_array_equal(u.samples(100, seed=3)["s_o"], a["s_o"][:100])
    # marginals: Kolmogorov-Smirnov distance of quasi-random samples is small
    for k, d in u.fields.items():
        assert stats.kstest(a[k], d.cdf).statistic < 0.02, k
    assert 0.30 <= a["mu_e"].min() and a["mu_e"].max() <= 0.40


def test_correlation_is_a_gaussian_copula():
    c = np.array([[1.0, 0.8, 0.0], [0.8, 1.0, 0.0], [0.0, 0.0, 1.0]])
    s = _u(correlation=c).samples(2048, seed=0)
    rho = stats.spearmanr(s["mu_e"], s["s_o"]).statistic
    # Spearman's rho of a Gaussian copula: (6/π) asin(ρ/2) = 0.786 for ρ = 0.8
    assert rho == pytest.approx(6 / np.pi * np.arcsin(0.4), abs=0.02)
    assert abs(stats.spearmanr(s["mu_e"], s["k_c"]).statistic) < 0.05
    for k, d in _u().fields.items():  # the marginals are kept
        assert stats.kstest(s[k], d.cdf).statistic < 0.03, k


def test_clear_errors():
    with pytest.raises(ValueError, match="'mu_x' is not a numeric DrillString field"):
        jd.Uncertainty(mu_x=stats.uniform(0, 1))
    with pytest.raises(ValueError, match="frozen scipy.stats distribution"):
        jd.Uncertainty(mu_e=0.35)
    with pytest.raises(ValueError, match="positive definite"):
        _u(correlation=[[1, 2, 0], [2, 1, 0], [0, 0, 1]])
    with pytest.raises(ValueError, match="symmetric"):
        _u(correlation=np.eye(2))
    with pytest.raises(ValueError, match="k_c.*valid range"):  # a normal law reaches k_c <= 0
        jd.Uncertainty(k_c=stats.norm(1e6, 1e6)).samples(256)
    assert "distribution" in _u().to_dict()["fields"]["mu_e"]


def _ishigami(v, a=7.0, b=0.1):
    x1, x2, x3 = v["x1"], v["x2"], v["x3"]
    return np.sin(x1) + a * np.sin(x2) ** 2 + b * x3**4 * np.sin(x1)


def test_sobol_indices_of_ishigami_match_the_analytic_values():
    a, b = 7.0, 0.1
    # hand-derived variances of the Ishigami function, inputs uniform on [-π, π]
    v1 = 0.5 * (1 + b * math.pi**4 / 5) ** 2
    v2 = a**2 / 8
    v13 = b**2 * math.pi**8 * (1 / 18 - 1 / 50)
    v = v1 + v2 + v13
    first, total = np.array([v1, v2, 0.0]) / v, np.array([v1 + v13, v2, v13]) / v
    dists = {k: stats.uniform(-math.pi, 2 * math.pi) for k in ("x1", "x2", "x3")}
    s = sobol_estimate(_ishigami, dists, n=2**12, seed=1, n_resamples=100)
    np.testing.assert_allclose(s.first[0], first, atol=0.01)  # measured errors below 0.002
    np.testing.assert_allclose(s.total[0], total, atol=0.01)
    lo, hi = s.total_ci
    assert np.all(lo[0] - 0.02 <= total) and np.all(total <= hi[0] + 0.02)  # the intervals hold the truth
    assert s.ranking() == ["x1", "x2", "x3"] and s.n_evaluations == 2**12 * 5
    with pytest.raises(ValueError, match="power of 2"):
        sobol_estimate(_ishigami, dists, n=1000)
    with pytest.raises(ValueError, match="independent"):
        sobol_estimate(_ishigami, _u(correlation=np.eye(3)))


def test_basin_with_uncertainty_equals_an_explicit_loop():
    # P(regime) under sampled parameters and kicks = the same samples run one by one
    p = jd.presets["bounce_whirl"].replace(start="steady")
    u = jd.Uncertainty(s_o=stats.uniform(0.5e-3, 1e-3), c_a=stats.uniform(2e3, 4e3))
    kick = jd.Perturbation(lateral_velocity=0.03)
    grid = {"rpm": np.array([45.0, 70.0])}
    b = jd.basin_stability(p, grid, n=3, perturbation=kick, uncertainty=u, seed=5, t1=6.0, t_transient=3.0,
                           engine="vmap", progress=False)
    assert b.dims == ("rpm",) and b.sweep.shape == (2, 3)
    drawn = u.samples(3, seed=5)
    ts = np.linspace(3.0, 6.0, 301)
    for i, rpm in enumerate(grid["rpm"]):
        kicks = jd.model.perturb_states(np.zeros(9), kick, 3, 5, i, jd.state_layout(p))
        for k in range(3):
            q = p.replace(rpm=rpm, s_o=drawn["s_o"][k], c_a=drawn["c_a"][k])
            y0 = np.asarray(jd.initial_state(q)) + kicks[k]
            reg = jd.classify(jd.simulate(q, t1=6.0, ts=ts, y0=y0), q, t_transient=3.0)
            for f in ("bit_bounce", "whirl", "stick_slip"):
                assert bool(b.sweep.flags[f][i, k]) == bool(getattr(reg, f)), (i, k, f)
            np.testing.assert_allclose(b.sweep.metrics["off_rock_fraction"][i, k], reg.metrics["off_rock_fraction"],
                                       rtol=1e-9, atol=1e-12)
    k_, n_ = b.counts()
    np.testing.assert_array_equal(b.probability("bit_bounce"), k_["bit_bounce"] / n_)
    assert "uncertain fields: s_o, c_a" in b.summary()
    with pytest.raises(ValueError, match="one or the other"):
        jd.basin_stability(p, {"s_o": [1e-3]}, n=2, uncertainty=u, t1=6.0)


def test_sobol_indices_of_the_model_and_their_bars():
    # at a bouncing point: the indices of the off-rock fraction with respect to s_o and c_a
    # through point-list sweeps (tiny: n = 8, 32 runs of 4 s); the bars draw them
    from jaxdrill import plots

    p = jd.presets["bounce_whirl"].replace(start="steady")
    u = jd.Uncertainty(s_o=stats.uniform(0.5e-3, 1e-3), c_a=stats.uniform(2e3, 4e3))
    s = jd.sobol_indices(p, u, output="off_rock_fraction", n=8, t1=4.0, t_transient=2.0, engine="vmap",
                         n_resamples=20)
    assert s.first.shape == (1, 2) and s.n_evaluations == 32 and np.all(np.isfinite(s.total))
    assert set(s.ranking()) == {"s_o", "c_a"}
    fig = plots.sobol_bars(s)
    assert_readable(fig)  # no text box over another (tests/_figures.py)
    assert len(fig.axes) == 1 and "off_rock_fraction" in fig.axes[0].get_title()
    with pytest.raises(ValueError, match="output"):
        jd.sobol_indices(p, u, output="nope")
