"""cvib.validation.residual_test: the target case, the statistics against direct formulas,
the calibration of the tests, the initial transient, errors.

The target: a simulated two-mode structure (built here with python-control, not cvib.sim)
with 10 % output noise and 5,000 samples, identified on the first 3,750 and tested on the
last 1,250; the right order (4) passes both tests, an order too low (2) fails both, on each
of five records. (In 40 records, seeds 100-178: 40 of 40 each way.)
"""

from __future__ import annotations

import dataclasses

import control
import numpy as np
import pytest
import scipy.stats
from matplotlib.figure import Figure

import cvib
from cvib.validation import residual_test

DT = 0.01

# n4sid warns that the order-2 model fits the held-back data poorly: that is the point
pytestmark = pytest.mark.filterwarnings("ignore:the model fits the held-back")


def two_modes() -> control.StateSpace:
    """5 Hz and 17 Hz, 2 % damping, unit static gain each, sampled at 100 Hz (ZOH)."""
    modes = [
        control.tf([w**2], [1, 2 * 0.02 * w, w**2]) for w in (2 * np.pi * 5.0, 2 * np.pi * 17.0)
    ]
    return control.ss(control.parallel(*modes)).sample(DT)


def record(seed: int, n: int = 5000, noise: float = 0.1):
    rng = np.random.default_rng(seed)
    u = rng.standard_normal(n)
    y0 = control.forced_response(two_modes(), U=u).outputs
    return u, y0 + noise * np.std(y0) * rng.standard_normal(n)


@pytest.fixture(scope="module")
def data():
    """One 5,000-sample record, split as the book does: 3,750 identify, 1,250 validate."""
    u, y = record(0)
    return (u[:3750], y[:3750]), (u[3750:], y[3750:])


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4])
def test_the_right_order_passes_and_an_order_too_low_fails(seed):
    u, y = record(seed)
    (ui, yi), (uv, yv) = (u[:3750], y[:3750]), (u[3750:], y[3750:])
    good = residual_test(cvib.n4sid(ui, yi, 4, dt=DT), uv, yv)
    bad = residual_test(cvib.n4sid(ui, yi, 2, dt=DT), uv, yv)
    assert good.white and good.independent and good.passed
    assert not bad.white and not bad.independent and not bad.passed
    # the errors of the right model are the sensor noise: 10 % of the output's RMS
    noise_var = 0.01 * np.var(y) / 1.01  # (0.1 std(y0))², var(y) = 1.01 var(y0)
    assert good.residual_covariance.item() == pytest.approx(noise_var, rel=0.2)
    assert bad.residual_covariance.item() > 3 * noise_var


def test_whiteness_also_tests_the_noise_model():
    # On all 5,000 samples the test is sharp enough to see the error of n4sid's noise
    # model: the truth has K = 0 (white output noise), the estimate has C K of about 0.03,
    # and its predictor leaves a lag-1 autocorrelation of about -0.03 (2 σ at N = 5,000).
    # The dynamics pass (independence); with K = 0 (the simulation errors) whiteness too.
    u, y = record(6)
    fit = cvib.n4sid(u, y, 4, dt=DT)
    assert abs((fit.model.C @ fit.L).item()) > 0.02
    with_k = residual_test(fit, u, y)
    assert with_k.independent and not with_k.white
    assert with_k.autocorrelation[1, 0, 0] < -0.02
    without_k = residual_test(fit.model, u, y)
    assert without_k.white and without_k.independent


def test_discarding_the_transient_gives_the_same_verdicts(data):
    (u, y), (uv, yv) = data
    for order, verdict in ((4, True), (2, False)):
        r = residual_test(cvib.n4sid(u, y, order, dt=DT), uv, yv, initial="discard")
        assert r.initial == "discard" and r.x0 is None and r.n_discarded > 0
        assert len(r.residuals) == len(uv) - r.n_discarded
        assert r.white is verdict and r.independent is verdict


def test_fitting_x0_removes_a_start_far_from_rest():
    # a model started far from rest: the zero-state predictor's first errors are large
    sys = control.ss([[0.95]], [[1.0]], [[1.0]], [[0.0]], 1.0)
    rng = np.random.default_rng(4)
    u = rng.standard_normal(3000)
    y = control.forced_response(sys, U=u, X0=[200.0]).outputs + 0.1 * rng.standard_normal(3000)
    r = residual_test(sys, u, y)
    assert r.white and r.x0 == pytest.approx([200.0], abs=0.5)
    assert np.std(r.residuals) == pytest.approx(0.1, rel=0.05)


def test_ljung_box_and_the_bands_against_direct_formulas():
    rng = np.random.default_rng(5)
    e = rng.standard_normal(800)
    u = rng.standard_normal(800)
    static = control.ss([[0.0]], [[0.0]], [[0.0]], [[0.0]], 1.0)  # ŷ = 0: the errors are y
    r = residual_test(static, u, e, max_lag=10, initial="discard")
    e = e[r.n_discarded :]
    u = u[r.n_discarded :]
    n = len(e)
    acf = np.array([np.sum(e[k:] * e[: n - k]) for k in range(11)]) / np.sum(e * e)
    np.testing.assert_allclose(r.autocorrelation[:, 0, 0], acf, rtol=1e-12)
    q = n * (n + 2) * np.sum(acf[1:] ** 2 / (n - np.arange(1, 11)))
    assert r.whiteness_statistic == pytest.approx(q, rel=1e-12)
    assert r.whiteness_threshold == pytest.approx(scipy.stats.chi2.ppf(0.99, 10))
    assert r.autocorrelation_bound == pytest.approx(scipy.stats.norm.ppf(0.995) / np.sqrt(n))
    ccf = [
        np.sum(e[k:] * u[: n - k]) / n / np.sqrt(np.mean(e**2) * np.mean(u**2)) for k in range(11)
    ]
    np.testing.assert_allclose(r.cross_correlation[:, 0, 0], ccf, rtol=1e-12)
    # ζ is N' R² of the regression of e on u[k], …, u[k-10]
    phi = np.column_stack([u[10 - k : n - k] for k in range(11)])
    ek = e[10:]
    fitted = phi @ np.linalg.lstsq(phi, ek, rcond=None)[0]
    assert r.independence_statistic == pytest.approx(
        len(ek) * np.sum(fitted**2) / np.sum(ek**2), rel=1e-10
    )
    assert r.independence_dof == 11


def test_the_tests_reject_at_about_their_level():
    # errors white and independent of a coloured input: rejections at about 1 - confidence
    rng = np.random.default_rng(6)
    static = control.ss([[0.0]], [[0.0]], [[0.0]], [[0.0]], 1.0)
    white = independent = 0
    runs = 200
    for _ in range(runs):
        u = np.convolve(rng.standard_normal(1500), 0.8 ** np.arange(30))[:1500]
        r = residual_test(static, u, rng.standard_normal(1500), confidence=0.9)
        white += not r.white
        independent += not r.independent
    # binomial(200, 0.1): mean 20, 3 sigma about 13
    assert 7 <= white <= 33 and 7 <= independent <= 33


def test_independence_sees_what_whiteness_does_not():
    # an unmodelled delayed path from the input: the errors stay white (u is white)
    rng = np.random.default_rng(7)
    u = rng.standard_normal(4000)
    y = 0.3 * np.roll(u, 3) + rng.standard_normal(4000)
    y[:3] = rng.standard_normal(3)
    static = control.ss([[0.0]], [[0.0]], [[0.0]], [[0.0]], 1.0)
    r = residual_test(static, u, y)
    assert r.white and not r.independent
    assert np.argmax(np.abs(r.cross_correlation[:, 0, 0])) == 3
    assert abs(r.cross_correlation[3, 0, 0]) > r.cross_correlation_bound[3, 0, 0]


def test_two_outputs_and_two_inputs():
    rng = np.random.default_rng(8)
    sys = control.ss(
        np.diag([0.9, 0.7]), np.eye(2), [[1.0, 0.5], [0.0, 1.0]], np.zeros((2, 2)), 1.0
    )
    u = rng.standard_normal((3000, 2))
    y = control.forced_response(sys, U=u.T).outputs.T + 0.1 * rng.standard_normal((3000, 2))
    fit = cvib.n4sid(u[:2000], y[:2000], 2, dt=1.0)
    r = residual_test(fit, u[2000:], y[2000:], max_lag=15)
    assert r.autocorrelation.shape == (16, 2, 2) and r.cross_correlation.shape == (16, 2, 2)
    assert r.whiteness_dof == 4 * 15 and r.independence_dof == 2 * 2 * 16
    assert r.passed
    np.testing.assert_allclose(np.diagonal(r.autocorrelation[0]), 1.0)
    fig = r.plot(dt=1.0)
    assert isinstance(fig, Figure) and len(fig.axes) == 2 + 4


def test_the_plot_shows_the_verdicts(data):
    (u, y), (uv, yv) = data
    fig = residual_test(cvib.n4sid(u, y, 2, dt=DT), uv, yv).plot(dt=DT)
    assert len(fig.axes) == 2
    assert "whiteness fails" in fig._suptitle.get_text()
    assert fig.axes[-1].get_xlabel().startswith("lag (s")


# ------------------------------------------------------------------- per-output tests
def three_sensors() -> control.StateSpace:
    """5, 17 and 31 Hz (2 %); sensor 2 alone sees the 31 Hz mode (30 % of its gain)."""
    A, B = np.zeros((6, 6)), np.zeros((6, 1))
    for k, f in enumerate((5.0, 17.0, 31.0)):
        w = 2 * np.pi * f
        A[2 * k : 2 * k + 2, 2 * k : 2 * k + 2] = [[0, 1], [-(w**2), -0.04 * w]]
        B[2 * k + 1, 0] = w**2
    C = np.array([[1, 0, 1, 0, 0, 0], [0.8, 0, -0.6, 0, 0, 0], [0.5, 0, 0.4, 0, 0.3, 0]])
    return control.ss(A, B, C, 0).sample(DT)


def three_sensor_record(seed: int):
    rng = np.random.default_rng(seed)
    u = rng.standard_normal(5000)
    y0 = control.forced_response(three_sensors(), U=u).outputs.T
    y = y0 + 0.1 * y0.std(axis=0) * rng.standard_normal(y0.shape)
    return (u[:3750], y[:3750]), (u[3750:], y[3750:])


def test_one_output_the_row_is_the_joint_test(data):
    (u, y), (uv, yv) = data
    for order, verdict in ((4, True), (2, False)):
        r = residual_test(cvib.n4sid(u, y, order, dt=DT), uv, yv)
        row = r.outputs.iloc[0]
        assert len(r.outputs) == 1 and r.outputs.attrs["confidence_per_output"] == r.confidence
        np.testing.assert_allclose(row["whiteness_statistic"], r.whiteness_statistic, rtol=1e-10)
        np.testing.assert_allclose(
            row["independence_statistic"], r.independence_statistic, rtol=1e-10
        )
        assert row["whiteness_threshold"] == pytest.approx(r.whiteness_threshold, rel=1e-12)
        assert row["independence_threshold"] == pytest.approx(r.independence_threshold, rel=1e-12)
        assert bool(row["passed"]) is r.passed is verdict
    assert r.message.startswith("fails whiteness and independence")
    assert "higher order (above 2)" in r.message


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_table_names_the_output_that_misses_a_mode(seed):
    """Order 4 has the two modes every sensor sees; sensor 2's own mode is left out."""
    (u, y), (uv, yv) = three_sensor_record(seed)
    bad = residual_test(cvib.n4sid(u, y, 4, dt=DT), uv, yv)
    assert bad.outputs["passed"].tolist() == [True, True, False]
    assert not bad.outputs["independent"].iloc[2]
    assert "output 2 not independent of the input" in bad.message
    assert "higher order (above 4)" in bad.message
    good = residual_test(cvib.n4sid(u, y, 6, dt=DT), uv, yv)
    assert good.passed and bool(good.outputs["passed"].all())
    assert good.message.startswith("passes at 99 %: the errors of all 3 outputs")


def test_the_per_output_statistics_against_direct_formulas():
    (u, y), (uv, yv) = three_sensor_record(0)
    r = residual_test(cvib.n4sid(u, y, 4, dt=DT), uv, yv, max_lag=10)
    e, n, M = r.residuals, len(r.residuals), 10
    level = 1 - 0.01 / 3
    phi = np.column_stack([uv[M - k : n - k] for k in range(M + 1)])
    for i in range(3):
        rho = np.array([e[k:, i] @ e[:-k, i] for k in range(1, M + 1)]) / (e[:, i] @ e[:, i])
        q = n * (n + 2) * np.sum(rho**2 / (n - np.arange(1, M + 1)))
        ek = e[M:, i]
        rvec = phi.T @ ek / len(ek)
        zeta = len(ek) * rvec @ np.linalg.solve(phi.T @ phi / len(ek), rvec) / np.mean(ek**2)
        row = r.outputs.iloc[i]
        np.testing.assert_allclose(row["whiteness_statistic"], q, rtol=1e-9)
        np.testing.assert_allclose(row["independence_statistic"], zeta, rtol=1e-9)
        assert row["whiteness_threshold"] == pytest.approx(scipy.stats.chi2.ppf(level, M))
        assert row["independence_threshold"] == pytest.approx(scipy.stats.chi2.ppf(level, M + 1))
        explained = 1 - np.mean(e[:, i] ** 2) / np.var(yv[:, i])
        assert row["explained"] == pytest.approx(explained, rel=1e-12)


def test_a_dead_sensor_is_named_with_what_to_do():
    (u, y), (uv, yv) = three_sensor_record(1)
    fit = cvib.n4sid(u, y, 6, dt=DT)
    yv = yv.copy()
    yv[300:700, 1] = 0.0  # sensor 1 drops out for 400 samples
    r = residual_test(fit, uv, yv)
    assert r.outputs["constant_run"].tolist() == [0, 400, 0]
    assert not r.outputs["passed"].iloc[1]
    assert "output 1 holds one value over a stretch (a dead or saturated sensor)" in r.message
    assert r.outputs["clipped"].tolist() == [0, 0, 0]
    yv[:, 1] = y[-len(yv) :, 1]
    limit = 0.3 * np.abs(yv[:, 2]).max()
    yv[:, 2] = np.clip(yv[:, 2], -limit, limit)  # sensor 2 saturates at 30 % of its peak
    r = residual_test(fit, uv, yv)
    at_limits = np.abs(yv[:, 2]) == limit
    assert 3 <= r.outputs["clipped"].iloc[2] <= at_limits.sum()
    assert r.outputs["clipped"].iloc[0] == 0 and r.outputs["constant_run"].iloc[2] < 64
    assert "output 2 sits at its maximum or minimum for stretches" in r.message


def test_many_outputs_plot_as_a_grid_of_small_multiples():
    (u, y), (uv, yv) = three_sensor_record(2)
    r = residual_test(cvib.n4sid(u, y, 4, dt=DT), uv, yv)
    fig = r.plot(dt=DT, layout="grid")
    panels = [ax for ax in fig.axes if ax.axison]
    assert len(panels) == 3
    titles = [ax.get_title() for ax in panels]
    assert titles[2].startswith("y2: Q ") and panels[2].title.get_color() == "tab:red"
    assert panels[0].title.get_color() == "black"
    assert len(r.plot(dt=DT).axes) == 3 + 3  # "auto" stacks 6 rows
    with pytest.raises(ValueError, match="layout must be one of"):
        r.plot(layout="table")


def test_an_unstable_predictor_warns():
    sys = control.ss([[1.05]], [[1.0]], [[1.0]], [[0.0]], 1.0)
    u = np.random.default_rng(9).standard_normal(200)
    with pytest.warns(UserWarning, match="predictor A − K C is unstable"):
        residual_test(sys, u, control.forced_response(sys, U=u).outputs, max_lag=5)


def test_argument_errors(data):
    (u, y), _ = data
    fit = cvib.n4sid(u, y, 4, dt=DT)
    with pytest.raises(TypeError, match="fit must be an IdentifiedModel"):
        residual_test("model", u, y)
    with pytest.raises(ValueError, match="must be a discrete-time system"):
        residual_test(control.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]]), u, y)
    with pytest.raises(ValueError, match=r"u must have 1 channel like the model"):
        residual_test(fit, np.column_stack([u, u]), y)
    with pytest.raises(ValueError, match="u and y must have the same length"):
        residual_test(fit, u[:100], y)
    with pytest.raises(ValueError, match="max_lag=2000 is too large for 3750 samples"):
        residual_test(fit, u, y, max_lag=2000)
    with pytest.raises(ValueError, match=r"confidence must lie in \(0\.5, 1\)"):
        residual_test(fit, u, y, confidence=1.0)
    with pytest.raises(ValueError, match="initial must be one of"):
        residual_test(fit, u, y, initial="zero")
    with pytest.raises(ValueError, match="identically zero"):
        residual_test(
            control.ss([[0.5]], [[1.0]], [[1.0]], [[0.0]], 1.0),
            np.zeros(200),
            np.zeros(200),
            max_lag=5,
        )


# ------------------------------------------------------------- model sets and robustness
TRUE_2 = control.ss([[0.9, 0.3], [-0.3, 0.9]], [[1.0], [0.0]], [[1.0, 0.0]], 0, 0.01)


def _record(seed, n=2000, noise=0.3):
    gen = np.random.default_rng(seed)
    u = gen.standard_normal(n)
    y = control.forced_response(TRUE_2, U=u).outputs + noise * gen.standard_normal(n)
    return u, y


def _fit(u, y):
    return cvib.n4sid(u, y, 2, dt=0.01, horizon=10, feedthrough=False)


def _pole_angle(fit):
    return float(np.max(np.angle(fit.poles)))


def test_the_bootstrap_spread_is_the_identifications_spread():
    # What a model set must get right: its members scatter as identifications from
    # independent records of the same system do. Monte Carlo over 60 records against the
    # bootstrap of one record, for the resonance's pole angle (frequency). The standard
    # deviation of 60 draws is known to about ±18 % (1 / sqrt(2 · 59)), of 60 bootstrap
    # members likewise; a factor 1.6 either way fails with a probability far below 1e-3
    # for a right bootstrap, and catches one that, say, forgot to resample (spread 0) or
    # doubled the noise.
    mc = np.std([_pole_angle(_fit(*_record(s))) for s in range(100, 160)], ddof=1)
    u, y = _record(0)
    fit = _fit(u, y)
    models = cvib.validation.bootstrap_models(fit, u, y, n_models=60, rng=1)
    assert len(models) == 60 and models.n_failed == 0 and models.n_unstable == 0
    boot = np.std([_pole_angle(m) for m in models.models], ddof=1)
    assert 1 / 1.6 < boot / mc < 1.6, (boot, mc)


def test_the_bootstrap_is_seeded_and_keeps_the_fits_structure():
    u, y = _record(0)
    fit = _fit(u, y)
    a = cvib.validation.bootstrap_models(fit, u, y, n_models=3, rng=5)
    b = cvib.validation.bootstrap_models(fit, u, y, n_models=3, rng=np.random.default_rng(5))
    for ma, mb in zip(a.models, b.models, strict=True):
        np.testing.assert_array_equal(ma.model.A, mb.model.A)  # same seed: same members
    assert a.options == {
        "order": 2,
        "dt": 0.01,
        "horizon": 10,
        "weighting": "moesp",
        "estimator": "output-error",
        "feedthrough": False,
    }
    assert all(np.all(m.model.D == 0) for m in a.models)
    assert a.block_length == 13  # ceil(2000 ** (1/3))
    c = cvib.validation.bootstrap_models(fit, u, y, n_models=2, rng=5, order=3, horizon=8)
    assert {m.order for m in c.models} == {3} and c.options["horizon"] == 8


def test_the_old_argument_order_of_the_bootstrap_warns_and_gives_the_same_set():
    u, y = _record(0)
    fit = _fit(u, y)
    new = cvib.validation.bootstrap_models(fit, u, y, n_models=2, rng=5)
    with pytest.warns(DeprecationWarning, match=r"bootstrap_models\(u, y, fit\) is now"):
        old = cvib.validation.bootstrap_models(u, y, fit, n_models=2, rng=5)
    for a, b in zip(new.models, old.models, strict=True):
        np.testing.assert_array_equal(a.model.A, b.model.A)


def test_the_bootstrap_refuses_what_it_cannot_simulate():
    u, y = _record(0)
    fit = _fit(u, y)
    with pytest.raises(ValueError, match="n_models"):
        cvib.validation.bootstrap_models(fit, u, y, n_models=0, rng=0)
    with pytest.raises(ValueError, match="block_length"):
        cvib.validation.bootstrap_models(fit, u, y, n_models=1, rng=0, block_length=0)
    with pytest.raises(TypeError, match="fit"):
        cvib.validation.bootstrap_models(fit.model, u, y, n_models=1, rng=0)
    with pytest.raises(ValueError, match="same length"):
        cvib.validation.bootstrap_models(fit, u, y[:-1], n_models=1, rng=0)
    A = np.asarray(fit.model.A) * 1.2  # |poles| about 1.14
    bad = dataclasses.replace(fit, model=control.ss(A, fit.model.B, fit.model.C, 0, 0.01))
    with pytest.raises(ValueError, match="fit must have a stable A"):
        cvib.validation.bootstrap_models(bad, u, y, n_models=1, rng=0)


def _design_on(fit, q=1.0):
    return cvib.design(fit.model, *cvib.lqg.output_weighting(fit.model, q, 1.0)[:2], noise=fit)


def test_robustness_over_agrees_with_the_loops_margins():
    u, y = _record(0)
    fit = _fit(u, y)
    d = _design_on(fit)
    rob = cvib.validation.robustness_over(d, [fit, TRUE_2])
    assert rob.n_models == 2 and not rob.unstable.any() and rob.unstable_fraction == 0.0
    # the grid's α is 1 / max over 801 points: at least the refined one of loop.margins,
    # and close to it (a smooth loop: the grid misses less than 1 % of the peak here)
    for alpha, plant in zip(rob.disk_margins, [fit.model, TRUE_2], strict=True):
        exact = cvib.loop.margins(d, plant=plant).disk_margin
        assert exact - 1e-12 <= alpha <= 1.01 * exact
    assert rob.nominal_disk_margin == rob.disk_margins[0]
    assert rob.worst_disk_margin == rob.disk_margins.min()
    assert rob.disk_margin_quantile(0.5) == pytest.approx(np.median(rob.disk_margins))


def test_robustness_over_counts_a_destabilised_member():
    u, y = _record(0)
    fit = _fit(u, y)
    d = _design_on(fit, q=100.0)
    k_high = cvib.loop.margins(d).stable_gain_range[1]
    assert np.isfinite(k_high)
    plant = fit.model
    scaled = [control.ss(plant.A, k * plant.B, plant.C, 0, 0.01) for k in (1.0, 1.1 * k_high)]
    rob = cvib.validation.robustness_over(d, scaled)
    assert list(rob.unstable) == [False, True] and rob.unstable_fraction == 0.5
    assert rob.disk_margins[1] == 0.0 and rob.worst_disk_margin == 0.0
    empty = cvib.validation.robustness_over(d, [])
    assert empty.n_models == 0 and np.isnan(empty.unstable_fraction)
    assert np.isnan(empty.worst_disk_margin) and np.isnan(empty.disk_margin_quantile(0.1))
    with pytest.raises(TypeError, match="design"):
        cvib.validation.robustness_over(fit, [fit])
    with pytest.raises(TypeError, match=r"models\[0\]"):
        cvib.validation.robustness_over(d, ["not a model"])
    with pytest.raises(ValueError, match="q"):
        rob.disk_margin_quantile(1.5)


# ----------------------------------------------------------------------------- asymptotic set
def armax_record(gen, n=2000):
    """``(1 − 0.9 q⁻¹) y = 0.5 q⁻¹ u + (1 − 0.3 q⁻¹) e``, white u (var 1), e (std 0.2)."""
    import scipy.signal

    u = gen.standard_normal(n)
    e = 0.2 * gen.standard_normal(n)
    y = scipy.signal.lfilter([0.0, 0.5], [1.0, -0.9], u)
    return u, y + scipy.signal.lfilter([1.0, -0.3], [1.0, -0.9], e)


def armax_theta(model, L):
    from cvib.validation import _armax

    A, B, C, D = (np.asarray(m, dtype=float) for m in control.ssdata(model))
    a, b, c = _armax(A, B, C, D, np.asarray(L, dtype=float))
    return np.concatenate([a[1:], b[1:], c[1:]])


def test_the_asymptotic_covariance_is_the_prediction_error_estimates_spread():
    """σ²(JᵀJ)⁻¹ from one record against the Monte-Carlo spread of the prediction-error
    estimate (scipy's least squares on the same ε(θ)) over 200 records: each standard
    deviation within 20 % (the Monte-Carlo std of a std from 200 runs is about 5 %)."""
    import scipy.optimize
    import scipy.signal

    def eps(t, u, y):
        return scipy.signal.lfilter([1.0, t[0]], [1.0, t[2]], y) - scipy.signal.lfilter(
            [0.0, t[1]], [1.0, t[2]], u
        )

    gen = np.random.default_rng(5)
    pem = []
    for _ in range(200):
        u, y = armax_record(gen)
        pem.append(scipy.optimize.least_squares(eps, [-0.9, 0.5, -0.3], args=(u, y)).x)
    mc_std = np.std(pem, axis=0, ddof=1)
    u, y = armax_record(np.random.default_rng(99))
    fit = cvib.n4sid(u, y, 1, dt=1.0, horizon=10, feedthrough=False)
    models = cvib.validation.asymptotic_models(fit, u, y, n_models=4000, rng=1)
    assert models.n_unstable == 0 and len(models) == 4000
    draws = np.array([armax_theta(m.model, m.L) for m in models.models])
    np.testing.assert_allclose(np.std(draws, axis=0, ddof=1), mc_std, rtol=0.2)
    # centred on the subspace estimate; σ² the innovation variance 0.2²
    np.testing.assert_allclose(draws.mean(axis=0), armax_theta(fit.model, fit.L), atol=2e-3)
    assert models.options["sigma2"] == pytest.approx(0.04, rel=0.1)


def test_the_asymptotic_set_round_trips_the_model_and_is_seeded():
    from cvib.validation import _armax, _from_armax

    sys = two_modes()
    A, B, C, D = (np.asarray(m, dtype=float) for m in control.ssdata(sys))
    L = 0.1 * np.ones((A.shape[0], 1))
    back, L2 = _from_armax(*_armax(A, B, C, D, L), sys.dt)
    f = np.linspace(0.0, 50.0, 201)
    from cvib.analysis import frequency_response

    # the polynomials of a lightly damped model lose about 7 digits: rtol 1e-6
    np.testing.assert_allclose(frequency_response(back, f), frequency_response(sys, f), rtol=1e-6)
    pred = control.ss(A - L @ C, L, -C, 1.0, sys.dt)  # e → ε: the inverse noise model
    pred2 = control.ss(back.A - L2 @ back.C, L2, -back.C, 1.0, sys.dt)
    np.testing.assert_allclose(
        frequency_response(pred2, f), frequency_response(pred, f), rtol=1e-6
    )
    gen = np.random.default_rng(0)
    u = gen.standard_normal(3000)
    y = control.forced_response(sys, U=u).outputs + 0.05 * gen.standard_normal(3000)
    fit = cvib.n4sid(u, y, 4, dt=DT, horizon=12, feedthrough=False)
    one = cvib.validation.asymptotic_models(fit, u, y, n_models=5, rng=3)
    two = cvib.validation.asymptotic_models(fit, u, y, n_models=5, rng=3)
    for m1, m2 in zip(one.models, two.models, strict=True):
        np.testing.assert_array_equal(m1.model.A, m2.model.A)
    assert one.nominal is fit and one.block_length == 0
    assert one.options["n_parameters"] == 12


def test_the_asymptotic_set_refuses_bad_input():
    gen = np.random.default_rng(0)
    u, y = armax_record(gen, 500)
    fit = cvib.n4sid(u, y, 1, dt=1.0, horizon=10, feedthrough=False)
    with pytest.raises(TypeError, match="fit must be an IdentifiedModel"):
        cvib.validation.asymptotic_models(fit.model, u, y, rng=0)
    with pytest.raises(ValueError, match="same length"):
        cvib.validation.asymptotic_models(fit, u[:-1], y, rng=0)
    with pytest.raises(ValueError, match="n_models"):
        cvib.validation.asymptotic_models(fit, u, y, n_models=0, rng=0)
    with pytest.raises(ValueError, match="at least"):
        cvib.validation.asymptotic_models(fit, u[:5], y[:5], rng=0)
    bad = dataclasses.replace(fit, L=np.array([[5.0]]))
    with pytest.raises(ValueError, match="predictor A − L C must be stable"):
        cvib.validation.asymptotic_models(bad, u, y, rng=0)
