"""cvib.lqg: gains against the Riccati solutions, separation, sign convention, integral
action, the identified noise model, the disturbance model, and argument errors (the loop
analysis is tested in test_loop.py)."""

import control
import numpy as np
import pytest
import scipy.linalg

import cvib
import cvib.book
from cvib import loop, lqg
from cvib.analysis import frequency_response

DT = 0.005


def published():
    return cvib.book.paper.published_model(DT)


def weights(model, q=1e-3, w=1e3):
    return lqg.output_weighting(model, q, w)


def test_output_weighting():
    m = published()
    Q, R, W, V = lqg.output_weighting(m, 2.0, 3.0)
    np.testing.assert_allclose(Q, 2.0 * m.C.T @ m.C)
    np.testing.assert_allclose(W, 3.0 * m.B @ m.B.T)
    assert R.shape == (1, 1) and V.shape == (1, 1)
    with pytest.raises(ValueError, match="q must be > 0"):
        lqg.output_weighting(m, 0.0, 1.0)


def oscillator(f_hz=30.0, zeta=0.02, d=0.0, dt=DT):
    """Mass-spring-damper with unit DC gain, ZOH-discretised (a plant with no zero at z=1)."""
    wn = 2 * np.pi * f_hz
    sys = control.ss([[0, 1], [-(wn**2), -2 * zeta * wn]], [[0], [wn**2]], [[1, 0]], [[d]])
    return control.c2d(sys, dt)


def sorted_poles(p):
    p = np.asarray(p, dtype=complex)
    return p[np.lexsort((np.round(p.imag, 8), np.round(p.real, 8)))]


# ----------------------------------------------------------------------------- gains
@pytest.mark.parametrize("estimator", ["current", "predictor"])
def test_gains_equal_the_riccati_solutions_from_scipy(estimator):
    m = published()
    Q, R, W, V = weights(m)
    d = lqg.design(m, Q, R, W, V, estimator=estimator)
    A, B, C = m.A, m.B, m.C
    X = scipy.linalg.solve_discrete_are(A, B, Q, R)
    K = np.linalg.solve(R + B.T @ X @ B, B.T @ X @ A)
    np.testing.assert_allclose(d.X, X, rtol=1e-8)
    np.testing.assert_allclose(d.K, K, rtol=1e-8, atol=1e-12)
    P = scipy.linalg.solve_discrete_are(A.T, C.T, W, V)
    np.testing.assert_allclose(d.P, P, rtol=1e-8)
    M = P @ C.T @ np.linalg.inv(C @ P @ C.T + V)
    np.testing.assert_allclose(d.M, M, rtol=1e-8)
    np.testing.assert_allclose(d.L, A @ P @ C.T @ np.linalg.inv(C @ P @ C.T + V), rtol=1e-8)
    # python-control's dlqe returns the predictor gain
    L_ctrl, P_ctrl, _ = control.dlqe(A, np.eye(4), C, W, V)
    np.testing.assert_allclose(d.L, L_ctrl, rtol=1e-6)
    np.testing.assert_allclose(d.P, P_ctrl, rtol=1e-6)


def test_riccati_residual_of_the_estimator_is_zero():
    m = published()
    _, _, W, V = weights(m, w=10.0)
    L, M, P = lqg.kalman_gains(m, W, V)
    A, C = m.A, m.C
    resid = A @ P @ A.T - A @ P @ C.T @ np.linalg.inv(C @ P @ C.T + V) @ C @ P @ A.T + W - P
    assert np.max(np.abs(resid)) < 1e-10 * max(1.0, np.max(np.abs(P)))
    np.testing.assert_allclose(L, A @ M)


# ----------------------------------------------------------------------------- separation
@pytest.mark.parametrize("estimator", ["current", "predictor"])
@pytest.mark.parametrize("integral", [False, True])
def test_closed_loop_poles_are_regulator_and_estimator_poles(estimator, integral):
    m = oscillator()
    C = m.C
    n = m.nstates
    Q = np.zeros((n + 1, n + 1)) if integral else 10.0 * C.T @ C
    if integral:
        Q[:n, :n] = 10.0 * C.T @ C
        Q[n, n] = 1e4
    d = lqg.design(m, Q, 1.0, 1e-2 * m.B @ m.B.T, 1e-4, integral=integral, estimator=estimator)
    union = np.concatenate([d.regulator_poles, d.estimator_poles])
    np.testing.assert_allclose(sorted_poles(d.closed_loop_poles), sorted_poles(union), atol=1e-8)
    assert np.all(np.abs(d.closed_loop_poles) < 1)


@pytest.mark.parametrize("estimator", ["current", "predictor"])
def test_separation_on_the_published_model_and_a_mimo_plant(estimator):
    d = lqg.design(published(), *weights(published()), estimator=estimator)
    union = np.concatenate([d.regulator_poles, d.estimator_poles])
    np.testing.assert_allclose(sorted_poles(d.closed_loop_poles), sorted_poles(union), atol=1e-8)
    rng = np.random.default_rng(0)
    A = np.diag([0.9, -0.5, 0.3]) + 0.05 * rng.standard_normal((3, 3))
    mimo = control.ss(A, rng.standard_normal((3, 2)), rng.standard_normal((2, 3)), 0, 0.01)
    d = lqg.design(mimo, np.eye(3), np.eye(2), np.eye(3), np.eye(2), estimator=estimator)
    union = np.concatenate([d.regulator_poles, d.estimator_poles])
    np.testing.assert_allclose(sorted_poles(d.closed_loop_poles), sorted_poles(union), atol=1e-8)


# ----------------------------------------------------------------------------- sign convention
@pytest.mark.parametrize("estimator", ["current", "predictor"])
@pytest.mark.parametrize("feedthrough", [0.0, 0.3])
def test_controller_is_for_negative_feedback(estimator, feedthrough):
    m = oscillator(d=feedthrough)
    d = lqg.design(m, 10 * m.C.T @ m.C, 1.0, m.B @ m.B.T, 1e-3, estimator=estimator)
    neg = control.feedback(m, d.controller)  # sign=-1
    pos = control.feedback(m, d.controller_positive, sign=1)
    for sys in (neg, pos):
        np.testing.assert_allclose(
            sorted_poles(np.linalg.eigvals(sys.A)), sorted_poles(d.closed_loop_poles), atol=1e-8
        )
    f = np.array([1.0, 20.0, 30.0, 60.0])
    # closed loop d_y -> y is S, and equals the feedback interconnection's response
    S = loop.sensitivity(d, f)
    np.testing.assert_allclose(frequency_response(d.closed_loop[0, 1], f), S, rtol=1e-9)
    np.testing.assert_allclose(
        frequency_response(control.feedback(1, control.series(d.controller, m)), f), S, rtol=1e-9
    )


def test_with_estimator_equals_a_fresh_design():
    m = published()
    dc = lqg.design(m, *weights(m), estimator="current")
    dp = dc.with_estimator("predictor")
    fresh = lqg.design(m, *weights(m), estimator="predictor")
    assert dp.estimator == "predictor" and dc.with_estimator("current") is dc
    for name in ("A", "B", "C", "D"):
        np.testing.assert_allclose(getattr(dp.controller, name), getattr(fresh.controller, name))
    np.testing.assert_allclose(dp.closed_loop.A, fresh.closed_loop.A)


def test_with_estimator_rebuilds_a_disturbance_model_with_integral_action():
    m = oscillator(30.0, 0.02)
    Q = scipy.linalg.block_diag(10 * m.C.T @ m.C, 1e3)
    args = (m, Q, 1.0, m.B @ m.B.T, 1e-3)
    opts = dict(integral=True, disturbance_hz=(20.0, 45.0), disturbance_variance=1.0)
    for est, other in (("current", "predictor"), ("predictor", "current")):
        switched = lqg.design(*args, estimator=est, **opts).with_estimator(other)
        fresh = lqg.design(*args, estimator=other, **opts)
        assert switched.estimator == other and switched.controller.nstates == 2 + 4 + 1
        for name in ("A", "B", "C", "D"):
            np.testing.assert_allclose(
                getattr(switched.controller, name), getattr(fresh.controller, name), atol=1e-12
            )
        np.testing.assert_allclose(switched.closed_loop.A, fresh.closed_loop.A, atol=1e-12)
        assert switched.closed_loop.input_labels == ["d_u", "d_y", "r"]
        union = np.concatenate([switched.regulator_poles, switched.estimator_poles])
        np.testing.assert_allclose(
            sorted_poles(switched.closed_loop_poles), sorted_poles(union), atol=1e-7
        )


def test_predictor_controller_is_strictly_proper_and_current_is_not():
    m = published()
    dp = lqg.design(m, *weights(m), estimator="predictor")
    dc = lqg.design(m, *weights(m), estimator="current")
    assert np.all(dp.controller.D == 0)
    np.testing.assert_allclose(dc.controller.D, dc.K @ dc.M)


# ----------------------------------------------------------------------------- integral action
def test_integral_action_rejects_a_constant_disturbance():
    m = oscillator()
    C = m.C
    Q = scipy.linalg.block_diag(10 * C.T @ C, 1e5)
    W, V = m.B @ m.B.T, 1e-3
    di = lqg.design(m, Q, 1.0, W, V, integral=True)
    dn = lqg.design(m, 10 * C.T @ C, 1.0, W, V)

    def dc(sys, i):
        return frequency_response(sys[0, i], [0.0])[0].real

    assert abs(dc(di.closed_loop, 0)) < 1e-9  # input disturbance d_u -> y
    assert abs(dc(di.closed_loop, 1)) < 1e-9  # output disturbance d_y -> y
    assert dc(di.closed_loop, 2) == pytest.approx(1.0, abs=1e-9)  # reference r -> y
    assert abs(dc(dn.closed_loop, 0)) > 0.05  # without the integrator it stays
    # and in time: a unit step at the plant input dies out
    t = np.arange(4000) * DT
    resp = control.forced_response(di.closed_loop[0, 0], T=t, U=np.ones_like(t))
    assert abs(resp.outputs[-1]) < 1e-6
    assert np.max(np.abs(resp.outputs)) > 1e-3
    assert di.closed_loop.input_labels == ["d_u", "d_y", "r"]


def test_integrator_uses_the_sample_time_and_r_minus_y():
    m = oscillator()
    Q = scipy.linalg.block_diag(m.C.T @ m.C, 1.0)
    d = lqg.design(m, Q, 1.0, m.B @ m.B.T, 1.0, integral=True)
    n = m.nstates
    # controller state xi is the last: xi[k+1] = xi[k] - dt * y[k]   (r = 0)
    np.testing.assert_allclose(d.controller_positive.B[n:], [[-DT]])
    np.testing.assert_allclose(d.controller_positive.A[n:, n:], [[1.0]])
    np.testing.assert_allclose(d.controller_positive.A[n:, :n], 0.0)


# ----------------------------------------------------------------------------- bad input
def test_errors_name_the_argument():
    m = published()
    Q, R, W, V = weights(m)
    with pytest.raises(ValueError, match="Q must be symmetric"):
        lqg.design(m, Q + np.triu(np.ones((4, 4)), 1), R, W, V)
    with pytest.raises(ValueError, match="R must be positive definite"):
        lqg.design(m, Q, -1.0, W, V)
    with pytest.raises(ValueError, match="RN must be positive definite"):
        lqg.design(m, Q, R, W, 0.0)
    with pytest.raises(ValueError, match="QN must be positive semi-definite"):
        lqg.design(m, Q, R, -np.eye(4), V)
    with pytest.raises(ValueError, match="Q must be positive semi-definite"):
        lqg.design(m, -np.eye(4), R, W, V)
    with pytest.raises(ValueError, match=r"QN must have shape \(4, 4\)"):
        lqg.design(m, Q, R, np.eye(3), V)
    with pytest.raises(ValueError, match=r"R must have shape \(1, 1\)"):
        lqg.design(m, Q, np.eye(2), W, V)
    with pytest.raises(ValueError, match=r"Q must have shape \(5, 5\).*integrator"):
        lqg.design(m, Q, R, W, V, integral=True)
    with pytest.raises(ValueError, match=r"Q must have shape \(4, 4\).*integral=True"):
        lqg.design(m, np.eye(5), R, W, V)
    with pytest.raises(ValueError, match="estimator must be one of"):
        lqg.design(m, Q, R, W, V, estimator="kalman")
    with pytest.raises(TypeError, match="integral must be a bool"):
        lqg.design(m, Q, R, W, V, integral=1)


def test_continuous_or_non_statespace_model_is_rejected():
    cont = control.ss([[0, 1], [-1, -0.1]], [[0], [1]], [[1, 0]], 0)
    with pytest.raises(ValueError, match="model must be a discrete-time system"):
        lqg.design(cont, np.eye(2), 1.0, np.eye(2), 1.0)
    with pytest.raises(TypeError, match=r"model must be a control\.StateSpace"):
        lqg.design(np.eye(2), np.eye(2), 1.0, np.eye(2), 1.0)
    with pytest.raises(ValueError, match="model must be a discrete-time system"):
        lqg.kalman_gains(cont, np.eye(2), 1.0)
    unspecified = control.ss([[0.5]], [[1.0]], [[1.0]], 0, True)
    with pytest.raises(ValueError, match=r"model has an unspecified sample time \(dt=True\)"):
        lqg.design(unspecified, np.eye(1), 1.0, np.eye(1), 1.0)
    d = lqg.design(published(), *weights(published()))
    with pytest.raises(ValueError, match=r"plant has an unspecified sample time \(dt=True\)"):
        loop.sensitivity(d, [1.0], plant=unspecified)


def test_not_stabilisable_or_not_detectable_is_rejected():
    A = np.diag([1.5, 0.5])
    m = control.ss(A, [[0.0], [1.0]], [[1.0, 1.0]], 0, DT)
    with pytest.raises(ValueError, match=r"model is not stabilisable.*1\.5"):
        lqg.design(m, np.eye(2), 1.0, np.eye(2), 1.0)
    m = control.ss(A, [[1.0], [1.0]], [[0.0, 1.0]], 0, DT)
    with pytest.raises(ValueError, match=r"model is not detectable.*1\.5"):
        lqg.design(m, np.eye(2), 1.0, np.eye(2), 1.0)
    # a stable uncontrollable mode is fine (stabilisable)
    m = control.ss(np.diag([0.9, 0.5]), [[1.0], [0.0]], [[1.0, 1.0]], 0, DT)
    lqg.design(m, np.eye(2), 1.0, np.eye(2), 1.0)


def test_integral_action_on_a_plant_with_a_zero_at_one_is_rejected():
    # y = x[k] - x[k-1]: a zero at z = 1, so the integrator is not controllable
    m = control.ss([[0.5, 0.0], [1.0, 0.0]], [[1.0], [0.0]], [[1.0, -1.0]], 0, DT)
    with pytest.raises(ValueError, match="zero at z = 1"):
        lqg.design(m, np.eye(3), 1.0, np.eye(2), 1.0, integral=True)


# ----------------------------------------------------------------------------- figures
def test_lqg_figures_build():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from cvib.book import plots

    m = published()
    d = lqg.design(m, *weights(m))
    f = np.linspace(0.5, 100, 50)
    figs = [
        plots.lqg_block_diagram(),
        plots.lqg_block_diagram(estimator="predictor", integral=True),
        plots.bode_hz(f, {"S": loop.sensitivity(d, f)}, marks={"35 Hz": 35.0}),
        plots.bode_hz(f, {"C": frequency_response(d.controller, f)}, db=False, phase=False),
        plots.disturbance_response(loop.suppression(d, 35.0, 20.0), t_max=0.5),
    ]
    assert len(figs[2].axes) == 2 and len(figs[3].axes) == 1
    assert len(figs[4].axes[0].lines) >= 2
    for fig in figs:
        plt.close(fig)


# ----------------------------------------------------------------------------- noise=fit
def identified_with_noise(seed=1, n_samples=5000):
    rng = np.random.default_rng(seed)
    A = np.array([[0.9, 0.3], [-0.3, 0.9]])
    B, C, K = np.array([1.0, 0.5]), np.array([1.0, 0.0]), np.array([0.5, 0.2])
    u = rng.standard_normal(n_samples)
    e = 0.3 * rng.standard_normal(n_samples)
    x, y = np.zeros(2), np.empty(n_samples)
    for k in range(n_samples):  # innovation form: w = K e, v = e (correlated)
        y[k] = C @ x + e[k]
        x = A @ x + B * u[k] + K * e[k]
    return cvib.n4sid(u, y, 2, dt=0.01)


@pytest.mark.parametrize("estimator", ["current", "predictor"])
def test_noise_fit_gives_the_identified_kalman_gain(estimator):
    fit = identified_with_noise()
    m = fit.model
    assert np.max(np.abs(fit.NN)) > 0  # correlated noise: the cross term matters
    d = lqg.design(m, m.C.T @ m.C, 1.0, noise=fit, estimator=estimator)
    np.testing.assert_allclose(d.L, fit.L, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(d.NN, fit.NN)
    np.testing.assert_allclose(d.QN, fit.QN)
    np.testing.assert_allclose(d.RN, fit.RN)
    Re = m.C @ d.P @ m.C.T + d.RN
    np.testing.assert_allclose(d.L, m.A @ d.M + d.NN @ np.linalg.inv(Re), rtol=1e-10)
    union = np.concatenate([d.regulator_poles, d.estimator_poles])
    np.testing.assert_allclose(sorted_poles(d.closed_loop_poles), sorted_poles(union), atol=1e-8)


def test_correlated_noise_closed_form_of_the_innovation_model():
    # w = K e, v = e: W = K Re Kᵀ, V = Re, S = K Re. The state is then predicted exactly:
    # P = 0, M = 0 (y[k] says nothing about x[k] beyond x̂[k|k-1]) and L = K.
    A, C = np.array([[0.8, 0.2], [0.0, 0.5]]), np.array([[1.0, 1.0]])
    K, Re = np.array([[0.4], [0.1]]), np.array([[2.0]])
    m = control.ss(A, [[1.0], [0.0]], C, 0, DT)
    L, M, P = lqg.kalman_gains(m, K @ Re @ K.T, Re, K @ Re)
    np.testing.assert_allclose(P, 0.0, atol=1e-12)
    np.testing.assert_allclose(M, 0.0, atol=1e-12)
    np.testing.assert_allclose(L, K, atol=1e-12)


def test_the_old_names_of_the_noise_covariances_warn_and_still_work():
    m = published()
    Q, R, QN, RN = weights(m)
    d = lqg.design(m, Q, R, QN, RN)
    with pytest.warns(DeprecationWarning, match=r"design\(W=\) is now design\(QN=\)"):
        old = lqg.design(m, Q, R, W=QN, RN=RN)
    np.testing.assert_array_equal(old.K, d.K)
    np.testing.assert_array_equal(old.L, d.L)
    with pytest.warns(DeprecationWarning, match=r"design\(V=\) is now design\(RN=\)"):
        lqg.design(m, Q, R, QN, V=RN)
    for old_name, new_name in (("W", "QN"), ("V", "RN"), ("S", "NN")):
        with pytest.warns(DeprecationWarning, match=f"LQGDesign.{old_name} is now"):
            np.testing.assert_array_equal(getattr(d, old_name), getattr(d, new_name))
    with pytest.warns(DeprecationWarning, match=r"kalman_gains\([WVS]=\) is now"):
        gains = lqg.kalman_gains(m, W=QN, V=RN, S=np.zeros((4, 1)))
    for a, b in zip(gains, lqg.kalman_gains(m, QN, RN), strict=True):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(TypeError, match=r"got both W= and QN="):
        lqg.design(m, Q, R, QN, RN, W=QN)
    with pytest.raises(TypeError, match=r"design\(\) got an unexpected keyword argument 'S'"):
        lqg.design(m, Q, R, QN, RN, S=np.zeros((4, 1)))
    with pytest.raises(TypeError, match=r"kalman_gains\(\) needs RN"):
        lqg.kalman_gains(m, QN)


def test_noise_errors_name_the_arguments():
    fit = identified_with_noise(n_samples=2000)
    m = fit.model
    Q = m.C.T @ m.C
    with pytest.raises(ValueError, match=r"give either noise= .* or QN and RN, not both"):
        lqg.design(m, Q, 1.0, np.eye(2), noise=fit)
    with pytest.raises(TypeError, match="noise must be an IdentifiedModel"):
        lqg.design(m, Q, 1.0, noise=(np.eye(2), 1.0))
    with pytest.raises(TypeError, match=r"design\(\) needs RN, or noise="):
        lqg.design(m, Q, 1.0, np.eye(2))
    other = control.ss(m.A, m.B, m.C, m.D, 0.02)
    with pytest.raises(ValueError, match=r"noise does not match model: noise.model has .*0\.01 s"):
        lqg.design(other, Q, 1.0, noise=fit)
    bigger = published()
    with pytest.raises(ValueError, match=r"noise does not match model.*\(2, 1, 1.*\(4, 1, 1"):
        lqg.design(bigger, bigger.C.T @ bigger.C, 1.0, noise=fit)
    basis = control.ss(2 * np.eye(2) @ m.A @ np.eye(2) / 2 + 1e-3, m.B, m.C, m.D, 0.01)
    with pytest.raises(ValueError, match=r"noise.model.A differs from model.A"):
        lqg.design(basis, Q, 1.0, noise=fit)


# ----------------------------------------------------------------------------- disturbance
def test_disturbance_model_nulls_s_and_suppresses_99_percent_on_the_published_model():
    m = published()
    d = lqg.design(m, *lqg.output_weighting(m, 0.1, 1e8), disturbance_hz=(35.0,))
    assert d.disturbance_hz == (35.0,) and d.disturbance_states == slice(4, 6)
    assert d.controller.nstates == 6 and d.L.shape == (6, 1)
    assert np.all(np.abs(d.closed_loop_poles) < 1)
    # the controller has the oscillator's poles: the internal model
    z0 = np.exp(2j * np.pi * 35.0 * DT)
    assert np.min(np.abs(np.linalg.eigvals(d.controller.A) - z0)) < 1e-9
    assert abs(loop.sensitivity(d, [35.0])[0]) < 1e-9
    for route in ("input", "output"):
        r = loop.suppression(d, 35.0, 20.0, disturbance=route)
        assert r.percent >= 99.0
    # the regulator subtracts the estimate: K on the disturbance states is C_d
    np.testing.assert_allclose(d.K[:, d.disturbance_states], [[1.0, 0.0]])
    # separation still holds on the augmented estimator
    union = np.concatenate([d.regulator_poles, d.estimator_poles])
    np.testing.assert_allclose(sorted_poles(d.closed_loop_poles), sorted_poles(union), atol=1e-7)


@pytest.mark.parametrize("estimator", ["current", "predictor"])
def test_disturbance_model_at_two_frequencies_with_integral_action(estimator):
    m = oscillator(30.0, 0.02)
    Q = scipy.linalg.block_diag(10 * m.C.T @ m.C, 1e3)
    d = lqg.design(
        m,
        Q,
        1.0,
        m.B @ m.B.T,
        1e-3,
        integral=True,
        estimator=estimator,
        disturbance_hz=(20.0, 45.0),
        disturbance_variance=1.0,
    )
    assert d.controller.nstates == 2 + 4 + 1
    assert np.all(np.abs(d.closed_loop_poles) < 1)
    np.testing.assert_allclose(np.abs(loop.sensitivity(d, [20.0, 45.0])), 0.0, atol=1e-9)
    assert d.closed_loop.input_labels == ["d_u", "d_y", "r"]


def test_default_disturbance_variance_is_the_input_noise_variance_of_w():
    # W = w BBᵀ is input noise of variance w; the disturbance states get the same variance
    m = published()
    Q, R, W, V = lqg.output_weighting(m, 1e-3, 250.0)
    d = lqg.design(m, Q, R, W, V, disturbance_hz=35.0)
    assert d.disturbance_variance == pytest.approx(250.0, rel=1e-12)
    np.testing.assert_allclose(d.QN[d.disturbance_states, d.disturbance_states], 250.0 * np.eye(2))
    assert lqg.design(m, Q, R, W, V).disturbance_variance == 0.0
    with pytest.raises(
        ValueError, match="QN puts no noise on the output at disturbance_hz, so disturbance_var"
    ):
        lqg.design(m, Q, R, np.zeros((4, 4)), V, disturbance_hz=35.0)


def test_damped_disturbance_model_is_a_finite_notch():
    m = published()
    args = (m, *lqg.output_weighting(m, 1e-3, 1e3))
    sharp = lqg.design(*args, disturbance_hz=35.0, disturbance_variance=1e3)
    damped = lqg.design(
        *args, disturbance_hz=35.0, disturbance_variance=1e3, disturbance_damping=0.05
    )
    s_damped = abs(loop.sensitivity(damped, [35.0])[0])
    assert 1e-6 < s_damped < abs(loop.sensitivity(lqg.design(*args), [35.0])[0])
    assert abs(loop.sensitivity(sharp, [35.0])[0]) < 1e-9
    z = np.linalg.eigvals(damped.controller.A)
    assert np.min(np.abs(np.abs(z) - np.exp(-0.05 * 2 * np.pi * 35.0 * DT))) < 1e-9


def test_disturbance_errors_name_the_argument():
    m = published()
    args = (m, *weights(m))
    for bad in (0.0, -5.0, 100.0, 150.0, np.nan, np.inf):
        with pytest.raises(ValueError, match="disturbance_hz must hold finite frequencies"):
            lqg.design(*args, disturbance_hz=(bad,))
    with pytest.raises(ValueError, match="disturbance_hz must not repeat"):
        lqg.design(*args, disturbance_hz=(35.0, 35.0))
    with pytest.raises(TypeError, match="disturbance_hz must be a frequency in Hz"):
        lqg.design(*args, disturbance_hz="35")
    with pytest.raises(ValueError, match="disturbance_damping must be below 1"):
        lqg.design(*args, disturbance_hz=35.0, disturbance_damping=1.0)
    with pytest.raises(ValueError, match="disturbance_variance must be > 0"):
        lqg.design(*args, disturbance_hz=35.0, disturbance_variance=0.0)
    # a plant with a transmission zero at the disturbance frequency cannot see it
    th = 2 * np.pi * 25.0 * DT
    notch = control.ss(
        [[0.0, 0.0], [1.0, 0.0]], [[1.0], [0.0]], [[-2 * np.cos(th), 1.0]], 1, DT
    )  # y = u[k] - 2cos(θ) u[k-1] + u[k-2]
    with pytest.raises(ValueError, match=r"disturbance_hz: the disturbance model at \[25.0\] Hz"):
        lqg.design(notch, np.eye(2), 1.0, np.eye(2), 1.0, disturbance_hz=25.0)


# ----------------------------------------------------------------------------- state basis
def _random_basis(n, seed):
    """A random well-conditioned similarity transform (condition number at most 4)."""
    rng = np.random.default_rng(seed)
    U, _ = np.linalg.qr(rng.standard_normal((n, n)))
    V, _ = np.linalg.qr(rng.standard_normal((n, n)))
    return U @ np.diag(np.geomspace(0.5, 2.0, n)) @ V


def _transformed(sys, T):
    Ti = np.linalg.inv(T)
    return control.ss(T @ sys.A @ Ti, T @ sys.B, sys.C @ Ti, sys.D, sys.dt)


def _transformed_fit(fit, T):
    import dataclasses

    return dataclasses.replace(
        fit, model=_transformed(fit.model, T), L=T @ fit.L, QN=T @ fit.QN @ T.T, NN=T @ fit.NN
    )


def _controller_change(d1, d2, f_hz):
    c1 = frequency_response(d1.controller, f_hz)
    c2 = frequency_response(d2.controller, f_hz)
    return float(np.max(np.abs(c1 - c2)) / np.max(np.abs(c1)))


@pytest.mark.parametrize("estimator", ["current", "predictor"])
@pytest.mark.parametrize("disturbance", [(), 20.0])
def test_every_default_is_invariant_to_the_state_basis(estimator, disturbance):
    # noise=fit: the identified model and its noise model in a random basis
    fit = identified_with_noise()
    f = np.linspace(0.0, 49.0, 400)
    f = f[np.abs(f - 20.0) > 0.2]  # (the undamped notch makes C infinite at 20 Hz)
    kw = {"estimator": estimator, "disturbance_hz": disturbance}
    ref = lqg.design(fit.model, 1e2 * fit.model.C.T @ fit.model.C, 1.0, noise=fit, **kw)
    for seed in range(3):
        T = _random_basis(2, seed)
        other = _transformed_fit(fit, T)
        d = lqg.design(other.model, 1e2 * other.model.C.T @ other.model.C, 1.0, noise=other, **kw)
        assert d.disturbance_variance == pytest.approx(ref.disturbance_variance, rel=1e-10)
        assert _controller_change(ref, d, f) < 1e-8
    # output weighting (Q = q CᵀC, W = w BBᵀ) on the published model
    m = published()
    f = np.linspace(0.0, 99.0, 400)
    kw = {"estimator": estimator, "disturbance_hz": 35.0 if disturbance else ()}
    f = f[np.abs(f - 35.0) > 0.2]
    ref = lqg.design(m, *weights(m, 0.1, 1e4), **kw)
    for seed in range(3):
        mt = _transformed(m, _random_basis(4, seed))
        d = lqg.design(mt, *weights(mt, 0.1, 1e4), **kw)
        assert d.disturbance_variance == pytest.approx(ref.disturbance_variance, rel=1e-10)
        assert _controller_change(ref, d, f) < 1e-8


def test_the_former_disturbance_variance_rule_was_not_basis_invariant():
    # bᵀWb / (bᵀb)² with the identified W: it changes with the basis, the new rule does not
    fit = identified_with_noise()
    old, new = [], []
    for seed in range(3):
        other = _transformed_fit(fit, _random_basis(2, seed))
        b = np.asarray(other.model.B, float)[:, 0]
        old.append(float(b @ other.QN @ b) / float(b @ b) ** 2)
        d = lqg.design(
            other.model, other.model.C.T @ other.model.C, 1.0, noise=other, disturbance_hz=20.0
        )
        new.append(d.disturbance_variance)
    assert np.ptp(old) / np.mean(old) > 0.05
    assert np.ptp(new) / np.mean(new) < 1e-10


# ---------------------------------------------------------------- washout and anti-windup
def _one_mode(dt=0.002):
    wn = 2 * np.pi * 30.0
    return control.ss(control.tf([wn**2], [1, 0.04 * wn, wn**2])).sample(dt)


def test_a_washout_blocks_0_hz_and_leaves_the_band_alone():
    m = _one_mode()
    Q, R, QN, RN = cvib.lqg.output_weighting(m, 1.0, 1e4)
    plain = cvib.design(m, Q, R, QN, RN)
    washed = cvib.design(m, Q, R, QN, RN, washout_hz=0.5)
    assert washed.washout_hz == 0.5 and washed.controller.nstates == plain.controller.nstates + 1
    assert abs(cvib.analysis.frequency_response(washed.controller, 0.0)) < 1e-12
    f = np.array([30.0, 60.0, 200.0])
    s0, s1 = (np.abs(cvib.loop.sensitivity(d, f)) for d in (plain, washed))
    np.testing.assert_allclose(s1, s0, rtol=0.02)  # a corner 60× below the mode
    assert abs(cvib.loop.sensitivity(washed, [0.0])[0]) == pytest.approx(1.0, abs=1e-9)


def test_washout_arguments_are_checked():
    m = _one_mode()
    Q, R, QN, RN = cvib.lqg.output_weighting(m, 1.0, 1e4)
    with pytest.raises(ValueError, match="washout_hz must be > 0"):
        cvib.design(m, Q, R, QN, RN, washout_hz=0.0)
    with pytest.raises(ValueError, match="below the Nyquist frequency"):
        cvib.design(m, Q, R, QN, RN, washout_hz=300.0)
    Qi = np.eye(3)
    with pytest.raises(ValueError, match="washout_hz with integral=True"):
        cvib.design(m, Qi, R, QN, RN, integral=True, washout_hz=1.0)


@pytest.mark.parametrize("estimator", ["current", "predictor"])
def test_the_anti_windup_column_is_the_estimators_command_input(estimator):
    # with u_a = u the anti-windup form is the controller; with any u_a the estimator
    # states follow x+ = (A - L C) x + L y + (B - L D) u_a
    m = _one_mode()
    Q, R, QN, RN = cvib.lqg.output_weighting(m, 1.0, 1e4)
    d = cvib.design(m, Q, R, QN, RN, estimator=estimator, delay_samples=1, washout_hz=1.0,
                    disturbance_hz=20.0)  # fmt: skip
    b_aw = d.anti_windup_input
    n_c = d.controller.nstates
    assert b_aw.shape == (n_c, 1) and b_aw[-1, 0] == 0.0  # the washout state: no input
    em = d.estimator_model
    n_e = em.nstates
    np.testing.assert_allclose(b_aw[:n_e], np.asarray(em.B) - d.L @ np.asarray(em.D))
    # clipped to zero command: the estimator's own dynamics A - L C drive its states
    A = np.asarray(d.controller.A)
    C, D = np.asarray(d.controller.C), np.asarray(d.controller.D)
    x = np.random.default_rng(0).standard_normal(n_c)
    x[n_e:] = 0.0  # the washout at rest, y = 0: only the estimator states move
    u = -(C @ x)  # the command (negative convention)
    x_next = A @ x + b_aw[:, 0] * (0.0 - u[0])
    Ae = np.asarray(em.A) - d.L @ np.asarray(em.C)
    np.testing.assert_allclose(x_next[:n_e], Ae @ x[:n_e], atol=1e-9 * np.abs(x).max())
    assert not np.any(D) or estimator == "current"


# ----------------------------------------------------------------------------- fractional delay
def _same_design(a, b):
    for name in ("K", "L", "M", "P", "X", "Q", "QN", "NN"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    for x, y in zip(control.ssdata(a.controller), control.ssdata(b.controller), strict=True):
        assert np.array_equal(x, y)


def test_a_whole_delay_given_as_a_float_is_the_integer_design_bit_for_bit():
    m = published()
    _same_design(lqg.design(m, *weights(m), delay_samples=0.0), lqg.design(m, *weights(m)))
    one, one_f = (lqg.design(m, *weights(m), delay_samples=n) for n in (1, 1.0))
    _same_design(one, one_f)
    assert isinstance(one_f.delay_samples, int) and one_f.design_model.nstates == 5


def test_a_design_for_a_fractional_delay():
    from cvib import _lti

    m = published()
    d = lqg.design(m, *weights(m), delay_samples=0.6)  # 3 ms at 200 Hz
    assert d.delay_samples == 0.6 and d.model is m
    ref = _lti.with_input_delay(m, 0.6)
    assert d.design_model.nstates == m.nstates + 1  # one register: u[k-1]
    for x, y in zip(control.ssdata(d.design_model), control.ssdata(ref), strict=True):
        np.testing.assert_array_equal(x, y)
    np.testing.assert_array_equal(d.design_model.A[:4, :4], m.A)  # the model's own states
    assert np.max(np.abs(d.closed_loop_poles)) < 1.0
    assert d.Q.shape == (5, 5) and np.all(d.Q[4] == 0) and np.all(d.QN[4] == 0)
    # the design made for the delay keeps more disk margin on the delayed loop than the
    # design made without it (1.75 against 1.20 on this model)
    blind = lqg.design(m, *weights(m))
    late = loop.implementation_effect(blind, [35.0], delay_samples=0.6)
    assert loop.margins(d).disk_margin > late.disk_margin + 0.3


def test_a_fractional_design_makes_the_aggressive_loop_safe():
    """Chapter 4's fast predictor loop: 0.6 of a sample costs it 0.31 of disk margin; made
    for the delay it keeps 0.65."""
    m = published()
    W = lqg.output_weighting(m, 0.1, 1e8)
    blind = lqg.design(m, *W, estimator="predictor")
    made = lqg.design(m, *W, estimator="predictor", delay_samples=0.6)
    late = loop.implementation_effect(blind, [35.0], delay_samples=0.6)
    assert late.disk_margin < 0.25 < 0.6 < loop.margins(made).disk_margin


def test_delay_samples_errors_name_the_argument():
    m = published()
    for bad in (-1, -0.5, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="delay_samples must be"):
            lqg.design(m, *weights(m), delay_samples=bad)
    with pytest.raises(TypeError, match="delay_samples must be a number of samples"):
        lqg.design(m, *weights(m), delay_samples="1")
    neg = control.ss([[-0.5]], [[1.0]], [[1.0]], 0, DT)  # a pole on the negative real axis
    with pytest.raises(ValueError, match=r"negative real axis.*whole number of samples"):
        lqg.design(neg, 1.0, 1.0, 1.0, 1.0, delay_samples=0.5)
    assert lqg.design(neg, 1.0, 1.0, 1.0, 1.0, delay_samples=1).delay_samples == 1


def test_design_for_budget_passes_a_fractional_delay_through():
    """(cvib.budgets checks the delay with the design's rule, then designs for it.)"""
    wn = 2 * np.pi * 30.0
    plant = control.ss(control.tf([wn**2], [1, 0.04 * wn, wn**2])).sample(0.002)
    kw = dict(u_rms=0.1, disturbance_hz=30.0, disturbance_amplitude=1.0, noise_variance=1e-4)
    kw |= dict(disturbance_model=False, washout_hz=None)  # the delay's effect alone
    s = {}
    for n in (0, 0.6, 1.0):
        b = cvib.design_for_budget(plant, delay_samples=n, **kw)
        assert b.delay_samples == n == b.design.delay_samples
        s[n] = b.s_at_disturbance
    assert isinstance(b.delay_samples, int)
    assert s[0] < s[0.6] < s[1.0]  # 0.025 < 0.034 < 0.049: the later, the less suppression
    for bad in (-0.5, float("nan")):
        with pytest.raises(ValueError, match="delay_samples must be"):
            cvib.design_for_budget(plant, delay_samples=bad, **kw)


def test_a_tiny_weight_is_still_a_weight():
    # definiteness is judged relative to the matrix's own size, not against 1e-12
    m = published()
    Q, R, W, V = weights(m)
    small = lqg.design(m, 1e-14 * Q, 1e-14 * R, W, V)
    plain = lqg.design(m, Q, R, W, V)
    # the same controller up to the Riccati solver's accuracy, which is not quite
    # scale-invariant (6e-4 relative measured at this scaling)
    np.testing.assert_allclose(small.K, plain.K, rtol=3e-3)
    with pytest.raises(ValueError, match="R must be positive definite"):
        lqg.design(m, Q, 0.0, W, V)
