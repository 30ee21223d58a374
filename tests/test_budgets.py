"""cvib.budgets.design_for_budget: the command budget is met in a simulated closed loop.

The closed loop is simulated here sample by sample (plant, controller, a sinusoidal
disturbance and seeded sensor noise), independently of the closed forms the function
uses; the plant is a two-mode structure built with python-control.
"""

from __future__ import annotations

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
    """Simulate y = P (u + d_u) + d_y + v, u = -C(z) y; return (t, u, y) after settling."""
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
    for k in range(n):
        y[k] = Cp[0] @ xp + d_y[k] + v[k]
        u[k] = -(Cc[0] @ xc + Dc[0, 0] * y[k])  # u = -C(z) y
        xp = Ap @ xp + Bp[:, 0] * (u[k] + d_u[k])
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
    s = 1 / (1 + plant(z) * d.controller(z))
    assert rms_design.s_peak == pytest.approx(np.max(np.abs(s)), rel=1e-6)
    assert rms_design.s_peak_hz == pytest.approx(f[np.argmax(np.abs(s))], abs=2 * f[1])
    z_d = np.exp(2j * np.pi * F_D * DT)
    assert rms_design.s_at_disturbance == pytest.approx(
        abs(1 / (1 + plant(z_d) * d.controller(z_d))), rel=1e-9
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
    kw = {"disturbance_hz": F_D, "disturbance_amplitude": AMPLITUDE, "noise_variance": 1e-6}
    free = design_for_budget(two_modes(), u_rms=0.05, max_sensitivity=None, **kw)
    assert free.limited_by == "budget" and free.s_peak > 5.0
    safe = design_for_budget(two_modes(), u_rms=0.05, **kw)
    assert safe.limited_by == "sensitivity" and safe.u_rms < 0.05
    assert safe.s_peak <= 2.0 and safe.s_peak == pytest.approx(2.0, rel=0.01)
    assert cvib.margins(safe.design).peak_sensitivity <= 2.0 * (1 + 1e-3)
    assert safe.rho > free.rho and safe.s_at_disturbance > free.s_at_disturbance


def test_a_budget_that_does_not_bind_warns():
    with pytest.warns(UserWarning, match="neither the budget nor max_sensitivity binds"):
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
    assert table.columns.tolist() == ["quantity", "value", "unit"] and len(table) == 13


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
