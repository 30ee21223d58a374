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


# ----------------------------------------------------------------------------- delays
def beam_modes(f_hz=(30.0, 80.0, 95.0), zeta=0.02, inputs=1, d=0.0):
    """A continuous beam-like chain: lightly damped modes, one output, ``inputs`` inputs."""
    n = 2 * len(f_hz)
    A = np.zeros((n, n))
    for i, f in enumerate(f_hz):
        w = 2 * np.pi * f
        A[2 * i, 2 * i + 1] = 1.0
        A[2 * i + 1, 2 * i], A[2 * i + 1, 2 * i + 1] = -(w**2), -2 * zeta * w
    rng = np.random.default_rng(3)
    B = np.zeros((n, inputs))
    B[1::2] = rng.uniform(0.5, 2.0, (len(f_hz), inputs)) * (2 * np.pi * 30.0) ** 2
    C = np.zeros((1, n))
    C[0, ::2] = 1.0
    return control.ss(A, B, C, np.full((1, inputs), d))


def dense_simulation(cont, u, delay, inputs=None, N=20):
    """The reference: ``cont`` sampled every ``DT / N`` (ZOH, python-control), the command
    of each delayed input held over ``[t_k + τ, t_{k+1} + τ)``; ``τ N / DT`` must be whole,
    so every switch is on the fine grid and the result is exact to rounding."""
    u = np.atleast_2d(np.asarray(u, float).T).T
    fine = control.c2d(cont, DT / N)
    shift = round(delay * N)
    assert abs(shift - delay * N) < 1e-9
    uf = np.repeat(u, N, axis=0)
    for j in range(u.shape[1]) if inputs is None else inputs:
        uf[:, j] = np.concatenate([np.zeros(shift), uf[:, j]])[: uf.shape[0]]
    y = control.forced_response(fine, U=uf.T).outputs
    return np.atleast_2d(y)[0, ::N]


def test_check_delay_whole_fractional_and_errors():
    assert _lti.check_delay("delay_samples", 2) == 2
    assert isinstance(_lti.check_delay("delay_samples", 2.0), int)
    assert isinstance(_lti.check_delay("delay_samples", np.int64(3)), int)
    assert _lti.check_delay("delay_samples", 0.6) == 0.6
    assert _lti.check_delay("delay_samples", 1 + 1e-12) == 1  # rounding of a whole delay
    for bad in (-1, -0.5, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="delay_samples must be"):
            _lti.check_delay("delay_samples", bad)
    for bad in (True, "1", None):
        with pytest.raises(TypeError, match="delay_samples must be a number of samples"):
            _lti.check_delay("delay_samples", bad)


def test_delay_in_samples_from_seconds():
    assert _lti.delay_in_samples(0.003, 1 / 200) == 0.6  # 3 ms at 200 Hz
    assert _lti.delay_in_samples(0.005, 1 / 200) == 1
    assert isinstance(_lti.delay_in_samples(0.010, 0.005), int)
    assert _lti.delay_in_samples(0.0, 0.005) == 0
    with pytest.raises(ValueError, match="delay_s must be >= 0"):
        _lti.delay_in_samples(-0.001, 0.005)
    with pytest.raises(ValueError, match="dt must be > 0"):
        _lti.delay_in_samples(0.003, 0.0)


def test_whole_delays_keep_the_shift_register_model():
    g = control.c2d(beam_modes(inputs=2, d=0.3), DT)
    ref = _lti._shift_registers(g, 2)
    for n in (2, 2.0):
        p = _lti.with_input_delay(g, n)
        for a, b in zip(control.ssdata(p), control.ssdata(ref), strict=True):
            assert np.array_equal(a, b)  # bit for bit: no logm for a whole delay
    assert _lti.with_input_delay(g, 0) is g and _lti.with_input_delay(g, 0.0) is g
    # the general builder with no fraction is the same model
    A, B, C, D = control.ssdata(g)
    built = _lti._delayed(A, B, B, 0 * B, C, D, 2, False, [0, 1], DT)
    for a, b in zip(control.ssdata(built), control.ssdata(ref), strict=True):
        np.testing.assert_array_equal(a, b)


def test_a_fraction_near_zero_or_one_tends_to_the_whole_delays():
    g = control.c2d(beam_modes(), DT)
    f = np.linspace(0.5, 99.0, 50)
    h = {n: _lti.frequency_response(_lti.with_input_delay(g, n), f) for n in (1, 2)}
    scale = np.max(np.abs(h[1]))
    # the response moves by O(ε) with the delay: ε = 1e-7 samples
    near1 = _lti.frequency_response(_lti.with_input_delay(g, 1 + 1e-7), f)
    near2 = _lti.frequency_response(_lti.with_input_delay(g, 2 - 1e-7), f)
    assert np.max(np.abs(near1 - h[1])) < 1e-5 * scale
    assert np.max(np.abs(near2 - h[2])) < 1e-5 * scale


@pytest.mark.parametrize("delay", [0.05, 0.6, 1.25, 2.9])
def test_fractional_delay_is_the_continuous_plant_commanded_late(delay):
    cont = beam_modes(d=0.0)
    g = control.c2d(cont, DT)
    rng = np.random.default_rng(11)
    u = rng.standard_normal(600)
    ref = dense_simulation(cont, u, delay)
    step = dense_simulation(cont, np.ones(600), delay)
    for p in (_lti.with_input_delay(g, delay), _lti.with_input_delay(cont, delay, dt=DT)):
        assert p.nstates == g.nstates + int(np.ceil(delay))
        y = _lti.simulate(p, u)[:, 0]
        assert np.max(np.abs(y - ref)) <= 1e-9 * np.max(np.abs(ref))
        ys = _lti.simulate(p, np.ones(600))[:, 0]
        assert np.max(np.abs(ys - step)) <= 1e-9 * np.max(np.abs(step))
    # the step reaches the sensor only after the delay: ceil(delay) samples of zero
    assert np.all(ys[: int(np.ceil(delay))] == 0.0) and ys[int(np.ceil(delay))] != 0.0


def test_fractional_delay_with_feedthrough_and_on_one_input():
    """A direct term sees at t_k the command then applied; only input 1 is delayed (the
    control command of a plant whose input 0 is the exciter)."""
    cont = beam_modes(inputs=2, d=0.25)
    rng = np.random.default_rng(5)
    u = rng.standard_normal((400, 2))
    for delay in (0.6, 1.45):
        ref = dense_simulation(cont, u, delay, inputs=[1])
        p = _lti.with_input_delay(cont, delay, dt=DT, inputs=[1])
        q = _lti.with_input_delay(control.c2d(cont, DT), delay, inputs=[1])
        assert p.nstates == 6 + int(np.ceil(delay))  # registers for the one input only
        for sys in (p, q):
            y = _lti.simulate(sys, u)[:, 0]
            assert np.max(np.abs(y - ref)) <= 1e-9 * np.max(np.abs(ref))


def test_fractional_delay_lags_by_omega_tau_at_low_frequency():
    # first order a / (s + a): the ratio of the delayed to the plain response is, exactly,
    # z^-d (Γ0 + Γ1 z^-1) / B_d (the two share (zI - Φ)^-1), in closed form
    for a, f_frac, d in ((20.0, 0.6, 0), (20.0, 0.3, 1), (300.0, 0.5, 0)):
        g = control.c2d(control.ss([[-a]], [[a]], [[1.0]], 0), DT)
        p = _lti.with_input_delay(g, d + f_frac)
        f = np.array([0.01, 1.0, 10.0, 60.0])
        z = np.exp(2j * np.pi * f * DT)
        g0 = 1 - np.exp(-a * (1 - f_frac) * DT)
        g1 = (1 - np.exp(-a * f_frac * DT)) * np.exp(-a * (1 - f_frac) * DT)
        expect = z ** (-d) * (g0 + g1 / z) / (g0 + g1)
        ratio = _lti.frequency_response(p, f) / _lti.frequency_response(g, f)
        np.testing.assert_allclose(ratio, expect, rtol=1e-10)
    # a plant slow against the sampling: the lag is ω τ, to a·dt = 1 % of itself
    g = control.c2d(control.ss([[-2.0]], [[2.0]], [[1.0]], 0), DT)
    for delay in (0.3, 0.6, 1.6):
        lag = -np.angle(
            _lti.frequency_response(_lti.with_input_delay(g, delay), 0.2)
            / _lti.frequency_response(g, 0.2)
        )
        assert lag == pytest.approx(2 * np.pi * 0.2 * delay * DT, rel=0.01)


def test_zoh_to_continuous_recovers_the_continuous_model():
    cont = beam_modes(inputs=2)
    A, B = np.asarray(cont.A), np.asarray(cont.B)
    A2 = np.zeros((7, 7))  # with an integrator (a pole at z = 1, a Jordan block of the log)
    A2[:6, :6] = A
    B2 = np.vstack([B, [[1.0, 0.0]]])
    C2 = np.ones((1, 7))
    for Ac, Bc, C in ((A, B, np.asarray(cont.C)), (A2, B2, C2)):
        back = _lti.zoh_to_continuous(control.c2d(control.ss(Ac, Bc, C, 0), DT))
        assert back.dt == 0
        # the log of a well-conditioned ZOH model: a few hundred roundings of ‖A_c‖
        assert np.max(np.abs(back.A - Ac)) <= 1e-10 * np.max(np.abs(Ac))
        assert np.max(np.abs(back.B - Bc)) <= 1e-10 * np.max(np.abs(Bc))
        np.testing.assert_array_equal(back.C, C)


def test_zoh_to_continuous_folds_a_mode_above_nyquist():
    """The principal logarithm: a 205 Hz mode sampled at 200 Hz comes back at 5 Hz."""
    zeta = 0.01
    back = _lti.zoh_to_continuous(control.c2d(beam_modes(f_hz=(205.0,), zeta=zeta), DT))
    f = np.abs(np.linalg.eigvals(back.A).imag) / (2 * np.pi)
    np.testing.assert_allclose(f, 205.0 * np.sqrt(1 - zeta**2) - 200.0, rtol=1e-9)


def test_no_fraction_without_a_continuous_model():
    g = control.ss([[-0.5]], [[1.0]], [[1.0]], 0, DT)
    with pytest.raises(ValueError, match=r"pole -0\.5 on the negative real axis.*whole number"):
        _lti.with_input_delay(g, 0.5)
    z0 = control.ss([[0.5, 0.0], [1.0, 0.0]], [[1.0], [0.0]], [[0.0, 1.0]], 0, DT)
    with pytest.raises(ValueError, match="pole 0 at z = 0"):
        _lti.zoh_to_continuous(z0)
    assert _lti.with_input_delay(g, 1).nstates == 2  # a whole delay needs no model
    with pytest.raises(ValueError, match=r"dt \(s\) is required"):
        _lti.with_input_delay(beam_modes(), 0.5)
    with pytest.raises(ValueError, match="dt must be the plant's sample time"):
        _lti.with_input_delay(g, 1, dt=0.001)
    with pytest.raises(ValueError, match="inputs must be indices"):
        _lti.with_input_delay(g, 1, inputs=[1])
    with pytest.raises(ValueError, match="n_samples must be >= 0"):
        _lti.with_input_delay(g, -0.5)


def test_a_delay_rule_puts_a_further_fraction_on_the_plant():
    cont = beam_modes()
    g = control.c2d(cont, DT)
    f = np.linspace(0.5, 99.0, 40)
    for first, more in ((1, 0.6), (0.4, 0.6), (0.4, 1), (0.25, 1.5)):
        built = _lti.with_input_delay(g, first)
        p = _lti.with_input_delay(built, more, follow_rule=True)
        ref = _lti.with_input_delay(cont, first + more, dt=DT)
        h, r = _lti.frequency_response(p, f), _lti.frequency_response(ref, f)
        assert np.max(np.abs(h - r)) <= 1e-9 * np.max(np.abs(r))
    # without the rule a register (a pole at 0) has no continuous model
    with pytest.raises(ValueError, match="at z = 0"):
        _lti.with_input_delay(_lti.with_input_delay(g, 1), 0.6)
    with pytest.raises(TypeError, match="build a callable"):
        _lti.set_delay_rule(g, None, 0)


def test_sampled_average_is_the_dense_sensor_mean_with_a_late_input():
    """Five taps a fine step apart (an averaging sensor), input 1 three fine steps (0.375
    of a sample) or ten (1.25 samples) late, input 0 on time: the model against the
    fine-grid simulation, every switch and tap on the grid."""
    cont = beam_modes(inputs=2, d=0.2)
    N = 8
    taps = np.arange(5)  # in fine steps of DT / N
    rng = np.random.default_rng(2)
    u = rng.standard_normal((300, 2))
    fine = control.c2d(cont, DT / N)
    for late in (3, 10):
        uf = np.repeat(u, N, axis=0)
        uf[:, 1] = np.concatenate([np.zeros(late), uf[:, 1]])[: uf.shape[0]]
        yf = np.atleast_2d(control.forced_response(fine, U=uf.T).outputs)[0]
        yf = np.concatenate([np.zeros(taps.max()), yf])  # at rest before t_0
        ref = np.mean([yf[taps.max() + N * np.arange(300) - j] for j in taps], axis=0)
        p = _lti.sampled_average(cont, DT, taps * DT / N, input_delays_s=[0.0, late * DT / N])
        y = _lti.simulate(p, u)[:, 0]
        assert np.max(np.abs(y - ref)) <= 1e-9 * np.max(np.abs(ref))
    # one tap at 0 and one delay for all inputs: the plant of with_input_delay
    f = np.linspace(0.5, 99.0, 30)
    for delay in (0.6, 1.0, 2.3):
        p = _lti.sampled_average(cont, DT, [0.0], input_delays_s=[delay * DT] * 2)
        q = _lti.with_input_delay(cont, delay, dt=DT)
        hp, hq = _lti.frequency_response(p, f), _lti.frequency_response(q, f)
        assert np.max(np.abs(hp - hq)) <= 1e-9 * np.max(np.abs(hq))
    with pytest.raises(ValueError, match="input_delays_s must hold 2"):
        _lti.sampled_average(cont, DT, [0.0], input_delays_s=[0.0])
    with pytest.raises(ValueError, match="taps_s must hold"):
        _lti.sampled_average(cont, DT, [-1e-3])


def test_sampled_average_is_the_rigs_plant():
    """With no delay, the virtual rig's exact sampled chain (the same arithmetic), so the
    rig can build its plant with a late control command from it."""
    import warnings

    from cvib.sim.rig import Rig

    for fs, kw in ((200.0, {}), (200.0, {"anti_alias_hz": 80.0}), (1000.0, {})):
        rig = Rig(fs, **kw)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # a mode aliases at 200 Hz
            p = rig.plant()
        taps = np.arange(rig.moving_average) / rig.internal_rate_hz
        q = _lti.sampled_average(rig._continuous_chain(), 1 / fs, taps)
        g = rig.amplifier_gain
        for a, b in zip((p.A, p.B, p.C, p.D), (q.A, g * q.B, q.C, g * q.D), strict=True):
            np.testing.assert_array_equal(a, b)
