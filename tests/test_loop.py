"""cvib.loop: S + T = 1, the suppression band and its edge, margins against the loop gain
and python-control, the Bode integral against its pole sum, time-domain suppression against
|S|, and argument errors."""

import control
import numpy as np
import pytest

import cvib
import cvib.book
from cvib import loop, lqg
from cvib.analysis import frequency_response

DT = 0.005


def published():
    return cvib.book.paper.published_model(DT)


def weights(model, q=1e-3, w=1e3):
    return lqg.output_weighting(model, q, w)


def oscillator(f_hz=30.0, zeta=0.02, d=0.0, dt=DT):
    """Mass-spring-damper with unit DC gain, ZOH-discretised (a plant with no zero at z=1)."""
    wn = 2 * np.pi * f_hz
    sys = control.ss([[0, 1], [-(wn**2), -2 * zeta * wn]], [[0], [wn**2]], [[1, 0]], [[d]])
    return control.c2d(sys, dt)


# ----------------------------------------------------------------------------- frequency domain
def test_sensitivity_plus_complementary_is_one():
    m = published()
    d = lqg.design(m, *weights(m))
    f = np.linspace(0, 100, 301)
    np.testing.assert_allclose(
        loop.sensitivity(d, f) + loop.complementary_sensitivity(d, f), 1.0, atol=1e-12
    )


def test_frequency_response_matches_python_control():
    m = published()
    f = np.array([0.5, 10.0, 33.0, 80.0])
    resp = control.frequency_response(m, 2 * np.pi * f)
    np.testing.assert_allclose(frequency_response(m, f), resp.complex.ravel(), rtol=1e-10)


def test_band_edge_is_where_abs_s_reaches_one():
    m = published()
    d = lqg.design(m, *weights(m, q=1e2, w=1e6))
    lo, hi = loop.suppression_band(d)
    assert loop.band_edge(d) == hi
    assert lo < 33.3 < hi
    assert abs(loop.sensitivity(d, [hi])[0]) == pytest.approx(1.0, abs=1e-8)
    inside = np.linspace(lo, hi, 200)[1:-1]
    assert np.all(np.abs(loop.sensitivity(d, inside)) < 1)
    assert abs(loop.sensitivity(d, [hi + 0.5])[0]) > 1


def test_band_edge_from_a_reference_frequency():
    m = published()
    d = lqg.design(m, *weights(m, q=1e2, w=1e6))
    assert loop.band_edge(d, f_ref_hz=33.3) == pytest.approx(loop.band_edge(d), abs=1e-6)
    with pytest.warns(UserWarning, match="not at f_ref_hz = 60 Hz below 1"):
        assert loop.suppression_band(d, f_ref_hz=60.0) == (60.0, 60.0)
    with pytest.raises(ValueError, match="f_ref_hz must lie in"):
        loop.band_edge(d, f_ref_hz=150.0)


def test_margins_are_consistent_with_the_loop_gain():
    m = published()
    d = lqg.design(m, *weights(m))
    mg = loop.margins(d)
    assert abs(loop.loop_gain(d, [mg.gain_crossover_hz])[0]) == pytest.approx(1.0, rel=1e-4)
    f = np.linspace(0, 100, 8001)
    assert mg.peak_sensitivity == pytest.approx(np.max(np.abs(loop.sensitivity(d, f))))


@pytest.mark.parametrize("estimator", ["current", "predictor"])
def test_bode_integral_for_a_stable_and_an_unstable_plant(estimator):
    m = published()
    d = lqg.design(m, *weights(m), estimator=estimator)
    b = loop.bode_integral(d)
    assert isinstance(b, loop.BodeIntegral)
    lhs, rhs = b.integral, b.prediction
    # stable plant (D = 0) and a stable controller: no unstable pole, S(∞) = 1, so the
    # known value of the integral is 0 exactly
    assert np.max(np.abs(np.linalg.eigvals(d.controller.A))) < 1
    assert rhs == 0.0
    assert lhs == pytest.approx(0.0, abs=1e-6)
    # unstable plant: a pole at z = 1.2 plus the oscillator
    unstable = control.ss([[1.2, 0.0], [0.1, 0.5]], [[1.0], [0.0]], [[1.0, 1.0]], 0, DT)
    d = lqg.design(unstable, np.eye(2), 1.0, np.eye(2), 1.0, estimator=estimator)
    b = loop.bode_integral(d)
    lhs, rhs = b.integral, b.prediction
    c_unstable = np.abs(np.linalg.eigvals(d.controller.A))
    expected = np.log(1.2) + np.sum(np.log(c_unstable[c_unstable > 1]))
    assert rhs == pytest.approx(expected)
    assert lhs == pytest.approx(rhs, abs=1e-5)


# ----------------------------------------------------------------------------- time domain
@pytest.mark.parametrize("route", ["output", "input", "exciter"])
@pytest.mark.parametrize("f_hz", [20.0, 35.0, 50.0])
def test_time_domain_suppression_matches_abs_s(route, f_hz):
    m = published()
    d = lqg.design(m, *weights(m, q=1e2, w=1e6))
    disturbance = oscillator(33.0, 0.05) if route == "exciter" else route
    r = loop.suppression(d, f_hz, 20.0, disturbance=disturbance)
    assert r.open_amplitude == pytest.approx(20.0, rel=1e-6)
    s = abs(loop.sensitivity(d, [f_hz])[0])
    assert r.ratio == pytest.approx(s, rel=0.01)
    assert r.percent == pytest.approx(100 * (1 - s), abs=1.0)
    assert r.y_closed.shape == r.t.shape == r.u_closed.shape


def test_suppression_on_another_plant_uses_that_plant():
    m = oscillator(30.0)
    d = lqg.design(m, 10 * m.C.T @ m.C, 1.0, m.B @ m.B.T, 1e-3)
    other = oscillator(36.0, 0.03)
    r = loop.suppression(d, 31.0, 5.0, plant=other)
    s_other = abs(loop.sensitivity(d, [31.0], plant=other)[0])
    assert r.ratio == pytest.approx(s_other, rel=0.01)
    assert abs(s_other / abs(loop.sensitivity(d, [31.0])[0]) - 1) > 0.1


def test_analysis_errors():
    m = published()
    d = lqg.design(m, *weights(m))
    with pytest.raises(ValueError, match="f_hz must be below the Nyquist frequency 100"):
        loop.suppression(d, 120.0, 20.0)
    with pytest.raises(ValueError, match="amplitude must be > 0"):
        loop.suppression(d, 35.0, -1.0)
    with pytest.raises(ValueError, match="disturbance must be one of"):
        loop.suppression(d, 35.0, 1.0, disturbance="exciter")
    with pytest.raises(ValueError, match="plant must have the design's sample time"):
        loop.sensitivity(d, [1.0], plant=cvib.book.paper.published_model(0.001))
    with pytest.raises(ValueError, match="plant must be single-input single-output"):
        loop.sensitivity(d, [1.0], plant=control.ss(m.A, np.hstack([m.B, m.B]), m.C, 0, DT))
    with pytest.raises(TypeError, match="design must be an LQGDesign"):
        loop.sensitivity(m, [1.0])


def test_suppression_of_a_loop_that_does_not_settle_is_nan():
    d = ch4_design()
    m = d.model
    twice = control.ss(m.A, 2 * m.B, m.C, 2 * m.D, DT)  # radius 1.022
    r = loop.suppression(d, 35.0, 1.0, plant=twice, disturbance="input")
    rho = float(np.max(np.abs(control.feedback(twice, d.controller).poles())))
    assert rho > 1.01 and not r.stable
    assert r.spectral_radius == pytest.approx(rho, rel=1e-9)
    assert np.isnan(r.closed_amplitude) and np.isnan(r.ratio) and np.isnan(r.percent)
    assert np.isfinite(r.open_amplitude)  # the open loop is still a number
    # the simulated loop diverges: the last window is far larger than the first
    n = r.t.size // 2
    assert r.t.size == 2 * r.settle_samples
    assert np.max(np.abs(r.y_closed[n:])) > 10 * np.max(np.abs(r.y_closed[:n]))
    ok = loop.suppression(d, 35.0, 1.0, disturbance="input")
    assert ok.stable and ok.spectral_radius < 1 and np.isfinite(ok.percent)
    # an unstable mode the inputs cannot reach is still an unstable loop (eigenvalues)
    hidden = control.ss(np.diag([1.2, 0.3]), [[0.0], [1.0]], [[1.0, 1.0]], 0, DT)
    r = loop.suppression(d, 35.0, 1.0, plant=hidden)
    assert not r.stable and r.spectral_radius == pytest.approx(1.2) and np.isnan(r.percent)


# ----------------------------------------------------------------------------- margins
def test_margins_against_the_loop_gain_at_the_crossovers():
    m = published()
    for est in ("predictor", "current"):
        d = lqg.design(m, *lqg.output_weighting(m, 0.1, 1e8), estimator=est)
        mg = loop.margins(d)
        L_gc = complex(loop.loop_gain(d, [mg.gain_crossover_hz])[0])
        L_pc = complex(loop.loop_gain(d, [mg.phase_crossover_hz])[0])
        assert abs(L_gc) == pytest.approx(1.0, abs=1e-9)
        assert mg.phase_margin == pytest.approx(np.degrees(np.angle(L_gc)) + 180.0, abs=1e-9)
        assert L_pc.real < 0 and abs(L_pc.imag) < 1e-9 * abs(L_pc)
        assert mg.gain_margin == pytest.approx(1.0 / abs(L_pc), rel=1e-9)
        # the python-control value for the predictor loop (well conditioned there)
        if est == "predictor":
            gm, *_ = control.stability_margins(control.series(d.controller, m))
            assert mg.gain_margin == pytest.approx(gm, rel=1e-8)


@pytest.mark.parametrize("estimator", ["current", "predictor"])
def test_margins_include_a_phase_crossover_at_dc(estimator):
    # The chapter-4 loop on the published model has L(1) ≈ -3.5: real and negative at
    # 0 Hz, a phase crossover there. On the plant at half gain that crossover is the one
    # nearest a gain factor of 1, so it is reported: a gain-*reduction* margin 1/|L(1)|.
    m = published()
    d = lqg.design(m, *lqg.output_weighting(m, 0.1, 1e8), estimator=estimator)
    half = control.ss(m.A, 0.5 * m.B, m.C, 0.5 * m.D, DT)
    L0 = complex(loop.loop_gain(d, [0.0], plant=half)[0])
    assert L0.real < -1 and L0.imag == 0.0
    mg = loop.margins(d, plant=half)
    assert mg.phase_crossover_hz == 0.0
    assert mg.gain_margin == pytest.approx(1 / abs(L0), rel=1e-12)
    assert mg.gain_margin < 1
    # independently: at that gain factor a closed-loop pole sits on z = 1
    edge = control.ss(m.A, 0.5 * mg.gain_margin * m.B, m.C, 0.5 * mg.gain_margin * m.D, DT)
    poles = control.feedback(edge, d.controller).poles()
    assert np.min(np.abs(poles - 1.0)) < 1e-8


def test_bode_integral_with_an_undamped_notch():
    m = published()
    d = lqg.design(
        m, *lqg.output_weighting(m, 1e-3, 1e3), disturbance_hz=35.0, disturbance_variance=1e3
    )
    # the 35 Hz grid point sits exactly on the notch (ln|S| = -inf there); the controller's
    # pole at z = 0.99996 makes ln|S| steep near 0 Hz, hence the fine grid
    b = loop.bode_integral(d, n_points=80001)
    assert b.prediction == 0.0
    assert b.integral == pytest.approx(b.prediction, abs=1e-6)


# ----------------------------------------------------------------------------- docstrings
def test_shared_docstring_paragraphs_are_expanded():
    for fn in (loop.loop_gain, loop.sensitivity, loop.margins, loop.bode_integral, loop.band_edge):
        doc = fn.__doc__
        assert "%(" not in doc
        assert "plant : control.StateSpace, optional" in doc
        assert "the true beam's control" in doc
    assert "(default 8001)" in loop.margins.__doc__


# ------------------------------------------------------------ disk margins, stable gain range
def _radius(plant, controller, k):
    scaled = control.ss(plant.A, k * plant.B, plant.C, k * plant.D, DT)
    return np.max(np.abs(control.feedback(scaled, controller).poles()))


@pytest.mark.parametrize("estimator", ["current", "predictor"])
def test_disk_margin_and_stable_gain_range_against_an_independent_computation(estimator):
    m = published()
    d = lqg.design(m, *lqg.output_weighting(m, 0.1, 1e8), estimator=estimator)
    mg = loop.margins(d)
    # disk margin: 1 / max |S - 1/2| on a fine grid of our own sensitivity
    f = np.linspace(0, 100, 200001)
    alpha = 1 / np.max(np.abs(loop.sensitivity(d, f) - 0.5))
    assert mg.disk_margin == pytest.approx(alpha, rel=1e-6)
    g_hi = (1 + alpha / 2) / (1 - alpha / 2)
    assert mg.disk_gain_range[1] == pytest.approx(g_hi, rel=1e-5)
    assert mg.disk_gain_range[0] == pytest.approx(1 / g_hi, rel=1e-5)
    # at unit gain, the disk |f - (γ₋+γ₊)/2| ≤ (γ₊-γ₋)/2 meets |f| = 1 at this phase
    phase = np.degrees(np.arccos(2 / (g_hi + 1 / g_hi)))
    assert mg.disk_phase_margin == pytest.approx(phase, rel=1e-5)
    # the stable gain range by a scan of the closed-loop eigenvalues over gain factors
    ks = np.geomspace(0.05, 10.0, 400)
    stable = np.array([_radius(m, d.controller, k) < 1 for k in ks])
    assert stable[np.searchsorted(ks, 1.0)]
    lo, hi = mg.stable_gain_range
    assert np.all(stable[(ks > lo * 1.001) & (ks < hi / 1.001)])
    assert not np.any(stable[(ks < lo / 1.001) & (ks > lo / 1.1)])
    assert not np.any(stable[(ks > hi * 1.001) & (ks < hi * 1.1)])
    for k in (lo, hi):  # at each end a closed-loop pole is on the unit circle
        assert _radius(m, d.controller, k) == pytest.approx(1.0, abs=1e-7)
    # the disk's gain interval lies inside the stable one
    assert lo < mg.disk_gain_range[0] and mg.disk_gain_range[1] < hi
    # every gain crossover, each with its phase margin
    assert len(mg.gain_crossovers_hz) == len(mg.phase_margins) == 3
    for fc, pm in zip(mg.gain_crossovers_hz, mg.phase_margins, strict=True):
        L = complex(loop.loop_gain(d, [fc])[0])
        assert abs(L) == pytest.approx(1.0, abs=1e-9)
        wrapped = (np.degrees(np.angle(L)) + 360.0) % 360.0 - 180.0
        assert pm == pytest.approx(wrapped, abs=1e-9)
    assert mg.phase_margin in mg.phase_margins
    assert min(mg.phase_margins) < -80  # the 26.45 Hz crossover


def test_chapter_4_loop_margins():
    m = published()
    d = lqg.design(m, *lqg.output_weighting(m, 0.1, 1e8), estimator="predictor")
    mg = loop.margins(d)
    assert mg.stable_gain_range == pytest.approx((0.2846, 1.7245), abs=1e-4)
    assert mg.disk_margin == pytest.approx(0.530, abs=1e-3)
    assert mg.disk_phase_margin == pytest.approx(29.7, abs=0.05)
    assert mg.gain_crossovers_hz[1] == pytest.approx(26.45, abs=0.01)
    assert mg.phase_margins[1] == pytest.approx(-84.2, abs=0.1)


def test_margins_of_an_unstable_loop():
    m = published()
    d = lqg.design(m, *lqg.output_weighting(m, 0.1, 1e8), estimator="predictor")
    for factor in (2.0, 3.0):  # both above the stable gain range's 1.72
        big = control.ss(m.A, factor * m.B, m.C, factor * m.D, DT)
        mg = loop.margins(d, plant=big)
        rho = _radius(m, d.controller, factor)
        assert rho > 1.01 and not mg.stable
        assert mg.spectral_radius == pytest.approx(rho, rel=1e-9)
        for name in (
            "gain_margin",
            "phase_margin",
            "gain_crossover_hz",
            "phase_crossover_hz",
            "peak_sensitivity",
            "peak_sensitivity_hz",
            "disk_margin_hz",
        ):
            assert np.isnan(getattr(mg, name)), name
        assert np.all(np.isnan(mg.stable_gain_range))
        assert mg.disk_margin == 0.0 and mg.disk_gain_range == (1.0, 1.0)
        assert mg.disk_phase_margin == 0.0
        # the loop gain's crossovers are kept (facts of L), their phase margins are not
        assert len(mg.gain_crossovers_hz) == len(mg.phase_margins) > 0
        assert np.all(np.isnan(mg.phase_margins))
        for fc in mg.gain_crossovers_hz:
            assert abs(loop.loop_gain(d, [fc], plant=big)[0]) == pytest.approx(1.0, abs=1e-9)
        assert (
            repr(mg)
            == str(mg)
            == (f"Margins: unstable (closed-loop radius {rho:.5g}): no margins")
        )


def test_a_stable_loops_summary_names_a_conditionally_stable_loop():
    m = published()
    d = lqg.design(m, *lqg.output_weighting(m, 0.1, 1e8), estimator="predictor")
    mg = loop.margins(d)
    assert mg.stable and mg.spectral_radius == pytest.approx(_radius(m, d.controller, 1.0))
    lo, hi = mg.stable_gain_range
    text = str(mg)
    assert text.startswith(f"Margins: stable (closed-loop radius {mg.spectral_radius:.5g})")
    assert f"conditionally stable: stable for gain factors {lo:.3g} < k < {hi:.3g}" in text
    assert "0.285 < k < 1.72" in text
    # a loop that is not conditionally stable says only where it stops being stable
    osc = oscillator(30.0)
    mo = loop.margins(lqg.design(osc, 10 * osc.C.T @ osc.C, 1.0, osc.B @ osc.B.T, 1e-3))
    assert mo.stable and mo.stable_gain_range[0] == 0.0
    assert "conditionally" not in str(mo)
    assert f"stable for gain factors 0 < k < {mo.stable_gain_range[1]:.3g}" in str(mo)


def test_stable_margins_equal_python_control_on_a_well_conditioned_loop():
    # One damped mode (no zero near z = 1): python-control's polynomial crossovers are
    # reliable here, and its disk margins on a dense grid are an independent computation.
    osc = oscillator(30.0, 0.05)
    d = lqg.design(osc, 30 * osc.C.T @ osc.C, 1.0, osc.B @ osc.B.T, 1e-3)
    mg = loop.margins(d)
    lp = control.series(d.controller, osc)
    gm, pm, _, wpc, wgc, _ = control.stability_margins(lp)
    assert np.isfinite(gm) and np.isfinite(pm)  # both margins exist on this loop
    # python-control's crossovers are roots of transfer-function polynomials, good to
    # ~1e-6 here (ours satisfy |L| = 1 and Im L = 0 to 1e-9: the tests above)
    assert mg.gain_margin == pytest.approx(gm, rel=1e-5)
    assert mg.phase_margin == pytest.approx(pm, abs=1e-4)
    assert mg.phase_crossover_hz == pytest.approx(wpc / (2 * np.pi), rel=1e-5)
    assert mg.gain_crossover_hz == pytest.approx(wgc / (2 * np.pi), rel=1e-5)
    f = np.linspace(0.0, 0.5 / DT, 400001)  # a dense grid: peak |S| and α to ~1e-9
    S = frequency_response(control.feedback(control.ss([], [], [], [[1.0]], DT), lp), f)
    assert mg.peak_sensitivity == pytest.approx(np.max(np.abs(S)), rel=1e-6)
    alpha = np.min(control.disk_margins(lp, 2 * np.pi * f[::20], returnall=True)[0])
    assert mg.disk_margin == pytest.approx(alpha, rel=1e-5)


def test_figures_of_an_unstable_loop_are_nan_and_warn():
    d = ch4_design()
    m = d.model
    twice = control.ss(m.A, 2 * m.B, m.C, 2 * m.D, DT)
    f = [10.0, 35.0, 50.0]
    rho = _radius(m, d.controller, 2.0)
    calls = {
        "|S|": lambda: loop.sensitivity(d, f, plant=twice),
        "T": lambda: loop.complementary_sensitivity(d, f, plant=twice),
        "suppression band": lambda: np.array(loop.suppression_band(d, plant=twice)),
        "band edge": lambda: np.array(loop.band_edge(d, plant=twice, f_ref_hz=32.8)),
    }
    for what, call in calls.items():
        with pytest.warns(loop.UnstableLoopWarning, match=f"closed-loop radius {rho:.5g}"):
            out = call()
        assert np.all(np.isnan(out)), what
    with pytest.warns(loop.UnstableLoopWarning, match="redesign the controller") as rec:
        loop.sensitivity(d, f, plant=twice)
    assert rec[0].filename == __file__  # the warning points at the caller
    # the loop gain stays a plain (finite) frequency response
    assert np.all(np.isfinite(loop.loop_gain(d, f, plant=twice)))
    b = loop.bode_integral(d, plant=twice)
    assert not b.stable and np.isnan(b.integral) and np.isnan(b.prediction)
    assert b.spectral_radius == pytest.approx(rho, rel=1e-9)
    # a stable loop: no warning, finite figures
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", loop.UnstableLoopWarning)
        assert np.all(np.isfinite(loop.sensitivity(d, f)))
        assert np.isfinite(loop.band_edge(d, f_ref_hz=32.8))
        assert loop.bode_integral(d).stable


# ----------------------------------------------------------------------------- implementation
def ch4_design():
    m = published()
    return lqg.design(m, *lqg.output_weighting(m, 0.1, 1e8), estimator="predictor")


def independent_radius(plant, controller, delay):
    """Spectral radius of the delayed loop, built with python-control alone."""
    z_inv = control.tf([1.0], [1.0, 0.0], DT)  # z^-1
    delayed = control.ss(plant)
    for _ in range(delay):
        delayed = control.series(delayed, control.ss(z_inv))
    return float(np.max(np.abs(control.feedback(delayed, controller).poles())))


def test_delay_line_is_a_pure_delay():
    f = np.array([0.0, 10.0, 35.0, 99.0])
    for n in (0, 1, 3):
        h = frequency_response(loop.delay_line(n, DT), f)
        # exact in closed form: rounding only
        np.testing.assert_allclose(h, np.exp(-2j * np.pi * f * n * DT), atol=1e-12)
    assert loop.delay_line(3, DT).nstates == 3


def test_a_one_sample_delay_destabilises_the_chapter4_loop():
    d = ch4_design()
    ideal = loop.implementation_effect(d, [35.0])
    late = loop.implementation_effect(d, [35.0], delay_samples=1)
    assert ideal.stable and not late.stable
    # the same verdict from python-control's feedback on the delayed loop (the radius is a
    # well-conditioned eigenvalue modulus, away from 1 on both sides)
    for n, eff in ((0, ideal), (1, late)):
        rho = independent_radius(d.model, d.controller, n)
        assert abs(eff.spectral_radius - rho) < 1e-8
    assert independent_radius(d.model, d.controller, 1) > 1.01
    assert np.isnan(late.sensitivity[0]) and late.disk_margin == 0.0
    assert late.delay_s == pytest.approx(DT)


def test_delay_stability_agrees_with_python_control_over_several_delays():
    m = published()
    for d in (ch4_design(), lqg.design(m, *weights(m), estimator="current")):
        for n in range(4):
            eff = loop.implementation_effect(d, [35.0], delay_samples=n)
            rho = independent_radius(d.model, d.controller, n)
            assert eff.stable == (rho < 1.0)
            assert abs(eff.spectral_radius - rho) < 1e-8


def test_no_delay_no_filter_is_the_plain_loop():
    d = ch4_design()
    eff = loop.implementation_effect(d, [35.0, 50.0])
    mg = loop.margins(d)
    s = np.abs(loop.sensitivity(d, [35.0, 50.0]))
    np.testing.assert_allclose(eff.sensitivity, s, rtol=1e-12)
    assert eff.disk_margin == pytest.approx(mg.disk_margin, rel=1e-12)
    assert eff.peak_sensitivity == pytest.approx(mg.peak_sensitivity, rel=1e-12)
    assert eff.stable_gain_range == pytest.approx(mg.stable_gain_range, rel=1e-12)


def test_anti_alias_filter_is_scipys_butterworth():
    import scipy.signal

    f = np.linspace(0.0, 99.0, 50)
    for order in (1, 2, 4):
        aaf = loop.anti_alias_filter(60.0, DT, order=order)
        b, a = scipy.signal.butter(order, 60.0, fs=1 / DT)
        _, h = scipy.signal.freqz(b, a, worN=f, fs=1 / DT)
        # a well-conditioned low-order filter: agreement to rounding
        np.testing.assert_allclose(frequency_response(aaf, f), h, atol=1e-10)
        assert abs(frequency_response(aaf, 60.0)) == pytest.approx(2**-0.5, rel=1e-9)


def test_implemented_plant_is_the_product_of_its_blocks():
    m = published()
    aaf = loop.anti_alias_filter(80.0, DT, order=4)
    p = loop.implemented_plant(m, delay_samples=2, anti_alias=aaf)
    f = np.linspace(1.0, 99.0, 40)
    expect = frequency_response(m, f) * np.exp(-4j * np.pi * f * DT)
    expect = expect * frequency_response(aaf, f)
    np.testing.assert_allclose(frequency_response(p, f), expect, rtol=1e-9)
    bare = loop.implemented_plant(m)
    np.testing.assert_allclose(frequency_response(bare, f), frequency_response(m, f))
    assert p.nstates == m.nstates + 6


def test_a_filter_costs_disk_margin_and_stability_agrees_with_feedback():
    d = ch4_design()
    for fc, order in ((90.0, 2), (80.0, 2), (40.0, 4)):
        aaf = loop.anti_alias_filter(fc, DT, order=order)
        eff = loop.implementation_effect(d, [35.0], anti_alias=aaf)
        p = control.series(d.model, aaf)
        rho = float(np.max(np.abs(control.feedback(p, d.controller).poles())))
        assert eff.stable == (rho < 1.0)
    eff = loop.implementation_effect(d, [35.0], anti_alias=loop.anti_alias_filter(80.0, DT))
    assert eff.disk_margin < loop.margins(d).disk_margin


def test_implementation_argument_errors():
    d = ch4_design()
    with pytest.raises(ValueError, match="n_samples"):
        loop.delay_line(-1, DT)
    with pytest.raises(ValueError, match="cutoff_hz must be below the Nyquist"):
        loop.anti_alias_filter(100.0, DT)
    with pytest.raises(ValueError, match="delay_samples"):
        loop.implementation_effect(d, [35.0], delay_samples=-2)
    with pytest.raises(ValueError, match="anti_alias must have the design's sample time"):
        loop.implementation_effect(d, [35.0], anti_alias=loop.anti_alias_filter(80.0, 0.001))
    with pytest.raises(ValueError, match="anti_alias must have the plant's sample time"):
        loop.implemented_plant(d.model, anti_alias=loop.anti_alias_filter(80.0, 0.001))
    with pytest.raises(ValueError, match="f_hz"):
        loop.implementation_effect(d, [])


# ----------------------------------------------------------------------------- fractional delay
def two_modes_continuous():
    """Two lightly damped modes (30 and 80 Hz), a beam-like continuous plant."""
    A = np.zeros((4, 4))
    for i, (f, z) in enumerate(((30.0, 0.02), (80.0, 0.03))):
        w = 2 * np.pi * f
        A[2 * i, 2 * i + 1], A[2 * i + 1, 2 * i], A[2 * i + 1, 2 * i + 1] = 1, -(w**2), -2 * z * w
    B = np.array([[0.0], [(2 * np.pi * 30) ** 2], [0.0], [0.4 * (2 * np.pi * 80) ** 2]])
    return control.ss(A, B, [[1.0, 0.0, 1.0, 0.0]], 0)


def lifted(cont, delay, N=20):
    """``cont`` sampled at DT with its command ``delay`` samples late, built from its fine
    ZOH model (python-control at DT/N) by lifting one sample into N steps, the command
    switching at step ``round(N f)``: independent of cvib's expm and logm."""
    fine = control.c2d(cont, DT / N)
    Af, Bf, C = (np.asarray(x, float) for x in (fine.A, fine.B, fine.C))
    d, s = divmod(round(delay * N), N)
    powers = [np.linalg.matrix_power(Af, N - 1 - j) @ Bf for j in range(N)]
    G1, G0 = sum(powers[:s], 0 * Bf), sum(powers[s:], 0 * Bf)
    two = control.ss(np.linalg.matrix_power(Af, N), np.hstack([G0, G1]), C, [[0.0, 0.0]], DT)
    split = control.ss([[0.0]], [[1.0]], [[0.0], [1.0]], [[1.0], [0.0]], DT)  # u, z^-1 u
    p = control.series(split, two)
    for _ in range(d):
        p = control.series(control.ss(control.tf([1.0], [1.0, 0.0], DT)), p)
    return p


def test_implemented_plant_with_a_fractional_delay():
    m = published()
    f = np.linspace(0.0, 100.0, 41)
    p = loop.implemented_plant(m, delay_samples=0.6)
    np.testing.assert_array_equal(p.A, cvib._lti.with_input_delay(m, 0.6).A)
    assert loop.implemented_plant(m, delay_samples=0.0) is m
    whole = loop.implemented_plant(m, delay_samples=1.0)
    np.testing.assert_array_equal(whole.A, loop.implemented_plant(m, delay_samples=1).A)
    aaf = loop.anti_alias_filter(80.0, DT)
    pf = loop.implemented_plant(m, delay_samples=0.6, anti_alias=aaf)
    expect = frequency_response(p, f) * frequency_response(aaf, f)
    np.testing.assert_allclose(frequency_response(pf, f), expect, rtol=1e-10, atol=1e-12)


def test_fractional_delay_loop_agrees_with_an_independent_lifted_plant():
    cont = two_modes_continuous()
    m = control.c2d(cont, DT)
    d = lqg.design(m, *weights(m, q=1e-2, w=1e2))
    for delay in (0.25, 0.6, 1.45):
        eff = loop.implementation_effect(d, [35.0, 60.0], delay_samples=delay)
        ref = lifted(cont, delay)
        rho = float(np.max(np.abs(control.feedback(ref, d.controller).poles())))
        assert abs(eff.spectral_radius - rho) < 1e-8
        if eff.stable:
            lg = frequency_response(ref, [35.0, 60.0]) * frequency_response(
                d.controller, [35.0, 60.0]
            )
            np.testing.assert_allclose(eff.sensitivity, np.abs(1 / (1 + lg)), rtol=1e-8)
        assert eff.delay_s == pytest.approx(delay * DT)


def test_margins_degrade_monotonically_with_the_delay():
    m = published()
    for d in (lqg.design(m, *weights(m)), ch4_design()):
        mg = [loop.margins(d, plant=loop.implemented_plant(m, delay_samples=n)) for n in (0, 0.5)]
        one = loop.implementation_effect(d, [35.0], delay_samples=1)
        dm = [g.disk_margin for g in mg] + [one.disk_margin]
        peaks = [g.peak_sensitivity for g in mg] + [one.peak_sensitivity]
        assert dm[0] > dm[1] > dm[2]  # (ch4: 0.53 > 0.32 > 0, unstable at a whole sample)
        if one.stable:
            assert peaks[0] < peaks[1] < peaks[2]
        assert mg[0].gain_margin > mg[1].gain_margin


def test_a_delay_in_seconds_and_a_design_delay_add_up():
    m = published()
    dt_frac = loop.delay_in_samples(0.003, DT)  # the computation takes 3 ms at 200 Hz
    assert dt_frac == 0.6
    d = lqg.design(m, *weights(m), delay_samples=dt_frac)
    f = np.linspace(1.0, 99.0, 30)
    # a design for 0.6 of a sample met by 0.4 more: the plant one whole sample late
    p = d.loop_plant(loop.implemented_plant(m, delay_samples=0.4))
    expect = frequency_response(m, f) * np.exp(-2j * np.pi * f * DT)
    np.testing.assert_allclose(frequency_response(p, f), expect, rtol=1e-9)
    # behind a whole sample and a digital filter: the fraction acts on the plant
    aaf = loop.anti_alias_filter(80.0, DT)
    p = d.loop_plant(loop.implemented_plant(m, delay_samples=1, anti_alias=aaf))
    expect = frequency_response(cvib._lti.with_input_delay(m, 1.6), f)
    np.testing.assert_allclose(frequency_response(p, f), expect * frequency_response(aaf, f))
    eff = loop.implementation_effect(d, [35.0], delay_samples=0.4)
    assert eff.delay_s == pytest.approx(0.002) and eff.stable
    with pytest.raises(ValueError, match="delay_samples must be >= 0"):
        loop.implemented_plant(m, delay_samples=-0.5)


def test_a_rig_plant_with_its_own_delay_rule():
    """The rig's control channel read by its averaging sensor, rebuilt for each delay
    (cvib._lti.sampled_average), carries its rule: the loop functions of a design for
    0.6 of a sample then close the loop on the channel 0.6 of a sample late."""
    import warnings

    from cvib import _lti
    from cvib.sim.rig import Rig

    rig = Rig(1 / DT)
    taps = np.arange(rig.moving_average) / rig.internal_rate_hz
    channel = rig._continuous_chain()[0, 1]

    def control_channel(delay):
        p = _lti.sampled_average(channel, DT, taps, input_delays_s=[delay * DT])
        p = control.ss(p.A, rig.amplifier_gain * p.B, p.C, rig.amplifier_gain * p.D, DT)
        return _lti.set_delay_rule(p, control_channel, delay)

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        exact = rig.plant()[0, 1]
    f = np.linspace(0.0, 100.0, 41)
    np.testing.assert_allclose(
        frequency_response(control_channel(0), f), frequency_response(exact, f), rtol=1e-12
    )
    m = published()
    d = lqg.design(m, *weights(m), delay_samples=0.6)
    np.testing.assert_array_equal(d.loop_plant(control_channel(0)).A, control_channel(0.6).A)
    with pytest.raises(ValueError, match="at z = 0"):  # without a rule: registers, no fraction
        d.loop_plant(exact)
    eff = loop.implementation_effect(d, [35.0], plant=control_channel(0), delay_samples=0.4)
    rho = float(np.max(np.abs(control.feedback(control_channel(1.0), d.controller).poles())))
    assert eff.spectral_radius == pytest.approx(rho, abs=1e-9)
