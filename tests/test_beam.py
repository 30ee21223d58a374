"""cvib.sim.beam: Euler–Bernoulli roots, orthonormal modes, static flexibility, ZOH, validation."""

import dataclasses
import itertools

import control
import numpy as np
import pytest
import scipy.linalg

from cvib.sim.beam import BETA_L, CantileverBeam, PiezoPatch, cantilever_roots

BARE = CantileverBeam()
PATCHED = CantileverBeam(include_patch_dynamics=True)


def _gauss_integral(beam, f, n_per_piece=64):
    """∫₀ᴸ f(x) dx by Gauss–Legendre on the pieces cut at every patch end."""
    cuts = {0.0, beam.free_length}
    for p in (beam.exciter, beam.control):
        cuts |= {p.position, p.end}
    cuts = sorted(cuts)
    xg, wg = np.polynomial.legendre.leggauss(n_per_piece)
    total = 0.0
    for a, b in itertools.pairwise(cuts):
        x = a + (xg + 1) * (b - a) / 2
        total = total + f(x) @ (wg * (b - a) / 2)
    return total


def _mass_per_length(beam, x):
    m = np.full_like(x, beam.mass_per_length)
    for p in (beam.exciter, beam.control):
        inside = (x >= p.position) & (x <= p.end)
        m[inside] += beam.patched_section(p)["added_mass"]
    return m


def test_roots_are_the_clamped_free_roots():
    np.testing.assert_allclose(BETA_L, [1.8751, 4.6941, 7.8548], atol=5e-5)
    r = cantilever_roots(12)
    np.testing.assert_allclose(np.cos(r) + 1 / np.cosh(r), 0.0, atol=1e-12)  # cos·cosh = −1
    np.testing.assert_allclose(r[5:], (np.arange(6, 13) - 0.5) * np.pi, atol=1e-4)


def test_bare_frequencies_match_euler_bernoulli_to_0p1_percent():
    L = 0.220
    EI = 193e9 * 0.025 * 0.002**3 / 12
    rhoA = 8000 * 0.025 * 0.002
    expected = np.array([1.8751, 4.6941, 7.8548]) ** 2 / (2 * np.pi * L**2) * np.sqrt(EI / rhoA)
    np.testing.assert_allclose(BARE.natural_frequencies(3), expected, rtol=1e-3)


def test_default_first_mode_is_within_one_percent_of_the_paper():
    assert abs(BARE.natural_frequencies(1)[0] / 32.8 - 1) < 0.01


@pytest.mark.parametrize("beam", [BARE, PATCHED], ids=["bare", "patched"])
def test_mode_shapes_are_mass_orthonormal(beam):
    n = 5
    gram = np.array(
        [
            [
                _gauss_integral(
                    beam,
                    lambda x, i=i, j=j: (
                        _mass_per_length(beam, x) * beam.mode_shape(i, x) * beam.mode_shape(j, x)
                    ),
                )
                for j in range(1, n + 1)
            ]
            for i in range(1, n + 1)
        ]
    )
    np.testing.assert_allclose(gram, np.eye(n), atol=1e-6)


def test_mode_shape_boundary_conditions_and_sign():
    L = BARE.free_length
    for k in range(1, 6):
        assert abs(BARE.mode_shape(k, 0.0)) < 1e-9
        assert abs(BARE.mode_shape(k, 0.0, derivative=1)) < 1e-7
        # free end: no moment, no shear (relative to the curvature scale)
        scale2 = abs(BARE.mode_shape(k, 0.0, derivative=2))
        assert abs(BARE.mode_shape(k, L, derivative=2)) < 1e-8 * scale2
        assert BARE.mode_shape(k, L) > 0


def test_mode_shape_derivatives_by_finite_differences():
    x = np.linspace(0.01, 0.21, 7)
    h = 1e-6
    for k in (1, 3):
        for d in (0, 1, 2):
            fd = (
                BARE.mode_shape(k, x + h, derivative=d) - BARE.mode_shape(k, x - h, derivative=d)
            ) / (2 * h)
            np.testing.assert_allclose(
                BARE.mode_shape(k, x, derivative=d + 1), fd, rtol=1e-5, atol=1e-3
            )


def test_stiffness_is_orthogonal_with_eigenvalues_omega_squared():
    """∫ EI φ_i'' φ_j'' dx = ω_i² δ_ij (bare beam)."""
    n = 4
    om2 = (2 * np.pi * BARE.natural_frequencies(n)) ** 2
    K = np.array(
        [
            [
                _gauss_integral(
                    BARE,
                    lambda x, i=i, j=j: (
                        BARE.bending_stiffness
                        * BARE.mode_shape(i, x, derivative=2)
                        * BARE.mode_shape(j, x, derivative=2)
                    ),
                )
                for j in range(1, n + 1)
            ]
            for i in range(1, n + 1)
        ]
    )
    np.testing.assert_allclose(K / np.sqrt(np.outer(om2, om2)), np.eye(n), atol=1e-7)


def test_static_tip_deflection_converges_to_PL3_over_3EI():
    P, L = 1.0, BARE.free_length
    exact = P * L**3 / (3 * BARE.bending_stiffness)
    errors = [abs(BARE.static_deflection(L, P, L, n) / exact - 1) for n in (1, 2, 4, 8, 16)]
    assert all(e2 < e1 for e1, e2 in itertools.pairwise(errors))
    assert errors[0] < 0.03  # one mode already holds ≈ 97 % of the tip flexibility
    assert errors[-1] < 1e-4


def test_patches_raise_the_frequencies_and_converge_with_the_ritz_basis():
    f_bare = BARE.natural_frequencies(3)
    f_24 = PATCHED.natural_frequencies(3)
    f_48 = dataclasses.replace(PATCHED, n_ritz=48).natural_frequencies(3)
    assert np.all(f_24 > f_bare)
    np.testing.assert_allclose(f_24, f_48, rtol=2e-3)
    assert np.all(f_48 <= f_24 * (1 + 1e-12))  # Ritz converges from above


def test_vanishing_patches_give_the_bare_beam_on_both_paths():
    """The Rayleigh–Ritz path and the closed-form path meet as the patches vanish."""
    thin = {"thickness": 1e-13, "density": 1e-3}  # stiffness ∝ t_p · (h/2)²: keep it tiny
    ex, co = (dataclasses.replace(p, **thin) for p in (BARE.exciter, BARE.control))
    bare = dataclasses.replace(BARE, exciter=ex, control=co)
    ritz = dataclasses.replace(bare, include_patch_dynamics=True)
    np.testing.assert_allclose(ritz.natural_frequencies(4), bare.natural_frequencies(4), rtol=1e-9)
    x = np.linspace(0.0, bare.free_length, 23)
    for k, d in itertools.product((1, 2, 4), (0, 1, 2)):
        ref = bare.mode_shape(k, x, derivative=d)
        np.testing.assert_allclose(
            ritz.mode_shape(k, x, derivative=d), ref, atol=1e-7 * np.max(np.abs(ref))
        )
    assert bare.patched_section(ex) == {
        "neutral_axis": 0.0,
        "bending_stiffness": bare.bending_stiffness,
        "added_stiffness": 0.0,
        "added_mass": 0.0,
        "moment_arm": (bare.thickness + ex.thickness) / 2,
    }
    sec = ritz.patched_section(ex)
    assert sec["moment_arm"] == pytest.approx((bare.thickness + ex.thickness) / 2, rel=1e-9)
    assert 0 < sec["added_mass"] < 1e-14
    assert bare.natural_frequencies(30).size == 30  # the bare beam has no Ritz limit


def test_patch_section_closed_form():
    p = PATCHED.exciter
    sec = PATCHED.patched_section(p)
    E, b, h = 193e9, 0.025, 0.002
    Y, bp, tp = p.youngs_modulus, p.width, p.thickness
    zp = (h + tp) / 2
    zn = Y * bp * tp * zp / (E * b * h + Y * bp * tp)
    assert sec["neutral_axis"] == pytest.approx(zn)
    # parallel-axis theorem about the neutral axis
    ei = E * b * h**3 / 12 + E * b * h * zn**2 + Y * bp * tp**3 / 12 + Y * bp * tp * (zp - zn) ** 2
    assert sec["bending_stiffness"] == pytest.approx(ei)
    assert sec["added_mass"] == pytest.approx(7800 * bp * tp)


def test_piezo_constants_from_table1():
    p = PiezoPatch()
    c = np.array([[12.6, 5.5, 5.3], [5.5, 12.6, 5.3], [5.3, 5.3, 11.7]]) * 1e10
    s = np.linalg.inv(c)
    assert p.youngs_modulus == pytest.approx(1 / s[0, 0])
    # stress-free across width and thickness: T1 = Y S1 − ê E3 with ê = d31 Y
    d = np.array([-6.5, -6.5, 23.3]) @ s  # d3j = e3k s_kj
    assert p.d31 == pytest.approx(d[0])
    assert p.effective_e31 == pytest.approx(d[0] * p.youngs_modulus)
    assert p.d31 < 0


def test_state_space_structure_and_gains():
    sys = BARE.state_space(3)
    assert isinstance(sys, control.StateSpace) and sys.isctime()
    assert sys.input_labels == ["exciter_V", "control_V"]
    assert sys.output_labels == ["sensor_um"]
    poles = np.sort_complex(sys.poles())
    wn = np.sort(np.abs(poles))[::2]
    np.testing.assert_allclose(wn / (2 * np.pi), BARE.natural_frequencies(3), rtol=1e-10)
    # B = M_p (φ'(x2) − φ'(x1)), C = 1e6 φ(x_s)
    p = BARE.exciter
    phi1 = BARE.mode_shape(1, np.array([p.position, p.end]), derivative=1)
    assert sys.B[1, 0] == pytest.approx(BARE.patch_moment_per_volt(p) * (phi1[1] - phi1[0]))
    assert sys.C[0, 0] == pytest.approx(1e6 * BARE.mode_shape(1, BARE.sensor_position))


def test_static_response_to_a_patch_moment_pair():
    """DC gain of the patch input = the static deflection under a moment pair (closed form)."""
    beam = CantileverBeam()
    p = beam.exciter
    M = beam.patch_moment_per_volt(p)
    x1, x2, xs = p.position, p.end, beam.sensor_position
    # uniform curvature M/EI on [x1, x2], rigid rotation beyond: w(xs) for xs > x2
    w = M / beam.bending_stiffness * (x2 - x1) * (xs - (x1 + x2) / 2)
    dc = [control.dcgain(beam.state_space(n)[0, 0]) for n in (3, 10)]
    assert dc[1] == pytest.approx(1e6 * w, rel=2e-3)
    assert abs(dc[1] - 1e6 * w) < abs(dc[0] - 1e6 * w)


def test_force_input_route():
    sys = BARE.state_space(10, force_at=BARE.free_length)
    assert sys.input_labels[-1] == "force_N"
    L = BARE.free_length
    exact = (
        1e6
        * (BARE.sensor_position**2 * (3 * L - BARE.sensor_position))
        / (6 * BARE.bending_stiffness)
    )
    assert control.dcgain(sys[0, 2]) == pytest.approx(exact, rel=1e-3)


def test_discrete_is_zoh_of_the_continuous_model():
    fs = 2000.0
    sysc = BARE.state_space(3)
    sysd = BARE.discrete(fs, 3)
    assert sysd.dt == pytest.approx(1 / fs)
    n, m = sysc.nstates, sysc.ninputs
    big = np.zeros((n + m, n + m))
    big[:n, :n], big[:n, n:] = sysc.A, sysc.B
    e = scipy.linalg.expm(big / fs)
    np.testing.assert_allclose(sysd.A, e[:n, :n], atol=1e-12)
    np.testing.assert_allclose(sysd.B, e[:n, n:], rtol=1e-9, atol=1e-15)


def test_discrete_warns_about_aliasing():
    with pytest.warns(UserWarning, match=r"mode \(575.3 Hz\): that mode aliases to 424.7 Hz"):
        BARE.discrete(1000.0, 3)  # third mode at ≈575 Hz > 500 Hz
    with pytest.warns(UserWarning, match=r"mode \(205.5 Hz\): that mode aliases to 5.5 Hz"):
        BARE.discrete(200.0, 2)


# Each pattern names the argument and what was expected (anchored at the message's start).
@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"length_total": -0.25}, r"^length_total must be > 0, got -0.25"),
        ({"width": 0.0}, r"^width must be > 0, got 0"),
        ({"thickness": float("nan")}, r"^thickness must be finite, got nan"),
        ({"youngs_modulus": -1.0}, r"^youngs_modulus must be > 0, got -1"),
        ({"clamped_length": 0.3}, r"^clamped_length must be shorter than length_total"),
        ({"sensor_from_tip": 0.3}, r"^sensor_from_tip must put the sensor on the free length"),
        ({"sensor_from_tip": -0.01}, r"^sensor_from_tip must be >= 0, got -0.01"),
        ({"damping_ratios": (0.01, -0.02)}, r"^damping_ratios must be >= 0, got \(0.01, -0.02\)"),
        ({"damping_ratios": (1.2,)}, r"^damping_ratios must be < 1"),
        ({"exciter": PiezoPatch(position=0.2)}, r"^exciter patch must lie on the free length"),
        (
            {"control": PiezoPatch(position=0.01)},
            r"^exciter \(.*\) and control \(.*\) patches overlap",
        ),
    ],
)
def test_bad_beam_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        CantileverBeam(**kwargs)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"position": -0.005}, r"^position must be >= 0, got -0.005"),  # over the clamp
        ({"length": 0.0}, r"^length must be > 0, got 0"),
        ({"thickness": -1e-4}, r"^thickness must be > 0, got -0.0001"),
        ({"width": float("inf")}, r"^width must be finite, got inf"),
    ],
)
def test_bad_patch_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        PiezoPatch(**kwargs)


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: BARE.natural_frequencies(0), r"^n_modes must be >= 1, got 0"),
        (lambda: BARE.mode_shape(0, 0.1), r"^k must be >= 1, got 0"),
        (lambda: BARE.mode_shape(1, 0.5), r"^x must lie on the free length \[0, 0.22\] m"),
        (lambda: BARE.discrete(-1.0), r"^fs must be > 0, got -1"),
        (
            lambda: BARE.state_space(3, force_at=1.0),
            r"^force_at must lie on the free length \[0, 0.22\] m, got 1",
        ),
        (lambda: PATCHED.natural_frequencies(20), r"^n_modes must be <= n_ritz // 2 = 12"),
    ],
)
def test_bad_method_arguments(call, match):
    with pytest.raises(ValueError, match=match):
        call()
