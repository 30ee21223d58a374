"""cvib.budgets.design_for_budget: the command budget is met in a simulated closed loop.

The closed loop is simulated here sample by sample (plant, controller, a sinusoidal
disturbance and seeded sensor noise), independently of the closed forms the function
uses; the plant is a two-mode structure built with python-control.
"""

from __future__ import annotations

import warnings

import control
import numpy as np
import pytest

import cvib
from cvib.budgets import PEAK_SIGMAS, design_for_budget

DT = 0.002
F_D = 30.0  # Hz, on the first mode
AMPLITUDE = 2.0  # open-loop amplitude at the sensor, output units
NOISE_VAR = 1e-3


def two_modes() -> control.StateSpace:
    modes = [
        control.tf([w**2], [1, 2 * 0.01 * w, w**2]) for w in (2 * np.pi * 30.0, 2 * np.pi * 140.0)
    ]
    return control.ss(control.parallel(*modes)).sample(DT)


def closed_loop_run(plant, design, *, n=60_000, route="input", seed=0, noise=True):
    """Simulate y = P (u_applied + d_u) + d_y + v, u = -C(z) y, with the command computed
    from y[k] applied ``design.delay_samples`` later (as a target writes it at a later
    tick); return (t, u, y) after settling."""
    Ap, Bp, Cp, Dp = (np.asarray(x, float) for x in control.ssdata(plant))
    ctrl = design.controller
    Ac, Bc, Cc, Dc = (np.asarray(x, float) for x in control.ssdata(ctrl))
    assert np.all(Dp == 0)
    t = DT * np.arange(n)
    gain = abs(complex(plant(np.exp(2j * np.pi * F_D * DT))))
    if route == "input":
        d_u, d_y = (AMPLITUDE / gain) * np.sin(2 * np.pi * F_D * t), np.zeros(n)
    else:
        d_u, d_y = np.zeros(n), AMPLITUDE * np.sin(2 * np.pi * F_D * t)
    v = np.sqrt(NOISE_VAR) * np.random.default_rng(seed).standard_normal(n) if noise else 0 * t
    xp, xc = np.zeros(Ap.shape[0]), np.zeros(Ac.shape[0])
    u, y = np.empty(n), np.empty(n)
    delay = design.delay_samples
    for k in range(n):
        y[k] = Cp[0] @ xp + d_y[k] + v[k]
        u[k] = -(Cc[0] @ xc + Dc[0, 0] * y[k])  # u = -C(z) y
        applied = u[k - delay] if k >= delay else 0.0
        xp = Ap @ xp + Bp[:, 0] * (applied + d_u[k])
        xc = Ac @ xc + Bc[:, 0] * y[k]
    keep = slice(n // 4, n)
    return t[keep], u[keep], y[keep]


def amplitude(t, x, f=F_D):
    X = np.column_stack([np.sin(2 * np.pi * f * t), np.cos(2 * np.pi * f * t)])
    return float(np.hypot(*np.linalg.lstsq(X, x, rcond=None)[0]))


@pytest.fixture(scope="module")
def rms_design():
    return design_for_budget(
        two_modes(),
        u_rms=0.03,
        disturbance_hz=F_D,
        disturbance_amplitude=AMPLITUDE,
        noise_variance=NOISE_VAR,
    )


def test_the_rms_budget_is_met_in_the_simulated_closed_loop(rms_design):
    b = rms_design
    assert b.limited_by == "budget" and b.budget_kind == "rms" and b.u_rms <= 0.03
    assert b.s_peak <= 2.0
    assert b.u_rms == pytest.approx(0.03, rel=1e-3)  # the budget is used, not wasted
    t, u, y = closed_loop_run(two_modes(), b.design)
    assert np.sqrt(np.mean(u**2)) == pytest.approx(b.u_rms, rel=0.02)
    assert amplitude(t, u) == pytest.approx(b.u_disturbance_amplitude, rel=0.02)
    # |S(f_d)| is the closed-loop over open-loop amplitude at the sensor
    assert amplitude(t, y) / AMPLITUDE == pytest.approx(b.s_at_disturbance, rel=0.02, abs=2e-3)


def test_the_route_of_the_disturbance_does_not_change_the_command(rms_design):
    runs = [
        closed_loop_run(two_modes(), rms_design.design, n=20_000, route=r, noise=False)
        for r in ("input", "output")
    ]
    amps = [amplitude(t, u) for t, u, _ in runs]
    assert amps[0] == pytest.approx(amps[1], rel=1e-3)
    assert amps[0] == pytest.approx(rms_design.u_disturbance_amplitude, rel=1e-3)


def test_the_peak_budget_is_met_in_the_simulated_closed_loop():
    b = design_for_budget(
        two_modes(),
        u_peak=0.1,
        disturbance_hz=F_D,
        disturbance_amplitude=AMPLITUDE,
        noise_variance=NOISE_VAR,
    )
    assert b.limited_by == "budget" and b.u_peak == pytest.approx(0.1, rel=1e-3)
    assert b.u_peak <= 0.1
    t, u, _ = closed_loop_run(two_modes(), b.design, seed=1)
    # the 3-sigma rule: a Gaussian noise part exceeds it in about 0.27 % of the samples
    assert np.mean(np.abs(u) > 0.1) < 0.01
    sine = amplitude(t, u)
    noise_rms = np.std(
        u
        - sine
        * np.sin(2 * np.pi * F_D * t + np.angle(np.sum(u * np.exp(-2j * np.pi * F_D * t)) * 1j))
    )
    assert sine + PEAK_SIGMAS * noise_rms == pytest.approx(0.1, rel=0.05)


def test_sensitivity_against_python_control(rms_design):
    d = rms_design.design
    plant = two_modes()
    f = np.linspace(0, 0.5 / DT, 4001)
    z = np.exp(2j * np.pi * f * DT)
    assert d.delay_samples == 1  # the default: one sample of computation delay
    s = 1 / (1 + plant(z) * z**-1 * d.controller(z))
    assert rms_design.s_peak == pytest.approx(np.max(np.abs(s)), rel=1e-6)
    assert rms_design.s_peak_hz == pytest.approx(f[np.argmax(np.abs(s))], abs=2 * f[1])
    z_d = np.exp(2j * np.pi * F_D * DT)
    assert rms_design.s_at_disturbance == pytest.approx(
        abs(1 / (1 + plant(z_d) * z_d**-1 * d.controller(z_d))), rel=1e-9
    )


def test_the_rule_the_docstring_states(rms_design):
    b, plant = rms_design, two_modes()
    gain = abs(complex(plant(np.exp(2j * np.pi * F_D * DT))))
    np.testing.assert_allclose(b.Q, plant.C.T @ plant.C / AMPLITUDE**2)
    np.testing.assert_allclose(b.R, [[b.rho / 0.03**2]])
    np.testing.assert_allclose(b.QN, AMPLITUDE**2 / (2 * gain**2) * plant.B @ plant.B.T)
    np.testing.assert_allclose(b.RN, [[NOISE_VAR]])
    np.testing.assert_allclose(b.design.RN, b.RN)


def test_the_old_names_of_the_covariances_warn(rms_design):
    for old, new in (("W", "QN"), ("V", "RN")):
        with pytest.warns(DeprecationWarning, match=f"BudgetDesign.{old} is now .*{new}"):
            np.testing.assert_array_equal(getattr(rms_design, old), getattr(rms_design, new))


def test_a_larger_budget_suppresses_more():
    kw = {"disturbance_hz": F_D, "disturbance_amplitude": AMPLITUDE, "noise_variance": NOISE_VAR}
    s = [
        design_for_budget(two_modes(), u_rms=ub, **kw).s_at_disturbance
        for ub in (0.01, 0.02, 0.03)
    ]
    assert s[0] > s[1] > s[2]


def test_a_generous_budget_is_limited_by_the_sensitivity_peak():
    # a quiet sensor and plenty of command: the budget alone would allow a fragile loop
    # (a stable controller is not asked for: that constraint would bind first)
    kw = {
        "disturbance_hz": F_D,
        "disturbance_amplitude": AMPLITUDE,
        "noise_variance": 1e-6,
        "stable_controller": False,
    }
    free = design_for_budget(two_modes(), u_rms=0.05, max_sensitivity=None, **kw)
    assert free.limited_by == "budget" and free.s_peak > 5.0
    safe = design_for_budget(two_modes(), u_rms=0.05, **kw)
    assert safe.limited_by == "sensitivity" and safe.u_rms < 0.05
    assert safe.s_peak <= 2.0 and safe.s_peak == pytest.approx(2.0, rel=0.01)
    assert cvib.margins(safe.design).peak_sensitivity <= 2.0 * (1 + 1e-3)
    assert safe.rho > free.rho
    # both keep the disturbance model: its internal model zeroes S at f_d, whatever ρ
    assert max(safe.s_at_disturbance, free.s_at_disturbance) < 1e-6


def test_a_budget_that_does_not_bind_warns():
    with pytest.warns(UserWarning, match="no constraint binds"):
        b = design_for_budget(
            two_modes(),
            u_rms=100.0,
            disturbance_hz=F_D,
            disturbance_amplitude=AMPLITUDE,
            noise_variance=NOISE_VAR,
            rho_range=(1e-2, 1e2),
            max_sensitivity=None,
        )
    assert b.limited_by == "rho_range" and b.rho == 1e-2 and b.u_rms < 100.0


def test_an_identified_model_is_accepted():
    rng = np.random.default_rng(3)
    u = rng.standard_normal(4000)
    y = control.forced_response(two_modes(), U=u).outputs + 0.01 * rng.standard_normal(4000)
    fit = cvib.n4sid(u, y, 4, dt=DT)
    b = design_for_budget(
        fit, u_rms=0.02, disturbance_hz=F_D, disturbance_amplitude=AMPLITUDE, noise_variance=1e-4
    )
    assert b.design.model is fit.model and b.u_rms == pytest.approx(0.02, rel=1e-3)
    table = b.summary()
    assert table.columns.tolist() == ["quantity", "value", "unit"] and len(table) == 20


def test_argument_errors():
    plant = two_modes()
    kw = {"disturbance_hz": F_D, "disturbance_amplitude": 1.0, "noise_variance": 1e-3}
    with pytest.raises(ValueError, match="give exactly one budget"):
        design_for_budget(plant, **kw)
    with pytest.raises(ValueError, match="give exactly one budget"):
        design_for_budget(plant, u_rms=1.0, u_peak=1.0, **kw)
    with pytest.raises(ValueError, match="u_rms must be > 0"):
        design_for_budget(plant, u_rms=0.0, **kw)
    with pytest.raises(ValueError, match="below the Nyquist frequency 250 Hz"):
        design_for_budget(plant, u_rms=1.0, **(kw | {"disturbance_hz": 300.0}))
    with pytest.raises(ValueError, match="noise_variance must be > 0"):
        design_for_budget(plant, u_rms=1.0, **(kw | {"noise_variance": -1.0}))
    with pytest.raises(ValueError, match="single-input single-output"):
        design_for_budget(control.append(plant, plant), u_rms=1.0, **kw)
    with pytest.raises(ValueError, match=r"rho_range must satisfy 0 < low < high"):
        design_for_budget(plant, u_rms=1.0, rho_range=(1.0, 0.1), **kw)
    # R = rho / budget² = 1 at the top of the bracket: far more command than 1e-6
    with pytest.raises(ValueError, match=r"even rho = 1e-12 .* > the budget 1e-06"):
        design_for_budget(plant, u_rms=1e-6, rho_range=(1e-13, 1e-12), **kw)
    with pytest.raises(ValueError, match="max_sensitivity must exceed 1"):
        design_for_budget(plant, u_rms=1.0, max_sensitivity=0.9, **kw)
    with pytest.raises(TypeError, match=r"model must be a control\.StateSpace"):
        design_for_budget("plant", u_rms=1.0, **kw)


# ------------------------------------------------------------------ the implementation
def test_the_default_design_is_for_one_sample_of_delay_and_a_stable_controller(rms_design):
    b = rms_design
    assert b.delay_samples == 1 and b.design.delay_samples == 1
    poles = np.linalg.eigvals(np.asarray(b.design.controller.A, float))
    assert np.max(np.abs(poles)) == pytest.approx(b.controller_radius, rel=1e-9)
    assert b.controller_radius < 1.0
    # independently: the loop with the delay, closed by python-control, is stable
    late = control.series(control.ss([[0.0]], [[1.0]], [[1.0]], [[0.0]], DT), two_modes())
    closed = control.feedback(late, b.design.controller)
    assert np.max(np.abs(closed.poles())) == pytest.approx(b.closed_loop_radius, rel=1e-9)
    assert b.closed_loop_radius < 1.0


def test_check_models_keep_the_loop_stable_on_them():
    kw = {"disturbance_hz": F_D, "disturbance_amplitude": AMPLITUDE, "noise_variance": 1e-6}
    plant = two_modes()
    # a neighbour: the first mode 4 % lower (what another order or record might say)
    w1 = 2 * np.pi * 28.8
    other = control.ss(
        control.parallel(
            control.tf([w1**2], [1, 2 * 0.01 * w1, w1**2]),
            control.tf(
                [(2 * np.pi * 140) ** 2], [1, 2 * 0.01 * 2 * np.pi * 140, (2 * np.pi * 140) ** 2]
            ),
        )
    ).sample(DT)
    free = design_for_budget(plant, u_rms=0.05, max_sensitivity=None, **kw)
    late = free.design.loop_plant(other)
    r_free = float(np.max(np.abs(control.feedback(late, free.design.controller).poles())))
    checked = design_for_budget(
        plant, u_rms=0.05, max_sensitivity=None, check_models=[other], **kw
    )
    late = checked.design.loop_plant(other)
    r_checked = float(np.max(np.abs(control.feedback(late, checked.design.controller).poles())))
    assert checked.check_radii == (pytest.approx(r_checked, rel=1e-9),)
    assert r_checked < 1.0
    if r_free >= 1.0:  # the check mattered: it limits the design
        assert checked.limited_by == "check_models" and checked.rho > free.rho


def test_a_measured_disturbance_record_meets_the_budget_when_replayed():
    plant = two_modes()
    rng = np.random.default_rng(5)
    n = 30_000
    t = DT * np.arange(n)
    # what the sensor saw with the loop open: a 30 Hz tone through the plant's input,
    # a broadband input disturbance, and sensor noise
    gain = abs(complex(plant(np.exp(2j * np.pi * F_D * DT))))
    d_u = (AMPLITUDE / gain) * np.sin(2 * np.pi * F_D * t) + 0.02 * rng.standard_normal(n)
    v = np.sqrt(NOISE_VAR) * rng.standard_normal(n)
    record = control.forced_response(plant, U=d_u).outputs + v
    b = design_for_budget(plant, u_peak=0.1, disturbance=record, noise_variance=NOISE_VAR)
    assert b.disturbance_kind == "record" and b.disturbance_hz == pytest.approx(F_D, abs=0.5)
    assert b.disturbance_amplitude == pytest.approx(np.sqrt(2) * np.std(record), rel=1e-12)
    assert b.u_peak <= 0.1 and b.limited_by in ("budget", "sensitivity")
    # independently: replay the record through the loop sample by sample (the disturbance
    # added at the sensor, the controller's command applied one tick later)
    Ac, Bc, Cc, Dc = (np.asarray(x, float) for x in control.ssdata(b.design.controller))
    Ap, Bp, Cp, _ = (np.asarray(x, float) for x in control.ssdata(plant))
    xp, xc, prev = np.zeros(Ap.shape[0]), np.zeros(Ac.shape[0]), 0.0
    u = np.empty(n)
    for k in range(n):
        y = Cp[0] @ xp + record[k] - np.mean(record)
        u[k] = -(Cc[0] @ xc + Dc[0, 0] * y)
        xp = Ap @ xp + Bp[:, 0] * prev
        xc = Ac @ xc + Bc[:, 0] * y
        prev = u[k]
    assert np.max(np.abs(u)) == pytest.approx(b.u_peak, rel=1e-6)
    assert np.sqrt(np.mean(u**2)) == pytest.approx(b.u_rms, rel=1e-6)
    # the sinusoid rule on the same amplitude is not what the record needs
    sine = design_for_budget(
        plant, u_peak=0.1, disturbance_hz=F_D, disturbance_amplitude=b.disturbance_amplitude,
        noise_variance=NOISE_VAR,
    )  # fmt: skip
    assert sine.rho != pytest.approx(b.rho, rel=1e-3)


def modal_two_modes() -> control.StateSpace:
    """The same two modes, each a well-scaled 2 × 2 block (a companion form's eigenvalues
    are too ill-conditioned to survive a change of basis to many digits)."""
    blocks = [
        np.array([[0.0, w], [-w, -2 * 0.01 * w]]) for w in 2 * np.pi * np.array([30.0, 140.0])
    ]
    A = np.zeros((4, 4))
    A[:2, :2], A[2:, 2:] = blocks
    B = np.array([[0.0], [2 * np.pi * 30.0], [0.0], [2 * np.pi * 140.0]])
    return control.c2d(control.ss(A, B, [[1.0, 0.0, 1.0, 0.0]], 0), DT)


def test_modes_weight_only_the_chosen_mode_and_do_not_depend_on_the_basis():
    plant = modal_two_modes()
    kw = {"u_rms": 0.03, "disturbance_hz": 140.0, "disturbance_amplitude": 0.1}
    b = design_for_budget(plant, modes=[140.0], noise_variance=NOISE_VAR, **kw)
    assert b.modes_hz == (pytest.approx(140.0, rel=0.01),)
    # Q sees the 140 Hz mode's output only: zero on the 30 Hz mode's eigenvectors
    lam, vec = np.linalg.eig(np.asarray(plant.A, float))
    low = np.abs(np.abs(np.angle(lam)) / (2 * np.pi * DT) - 30.0) < 1.0
    assert np.allclose(b.Q @ vec[:, low], 0.0, atol=1e-9 * np.abs(b.Q).max())
    # the same design in another state basis: the same controller transfer function
    T = np.linalg.qr(np.random.default_rng(0).standard_normal((4, 4)))[0] @ np.diag([1, 2, 0.5, 3])
    Ti = np.linalg.inv(T)
    moved = control.ss(Ti @ plant.A @ T, Ti @ plant.B, plant.C @ T, plant.D, DT)
    b2 = design_for_budget(moved, modes=[140.0], noise_variance=NOISE_VAR, **kw)
    f = np.array([10.0, 30.0, 140.0, 200.0])
    h1 = cvib._lti.frequency_response(b.design.controller, f)
    h2 = cvib._lti.frequency_response(b2.design.controller, f)
    np.testing.assert_allclose(h2, h1, rtol=1e-5)


def test_record_and_mode_errors():
    plant = two_modes()
    kw = {"u_rms": 1.0, "noise_variance": 1e-3}
    good = np.sin(np.arange(1000) * 0.3)
    with pytest.raises(ValueError, match=r"shape \(N,\) or \(N, 1\), got shape \(1000, 2\)"):
        design_for_budget(plant, disturbance=np.column_stack([good, good]), **kw)
    bad = good.copy()
    bad[17] = np.nan
    with pytest.raises(ValueError, match="the first at index 17"):
        design_for_budget(plant, disturbance=bad, **kw)
    with pytest.raises(ValueError, match="at least 64 samples"):
        design_for_budget(plant, disturbance=good[:10], **kw)
    with pytest.raises(ValueError, match="not both"):
        design_for_budget(plant, disturbance=good, disturbance_amplitude=1.0, **kw)
    with pytest.raises(ValueError, match="give the disturbance"):
        design_for_budget(plant, disturbance_hz=30.0, **kw)
    with pytest.raises(ValueError, match="no mode of the model within 10 % of 80 Hz"):
        design_for_budget(
            plant, disturbance_hz=30.0, disturbance_amplitude=1.0, modes=[80.0], **kw
        )
    with pytest.raises(ValueError, match=r"check_models\[0\] must have the model's sample time"):
        slow = control.ss(plant.A, plant.B, plant.C, plant.D, 2 * DT)
        design_for_budget(
            plant, disturbance_hz=30.0, disturbance_amplitude=1.0, check_models=[slow], **kw
        )


def test_the_default_washout_and_disturbance_model():
    plant = two_modes()
    kw = {"disturbance_hz": F_D, "disturbance_amplitude": AMPLITUDE, "noise_variance": 1e-4}
    b = design_for_budget(plant, u_rms=0.5, **kw)
    assert b.design.washout_hz == pytest.approx(cvib.budgets.auto_washout_hz(plant, None, F_D))
    assert 0 < b.design.washout_hz <= cvib.budgets.MAX_WASHOUT_HZ
    assert abs(cvib.analysis.frequency_response(b.design.controller, 0.0)) < 1e-9
    none = design_for_budget(plant, u_rms=0.5, washout_hz=None, **kw)
    assert none.design.washout_hz is None
    with pytest.raises(ValueError, match='washout_hz must be a number, "auto" or None'):
        design_for_budget(plant, u_rms=0.5, washout_hz="fast", **kw)


def test_the_disturbance_model_by_default_or_a_warning_naming_why_not():
    plant = two_modes()
    kw = {"disturbance_hz": F_D, "disturbance_amplitude": AMPLITUDE, "noise_variance": 1e-4}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        b = design_for_budget(plant, u_rms=10.0, **kw)
    if b.design.disturbance_hz:
        assert b.s_at_disturbance < 1e-9
        assert not [w for w in caught if "without a disturbance model" in str(w.message)]
    else:
        assert any("without a disturbance model" in str(w.message) for w in caught)
    # a budget too small for the cancellation's command: designed without it, said so
    with pytest.warns(UserWarning, match="designed without a disturbance model"):
        small = design_for_budget(plant, u_rms=1e-4, max_sensitivity=None, **kw)
    assert not small.design.disturbance_hz


def test_the_notch_on_the_grid_does_not_skip_the_bound_on_s():
    # the disturbance model's pole sits on the grid at f_d, where the controller's
    # response is not finite: |S| is 0 there (the notch), and the bound on the peak of
    # |S| still holds everywhere else (a NaN there once skipped the check)
    from cvib.budgets import _sensitivity_magnitude

    f = np.array([10.0, 35.0, 60.0])
    c_f = np.array([1.0 + 0j, np.nan + 1j * np.nan, 2.0 + 0j])
    p_f = np.array([0.5 + 0j, 1.0 + 0j, -0.9 + 0j])
    s = _sensitivity_magnitude(p_f, c_f, f, (35.0,))
    assert s[1] == 0.0 and np.isfinite(s).all() and s[2] == pytest.approx(1 / abs(1 - 1.8))
    assert np.isinf(_sensitivity_magnitude(p_f, c_f, f, ()))[1]  # elsewhere: a failure
    wn = 2 * np.pi * 30.0
    plant = control.ss(control.tf([wn**2], [1, 0.04 * wn, wn**2])).sample(0.002)
    b = design_for_budget(
        plant, u_rms=1.0, disturbance_hz=20.0, disturbance_amplitude=1.0,
        noise_variance=1e-4, disturbance_model=True, max_sensitivity=2.5,
    )  # fmt: skip
    assert np.isfinite(b.s_peak) and b.s_peak <= 2.5 and b.s_at_disturbance < 1e-9
    assert b.limited_by == "sensitivity"  # the bound binds: it was checked


# ------------------------------------------------------------- one actuator, three sensors
def beam_three_sensors(fs: float = 500.0) -> control.StateSpace:
    """The simulated beam's control patch (V) read at three points (µm), two modes, its
    modal states scaled to order one (a similarity transform)."""
    from cvib.sim.beam import CantileverBeam

    sys = [CantileverBeam(sensor_from_tip=s).discrete(fs, 2) for s in (0.010, 0.060, 0.120)]
    A, B = np.asarray(sys[0].A), np.asarray(sys[0].B)[:, [1]]
    C = np.vstack([np.asarray(s.C) for s in sys])
    w = np.abs(np.log(np.linalg.eigvals(A)[::2])) * fs
    scale = np.max(np.abs(C), axis=0)
    T = np.diag([scale[0], scale[0] / w[0], scale[2], scale[2] / w[1]])
    Ti = np.linalg.inv(T)
    return control.ss(T @ A @ Ti, T @ B, C @ Ti, np.zeros((3, 1)), 1.0 / fs)


def closed_loop_run_p(plant, design, d_u, noise_cov, *, seed=0):
    """y = P (u_applied + d_u) + v (v ~ N(0, noise_cov), one column per sensor),
    u = -C(z) y applied ``design.delay_samples`` later; (u, y) after settling."""
    Ap, Bp, Cp, _ = (np.asarray(x, float) for x in control.ssdata(plant))
    Ac, Bc, Cc, Dc = (np.asarray(x, float) for x in control.ssdata(design.controller))
    n, p = d_u.size, Cp.shape[0]
    v = np.random.default_rng(seed).multivariate_normal(np.zeros(p), noise_cov, size=n)
    xp, xc = np.zeros(Ap.shape[0]), np.zeros(Ac.shape[0])
    u, y = np.empty(n), np.empty((n, p))
    delay = design.delay_samples
    for k in range(n):
        y[k] = Cp @ xp + v[k]
        u[k] = -(Cc[0] @ xc + Dc[0] @ y[k])
        applied = u[k - delay] if k >= delay else 0.0
        xp = Ap @ xp + Bp[:, 0] * (applied + d_u[k])
        xc = Ac @ xc + Bc @ y[k]
    keep = slice(n // 4, n)
    return u[keep], y[keep]


@pytest.mark.slow
def test_one_actuator_three_sensors_meets_its_budget_in_simulation():
    plant, f_d, a, k = beam_three_sensors(), 32.8, 5.0, 1  # on the first mode
    noise = np.diag([1e-3, 2e-3, 4e-3])
    b = design_for_budget(
        plant, u_rms=0.2, disturbance_hz=f_d, disturbance_amplitude=a, noise_variance=noise,
        performance_output=k, disturbance_model=False,
    )  # fmt: skip
    assert b.limited_by == "budget" and b.u_rms == pytest.approx(0.2, rel=1e-3)
    assert b.s_at_disturbance < 0.5
    assert b.performance_output == k and b.s_peak <= 2.0
    np.testing.assert_allclose(b.RN, noise)
    np.testing.assert_allclose(b.Q, plant.C.T @ plant.C / a**2)  # every sensor alike
    dt, n = float(plant.dt), 40_000
    t = dt * np.arange(n)
    G = cvib._lti.frequency_response(plant, [f_d])[0, :, 0]
    d_u = a / abs(G[k]) * np.sin(2 * np.pi * f_d * t)  # amplitude a at sensor k, open loop
    u, y = closed_loop_run_p(plant, b.design, d_u, noise)
    tk = t[n // 4 :]
    assert np.sqrt(np.mean(u**2)) == pytest.approx(b.u_rms, rel=0.03)
    assert amplitude(tk, u, f_d) == pytest.approx(b.u_disturbance_amplitude, rel=0.02)
    # the input disturbance is reduced by |S_i(f_d)| at every sensor
    for j in range(3):
        ratio = amplitude(tk, y[:, j], f_d) / (abs(G[j]) * a / abs(G[k]))
        assert ratio == pytest.approx(b.s_at_disturbance, rel=0.05, abs=2e-3)
    s_i = cvib.loop.sensitivity(b.design, [f_d], at="input")[0, 0, 0]
    assert abs(s_i) == pytest.approx(b.s_at_disturbance, rel=1e-9)
    m = cvib.loop.margins(b.design)
    assert m.at == "input (SISO: one actuator)"
    assert m.peak_sensitivity == pytest.approx(b.s_peak, rel=1e-3)


def test_one_actuator_three_sensors_argument_errors():
    plant = beam_three_sensors()
    kw = {"u_rms": 1.0, "disturbance_hz": 25.0, "disturbance_amplitude": 1.0}
    with pytest.raises(ValueError, match=r"one variance per sensor \(3\), got 2"):
        design_for_budget(plant, noise_variance=[1e-3, 1e-3], **kw)
    with pytest.raises(ValueError, match=r"noise_variance\[1\] must be > 0"):
        design_for_budget(plant, noise_variance=[1e-3, -1.0, 1e-3], **kw)
    with pytest.raises(ValueError, match="positive-definite"):
        design_for_budget(plant, noise_variance=np.zeros((3, 3)), **kw)
    with pytest.raises(ValueError, match=r"performance_output must name one of .* 3 outputs"):
        design_for_budget(plant, noise_variance=1e-3, performance_output=3, **kw)
    with pytest.raises(
        ValueError, match=r"check_models\[0\] must have the model's shape \(3, 1\)"
    ):
        design_for_budget(plant, noise_variance=1e-3, check_models=[plant[0, :]], **kw)
    with pytest.raises(ValueError, match=r"shape \(N, 3\), got shape \(1000,\)"):
        design_for_budget(plant, u_rms=1.0, noise_variance=1e-3, disturbance=np.ones(1000))
    two = control.ss(plant.A, np.hstack([plant.B, plant.B]), plant.C, np.zeros((3, 2)), plant.dt)
    with pytest.raises(ValueError, match=r"single-input .* got 2 inputs and 3 outputs"):
        design_for_budget(two, noise_variance=1e-3, **kw)


def test_one_actuator_three_sensors_with_the_internal_model_and_a_record():
    plant, noise = beam_three_sensors(), 1e-3
    b = design_for_budget(
        plant, u_rms=0.5, disturbance_hz=32.8, disturbance_amplitude=5.0, noise_variance=noise
    )
    assert b.design.disturbance_hz == (32.8,) and b.limited_by == "sensitivity"
    assert b.s_at_disturbance < 1e-9 and b.s_peak <= 2.0 and b.u_rms <= 0.5  # the notch
    np.testing.assert_allclose(b.RN, noise * np.eye(3))
    # a record of the three sensors with the loop open, replayed
    t = np.arange(20_000) * float(plant.dt)
    gen = np.random.default_rng(4)
    y = cvib._lti.simulate(plant, np.sin(2 * np.pi * 32.8 * t))
    y = y + np.sqrt(noise) * gen.standard_normal(y.shape)
    r = design_for_budget(plant, u_peak=2.0, disturbance=y, noise_variance=noise)
    assert r.disturbance_kind == "record" and r.disturbance_hz == pytest.approx(32.8, abs=0.3)
    assert r.u_peak <= 2.0
    assert r.disturbance_amplitude == pytest.approx(np.sqrt(2) * np.std(y[:, 0]), rel=1e-9)


def test_one_actuator_three_sensors_does_not_depend_on_the_state_basis():
    plant = beam_three_sensors()
    T = np.eye(4) + 0.3 * np.random.default_rng(7).standard_normal((4, 4))
    Ti = np.linalg.inv(T)
    other = control.ss(T @ plant.A @ Ti, T @ plant.B, plant.C @ Ti, plant.D, plant.dt)
    kw = dict(u_rms=0.2, disturbance_hz=32.8, disturbance_amplitude=5.0, noise_variance=1e-3)
    b1, b2 = (design_for_budget(p, disturbance_model=False, **kw) for p in (plant, other))
    assert b2.rho == pytest.approx(b1.rho, rel=1e-3)  # the bisection's resolution
    f = np.linspace(0.0, 250.0, 101)
    h1 = cvib._lti.frequency_response(b1.design.controller, f)
    h2 = cvib._lti.frequency_response(b2.design.controller, f)
    np.testing.assert_allclose(h2, h1, rtol=1e-3, atol=1e-6 * np.max(np.abs(h1)))


def test_a_disturbance_on_a_lightly_damped_mode_keeps_its_model():
    # 30 Hz is the plant's first mode (ζ = 1 %), in a badly scaled basis (a sampled
    # transfer function): the disturbance is as observable as it gets, and is kept
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        b = design_for_budget(
            two_modes(), u_rms=0.5, disturbance_hz=F_D, disturbance_amplitude=AMPLITUDE,
            noise_variance=NOISE_VAR,
        )  # fmt: skip
    assert b.design.disturbance_hz == (F_D,)
    assert b.s_at_disturbance < 0.05


def test_a_budget_of_hundreds_of_volts_is_accepted():
    # R = rho / u_b² is tiny for a large budget: as definite as any, never "R must be
    # positive definite" for a weight the caller did not give
    b = design_for_budget(
        two_modes(), u_peak=200.0, disturbance_model=False, disturbance_hz=F_D,
        disturbance_amplitude=AMPLITUDE, noise_variance=NOISE_VAR,
    )  # fmt: skip
    assert b.limited_by == "sensitivity" and b.u_peak < 200.0  # |S| <= 2 binds first
    assert b.s_peak == pytest.approx(2.0, rel=0.01)
