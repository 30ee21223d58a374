"""cvib.certificate: the ν-gap and the stability margin against an independent dense-grid
computation (polynomials, numpy's SVD and root finder), closed forms, the certificate
theorem on random plant pairs, the winding condition, and argument errors."""

import control
import numpy as np
import pytest

import cvib
from cvib import lqg
from cvib.book import studies
from cvib.certificate import (
    BOOK_SCALES,
    certify,
    closed_loop_radius,
    nu_gap,
    stability_margin,
)

DT = 0.01
N_DENSE = 20_001


def first_order(pole, gain=1.0, dt=DT):
    return control.ss([[pole]], [[1.0]], [[gain]], 0.0, dt)


def static(k, dt=DT):
    return control.ss([], [], [], k, dt)


def polys(sys, k=1.0):
    """Numerator and denominator polynomials in z (highest power first) of k · sys."""
    A, B, C, D = (np.asarray(m, dtype=float) for m in control.ssdata(sys))
    if A.size == 0:
        return np.array([k * float(D[0, 0])]), np.array([1.0])
    den = np.poly(A)
    num = np.poly(A - B @ C) - den + float(D[0, 0]) * den  # C adj(zI−A) B + D det(zI−A)
    return k * num, den


def dense_response(sys, k=1.0, n=N_DENSE):
    num, den = polys(sys, k)
    z = np.exp(1j * np.linspace(0.0, np.pi, n))
    return np.polyval(num, z) / np.polyval(den, z)


def reference_nu_gap(p1, p2, k=1.0):
    """δν by the definition: chordal distance on a dense grid; winding condition by the roots
    of the polynomials of g(z) = 1 + P2(1/z) P1(z) = N(z) / (d2r(z) d1(z))."""
    a, b = dense_response(p1, k), dense_response(p2, k)
    kappa = np.max(np.abs(a - b) / np.sqrt((1 + abs(a) ** 2) * (1 + abs(b) ** 2)))
    n1, d1 = polys(p1, k)
    n2, d2 = polys(p2, k)
    m = len(d2) - 1
    # z^m P2(1/z): reversed coefficients, padded to degree m
    d2r = d2[::-1]
    n2r = np.concatenate([np.zeros(m + 1 - len(n2)), n2])[::-1]
    N = np.polyadd(np.polymul(d2r, d1), np.polymul(n2r, n1))
    N = np.trim_zeros(N, "f")
    zeros_in = int(np.sum(np.abs(np.roots(N)) <= 1.0))
    poles_in = int(np.sum(np.abs(np.roots(d1)) <= 1.0)) + int(
        np.sum(np.abs(np.roots(np.trim_zeros(d2r, "f"))) <= 1.0)
    )
    eta1 = int(np.sum(np.abs(np.roots(d1)) > 1.0))
    eta2 = int(np.sum(np.abs(np.roots(d2)) > 1.0))
    wno = poles_in - zeros_in
    return float(kappa) if wno + eta1 - eta2 == 0 else 1.0


def reference_margin(design, plant, k=1.0):
    """b by the definition: 1 / largest singular value of [P; 1](1 + F P)⁻¹[F 1], dense grid."""
    P = dense_response(plant, k)
    F = dense_response(design.controller, 1.0 / k)
    M = (
        np.stack([np.stack([P * F, P], axis=-1), np.stack([F, np.ones_like(F)], axis=-1)], axis=-2)
        / (1 + P * F)[:, None, None]
    )
    return float(1.0 / np.max(np.linalg.svd(M, compute_uv=False)[:, 0]))


def random_plant(rng, n, scale=0.8):
    A = rng.standard_normal((n, n)) * rng.uniform(0.3, scale)
    D = float(rng.standard_normal()) * int(rng.integers(0, 2))
    return control.ss(A, rng.standard_normal((n, 1)), rng.standard_normal((1, n)), D, DT)


def perturbed(rng, p):
    n = p.nstates
    A = np.asarray(p.A) + rng.uniform(0.0, 0.5) * rng.standard_normal((n, n))
    return control.ss(A, np.asarray(p.B) * (1 + 0.4 * rng.standard_normal()), p.C, p.D, DT)


def random_design(rng, p):
    q, w = 10.0 ** rng.uniform(-2.0, 2.0, size=2)
    return lqg.design(p, *lqg.output_weighting(p, float(q), float(w)))


# ----------------------------------------------------------------------------- closed forms
@pytest.mark.parametrize("k1, k2", [(2.0, 3.0), (0.0, 1.0), (-0.5, 4.0), (2.0, -2.0), (1e-3, 1e3)])
def test_constant_gains_closed_form(k1, k2):
    expected = abs(k1 - k2) / np.sqrt((1 + k1**2) * (1 + k2**2))
    assert nu_gap(static(k1), static(k2)) == pytest.approx(expected, rel=1e-12)


def test_gains_whose_loop_1_plus_k1_k2_vanishes_are_a_gap_of_one():
    assert nu_gap(static(1.0), static(-1.0)) == 1.0


@pytest.mark.parametrize("pole", [0.5, 0.99, 1.0, 1.05, -0.7])
def test_a_plant_is_at_gap_zero_from_itself(pole):
    p = first_order(pole, 0.3)
    assert nu_gap(p, p) == pytest.approx(0.0, abs=1e-12)
    two = control.ss([[0.9, 0.3], [-0.3, 0.9]], [[1.0], [0.0]], [[1.0, 0.5]], 0.0, DT)
    assert nu_gap(two, two) == pytest.approx(0.0, abs=1e-12)


def test_symmetric_bounded_and_equal_to_the_dense_grid_definition():
    rng = np.random.default_rng(3)
    gaps = []
    for _ in range(40):
        n = int(rng.integers(1, 4))
        p1 = random_plant(rng, n)
        p2 = perturbed(rng, p1)
        k = float(rng.choice([0.1, 1.0, 10.0]))
        g12 = nu_gap(p1, p2, output_scale=1.0 / k)
        g21 = nu_gap(p2, p1, output_scale=1.0 / k)
        ref = reference_nu_gap(p1, p2, k)
        assert 0.0 <= g12 <= 1.0
        assert g12 == pytest.approx(g21, abs=1e-9)
        # the grid's maximum is below the refined one by at most its sampling error
        assert g12 == pytest.approx(ref, abs=2e-3)
        assert g12 >= ref - 1e-9
        gaps.append(g12)
    assert min(gaps) < 0.5 and max(gaps) == 1.0  # both outcomes of the winding test occur


def test_the_winding_condition_alone_makes_the_gap_one():
    # two small-gain plants, close pointwise, one with an unstable pole: no controller
    # stabilises both with the same loop
    p1, p2 = first_order(0.5, 0.01), first_order(2.0, 0.01)
    a, b = dense_response(p1), dense_response(p2)
    chordal = np.max(np.abs(a - b) / np.sqrt((1 + abs(a) ** 2) * (1 + abs(b) ** 2)))
    assert chordal < 0.05
    assert reference_nu_gap(p1, p2) == 1.0
    assert nu_gap(p1, p2) == 1.0


def test_a_stable_and_an_unstable_plant_one_controller_stabilises():
    # the sign convention of the winding number: these are close (δν < 1)
    stable, unstable = first_order(0.99, 0.1), first_order(1.01, 0.1)
    gap = nu_gap(stable, unstable)
    assert gap == pytest.approx(reference_nu_gap(stable, unstable), abs=1e-3)
    assert gap < 0.25
    d = lqg.design(unstable, 1.0, 1.0, 1.0, 1.0)
    assert stability_margin(d) > gap
    assert closed_loop_radius(d, stable) < 1.0


def test_a_lightly_damped_beam_against_the_dense_grid():
    beam = studies.two_mode_beam(1000.0)
    A = np.asarray(beam.A)
    other = control.ss(A, np.asarray(beam.B) * 1.3, beam.C, beam.D, beam.dt)
    gap = nu_gap(beam, other)
    assert 0.05 < gap < 1.0
    assert gap == pytest.approx(reference_nu_gap(beam, other), abs=1e-3)


# ----------------------------------------------------------------------------- the margin
def test_stability_margin_against_the_largest_singular_value():
    rng = np.random.default_rng(5)
    checked = 0
    for _ in range(30):
        p = random_plant(rng, int(rng.integers(1, 4)))
        try:
            d = random_design(rng, p)
        except ValueError:
            continue
        for k in (1.0, 0.2):
            b = stability_margin(d, output_scale=1.0 / k)
            ref = reference_margin(d, p, k)
            assert b == pytest.approx(ref, abs=2e-3)
            assert b <= ref + 1e-9  # the refined minimum is at most the grid's
        checked += 1
    assert checked >= 20


def test_stability_margin_is_zero_for_an_unstable_loop_and_depends_on_the_scaling():
    p = first_order(0.9)
    d = lqg.design(p, 1.0, 1.0, 1.0, 1.0)
    assert closed_loop_radius(d, -p) > 1.0
    assert stability_margin(d, plant=-p) == 0.0
    assert stability_margin(d) != pytest.approx(stability_margin(d, output_scale=10.0), abs=0.05)
    # the scaling is a ratio: outputs in units of 10 and inputs in units of 10 change nothing
    assert stability_margin(d) == pytest.approx(
        stability_margin(d, output_scale=10.0, input_scale=10.0), rel=1e-12
    )


def test_a_design_with_a_computation_delay_is_measured_behind_it():
    p = first_order(0.9)
    d = lqg.design(p, 1.0, 1.0, 1.0, 1.0, delay_samples=1)
    delayed = d.loop_plant(p)
    assert delayed.nstates == 2
    assert stability_margin(d) == pytest.approx(reference_margin(d, delayed), abs=2e-3)
    radius = np.max(np.abs(control.feedback(delayed, d.controller).poles()))
    assert closed_loop_radius(d) == pytest.approx(radius, rel=1e-12)
    # a common delay does not change the ν-gap, so the certificate compares like with like
    q = first_order(0.8)
    assert nu_gap(delayed, d.loop_plant(q)) == pytest.approx(nu_gap(p, q), abs=1e-9)


def test_an_identified_model_gives_its_model():
    rng = np.random.default_rng(0)
    u = rng.standard_normal(2000)
    y = control.forced_response(first_order(0.9, 0.5), U=u).outputs
    y = y + 0.01 * rng.standard_normal(u.size)
    fit = cvib.n4sid(u, y, 1, dt=DT, horizon=5, feedthrough=False)
    assert nu_gap(fit, fit.model) == 0.0
    assert nu_gap(fit, first_order(0.9, 0.5)) < 0.02


# ----------------------------------------------------------------------------- the theorem
def test_certified_plants_are_stabilised_with_the_guaranteed_margin():
    rng = np.random.default_rng(11)
    n_cert = n_not = 0
    for _ in range(80):
        p0 = random_plant(rng, int(rng.integers(1, 4)))
        p1 = perturbed(rng, p0)
        try:
            d = random_design(rng, p0)
        except ValueError:
            continue
        b, gap = stability_margin(d), nu_gap(p0, p1)
        if b > gap:
            n_cert += 1
            assert closed_loop_radius(d, p1) < 1.0
            bound = np.sin(np.arcsin(b) - np.arcsin(gap))
            assert stability_margin(d, plant=p1) >= bound - 2e-3
        else:
            n_not += 1
    assert n_cert >= 30 and n_not >= 20


def test_certify_table():
    p = first_order(0.9)
    d = lqg.design(p, 1.0, 1.0, 1.0, 1.0)
    t = certify(d, {"same": p, "gain 1.2": 1.2 * p, "reversed": -p}, **BOOK_SCALES)
    assert list(t.index) == ["same", "gain 1.2", "reversed"]
    assert t.loc["same", "nu_gap"] == 0.0 and t.loc["same", "certified"]
    assert t.loc["same", "b_plant"] == pytest.approx(t.loc["same", "b_model"], rel=1e-9)
    assert not t.loc["reversed", "certified"] and not t.loc["reversed", "stable"]
    assert (t.b_plant >= t.b_bound - 1e-6).all()
    assert t.loc["gain 1.2", "b_bound"] > 0


# ----------------------------------------------------------------------------- errors
def test_argument_errors():
    p = first_order(0.9)
    d = lqg.design(p, 1.0, 1.0, 1.0, 1.0)
    mimo = control.ss([[0.5]], [[1.0, 1.0]], [[1.0]], [[0.0, 0.0]], DT)
    with pytest.raises(ValueError, match="p2 must be single-input single-output"):
        nu_gap(p, mimo)
    with pytest.raises(ValueError, match="p1 must be a discrete-time system"):
        nu_gap(control.ss([[-1.0]], [[1.0]], [[1.0]], 0.0), p)
    with pytest.raises(ValueError, match=r"same sample time.*p1.dt = 0.01 s.*p2.dt = 0.02 s"):
        nu_gap(p, first_order(0.9, dt=0.02))
    with pytest.raises(ValueError, match="output_scale must be > 0"):
        nu_gap(p, p, output_scale=0.0)
    with pytest.raises(ValueError, match="input_scale must be > 0"):
        stability_margin(d, input_scale=-1.0)
    with pytest.raises(ValueError, match="n_points"):
        nu_gap(p, p, n_points=1)
    with pytest.raises(TypeError, match=r"p2 must be a control\.StateSpace"):
        nu_gap(p, [1.0])
    with pytest.raises(TypeError, match="design must be an LQGDesign"):
        stability_margin(p)
    with pytest.raises(ValueError, match="plant must have the design's sample time"):
        stability_margin(d, plant=first_order(0.9, dt=0.02))
    with pytest.raises(ValueError, match="plant must be single-input single-output"):
        stability_margin(d, plant=mimo)
    with pytest.raises(TypeError, match="plants must be a dict"):
        certify(d, [p])


def test_exported_from_cvib():
    assert cvib.nu_gap is nu_gap and cvib.stability_margin is stability_margin
