"""cvib.subspace (the function cvib.n4sid): exact recovery, consistency, defaults, errors."""

from __future__ import annotations

import dataclasses
import inspect
import re
import warnings

import control
import numpy as np
import pandas as pd
import pytest
import scipy.linalg
import scipy.signal
from hypothesis import given, settings
from hypothesis import strategies as st

import cvib
from cvib import n4sid
from cvib.subspace import (
    IdentifiedModel,
    _data,
    _diagnostics,
    _estimate,
    _order,
    _projections,
    default_horizon,
    output_error_bd,
    select_order,
    slowest_resonance,
    suggest_horizon,
)

N4 = cvib.subspace  # the module; cvib.n4sid is the function


# --------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------
def random_stable(order: int, n_in: int, n_out: int, rng: np.random.Generator):
    """A random minimal stable discrete system: modal blocks, then a random similarity."""
    blocks = []
    k = 0
    while k < order:
        if order - k >= 2 and rng.random() < 0.6:
            r = rng.uniform(0.3, 0.95)
            th = rng.uniform(0.2, 2.8)
            blocks.append(r * np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]]))
            k += 2
        else:
            blocks.append(np.array([[rng.uniform(-0.9, 0.9)]]))
            k += 1
    A = scipy.linalg.block_diag(*blocks)
    T = rng.standard_normal((order, order)) + 2 * np.eye(order)
    A = np.linalg.solve(T, A @ T)
    B = rng.standard_normal((order, n_in))
    C = rng.standard_normal((n_out, order))
    D = rng.standard_normal((n_out, n_in))
    return A, B, C, D


def simulate(A, B, C, D, u, x0=None):
    x = np.zeros(A.shape[0]) if x0 is None else np.asarray(x0, float)
    y = np.empty((len(u), C.shape[0]))
    for k in range(len(u)):
        y[k] = C @ x + D @ u[k]
        x = A @ x + B @ u[k]
    return y


def markov(A, B, C, D, count=25):
    out = [D]
    P = B
    for _ in range(count - 1):
        out.append(C @ P)
        P = A @ P
    return np.array(out)


def freq(A, B, C, D, n_points=40):
    z = np.exp(1j * np.linspace(0.01, np.pi, n_points))
    n = A.shape[0]
    return np.array([C @ np.linalg.solve(zk * np.eye(n) - A, B) + D for zk in z])


def rel(a, b):
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def model_mats(fit: IdentifiedModel):
    return tuple(np.asarray(x) for x in (fit.model.A, fit.model.B, fit.model.C, fit.model.D))


# --------------------------------------------------------------------------------------
# noise-free data: the truth to rounding error
# --------------------------------------------------------------------------------------
CASES = [(order, io) for order in range(1, 7) for io in (1, 2)]


@pytest.mark.parametrize(("order", "io"), CASES)
@pytest.mark.parametrize(("weighting", "seed"), [("n4sid", 0), ("moesp", 1), ("cva", 2)])
def test_noise_free_recovers_truth(order, io, weighting, seed):
    # a different random system for each weighting: 36 systems, each with both estimators
    rng = np.random.default_rng(1000 * order + 10 * io + seed)
    A, B, C, D = random_stable(order, io, io, rng)
    u = rng.standard_normal((1500, io))
    y = simulate(A, B, C, D, u)
    estimators = ("states", "shift", "output-error")
    for estimator in estimators:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # clean data: no warning is acceptable
            fit = n4sid(
                u,
                y,
                order,
                dt=0.01,
                weighting=weighting,
                feedthrough=True,
                estimator=estimator,
                horizon=8,
            )
        got = model_mats(fit)
        assert fit.order == order
        assert rel(markov(*got), markov(A, B, C, D)) < 1e-6, estimator
        assert rel(freq(*got), freq(A, B, C, D)) < 1e-6, estimator
        assert fit.model.dt == 0.01
        np.testing.assert_array_equal(fit.L, np.zeros((order, io)))


def test_noise_free_order_chosen_from_gap():
    rng = np.random.default_rng(3)
    A, B, C, D = random_stable(5, 1, 1, rng)
    u = rng.standard_normal(2000)
    y = simulate(A, B, C, D, u[:, None])[:, 0]
    fit = n4sid(u, y, dt=1.0, feedthrough=True)
    assert fit.order == 5
    assert fit.singular_values[4] / fit.singular_values[5] > 1e8
    assert len(fit.singular_values) == fit.horizon


def test_correlation_and_qr_agree_on_noisy_data():
    rng = np.random.default_rng(4)
    A, B, C, D = random_stable(4, 1, 1, rng)
    u = rng.standard_normal((5000, 1))
    y = simulate(A, B, C, D, u) + 0.1 * rng.standard_normal((5000, 1))
    a = n4sid(u, y, 4, dt=1.0, method="qr", feedthrough=True)
    b = n4sid(u, y, 4, dt=1.0, method="correlation", feedthrough=True)
    np.testing.assert_allclose(a.singular_values, b.singular_values, rtol=1e-8)
    assert rel(markov(*model_mats(a)), markov(*model_mats(b))) < 1e-7


def test_correlation_method_noise_free_is_accurate():
    # the Gram matrix squares the condition number: still far below 1e-6 here
    rng = np.random.default_rng(5)
    A, B, C, D = random_stable(4, 1, 1, rng)
    u = rng.standard_normal((3000, 1))
    y = simulate(A, B, C, D, u)
    fit = n4sid(u, y, 4, dt=1.0, method="correlation", feedthrough=True)
    assert rel(markov(*model_mats(fit)), markov(A, B, C, D)) < 1e-5


def test_hankel_blocks_match_explicit_hankel():
    rng = np.random.default_rng(6)
    u = rng.standard_normal((40, 2))
    y = rng.standard_normal((40, 1))
    i = 3
    j = 40 - 2 * i + 1
    H = np.vstack(
        [
            np.hstack([u[k + r] for r in range(2 * i)] + [y[k + r] for r in range(2 * i)])
            for k in range(j)
        ]
    )
    np.testing.assert_array_equal(_data._hankel_block(u, y, i, 0, j), H)
    G = H.T @ H
    for factor in (_data._r_factor_qr(u, y, i), _data._r_factor_correlation(u, y, i)):
        np.testing.assert_allclose(factor.T @ factor, G, rtol=1e-10, atol=1e-10)


# --------------------------------------------------------------------------------------
# noisy data: consistency
# --------------------------------------------------------------------------------------
def test_error_falls_like_one_over_sqrt_n():
    A = np.array([[1.2, -0.5], [1.0, 0.0]])  # poles 0.6 ± 0.37j
    B = np.array([[1.0], [0.0]])
    C = np.array([[0.5, 0.3]])
    D = np.zeros((1, 1))
    true = np.sort_complex(np.linalg.eigvals(A))
    errors = {}
    for n_samples in (2000, 32000):
        errs = []
        for seed in range(4):
            rng = np.random.default_rng(seed)
            u = rng.standard_normal((n_samples, 1))
            y = simulate(A, B, C, D, u) + 0.3 * rng.standard_normal((n_samples, 1))
            fit = n4sid(u, y, 2, dt=1.0, horizon=10)
            errs.append(np.max(np.abs(np.sort_complex(fit.poles) - true)))
        errors[n_samples] = np.sqrt(np.mean(np.square(errs)))
    ratio = errors[2000] / errors[32000]  # 1/sqrt(N) predicts 4
    assert 2.0 < ratio < 8.0, errors


def test_innovation_form_kalman_gain():
    A = np.array([[1.2, -0.5], [1.0, 0.0]])
    B = np.array([[1.0], [0.0]])
    C = np.array([[0.5, 0.3]])
    K = np.array([[0.6], [0.2]])
    rng = np.random.default_rng(7)
    n_samples = 40000
    u = rng.standard_normal(n_samples)
    e = 0.5 * rng.standard_normal(n_samples)
    x = np.zeros(2)
    y = np.empty(n_samples)
    for k in range(n_samples):
        y[k] = (C @ x)[0] + e[k]
        x = A @ x + B[:, 0] * u[k] + K[:, 0] * e[k]
    fit = n4sid(u, y, 2, dt=1.0, horizon=10)
    A_, C_ = np.asarray(fit.model.A), np.asarray(fit.model.C)
    np.testing.assert_allclose(
        np.sort_complex(np.linalg.eigvals(A_ - fit.L @ C_)),
        np.sort_complex(np.linalg.eigvals(A - K @ C)),
        atol=0.05,
    )
    np.testing.assert_allclose(fit.noise_covariance, [[0.25]], rtol=0.05)
    # K solves the innovation-form Riccati equation of the returned covariances
    P = scipy.linalg.solve_discrete_are(A_.T, C_.T, fit.QN, fit.RN, s=fit.NN)
    K_ref = (A_ @ P @ C_.T + fit.NN) @ np.linalg.inv(C_ @ P @ C_.T + fit.RN)
    np.testing.assert_allclose(fit.L, K_ref, rtol=1e-8)
    # one-step prediction beats simulation on such data; its residual is the innovation
    y1 = fit.predict(u, y, steps=1)
    assert np.var(y - y1) == pytest.approx(0.25, rel=0.05)
    assert cvib.metrics.nrmse_fit(y, y1) > cvib.metrics.nrmse_fit(y, fit.simulate(u, y))


def test_nfoursid_cross_check():
    from nfoursid import nfoursid

    A = np.array([[1.2, -0.5], [1.0, 0.0]])
    B = np.array([[1.0], [0.0]])
    C = np.array([[0.5, 0.3]])
    D = np.zeros((1, 1))
    rng = np.random.default_rng(8)
    u = rng.standard_normal((1500, 1))
    y = simulate(A, B, C, D, u) + 0.05 * rng.standard_normal((1500, 1))
    frame = pd.DataFrame({"u": u[:, 0], "y": y[:, 0]})
    peer = nfoursid.NFourSID(frame, output_columns=["y"], input_columns=["u"], num_block_rows=10)
    peer.subspace_identification()
    peer_ss, _ = peer.system_identification(rank=2)
    ours = n4sid(u, y, 2, dt=1.0, horizon=10, weighting="moesp", feedthrough=True)
    true = np.sort_complex(np.linalg.eigvals(A))
    p_ours = np.sort_complex(ours.poles)
    p_peer = np.sort_complex(np.linalg.eigvals(peer_ss.a))
    assert np.max(np.abs(p_ours - p_peer)) < 0.01
    assert np.max(np.abs(p_ours - true)) < 0.01
    # same simulated response within the noise
    y_peer = simulate(peer_ss.a, peer_ss.b, peer_ss.c, peer_ss.d, u)
    y_ours = ours.simulate(u)
    assert cvib.metrics.rmse(y_peer[:, 0], y_ours) < 0.02 * np.std(y)


# --------------------------------------------------------------------------------------
# estimator="output-error": B, D by output-error least squares (band-limited input)
# --------------------------------------------------------------------------------------
def lightly_damped_4th_order():
    """Two modes at 0.02 and 0.06 cycles/sample, damping 2 % and 3 %, zeros at 0.9, -0.5."""
    poles = []
    for f, zeta in ((0.02, 0.02), (0.06, 0.03)):
        w = 2 * np.pi * f
        s = complex(-zeta * w, w * np.sqrt(1 - zeta**2))
        poles += [np.exp(s), np.exp(s.conjugate())]
    den = np.real(np.poly(poles))
    return control.ss(control.tf(np.poly([0.9, -0.5]), den, 1.0))


def low_pass_noise(n_samples, rng):
    """White noise through an 8th-order Butterworth low-pass at 1/5 of the Nyquist frequency."""
    b, a = scipy.signal.butter(8, 0.2)
    return scipy.signal.lfilter(b, a, rng.standard_normal(n_samples + 200))[200:]


def simulation_fit(fit, u, y):
    """Simulation fit in %, -inf if the model's simulation diverges."""
    try:
        with np.errstate(all="ignore"):
            y_hat = fit.simulate(u, y)
    except np.linalg.LinAlgError:
        return -np.inf
    return float(cvib.metrics.nrmse_fit(y, y_hat)) if np.all(np.isfinite(y_hat)) else -np.inf


def test_output_error_estimator_on_band_limited_input():
    # Input band 0 … 0.1 cycles/sample: not persistently exciting of order 2·horizon = 40,
    # so the state sequence carries a component of the input and B from it is wrong; the
    # A, C of the shift invariance are right and fix B by output error.
    plant = lightly_damped_4th_order()
    rng = np.random.default_rng(0)
    u = low_pass_noise(4000, rng)
    y = control.forced_response(plant, U=u).outputs
    y = y + 0.01 * np.std(y) * rng.standard_normal(len(y))
    u_val = low_pass_noise(4000, rng)
    y_val = control.forced_response(plant, U=u_val).outputs
    fits = {}
    for estimator in ("states", "output-error"):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")  # "states" may also warn that A is unstable
            fits[estimator] = n4sid(
                u, y, 4, dt=1.0, horizon=20, weighting="moesp", estimator=estimator
            )
        assert any("persistently exciting" in str(w.message) for w in caught), estimator
    # found: output-error 99.9 % on fresh data, states -4e88 % (diverges for other seeds)
    assert simulation_fit(fits["output-error"], u_val, y_val) > 99.0
    assert simulation_fit(fits["states"], u_val, y_val) < 50.0
    # the model itself: frequency response within 1 % of the peak (found 0.07 %)
    got = model_mats(fits["output-error"])
    true = tuple(np.asarray(x) for x in control.ssdata(plant))
    assert rel(freq(*got, n_points=400), freq(*true, n_points=400)) < 0.01


def test_output_error_estimator_equals_two_step_refit():
    rng = np.random.default_rng(16)
    A, B, C, D = random_stable(4, 1, 1, rng)
    u = rng.standard_normal(3000)
    y = simulate(A, B, C, D, u[:, None])[:, 0] + 0.01 * rng.standard_normal(3000)
    shift = n4sid(u, y, 4, dt=0.01, horizon=10, feedthrough=True, estimator="shift")
    oe = n4sid(u, y, 4, dt=0.01, horizon=10, feedthrough=True, estimator="output-error")
    refit = output_error_bd(shift.model, u, y, feedthrough=True)
    for name in ("A", "B", "C", "D"):
        np.testing.assert_allclose(
            getattr(oe.model, name), getattr(refit, name), rtol=1e-10, atol=1e-12
        )
    assert oe.model.dt == 0.01
    assert oe.estimator == "output-error"
    assert not np.allclose(oe.model.B, shift.model.B, rtol=1e-6)  # B did change
    # the noise model does not depend on B, D: the same as the "shift" one
    for name in ("L", "noise_covariance", "QN", "RN", "NN", "singular_values"):
        np.testing.assert_allclose(getattr(oe, name), getattr(shift, name), rtol=1e-12)
    # without feedthrough D stays zero
    no_d = n4sid(u, y, 4, dt=0.01, horizon=10, estimator="output-error", feedthrough=False)
    np.testing.assert_array_equal(no_d.model.D, np.zeros((1, 1)))


@pytest.mark.parametrize(("n_in", "n_out"), [(2, 1), (1, 2), (2, 3)])
def test_output_error_bd_mimo_recovers_b_d_with_initial_state(n_in, n_out):
    rng = np.random.default_rng(17)
    A, B, C, D = random_stable(4, n_in, n_out, rng)
    u = rng.standard_normal((400, n_in))
    y = simulate(A, B, C, D, u, x0=rng.standard_normal(4))
    wrong = control.ss(A, np.ones_like(B), C, np.zeros_like(D), 1.0)
    fixed = output_error_bd(wrong, u, y, feedthrough=True)
    np.testing.assert_allclose(fixed.B, B, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(fixed.D, D, rtol=1e-8, atol=1e-10)
    np.testing.assert_array_equal(output_error_bd(wrong, u, y).D, np.zeros((n_out, n_in)))


# --------------------------------------------------------------------------------------
# IdentifiedModel helpers
# --------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def second_order():
    A = np.array([[1.2, -0.5], [1.0, 0.0]])
    B = np.array([[1.0], [0.0]])
    C = np.array([[0.5, 0.3]])
    D = np.array([[0.1]])
    rng = np.random.default_rng(9)
    u = rng.standard_normal(600)
    y = simulate(A, B, C, D, u[:, None])[:, 0]
    return (A, B, C, D), u, y, n4sid(u, y, 2, dt=0.002, feedthrough=True)


def test_simulate_estimates_initial_state(second_order):
    (A, B, C, D), u, _, fit = second_order
    y0 = simulate(A, B, C, D, u[:, None], x0=[3.0, -2.0])[:, 0]
    np.testing.assert_allclose(fit.simulate(u, y0), y0, atol=1e-8)
    assert fit.fit_percent(u, y0) == pytest.approx(100.0, abs=1e-6)
    # without y the initial state is zero (or x0)
    assert cvib.metrics.nrmse_fit(y0, fit.simulate(u)) < 99.0
    assert fit.simulate(u).shape == u.shape


def test_simulate_x0_argument(second_order):
    _, u, y, fit = second_order
    np.testing.assert_allclose(fit.simulate(u, x0=np.zeros(2)), y, atol=1e-9)


def test_predict_matches_explicit_recursion(second_order):
    _, u, y, fit = second_order
    rng = np.random.default_rng(10)
    yn = y + 0.01 * rng.standard_normal(len(y))
    A, C = np.asarray(fit.model.A), np.asarray(fit.model.C)
    P = scipy.linalg.solve_discrete_are(A.T, C.T, np.eye(2), np.eye(1))
    K = A @ P @ C.T @ np.linalg.inv(C @ P @ C.T + 1.0)  # a stable predictor
    model = IdentifiedModel(
        model=fit.model,
        order=2,
        singular_values=fit.singular_values,
        horizon=fit.horizon,
        weighting=fit.weighting,
        L=K,
        noise_covariance=np.eye(1),
        QN=np.eye(2),
        RN=np.eye(1),
        NN=np.zeros((2, 1)),
    )
    A, B, C, D = model_mats(model)
    for steps in (1, 3):
        y_hat = model.predict(u, yn, steps=steps)
        # rebuild: one-step predictor states from the same x0, then steps-1 open-loop steps
        pred = model.predictor()
        out = control.forced_response(pred, U=np.vstack([u, yn]), X0=0).states
        x0 = np.linalg.lstsq(
            np.array([C @ np.linalg.matrix_power(A - K @ C, k) for k in range(len(u))])[:, 0],
            yn - (C @ out)[0] - D[0, 0] * u,
            rcond=None,
        )[0]
        X = control.forced_response(pred, U=np.vstack([u, yn]), X0=x0).states.T
        for _ in range(steps - 1):
            X = np.vstack([x0, X[:-1] @ A.T + u[:-1, None] @ B.T])
        np.testing.assert_allclose(y_hat, X @ C[0] + D[0, 0] * u, atol=1e-8)


def test_predict_many_steps_tends_to_simulation(second_order):
    _, u, y, fit = second_order
    np.testing.assert_allclose(fit.predict(u, y, steps=5), y, atol=1e-8)  # K = 0, exact


def test_identified_model_is_frozen(second_order):
    fit = second_order[3]
    with pytest.raises(AttributeError):
        fit.order = 3


def test_identified_model_and_n4sid_have_one_default_estimator():
    fields = {f.name: f.default for f in dataclasses.fields(IdentifiedModel)}
    default = inspect.signature(n4sid).parameters["estimator"].default
    assert fields["estimator"] == default == "output-error"


# --------------------------------------------------------------------------------------
# stability, order and horizon helpers
# --------------------------------------------------------------------------------------
@pytest.mark.filterwarnings("ignore:no candidate gave a stable model")
def test_stable_option_gives_stable_model():
    rng = np.random.default_rng(11)
    u = rng.standard_normal((300, 1))
    A, B, C, D = np.array([[1.01]]), np.ones((1, 1)), np.ones((1, 1)), np.zeros((1, 1))
    y = simulate(A, B, C, D, u) + 0.1 * rng.standard_normal((300, 1))  # slowly divergent
    with pytest.warns(UserWarning, match="unstable"):
        unstable = n4sid(u, y, 1, dt=1.0, horizon=6)
    assert np.max(np.abs(unstable.poles)) >= 1
    for estimator in ("states", "output-error"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            fit = n4sid(u, y, 1, dt=1.0, horizon=6, stable=True, estimator=estimator)
        assert np.max(np.abs(fit.poles)) < 1, estimator


def test_select_order_largest_log_gap():
    assert select_order([10.0, 9.0, 1.0, 0.9, 0.8]) == 2
    assert select_order([5.0, 0.0, 0.0]) == 1
    assert select_order([10.0, 9.0, 1.0, 0.001], max_order=2) == 2


def test_suggest_horizon():
    assert suggest_horizon(32.8, 1e-3) == 77
    assert suggest_horizon(100.0, 0.005, periods=1.0) == 2


def beam_record(n_samples=20000, fs=1000.0, f_hz=30.0, zeta=0.02, seed=0):
    """A lightly damped 2nd-order 'beam' driven by white noise, 1 % output noise."""
    wn = 2 * np.pi * f_hz
    sys_ = control.ss(control.tf([wn**2], [1, 2 * zeta * wn, wn**2])).sample(1.0 / fs)
    rng = np.random.default_rng(seed)
    u = rng.standard_normal(n_samples)
    y = control.forced_response(sys_, U=u).outputs
    return u, y + 0.01 * np.std(y) * rng.standard_normal(n_samples), sys_


def test_default_horizon_from_the_slowest_resonance():
    u, y, _ = beam_record()
    assert slowest_resonance(u, y, dt=0.001) == pytest.approx(30.0, abs=0.5)
    assert default_horizon(u, y, dt=0.001) == suggest_horizon(30.0, 0.001) == 84
    assert n4sid(u, y, 2, dt=0.001, feedthrough=False).horizon == 84
    # the same beam sampled slower needs fewer block rows; bounded below by 10 and 2·order
    u, y, _ = beam_record(n_samples=4000, fs=200.0)
    assert default_horizon(u, y, dt=0.005) == suggest_horizon(30.0, 0.005) == 17
    u, y, _ = beam_record(n_samples=4000, fs=50.0, f_hz=20.0)
    assert default_horizon(u, y, dt=0.02) == 10  # 2.5 periods are only 7 samples: 10
    assert default_horizon(u, y, dt=0.02, order=8) == 16


def test_default_horizon_without_resonance_and_for_short_records():
    rng = np.random.default_rng(12)
    u = rng.standard_normal(500)
    y = np.convolve(u, [0.0, 1.0, 0.5])[:500]  # FIR: no resonance
    assert slowest_resonance(u, y, dt=1.0) is None
    assert default_horizon(u, y, dt=1.0) == 10
    assert default_horizon(u, y, dt=1.0, order=8) == 16
    assert default_horizon(u[:60], y[:60], dt=1.0, order=2) == 10  # 60 >= 2·10·2 + 19
    assert default_horizon(u[:40], y[:40], dt=1.0, order=2) == 6  # shortened to the record
    assert slowest_resonance(u[:40], y[:40], dt=1.0) is None  # too short to tell


def test_too_long_horizon_is_shortened_with_a_warning():
    with pytest.warns(UserWarning, match=r"horizon=10 is too long for 30 samples.*shortened to 5"):
        fit = n4sid(GOOD_U[:30], GOOD_Y[:30], 2, dt=1.0, horizon=10, feedthrough=False)
    assert fit.horizon == 5
    with pytest.raises(ValueError, match="too few samples"):
        n4sid(GOOD_U[:8], GOOD_Y[:8], 2, dt=1.0, horizon=10)


def test_constant_input_is_an_error_naming_u():
    with pytest.raises(ValueError, match=r"^u: input 1 is constant \(column u\[:, 1\]\)"):
        n4sid(np.c_[GOOD_U, np.ones(200)], GOOD_Y, 2, dt=1.0)
    with pytest.raises(ValueError, match=r"^u: inputs 0, 2 are constant"):
        n4sid(np.c_[np.zeros(200), GOOD_U, np.full(200, 3.0)], GOOD_Y, 2, dt=1.0)


@pytest.mark.parametrize("order", [None, 2])
def test_a_dead_output_channel_is_an_error_naming_the_channel(order):
    # a disconnected sensor: one output constant (issue 18); it used to fail in a metric
    y = np.c_[GOOD_Y, np.full(200, 0.25), np.roll(GOOD_Y, 1)]
    with pytest.raises(ValueError, match=r"^y: output 1 is constant \(column y\[:, 1\]\)"):
        n4sid(GOOD_U, y, order, dt=1.0)
    with pytest.raises(ValueError, match=r"^y: output 0 is constant"):
        n4sid(GOOD_U, np.zeros(200), order, dt=1.0)


# --------------------------------------------------------------------------------------
# warnings
# --------------------------------------------------------------------------------------
@pytest.mark.filterwarnings("ignore:the identified A is unstable")
@pytest.mark.filterwarnings("ignore:order 2 lies in the noise floor")
def test_warns_not_persistently_exciting():
    u = np.sin(0.3 * np.arange(400))
    y = np.convolve(u, [0.0, 1.0, 0.5])[:400] + 0.01 * np.random.default_rng(0).standard_normal(
        400
    )
    with pytest.warns(UserWarning, match="persistently exciting"):
        n4sid(u, y, 2, dt=1.0, horizon=5)


@pytest.mark.filterwarnings("ignore:the identified A is unstable")
def test_warns_order_in_noise_floor():
    rng = np.random.default_rng(13)
    A, B, C, D = random_stable(2, 1, 1, rng)
    u = rng.standard_normal((2000, 1))
    y = simulate(A, B, C, D, u) + 0.5 * rng.standard_normal((2000, 1))
    with pytest.warns(UserWarning, match="noise floor"):
        n4sid(u, y, 7, dt=1.0, horizon=10)


# --------------------------------------------------------------------------------------
# bad input
# --------------------------------------------------------------------------------------
GOOD_U = np.random.default_rng(14).standard_normal(200)
GOOD_Y = np.convolve(GOOD_U, [0.0, 1.0, 0.5])[:200]


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"u": np.r_[np.nan, GOOD_U[1:]]}, ValueError, "u must be finite"),
        ({"y": np.r_[GOOD_Y[:-1], np.inf]}, ValueError, "y must be finite"),
        ({"y": GOOD_Y[:-1]}, ValueError, "same number of samples"),
        ({"u": GOOD_U[:8], "y": GOOD_Y[:8], "horizon": 10}, ValueError, "too few samples"),
        ({"order": 10, "horizon": 5}, ValueError, "order must be < horizon"),
        ({"order": 0}, ValueError, "order must be >= 1"),
        ({"order": 2.0}, TypeError, "order must be an integer"),
        ({"dt": 0.0}, ValueError, "dt must be > 0"),
        ({"dt": -1.0}, ValueError, "dt must be > 0"),
        ({"dt": "1"}, TypeError, "dt must be a real number"),
        ({"weighting": "pca"}, ValueError, "weighting must be one of"),
        ({"weighting": 3}, TypeError, "weighting must be a string"),
        ({"estimator": "x"}, ValueError, "estimator must be one of"),
        ({"method": "svd"}, ValueError, "method must be one of"),
        ({"horizon": 0}, ValueError, "horizon must be >= 1"),
        ({"feedthrough": 1}, TypeError, "feedthrough must be a bool"),
        ({"feedthrough": "yes"}, ValueError, "feedthrough must be one of"),
        ({"u": np.ones(200)}, ValueError, "input 0 is constant"),
        ({"y": np.ones(200)}, ValueError, "output 0 is constant"),
        ({"u": np.zeros((200, 2, 2))}, ValueError, "u must have 1 or 2 dimension"),
        ({"u": ["a"] * 200}, TypeError, "u must be array-like"),
    ],
)
def test_bad_input(kwargs, error, match):
    args = {"u": GOOD_U, "y": GOOD_Y, "order": 2, "dt": 1.0} | kwargs
    with pytest.raises(error, match=match):
        n4sid(args.pop("u"), args.pop("y"), args.pop("order"), **args)


def test_bad_input_to_helpers(second_order):
    _, u, y, fit = second_order
    with pytest.raises(ValueError, match="y must have 600 samples"):
        fit.simulate(u, y[:-1])
    with pytest.raises(ValueError, match="steps must be >= 1"):
        fit.predict(u, y, steps=0)
    with pytest.raises(ValueError, match="u must have 1 channel"):
        fit.simulate(np.zeros((600, 2)))
    with pytest.raises(ValueError, match="slowest_frequency_hz must be > 0"):
        suggest_horizon(0.0, 0.001)


# --------------------------------------------------------------------------------------
# the defaults (issue 14): a stable model that validates, on every simulated case
# --------------------------------------------------------------------------------------
def _case_white_siso(rng):
    A, B, C, D = random_stable(4, 1, 1, rng)
    return control.ss(A, B, C, D, 1.0), lambda n: rng.standard_normal((n, 1)), 0.05


def _case_band_limited(rng):
    return lightly_damped_4th_order(), lambda n: low_pass_noise(n, rng)[:, None], 0.01


def _case_beam_1khz(rng):
    _, _, plant = beam_record()
    return plant, lambda n: rng.standard_normal((n, 1)), 0.1


def _case_mimo(rng):
    A, B, C, D = random_stable(6, 2, 2, rng)
    return control.ss(A, B, C, D, 1.0), lambda n: rng.standard_normal((n, 2)), 0.05


@pytest.mark.parametrize(
    ("case", "n_samples", "threshold"),
    [
        (_case_white_siso, 3000, 95.0),
        (_case_band_limited, 4000, 95.0),
        (_case_beam_1khz, 20000, 95.0),
        (_case_mimo, 3000, 95.0),
    ],
    ids=["white-siso", "band-limited", "beam-1khz", "mimo-2x2"],
)
def test_defaults_give_a_stable_model_that_validates(case, n_samples, threshold):
    rng = np.random.default_rng(30)
    plant, draw, noise = case(rng)

    def record(n):
        u = draw(n)
        y = control.forced_response(plant, U=u.T).outputs.T.reshape(n, -1)
        return u, y + noise * np.std(y, axis=0) * rng.standard_normal(y.shape)

    u, y = record(n_samples)
    uv, _ = record(n_samples // 2)
    fit = n4sid(u, y, dt=float(plant.dt))
    assert np.max(np.abs(fit.poles)) < 1.0
    truth = np.asarray(control.forced_response(plant, U=uv.T).outputs).T.reshape(len(uv), -1)
    assert np.all(fit.fit_percent(uv, truth) >= threshold), fit.order_selection
    assert fit.order_selection["chosen"].sum() == 1


@pytest.mark.filterwarnings("ignore:order 4 lies in the noise floor")
def test_order_selection_table_and_criterion():
    rng = np.random.default_rng(31)
    A, B, C, D = random_stable(4, 1, 1, rng)
    u = rng.standard_normal(3000)
    y = simulate(A, B, C, D, u[:, None])[:, 0] + 0.05 * rng.standard_normal(3000)
    fit = n4sid(u, y, dt=1.0)
    table = fit.order_selection
    assert list(table["order"]) == list(range(1, len(table) + 1))
    assert {"singular value", "log10 gap", "largest gap", "max |pole|", "stable"} <= set(table)
    scores = table[["fit, D = 0 (%)", "fit, D free (%)"]].to_numpy()
    misfit = 100 - scores
    best = np.nanmin(misfit)
    chosen = table.index[table["chosen"]][0]
    col = int(table["chosen, D free"].iloc[chosen])
    # the chosen one passes the stated criterion and no smaller order does
    limit = (1 + 1 / np.sqrt(750)) * best + N4.ORDER_FIT_TOLERANCE  # 750 held-back samples
    assert misfit[chosen, col] <= limit
    earlier = np.nan_to_num(misfit[:chosen], nan=np.inf)
    assert np.all(earlier > limit)
    assert fit.order <= 4 and np.any(fit.model.D)  # this system has a feedthrough
    # given both order and feedthrough: no table
    assert n4sid(u, y, 4, dt=1.0, feedthrough=True).order_selection is None


def test_unstable_warning_names_the_cause_and_the_fix():
    # band-limited input with the paper's eq. (8) options: B from the states goes wrong
    plant = lightly_damped_4th_order()
    rng = np.random.default_rng(32)
    u = low_pass_noise(4000, rng)
    y = control.forced_response(plant, U=u).outputs + 0.05 * rng.standard_normal(4000)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fit = n4sid(u, y, 8, dt=1.0, horizon=20, weighting="n4sid", estimator="states")
    messages = " ".join(str(w.message) for w in caught)
    assert "persistently exciting" in messages
    # this record (seed 32) does give an unstable A (|λ| = 1.014), and the warning says why
    assert np.max(np.abs(fit.poles)) > 1.005
    assert "the identified A is unstable" in messages
    assert "band-limited input" in messages and 'estimator="output-error"' in messages
    # the warnings point at the caller, not at cvib's internals
    assert all(w.filename == __file__ for w in caught)


def test_diagnosis_names_each_likely_cause_and_its_fix():
    # horizon too short: 5 block rows at 1 kHz against a 10 Hz mode (2.5 periods: 250 rows)
    u, y, _ = beam_record(n_samples=20000, f_hz=10.0, zeta=0.01)
    u2, y2 = u[:, None], y[:, None]
    sub = _projections._subspace(u2, y2, 5, "moesp", "auto", warn=False)
    text = _diagnostics._likely_causes(sub, u2, y2, 0.001, 2, "output-error")
    assert "horizon too short" in text
    # the suggested horizon is 2.5 periods of the resonance found (9.77 Hz: one 0.49 Hz bin)
    assert 250 <= int(text.split("pass horizon=")[1].split()[0]) <= 260
    # on a shorter record the default's cap (samples per block row and channel), not the
    # record, keeps the horizon short: the advice says so instead of contradicting it
    u, y, _ = beam_record(n_samples=8000, f_hz=10.0, zeta=0.01)
    u2, y2 = u[:, None], y[:, None]
    sub = _projections._subspace(u2, y2, 5, "moesp", "auto", warn=False)
    text = _diagnostics._likely_causes(sub, u2, y2, 0.001, 2, "output-error")
    assert "the default stops at 200" in text and "or use a longer record" in text
    # order too high: order 7 for a noisy 2nd-order system
    rng = np.random.default_rng(13)
    A, B, C, D = random_stable(2, 1, 1, rng)
    u2 = rng.standard_normal((2000, 1))
    y2 = simulate(A, B, C, D, u2) + 0.5 * rng.standard_normal((2000, 1))
    sub = _projections._subspace(u2, y2, 10, "moesp", "auto", warn=False)
    text = _diagnostics._likely_causes(sub, u2, y2, 1.0, 7, "output-error")
    assert "order too high" in text and "order=None" in text
    # band-limited input with the state regression: the fix is the default estimator
    u2 = low_pass_noise(4000, rng)[:, None]
    y2 = control.forced_response(lightly_damped_4th_order(), U=u2[:, 0]).outputs[:, None]
    sub = _projections._subspace(u2, y2, 20, "n4sid", "auto", warn=False)
    text = _diagnostics._likely_causes(sub, u2, y2, 1.0, 4, "states")
    assert "band-limited input" in text and 'estimator="output-error"' in text


def test_kernels_run_with_one_blas_thread(monkeypatch):
    import threadpoolctl

    def blas_threads():
        info = threadpoolctl.threadpool_info()
        return {i["num_threads"] for i in info if i["user_api"] == "blas"}

    seen = {}

    def spy(module, name, inner):
        def wrapped(*args, **kwargs):
            seen[name] = blas_threads()
            return inner(*args, **kwargs)

        monkeypatch.setattr(module, name, wrapped)

    spy(N4, "_n4sid", N4._n4sid)  # what n4sid runs after its checks
    # what output_error_bd runs
    spy(_estimate, "_output_error_solve", _estimate._output_error_solve)
    with threadpoolctl.threadpool_limits(limits=2, user_api="blas"):
        assert blas_threads() == {2}  # the caller's setting ...
        fit = n4sid(GOOD_U, GOOD_Y, 2, dt=1.0, horizon=5, feedthrough=False)
        output_error_bd(fit.model, GOOD_U, GOOD_Y)
        assert blas_threads() == {2}  # ... is restored on return
    assert seen == {"_n4sid": {1}, "_output_error_solve": {1}}


def test_output_error_on_an_unstable_a_says_so_instead_of_failing_in_lapack():
    unstable = control.ss([[1.2, 0.3], [-0.3, 1.2]], [[1.0], [0.0]], [[1.0, 0.0]], 0, 0.01)
    u = np.random.default_rng(0).standard_normal(5000)
    y = np.random.default_rng(1).standard_normal(5000)
    with pytest.raises(ValueError, match=r"needs a stable A.*spectral radius 1\.237.*stable=True"):
        output_error_bd(unstable, u, y)


# --------------------------------------------------------------------------------------
# difficult but valid data (issue 18): a model or an error that names an argument
# --------------------------------------------------------------------------------------
def non_causal_record(n_samples=2000, seed=0):
    """y[k] = 0.5 u[k+1] + 0.3 u[k] + 0.1 u[k-1]: a centred filter, the output leads."""
    u = np.random.default_rng(seed).standard_normal(n_samples)
    return u, np.convolve(u, [0.5, 0.3, 0.1], mode="same")


def test_an_explicit_order_on_a_non_causal_record_gives_a_stable_model():
    # it used to raise "the output-error step for B, D needs a stable A" (issue 18)
    u, y = non_causal_record()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fit = n4sid(u, y, 4, dt=1e-3)
    assert fit.order == 4 and np.max(np.abs(fit.poles)) < 1.0
    assert all(np.all(np.isfinite(x)) for x in model_mats(fit))
    text = " ".join(str(w.message) for w in caught)
    # the warning names the cause, what was done and the options
    assert "the identified A is unstable" in text and "overflow" in text
    assert "the output leads the input" in text and "non-causal" in text
    assert "stable construction" in text and 'estimator="shift"' in text
    assert all(w.filename == __file__ for w in caught)
    # the same with feedthrough given (no order selection on the way)
    with pytest.warns(UserWarning, match="the output leads the input"):
        assert np.max(np.abs(n4sid(u, y, 4, dt=1e-3, feedthrough=False).poles)) < 1.0
    # stable=False asks for no stable construction: then it is an error naming the options
    with pytest.raises(ValueError, match=r"needs a stable A.*pass stable=True"):
        n4sid(u, y, 4, dt=1e-3, feedthrough=False, stable=False)


def test_a_causal_record_is_not_called_non_causal():
    u, y = non_causal_record()
    y_late = np.convolve(u, [0.0, 0.5, 0.3, 0.1])[: len(u)]  # the same filter, causal
    leads = _diagnostics._leads_input(u[:, None], y[:, None])
    assert leads.startswith("the output leads the input")
    assert _diagnostics._leads_input(u[:, None], y_late[:, None]) == ""
    # a lightly damped causal system with a coloured input is not flagged either
    u_low = low_pass_noise(4000, np.random.default_rng(3))
    y_low = control.forced_response(lightly_damped_4th_order(), U=u_low).outputs
    assert _diagnostics._leads_input(u_low[:, None], y_low[:, None]) == ""


def test_automatic_order_never_returns_an_unstable_model():
    # a slowly diverging first-order system: every candidate is unstable on the whole record
    rng = np.random.default_rng(11)
    u = rng.standard_normal((300, 1))
    A, B, C, D = np.array([[1.01]]), np.ones((1, 1)), np.ones((1, 1)), np.zeros((1, 1))
    y = simulate(A, B, C, D, u) + 0.1 * rng.standard_normal((300, 1))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fit = n4sid(u, y, dt=1.0, horizon=6)
    assert np.max(np.abs(fit.poles)) < 1.0
    text = " ".join(str(w.message) for w in caught)
    assert "stable construction" in text and "stable=False" in text
    assert fit.order_selection["chosen"].sum() == 1
    # stable=False keeps the unstable estimate (with its warning)
    with pytest.warns(UserWarning, match="the identified A is unstable"):
        assert np.max(np.abs(n4sid(u, y, dt=1.0, horizon=6, stable=False).poles)) >= 1.0


def test_stable_accepts_a_bool_or_auto():
    with pytest.raises(ValueError, match="stable must be one of"):
        n4sid(GOOD_U, GOOD_Y, 2, dt=1.0, stable="yes")
    with pytest.raises(TypeError, match='stable must be a bool or "auto"'):
        n4sid(GOOD_U, GOOD_Y, 2, dt=1.0, stable=1)


def test_too_short_for_an_automatic_order_is_an_error_naming_the_record():
    # 5 samples allow one block row: no order < horizon · n_outputs = 1 to choose from
    u = np.random.default_rng(0).standard_normal(5)
    with pytest.raises(ValueError, match=r"too few samples for an automatic order.*at least 11"):
        n4sid(u, np.roll(u, 1), dt=1.0)


# --------------------------------------------------------------------------------------
# the ranking rule alone, on a table of scores
# --------------------------------------------------------------------------------------
def score_table(fits_d0, fits_d, gap_order=1):
    n = len(fits_d0)
    return pd.DataFrame(
        {
            "order": range(1, n + 1),
            "largest gap": [k + 1 == gap_order for k in range(n)],
            "fit, D = 0 (%)": fits_d0,
            "fit, D free (%)": fits_d,
        }
    )


def test_ranking_prefers_the_smallest_order_within_the_scatter_of_the_best():
    # best misfit 100 - 95 = 5; with 100 values the scatter allows 1.1 · 5 + 0.05 = 5.55
    table = score_table([60.0, 94.5, 95.0, np.nan], [61.0, 94.6, 94.9, 80.0])
    ranked = _order._rank_candidates(table, 100, given=None, feedthrough="auto")
    assert ranked[:4] == [(2, False), (2, True), (3, False), (3, True)]  # within 5.55
    assert ranked[4:] == [(4, True), (1, True), (1, False)]  # then by increasing misfit
    # 10⁶ values: the limit shrinks to 1.001 · 5 + 0.05, and only the best is accepted
    ranked = _order._rank_candidates(table, 10**6, given=None, feedthrough="auto")
    assert ranked[:4] == [(3, False), (3, True), (2, True), (2, False)]


def test_ranking_without_a_stable_candidate_takes_the_gap_or_the_given_order():
    table = score_table([np.nan] * 3, [np.nan] * 3, gap_order=2)
    with pytest.warns(UserWarning, match=r"order 2 \(largest singular-value gap, D = 0\)"):
        assert _order._rank_candidates(table, 100, given=None, feedthrough="auto") == [(2, False)]
    with pytest.warns(UserWarning, match=r"order 3 \(as given, D free\)"):
        assert _order._rank_candidates(table, 100, given=3, feedthrough=True) == [(3, True)]


def test_ranking_warns_when_the_fit_still_improves_at_the_largest_order():
    fits = list(np.linspace(50.0, 99.0, N4.MAX_AUTO_ORDER))
    table = score_table(fits, fits)
    with pytest.warns(UserWarning, match=f"still improves at order {N4.MAX_AUTO_ORDER}"):
        ranked = _order._rank_candidates(table, 1000, given=None, feedthrough="auto")
    assert ranked[0] == (N4.MAX_AUTO_ORDER, False)


# --------------------------------------------------------------------------------------
# properties (hypothesis): fixed examples (derandomize), no example database on disk
# --------------------------------------------------------------------------------------
PROPERTY = settings(max_examples=30, deadline=None, database=None, derandomize=True)

#: The arguments an error from n4sid may name.
ARGUMENT = re.compile(r"\b(u|y|order|horizon|dt|stable|estimator)\b")

RECORD_KINDS = ("system", "noise", "non-causal", "diverging", "impulses", "collinear", "copy")


@st.composite
def difficult_records(draw):
    """A finite record of random shape, scale, length and causality (seeded by hypothesis)."""
    m, l = draw(st.integers(1, 2)), draw(st.integers(1, 2))  # noqa: E741
    n = draw(st.integers(5, 600))
    kind = draw(st.sampled_from(RECORD_KINDS))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    u = rng.standard_normal((n, m))
    if kind == "impulses":  # three impulses: poorly exciting
        u = np.zeros((n, m))
        u[rng.integers(0, n, size=3)] = 1.0
        u[0] = -1.0  # never constant
    if kind == "collinear" and m == 2:
        u[:, 1] = 2.0 * u[:, 0]
    if kind == "noise":
        y = rng.standard_normal((n, l))
    elif kind == "copy":
        y = np.repeat(u[:, :1], l, axis=1)
    else:
        A, B, C, D = random_stable(draw(st.integers(1, 5)), m, l, rng)
        if kind == "diverging":
            A = 1.05 * A / np.max(np.abs(np.linalg.eigvals(A)))
        y = simulate(A, B, C, D, u)
        if kind == "non-causal":
            y = np.roll(y, -draw(st.integers(1, 4)), axis=0)
        y = y + draw(st.sampled_from([0.0, 1e-3, 1.0])) * np.std(y) * rng.standard_normal(y.shape)
    # random scales: of the record (1e-12 … 1e12) and of each channel against it (1e±3)
    u = u * 10.0 ** (draw(st.floats(-12, 12)) + rng.uniform(-3, 3, m))
    y = y * 10.0 ** (draw(st.floats(-12, 12)) + rng.uniform(-3, 3, l))
    if m == 1 and draw(st.booleans()):
        u = u[:, 0]
    if l == 1 and draw(st.booleans()):
        y = y[:, 0]
    dt = 10.0 ** draw(st.floats(-5, 2))
    order = draw(st.one_of(st.none(), st.integers(1, 6)))
    return u, y, dt, order


def finite_fit(fit):
    parts = (*model_mats(fit), fit.L, fit.noise_covariance, fit.QN, fit.RN, fit.NN)
    return all(np.all(np.isfinite(x)) for x in (*parts, fit.singular_values))


@PROPERTY
@given(difficult_records())
def test_property_defaults_give_a_stable_model_or_an_error_naming_an_argument(record):
    u, y, dt, order = record
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            fit = n4sid(u, y, order, dt=dt)
        except ValueError as exc:  # any other exception fails the test
            assert ARGUMENT.search(str(exc)), str(exc)
            return
    assert finite_fit(fit)  # never a silent NaN
    unstable = np.max(np.abs(fit.poles)) >= 1.0
    if order is None:  # all defaults: a stable model
        assert not unstable
    else:  # an explicit order may give an unstable A, never silently
        assert not unstable or any("unstable" in str(w.message) for w in caught)


@st.composite
def noise_free_systems(draw):
    order, m, l = draw(st.integers(1, 4)), draw(st.integers(1, 2)), draw(st.integers(1, 2))  # noqa: E741
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    A, B, C, D = random_stable(order, m, l, rng)
    u = rng.standard_normal((draw(st.integers(400, 1000)), m))
    options = {
        "weighting": draw(st.sampled_from(N4.WEIGHTINGS)),
        "estimator": draw(st.sampled_from(N4.ESTIMATORS)),
    }
    return (A, B, C, D), u, options


@PROPERTY
@given(noise_free_systems())
def test_property_noise_free_data_give_the_system_exactly(case):
    # method="qr" (exact to rounding); "correlation" squares the condition number, which
    # CVA's inverse square root amplifies on noise-free data (5e-5 seen): not "exact"
    (A, B, C, D), u, options = case
    y = simulate(A, B, C, D, u)
    fit = n4sid(u, y, A.shape[0], dt=1.0, horizon=8, feedthrough=True, method="qr", **options)
    assert rel(markov(*model_mats(fit)), markov(A, B, C, D)) < 1e-6, options
    assert rel(freq(*model_mats(fit)), freq(A, B, C, D)) < 1e-6, options


# --------------------------------------------------------------------------------------
# issue 19: the automatic order beyond 12 states
# --------------------------------------------------------------------------------------
def many_mode_record(n_samples=12_000, seed=0, lowest_hz=3.0):
    """Nine lightly damped modes (8 Hz apart from `lowest_hz`, ζ = 2 %) at 200 Hz, SISO,
    20 dB: 18 states."""
    rng = np.random.default_rng(seed)
    blocks, bs = [], []
    for k in range(9):
        w = 2 * np.pi * (lowest_hz + 8.0 * k)
        Ac = np.array([[0.0, 1.0], [-(w**2), -2 * 0.02 * w]])
        M = np.zeros((3, 3))
        M[:2, :2], M[:2, 2] = Ac / 200.0, [0.0, w**2 * rng.uniform(0.5, 1.5) / 200.0]
        E = scipy.linalg.expm(M)
        blocks.append(E[:2, :2])
        bs.append(E[:2, 2:])
    A, B = scipy.linalg.block_diag(*blocks), np.vstack(bs)
    C, D = np.tile([1.0, 0.0], 9)[None, :], np.zeros((1, 1))
    u = rng.standard_normal((n_samples, 1))
    y0 = simulate(A, B, C, D, u)
    return u[:, 0], (y0 + 0.1 * y0.std() * rng.standard_normal(y0.shape))[:, 0]


def test_automatic_order_goes_beyond_12_states_when_the_fit_still_improves():
    u, y = many_mode_record()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit = n4sid(u, y, dt=1 / 200.0, horizon=40)
    table = fit.order_selection
    # the grid doubled (12 -> 24, below the cap 39 = horizon · l − 1): 18 states need it,
    # and the chosen order is above the old cap of 12
    assert int(table["order"].max()) == 24
    assert 12 < fit.order <= 24


def test_an_explicit_order_uses_the_defaults_horizon_with_many_outputs():
    # issue 28: the lower bound is 2·order block rows *in all*, ⌈2·order / l⌉ each (as the
    # automatic order's own grid, orders up to horizon·l / 2); it was 2·order each, so an
    # explicit order with many outputs got a horizon several times the defaults' one
    rng = np.random.default_rng(12)
    u = rng.standard_normal(500)
    y1 = np.convolve(u, [0.0, 1.0, 0.5])[:500]  # FIR: no resonance, the bound decides
    y4 = np.column_stack([y1, 0.5 * y1, -y1, np.roll(y1, 1)]) + 0.01 * rng.standard_normal(
        (500, 4)
    )
    assert default_horizon(u, y1, dt=1.0, order=8) == 16  # one output: unchanged
    assert default_horizon(u, y4, dt=1.0, order=8) == 10  # 4 outputs: 10 (was 16)
    assert default_horizon(u, y4, dt=1.0, order=30) == 15  # ⌈60 / 4⌉ (was 60)
    u, y = many_mode_record(6000)
    y8 = np.column_stack([np.roll(y, k) for k in range(8)])  # eight outputs
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        auto = n4sid(u, y8, dt=1 / 200.0)
        explicit = n4sid(u, y8, auto.order, dt=1 / 200.0)
    assert 2 * auto.order > auto.horizon  # the old bound would have lengthened it
    assert explicit.horizon == auto.horizon


def test_default_horizon_grows_when_the_order_needs_it():
    u, y = many_mode_record(lowest_hz=20.0)  # 2.5 periods of 20 Hz: 25 block rows
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit = n4sid(u, y, dt=1 / 200.0)
    start = default_horizon(u, y, dt=1 / 200.0)
    # beyond 12, the order is capped at horizon / 2 with the default horizon: it doubles
    assert fit.horizon >= 2 * start
    assert fit.order > 12


def test_order_cap_follows_the_horizon_and_the_record():
    assert _order._order_cap(10, 10_000, 1, 1) == 9  # horizon · l − 1
    assert _order._order_cap(10, 10_000, 2, 8) == 79
    # 200 values: 10 per 20 values, minus D's 1, over m + 1 = 2 unknowns per state
    assert _order._order_cap(100, 200, 1, 1) == 4
    # the first grid stays 1 … min(12, horizon · l − 1) whatever the data rule says
    u, y = many_mode_record(600)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit = n4sid(u, y, dt=1 / 200.0, horizon=14)
    assert int(fit.order_selection["order"].max()) >= 12


def test_a_fit_still_improving_at_the_order_cap_warns():
    # 24 candidates (the grid doubled), the cap 24 reached: the fit at 24 is clearly better
    # than at 22 (misfit 5 vs 10) although 23 would be chosen within the scatter
    fits = [*np.linspace(40.0, 90.0, 22), 95.0, 95.0]
    table = score_table(fits, fits)
    table.attrs["order_cap"] = 24
    with pytest.warns(UserWarning, match=r"still improves at order 24.*horizon="):
        _order._rank_candidates(table, 10_000, given=None, feedthrough="auto")
    assert _order._still_improving(table, 10_000)
    # a plateau does not count: 95 at 22 and at 24
    plateau = [*fits[:21], 95.0, 95.0, 95.0]
    flat = score_table(plateau, plateau)
    assert not _order._still_improving(flat, 10_000)


# --------------------------------------------------------------------------------------
# the candidates' scores: batched dual recursion, modal Gram matrix (issue 19)
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("n_samples", [1, 20, 33, 517])
@pytest.mark.parametrize(("order", "n_in", "n_out"), [(1, 1, 1), (4, 2, 3), (7, 3, 2)])
def test_dual_forced_responses_equal_the_plain_recursion(n_samples, order, n_in, n_out):
    """Every (B[r, s] = 1, output o) response, for lengths below, at and beyond the blocks."""
    rng = np.random.default_rng(order + n_samples)
    A, _, C, _ = random_stable(order, n_in, n_out, rng)
    u = rng.standard_normal((n_samples, n_in))
    got = _estimate._dual_forced_responses(A, C, u)
    want = np.zeros((n_samples, n_out, order * n_in))
    for r in range(order):
        for s in range(n_in):
            x = np.zeros(order)
            for k in range(n_samples):
                want[k, :, r * n_in + s] = C @ x
                x = A @ x
                x[r] += u[k, s]
    scale = max(1.0, np.abs(want).max())
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * scale * n_samples)


def _direct_score(A, C, u, y, head, tail):
    """The held-back fit the candidates' scores stand for, by the public steps: output-error
    B, D (initial state fitted) on `head`, then a simulation of `tail` with its initial state
    fitted."""
    fits = {}
    for with_d in (False, True):
        oe = output_error_bd(
            control.ss(A, np.zeros((A.shape[0], u.shape[1])), C, 0, 1.0),
            u[head],
            y[head],
            feedthrough=with_d,
        )
        fits[with_d] = _order._held_back_fit(A, oe.B, C, oe.D, u[tail], y[tail])
    return fits


@pytest.mark.parametrize(("n_in", "n_out"), [(1, 1), (2, 2), (1, 4), (2, 5)])
def test_candidate_scores_equal_output_error_then_simulation(n_in, n_out):
    """Both ways of scoring a candidate (the regressors for few outputs, the modal Gram
    matrix from MODAL_MIN_OUTPUTS on) give the fit of output_error_bd + a simulation."""
    rng = np.random.default_rng(10 * n_in + n_out)
    A, B, C, D = random_stable(6, n_in, n_out, rng)
    u = rng.standard_normal((900, n_in))
    y = simulate(A, B, C, D, u)
    y = y + 0.3 * y.std(axis=0) * rng.standard_normal(y.shape)
    A_wrong = A + 0.02 * rng.standard_normal(A.shape)  # a candidate, not the truth
    A_wrong *= 0.97 / max(0.97, np.max(np.abs(np.linalg.eigvals(A_wrong))))
    head, tail = slice(100, 600), slice(600, 900)
    for candidate in (A, A_wrong):
        want = _direct_score(candidate, C, u, y, head, tail)
        got = _order._score_output_error(candidate, C, u, y, head, tail, [False, True])
        modal = _order._score_output_error_modal(candidate, C, u, y, head, tail, [False, True])
        for with_d in (False, True):
            # fits in percentage points; the least squares are well conditioned here
            assert got[with_d] == pytest.approx(want[with_d], abs=1e-8)
            assert modal[with_d] == pytest.approx(want[with_d], abs=1e-8)


def test_modal_score_declines_a_defective_a():
    """A Jordan block has no eigenvector basis: the modal score returns None and the
    regressors' score is used."""
    A = np.array([[0.9, 1.0, 0.0], [0.0, 0.9, 1.0], [0.0, 0.0, 0.9]])
    rng = np.random.default_rng(3)
    C = rng.standard_normal((4, 3))
    u = rng.standard_normal((400, 1))
    y = simulate(A, rng.standard_normal((3, 1)), C, np.zeros((4, 1)), u)
    y = y + 0.1 * rng.standard_normal(y.shape)
    head, tail = slice(0, 300), slice(300, 400)
    assert _order._score_output_error_modal(A, C, u, y, head, tail, [False]) is None
    got = _order._score_output_error(A, C, u, y, head, tail, [False, True])
    want = _direct_score(A, C, u, y, head, tail)
    for with_d in (False, True):
        assert got[with_d] == pytest.approx(want[with_d], abs=1e-6)


@pytest.mark.parametrize(
    ("n_samples", "d", "h"), [(5, 1, 4), (9, 2, 4), (40, 3, 6), (1001, 2, 40)]
)
def test_lag_products_equal_the_direct_sums(n_samples, d, h):
    """One pass over blocks gives every lag's product, also with a remainder and with no
    whole block."""
    z = np.random.default_rng(n_samples).standard_normal((n_samples, d))
    j = n_samples - h + 1
    want = np.stack([z[:j].T @ z[lag : lag + j] for lag in range(h)], axis=1)
    got = _data._lag_products(z, j, h)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * n_samples)


@pytest.mark.parametrize(
    ("n_samples", "m", "l", "i"),
    [(300, 1, 1, 5), (2000, 2, 3, 30), (5000, 1, 2, 64), (20000, 1, 1, 20)],
)
def test_correlation_factor_on_both_lag_paths(n_samples, m, l, i):  # noqa: E741
    """FᵀF = HᵀH whether the lags come from blocks or from the FFT (the rule picks the FFT
    for the 2 000- and 5 000-sample shapes here, blocks for the others)."""
    rng = np.random.default_rng(n_samples)
    u, y = rng.standard_normal((n_samples, m)), rng.standard_normal((n_samples, l))
    h, d = 2 * i, m + l
    j = n_samples - h + 1
    z = np.hstack([u, y])
    H = np.hstack([z[r : r + j] for r in range(h)])  # columns (lag, channel)
    order = [r * d + s for r in range(h) for s in range(m)] + [
        r * d + s for r in range(h) for s in range(m, d)
    ]
    G = (H.T @ H)[np.ix_(order, order)]
    F = _data._r_factor_correlation(u, y, i)
    # the sums over j products carry rounding of order j · eps relative to the largest
    np.testing.assert_allclose(F.T @ F, G, rtol=0, atol=1e-13 * j * np.abs(G).max())


def test_old_noise_names_read_with_a_deprecation_warning():
    """K, Q, R, S of an IdentifiedModel were renamed L, QN, RN, NN (python-control's)."""
    rng = np.random.default_rng(0)
    u = rng.standard_normal(400)
    y = control.forced_response(control.ss([[0.5]], [[1.0]], [[1.0]], [[0.0]], 1.0), U=u).y[0]
    fit = cvib.n4sid(u, y + 0.01 * rng.standard_normal(400), 1, dt=1.0, horizon=5)
    for old, new in (("K", "L"), ("Q", "QN"), ("R", "RN"), ("S", "NN")):
        with pytest.warns(DeprecationWarning, match=f"IdentifiedModel.{old} is now"):
            value = getattr(fit, old)
        assert value is getattr(fit, new)
