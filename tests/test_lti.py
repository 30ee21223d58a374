"""cvib._lti: the system checker, the Hz frequency response against closed forms and
python-control, and the blocked simulation against a plain loop and control.forced_response."""

import control
import numpy as np
import pytest

from cvib import _lti

DT = 0.005


def plain_loop(A, B, u, x0):
    """The reference: x[k+1] = A x[k] + B u[k], one sample at a time."""
    A, B = np.asarray(A, float), np.asarray(B, float)
    X = np.empty((len(u), A.shape[0]))
    x = np.array(x0, dtype=float)
    for k in range(len(u)):
        X[k] = x
        x = A @ x + B @ u[k]
    return X


def random_stable(n, m, p, seed):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    A *= 0.98 / max(np.max(np.abs(np.linalg.eigvals(A))), 1e-12)
    return A, rng.standard_normal((n, m)), rng.standard_normal((p, n)), rng.standard_normal((p, m))


# ----------------------------------------------------------------------------- checker
def test_check_system_converts_a_transfer_function():
    sys = _lti.check_system("g", control.tf([1.0], [1.0, -0.5], DT), discrete=True, siso=True)
    assert isinstance(sys, control.StateSpace)
    assert sys.dt == DT


def test_check_system_errors_name_the_argument():
    with pytest.raises(TypeError, match=r"plant must be a control\.StateSpace or control\.Tra"):
        _lti.check_system("plant", np.eye(2))
    with pytest.raises(ValueError, match=r"plant has an unspecified sample time \(dt=True\)"):
        _lti.check_system("plant", control.ss([[0.5]], [[1.0]], [[1.0]], 0, True))
    cont = control.ss([[-1.0]], [[1.0]], [[1.0]], 0)
    with pytest.raises(ValueError, match=r"plant must be a discrete-time system \(dt > 0 s\)"):
        _lti.check_system("plant", cont, discrete=True)
    disc = control.ss([[0.5]], [[1.0]], [[1.0]], 0, DT)
    with pytest.raises(ValueError, match=r"beam must be a continuous-time system .* 0\.005 s"):
        _lti.check_system("beam", disc, discrete=False)
    mimo = control.ss([[0.5]], [[1.0, 1.0]], [[1.0]], [[0.0, 0.0]], DT)
    with pytest.raises(ValueError, match=r"g must be single-input single-output, got 2 input"):
        _lti.check_system("g", mimo, siso=True)
    with pytest.raises(TypeError, match="discrete must be None, True or False"):
        _lti.check_system("g", disc, discrete="yes")


def test_check_system_accepts_a_static_gain_in_either_time_base():
    gain = control.ss([], [], [], [[2.0]])  # python-control gives it dt=None
    assert _lti.check_system("g", gain, discrete=True).nstates == 0
    assert _lti.check_system("g", gain, discrete=False).nstates == 0


def test_check_system_refuses_non_finite_matrices():
    sys = control.ss([[np.nan]], [[1.0]], [[1.0]], 0, DT)
    with pytest.raises(ValueError, match="g has non-finite entries"):
        _lti.check_system("g", sys)


# ----------------------------------------------------------------------------- frequency
def test_frequency_response_closed_forms():
    a = 0.5
    g = control.ss([[a]], [[1.0]], [[1.0]], 0, DT)  # 1 / (z - a)
    f = np.array([0.0, 12.5, 50.0, 100.0])
    z = np.exp(2j * np.pi * f * DT)
    np.testing.assert_allclose(_lti.frequency_response(g, f), 1.0 / (z - a), rtol=1e-14)
    wc = 2 * np.pi * 10.0
    lp = control.tf([wc], [1.0, wc])
    assert abs(_lti.frequency_response(lp, 10.0)) == pytest.approx(1 / np.sqrt(2), rel=1e-14)
    assert np.shape(_lti.frequency_response(lp, 10.0)) == ()
    assert _lti.frequency_response(lp, [[1.0, 2.0], [3.0, 4.0]]).shape == (2, 2)


def test_frequency_response_matches_python_control_mimo():
    A, B, C, D = random_stable(5, 2, 3, seed=1)
    sys = control.ss(A, B, C, D, DT)
    f = np.linspace(0.0, 100.0, 37)
    H = _lti.frequency_response(sys, f)
    assert H.shape == (37, 3, 2)
    ref = sys.frequency_response(2 * np.pi * f).complex  # (p, m, k)
    np.testing.assert_allclose(H, np.moveaxis(ref, -1, 0), rtol=1e-10)


def test_frequency_response_of_a_static_gain():
    np.testing.assert_allclose(_lti.frequency_response(control.ss([], [], [], [[3.0]]), [1, 2]), 3)


def test_frequency_response_errors():
    g = control.ss([[0.5]], [[1.0]], [[1.0]], 0, DT)
    with pytest.raises(ValueError, match="f_hz must not exceed the Nyquist frequency 100 Hz"):
        _lti.frequency_response(g, [150.0])
    with pytest.raises(ValueError, match="f_hz must hold finite frequencies >= 0 Hz"):
        _lti.frequency_response(g, [-1.0])
    with pytest.raises(ValueError, match="f_hz must hold finite frequencies"):
        _lti.frequency_response(g, [np.nan])
    with pytest.raises(ValueError, match="sys has an unspecified sample time"):
        _lti.frequency_response(control.ss([[0.5]], [[1.0]], [[1.0]], 0, True), [1.0])


# ----------------------------------------------------------------------------- time domain
@pytest.mark.parametrize(
    ("n", "m", "N"), [(1, 1, 1), (2, 1, 31), (4, 1, 33), (4, 1, 1000), (6, 2, 4097), (3, 3, 65)]
)
def test_state_trajectory_equals_the_plain_loop(n, m, N):
    A, B, _, _ = random_stable(n, m, 1, seed=n + 10 * m + N)
    rng = np.random.default_rng(N)
    u = rng.standard_normal((N, m))
    x0 = rng.standard_normal(n)
    X = _lti.state_trajectory(A, B, u, x0)
    ref = plain_loop(A, B, u, x0)
    assert X.shape == (N, n)
    np.testing.assert_allclose(X, ref, rtol=0, atol=1e-12 * np.max(np.abs(ref)))


def test_state_trajectory_of_an_undamped_oscillator_over_many_periods():
    th = 2 * np.pi * 35.0 * DT
    A = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    u = np.zeros((20000, 1))
    u[0] = 1.0
    X = _lti.state_trajectory(A, [[1.0], [0.0]], u)
    k = np.arange(1, 20000)
    np.testing.assert_allclose(X[1:, 0], np.cos(th * (k - 1)), atol=1e-10)  # closed form
    np.testing.assert_allclose(X[1:, 1], np.sin(th * (k - 1)), atol=1e-10)


def test_state_trajectory_block_length_does_not_change_the_result(monkeypatch):
    A, B, _, _ = random_stable(4, 1, 1, seed=3)
    u = np.random.default_rng(3).standard_normal(777)
    ref = plain_loop(A, B, u[:, None], np.zeros(4))
    for block in (1, 2, 7, 64):
        monkeypatch.setattr(_lti, "BLOCK", block)
        np.testing.assert_allclose(_lti.state_trajectory(A, B, u), ref, atol=1e-12)


def test_state_trajectory_degenerate_sizes():
    assert _lti.state_trajectory(np.zeros((0, 0)), np.zeros((0, 1)), np.ones(5)).shape == (5, 0)
    assert _lti.state_trajectory([[0.5]], [[1.0]], np.ones(0)).shape == (0, 1)


def test_state_trajectory_errors():
    with pytest.raises(ValueError, match="A must be square"):
        _lti.state_trajectory(np.ones((2, 3)), np.ones((2, 1)), np.ones(4))
    with pytest.raises(ValueError, match="B must be a 2-D array of shape 2 × any"):
        _lti.state_trajectory(np.eye(2), np.ones((3, 1)), np.ones(4))
    with pytest.raises(ValueError, match=r"u must have shape \(N, 2\) for 2 input"):
        _lti.state_trajectory(np.eye(2), np.ones((2, 2)), np.ones(4))
    with pytest.raises(ValueError, match="x0 must be a finite vector of 2 states"):
        _lti.state_trajectory(np.eye(2), np.ones((2, 1)), np.ones(4), x0=[1.0])
    with pytest.raises(ValueError, match="u must be finite"):
        _lti.state_trajectory(np.eye(2), np.ones((2, 1)), [1.0, np.inf])


def test_simulate_matches_forced_response_with_x0_mimo():
    A, B, C, D = random_stable(5, 2, 3, seed=7)
    sys = control.ss(A, B, C, D, DT)
    rng = np.random.default_rng(7)
    u = rng.standard_normal((500, 2))
    x0 = rng.standard_normal(5)
    y = _lti.simulate(sys, u, x0=x0)
    ref = control.forced_response(sys, U=u.T, X0=x0).outputs.T
    assert y.shape == (500, 3)
    np.testing.assert_allclose(y, ref, rtol=0, atol=1e-12 * np.max(np.abs(ref)))


def test_simulate_static_gain_and_siso_shapes():
    y = _lti.simulate(control.ss([], [], [], [[2.0, -1.0]], DT), np.ones((4, 2)))
    np.testing.assert_allclose(y, np.ones((4, 1)))
    g = control.tf([1.0], [1.0, -0.5], DT)
    y = _lti.simulate(g, np.ones(200))
    assert y.shape == (200, 1)
    assert y[-1, 0] == pytest.approx(2.0)  # DC gain 1 / (1 - 0.5), delayed one sample


def test_simulate_refuses_a_continuous_system():
    with pytest.raises(ValueError, match="sys must be a discrete-time system"):
        _lti.simulate(control.ss([[-1.0]], [[1.0]], [[1.0]], 0), np.ones(3))


def test_observability_rows_are_the_powers():
    A, _, C, _ = random_stable(4, 1, 2, seed=5)
    obs = _lti.observability_rows(A, C, 100)
    assert obs.shape == (100, 2, 4)
    P = np.eye(4)
    for k in range(100):
        np.testing.assert_allclose(obs[k], C @ P, atol=1e-13)
        P = A @ P
    assert _lti.observability_rows(A, C, 0).shape == (0, 2, 4)
    with pytest.raises(ValueError, match="N must be an integer >= 0"):
        _lti.observability_rows(A, C, -1)
    with pytest.raises(ValueError, match="C must be a 2-D array of shape any × 4"):
        _lti.observability_rows(A, np.ones((1, 3)), 5)


def test_observability_rows_recover_an_initial_state():
    A, B, C, D = random_stable(4, 1, 1, seed=9)
    sys = control.ss(A, B, C, D, DT)
    u = np.random.default_rng(9).standard_normal(300)
    x0 = np.array([1.0, -2.0, 0.5, 3.0])
    y = _lti.simulate(sys, u, x0=x0)
    obs = _lti.observability_rows(A, C, 300).reshape(300, 4)
    est, *_ = np.linalg.lstsq(obs, (y - _lti.simulate(sys, u))[:, 0], rcond=None)
    np.testing.assert_allclose(est, x0, rtol=1e-8)
