"""One actuator and several sensors (and m × p): sensitivities, margins, robustness.

The plant is the simulated beam's control patch read at three points of the free length
(cvib.sim's CantileverBeam, two modes, 500 Hz), its modal states scaled to order one by a
similarity transform. Checked: ``S_o`` and ``S_i`` against their identities and against
python-control's frequency responses; the loop broken at the one actuator against
python-control's SISO margins and against a SISO design it must equal; the D-scaling bound of
``μ`` against cases with known answers and a brute-force lower bound; loop-at-a-time against
multi-loop ordering; the state basis; unstable loops; bad input.
"""

from __future__ import annotations

import warnings

import control
import numpy as np
import pytest

import cvib
from cvib import _mimo, loop
from cvib._lti import check_system, frequency_response
from cvib.sim.beam import CantileverBeam

FS = 500.0
DT = 1.0 / FS
SENSORS_FROM_TIP = (0.010, 0.060, 0.120)  # m


def beam(inputs=(1,)) -> control.StateSpace:
    """The beam's patches ``inputs`` (0 exciter, 1 control; V) to three sensors (µm)."""
    sys = [CantileverBeam(sensor_from_tip=s).discrete(FS, 2) for s in SENSORS_FROM_TIP]
    A, B = np.asarray(sys[0].A), np.asarray(sys[0].B)[:, list(inputs)]
    C = np.vstack([np.asarray(s.C) for s in sys])
    scale = np.max(np.abs(C), axis=0)
    w = np.abs(np.log(np.linalg.eigvals(A)[::2])) * FS  # the two modes, rad/s
    d = np.array([scale[0], scale[0] / w[0], scale[2], scale[2] / w[1]])
    T = np.diag(d)  # x' = T x: positions and velocities of order one
    return control.ss(T @ A @ np.linalg.inv(T), T @ B, C @ np.linalg.inv(T), 0 * C @ B, DT)


def lqg(plant, *, q=1.0, r=1.0, noise=1e-3):
    n, p = plant.nstates, plant.noutputs
    B = np.asarray(plant.B)
    QN = 10.0 * B @ B.T + 1e-6 * np.eye(n)
    return cvib.design(
        plant, q * plant.C.T @ plant.C, r * np.eye(plant.ninputs), QN, noise * np.eye(p)
    )


@pytest.fixture(scope="module")
def plant3():
    return beam()


@pytest.fixture(scope="module")
def design3(plant3):
    return lqg(plant3)


F = np.linspace(0.0, FS / 2, 257)


# ------------------------------------------------------------------------ sensitivities
def test_shapes_and_the_identities_of_output_and_input_sensitivity(plant3, design3):
    So = loop.sensitivity(design3, F)
    Si = loop.sensitivity(design3, F, at="input")
    To = loop.complementary_sensitivity(design3, F)
    assert So.shape == (F.size, 3, 3) and Si.shape == (F.size, 1, 1)
    G = frequency_response(plant3, F)
    np.testing.assert_allclose(G @ Si, So @ G, atol=1e-10 * np.max(np.abs(G)))  # P S_i = S_o P
    # det(I + P F) = det(I + F P): det S_o = S_i for one actuator
    np.testing.assert_allclose(np.linalg.det(So), Si[:, 0, 0], rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(So + To, np.broadcast_to(np.eye(3), So.shape), atol=1e-12)
    # against python-control's own evaluation of the loop gain, (I + P F)^-1
    z = np.exp(2j * np.pi * F * DT)
    Lo = np.stack([plant3(zk) @ design3.controller(zk) for zk in z])
    np.testing.assert_allclose(So, np.linalg.inv(np.eye(3) + Lo), rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(loop.loop_gain(design3, F), Lo, rtol=1e-8, atol=1e-10)


def test_two_actuators_three_sensors_identities():
    plant = beam(inputs=(0, 1))
    d = lqg(plant)
    So, Si = loop.sensitivity(d, F), loop.sensitivity(d, F, at="input")
    assert So.shape == (F.size, 3, 3) and Si.shape == (F.size, 2, 2)
    G = frequency_response(plant, F)
    np.testing.assert_allclose(G @ Si, So @ G, atol=1e-10 * np.max(np.abs(G)))
    np.testing.assert_allclose(np.linalg.det(So), np.linalg.det(Si), rtol=1e-8, atol=1e-12)


def test_one_actuator_at_its_input_is_the_siso_loop_of_one_sensor_read_three_times():
    """Three copies of one sensor, each with three times the noise variance, carry what one
    sensor carries: the Kalman filter, so ``F P`` and ``S_i``, are the SISO design's."""
    single = beam()[0, :]
    triple = control.ss(single.A, single.B, np.vstack([single.C] * 3), np.zeros((3, 1)), DT)
    n, B, C = single.nstates, np.asarray(single.B), np.asarray(single.C)
    QN = 10.0 * B @ B.T + 1e-6 * np.eye(n)
    d1 = cvib.design(single, C.T @ C, 1.0, QN, 1e-3)
    d3 = cvib.design(triple, triple.C.T @ triple.C / 3, 1.0, QN, 3e-3 * np.eye(3))
    s1 = loop.sensitivity(d1, F)
    s3 = loop.sensitivity(d3, F, at="input")[:, 0, 0]
    np.testing.assert_allclose(s3, s1, rtol=1e-7, atol=1e-9)
    m1, m3 = loop.margins(d1), loop.margins(d3)
    assert m3.at == "input (SISO: one actuator)" and m1.at == "SISO loop"
    for name in ("gain_margin", "phase_margin", "peak_sensitivity", "disk_margin"):
        assert getattr(m3, name) == pytest.approx(getattr(m1, name), rel=1e-6), name
    assert m3.stable_gain_range == pytest.approx(m1.stable_gain_range, rel=1e-6)


# ------------------------------------------------------------------------------ margins
def test_margins_at_one_actuator_against_python_control(plant3, design3):
    m = loop.margins(design3)
    assert m.stable and m.at == "input (SISO: one actuator)"
    assert "at the input (SISO: one actuator)" in repr(m)
    L = control.series(design3.loop_plant(plant3), design3.controller)  # F P, SISO
    assert (L.ninputs, L.noutputs) == (1, 1)
    w = 2 * np.pi * np.linspace(0.0, FS / 2, 2001)
    dm = control.disk_margins(L, w, skew=0.0)[0]
    assert m.disk_margin == pytest.approx(dm, rel=1e-3)  # ours refines the peak
    assert m.disk_margin <= dm
    # python-control's gain margin (from transfer-function polynomials: their roots are
    # less accurate than the crossover refined on the unit circle)
    assert m.gain_margin == pytest.approx(control.stability_margins(L)[0], rel=1e-4)
    z_pc = np.exp(2j * np.pi * m.phase_crossover_hz * DT)
    assert abs(L(z_pc).imag) < 1e-9 and 1 / abs(L(z_pc)) == pytest.approx(m.gain_margin)
    # every gain crossover, from python-control's evaluation of F P on a dense grid
    f = np.linspace(0.0, FS / 2, 20_001)
    mag = np.abs(L(np.exp(2j * np.pi * f * DT))) - 1
    crossings = f[np.flatnonzero(np.sign(mag[1:]) != np.sign(mag[:-1]))]
    np.testing.assert_allclose(m.gain_crossovers_hz, crossings, atol=2 * f[1])
    for f_gc, pm in zip(m.gain_crossovers_hz, m.phase_margins, strict=True):
        l_gc = L(np.exp(2j * np.pi * f_gc * DT))
        assert abs(l_gc) == pytest.approx(1.0, abs=1e-9)
        assert pm == pytest.approx(np.remainder(np.degrees(np.angle(l_gc)), 360) - 180)
    Si = loop.sensitivity(design3, F, at="input")[:, 0, 0]
    z = np.exp(2j * np.pi * F * DT)
    np.testing.assert_allclose(Si, 1 / (1 + L(z)), rtol=1e-8)


def test_one_sensor_and_two_actuators_is_siso_at_the_sensor():
    plant = beam(inputs=(0, 1))[0, :]
    d = lqg(plant)
    m = loop.margins(d, at="output")
    assert m.stable and m.at == "output (SISO: one sensor)"
    L = control.series(d.controller, d.loop_plant(plant))  # P F, SISO
    w = 2 * np.pi * np.linspace(0.0, FS / 2, 2001)
    assert m.disk_margin == pytest.approx(control.disk_margins(L, w, skew=0.0)[0], rel=1e-3)
    assert isinstance(loop.margins(d), loop.MultiLoopMargins)  # two actuators


def test_multi_loop_is_at_most_loop_at_a_time(plant3, design3):
    for d, at in ((design3, "output"), (lqg(beam(inputs=(0, 1))), "input")):
        m = loop.margins(d, at=at)
        assert isinstance(m, loop.MultiLoopMargins) and m.stable and m.at == at
        assert len(m.loop_at_a_time) == len(m.channels)
        assert 0 < m.disk_margin <= min(m.loop_at_a_time) + 1e-12
        assert m.disk_margin <= m.disk_margin_upper * (1 + 1e-9)
        # up to three channels the D-scaling bound is mu: the bracket closes
        assert m.disk_margin == pytest.approx(m.disk_margin_upper, rel=1e-3)
        lo, hi = m.disk_gain_range
        assert lo == pytest.approx(1 / hi) and hi > 1
        S = loop.sensitivity(d, F, at=at)
        for j, a in enumerate(m.loop_at_a_time):  # the grid cannot beat the refined peak
            assert a <= 1 / np.max(np.abs(S[:, j, j] - 0.5)) * (1 + 1e-12)
        assert m.peak_sensitivity >= np.max(np.linalg.norm(S, 2, axis=(1, 2))) * (1 - 1e-12)


def test_the_mu_bound_on_known_answers():
    gen = np.random.default_rng(5)
    a = gen.standard_normal(3) + 1j * gen.standard_normal(3)
    b = gen.standard_normal(3) + 1j * gen.standard_normal(3)
    rank_one = np.outer(a, b.conj())  # mu of a b^H (diagonal complex blocks) = sum |a_i b_i|
    diagonal = np.diag([0.3, -2.0j, 1.0 + 1.0j])
    lo, up = _mimo.mu_bounds(np.stack([rank_one, diagonal]))
    assert up[0] == pytest.approx(np.sum(np.abs(a * b)), rel=1e-6)
    assert lo[0] <= up[0] * (1 + 1e-12)
    assert up[1] == pytest.approx(2.0, rel=1e-9) and lo[1] == pytest.approx(2.0, rel=1e-12)


@pytest.mark.parametrize("n", [2, 3])
def test_the_mu_bound_against_a_brute_force_search(n):
    gen = np.random.default_rng(n)
    M = gen.standard_normal((n, n)) + 1j * gen.standard_normal((n, n))
    _, up = _mimo.mu_bounds(M[None])
    # mu >= rho(Q M) for every diagonal unitary Q: a search over Q from below
    phases = gen.uniform(0, 2 * np.pi, (20000, n))
    Q = np.exp(1j * phases)
    below = np.max(np.abs(np.linalg.eigvals(Q[:, :, None] * M[None])))
    below = max(below, _mimo._rho_lower(M))
    assert below <= up[0] * (1 + 1e-9)
    assert up[0] == pytest.approx(below, rel=1e-3)  # exact for up to three blocks


def test_margins_do_not_depend_on_the_state_basis(plant3, design3):
    gen = np.random.default_rng(3)
    T = np.eye(4) + 0.3 * gen.standard_normal((4, 4))
    Ti = np.linalg.inv(T)
    other = control.ss(T @ plant3.A @ Ti, T @ plant3.B, plant3.C @ Ti, plant3.D, DT)
    n = plant3.nstates
    B = np.asarray(other.B)
    d2 = cvib.design(
        other, other.C.T @ other.C, np.eye(1), 10.0 * B @ B.T + 1e-6 * T @ T.T, 1e-3 * np.eye(3)
    )
    assert n == other.nstates
    np.testing.assert_allclose(
        loop.sensitivity(d2, F), loop.sensitivity(design3, F), rtol=1e-7, atol=1e-9
    )
    m1, m2 = loop.margins(design3, at="output"), loop.margins(d2, at="output")
    np.testing.assert_allclose(m2.loop_at_a_time, m1.loop_at_a_time, rtol=1e-6)
    assert m2.disk_margin == pytest.approx(m1.disk_margin, rel=1e-6)
    assert loop.margins(d2).disk_margin == pytest.approx(
        loop.margins(design3).disk_margin, rel=1e-6
    )
    # the same controller on the plant in another basis
    np.testing.assert_allclose(
        loop.sensitivity(design3, F, plant=other), loop.sensitivity(design3, F), atol=1e-9
    )


def test_an_unstable_loop_has_no_margins(plant3, design3):
    loud = control.ss(plant3.A, 50.0 * plant3.B, plant3.C, plant3.D, DT)
    mi = loop.margins(design3, plant=loud)
    assert not mi.stable and mi.spectral_radius >= 1 and np.isnan(mi.gain_margin)
    assert mi.disk_margin == 0.0 and "unstable" in repr(mi)
    mo = loop.margins(design3, plant=loud, at="output")
    assert not mo.stable and mo.disk_margin == 0.0 and mo.loop_at_a_time == (0.0,) * 3
    assert np.isnan(mo.peak_sensitivity) and "unstable" in repr(mo)
    with pytest.warns(loop.UnstableLoopWarning, match="closed-loop radius"):
        s = loop.sensitivity(design3, F, plant=loud)
    assert s.shape == (F.size, 3, 3) and np.all(np.isnan(s))


# ---------------------------------------------------------------------------- bad input
def test_mismatched_channel_counts_name_both_shapes(plant3, design3):
    with pytest.raises(ValueError, match=r"plant has shape \(2, 1\).*\(3, 1\)"):
        loop.sensitivity(design3, F, plant=plant3[:2, :])
    siso = cvib.design(plant3[0, :], plant3[0, :].C.T @ plant3[0, :].C, 1.0, np.eye(4), 1e-3)
    with pytest.raises(ValueError, match=r"single-input single-output.*shape \(3, 1\)"):
        loop.margins(siso, plant=plant3)
    with pytest.raises(ValueError, match="single-input single-output designs only"):
        loop.suppression_band(design3)
    with pytest.raises(ValueError, match="at must be one of"):
        loop.sensitivity(design3, F, at="middle")


def test_the_hint_of_a_non_siso_plant_names_what_to_select(plant3):
    with pytest.raises(ValueError, match=r"select one sensor \(output\), e\.g\. plant\[0, :\]"):
        check_system("plant", plant3, siso=True)
    two = beam(inputs=(0, 1))[0, :]
    with pytest.raises(ValueError, match=r"select one actuator \(input\), e\.g\. plant\[:, 0\]"):
        check_system("plant", two, siso=True)


# --------------------------------------------------------------------- robustness, bootstrap
@pytest.fixture(scope="module")
def identified(plant3):
    gen = np.random.default_rng(1)
    u = gen.standard_normal(6000)
    y = cvib._lti.simulate(plant3, u) + 0.05 * gen.standard_normal((6000, 3))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        fit = cvib.n4sid(u, y, 4, dt=DT, feedthrough=False)
    return fit, u, y


def test_bootstrap_and_robustness_over_a_one_by_three_model_set(identified):
    fit, u, y = identified
    models = cvib.validation.bootstrap_models(fit, u, y, n_models=6, rng=2)
    assert len(models) == 6 and all(m.model.noutputs == 3 for m in models.models)
    d = lqg(fit.model)
    rob = cvib.validation.robustness_over(d, models, n_points=2001)
    assert rob.n_models == 6 and rob.unstable_fraction == 0.0
    # the nominal figure is the disk margin at the one actuator (on a grid: at least it)
    alpha = loop.margins(d).disk_margin
    assert alpha <= rob.nominal_disk_margin <= alpha * 1.01
    assert 0.5 * alpha < rob.worst_disk_margin
    with pytest.raises(ValueError, match=r"models\[0\] has shape \(1, 1\).*\(3, 1\)"):
        cvib.validation.robustness_over(d, [fit.model[0, :]])
