"""Euler–Bernoulli modal model of the paper's piezo-actuated steel cantilever.

The beam (paper §2) is a steel strip 250 mm long, 25 mm wide and 2 mm thick, clamped over
30 mm, so that ``L = 220 mm`` vibrate. Two piezo ceramic patches are bonded near the clamp,
one to excite the beam and one to control it; a laser sensor reads the displacement 10 mm
from the free end. The coordinate ``x`` (m) runs along the free length from the clamp edge
(``x = 0``) to the tip (``x = L``); ``w(x, t)`` is the transverse displacement.

Model
-----
*Bare beam.* The clamped–free Euler–Bernoulli modes
``ψ_r(x) = cosh β_r x − cos β_r x − σ_r (sinh β_r x − sin β_r x)``, with
``cos β_r L · cosh β_r L = −1``, ``ω_r = β_r² √(EI / ρA)`` and ``ψ_r`` scaled so that
``∫ ρA ψ_r ψ_s dx = δ_rs`` (mass-normalised, unit 1/√kg).

*Patches.* A patch of length ``ℓ_p``, width ``b_p`` and thickness ``t_p`` on one face acts on
the beam, under a voltage ``V`` across its thickness, as a pair of opposite bending moments
``M_p = ê₃₁ · b_p · d · V`` at its two ends (``ê₃₁`` the beam-theory piezo stress
coefficient computed from Table 1, ``d`` the distance from the patch's mid-plane to the
section's neutral axis). Its modal force is ``M_p (φ_k'(x₂) − φ_k'(x₁))``. By default the
patches are treated as massless and stiffless (a thin-patch assumption); with
``include_patch_dynamics=True`` their mass and bending stiffness are added over their length
and the modes of the patched beam are computed by Rayleigh–Ritz on ``n_ritz`` bare-beam
modes (so the bare beam is recovered exactly when the patch terms vanish).

*Damping.* Modal viscous damping ratios ``damping_ratios`` — an assumption, see
:data:`DAMPING_RATIOS`.

Examples
--------
>>> from cvib.sim.beam import CantileverBeam
>>> beam = CantileverBeam()
>>> [round(float(f), 1) for f in beam.natural_frequencies(2)]
[32.8, 205.5]
>>> sys = beam.state_space(3)
>>> sys.ninputs, sys.noutputs, sys.nstates
(2, 1, 6)
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from dataclasses import dataclass, field
from functools import cached_property

import control
import numpy as np
import scipy.linalg
import scipy.optimize

from .._validate import check_integer, check_positive, check_real

__all__ = [
    "BETA_L",
    "DAMPING_RATIOS",
    "PATCH_DENSITY",
    "PATCH_LENGTH",
    "PATCH_THICKNESS",
    "PATCH_WIDTH",
    "STEEL_DENSITY",
    "STEEL_YOUNGS_MODULUS",
    "CantileverBeam",
    "ModalModel",
    "PiezoPatch",
    "cantilever_roots",
]

# ---------------------------------------------------------------------------------------
# Assumptions (the paper does not give these values)
# ---------------------------------------------------------------------------------------

#: Young's modulus of the beam in Pa. ASSUMPTION: the paper says "steel" only. We take an
#: austenitic stainless steel (AISI 304 class, handbook value 193 GPa); a plain carbon
#: steel (≈ 205–210 GPa, 7850 kg/m³) would raise every frequency by ≈ 4–5 %.
STEEL_YOUNGS_MODULUS = 193.0e9
#: Density of the beam in kg/m³. ASSUMPTION: AISI 304 class stainless steel, 8000 kg/m³.
STEEL_DENSITY = 8000.0
#: Patch length along the beam in m. ASSUMPTION: the paper gives no patch size.
PATCH_LENGTH = 0.030
#: Patch width in m. ASSUMPTION (the beam is 25 mm wide).
PATCH_WIDTH = 0.020
#: Patch thickness in m. ASSUMPTION: a common thickness of PZT plates.
PATCH_THICKNESS = 0.5e-3
#: Patch density in kg/m³. ASSUMPTION: typical of soft PZT ceramics (Table 1 gives none).
PATCH_DENSITY = 7800.0
#: Position of the exciter patch's clamp-side end, m from the clamp edge. ASSUMPTION: the
#: paper puts it "as close to the clamp as possible"; 5 mm leaves room for the clamp jaw.
EXCITER_POSITION = 0.005
#: Position of the control patch's clamp-side end, m from the clamp edge. ASSUMPTION: next
#: to the exciter with a 5 mm gap.
CONTROL_POSITION = 0.040
#: Sensor distance from the free end in m (paper §2: 10 mm).
SENSOR_FROM_TIP = 0.010
#: Modal damping ratios ζ₁, ζ₂, ζ₃, … (modes beyond the tuple take the last value).
#: ASSUMPTION: ζ₁ = 1.3 % is the damping of the light pole pair of the paper's published
#: A matrix (the only damping evidence from this rig); ζ = 1 % for the higher modes is a
#: typical value for a clamped steel strip with bonded patches (reported ranges 0.5–2 %).
DAMPING_RATIOS = (0.013, 0.010, 0.010)

#: The piezo ceramic's constants of the paper's Table 1, in SI units: elastic constants c^E
#: in N/m² (``c11, c12, c13, c33, c44``), piezoelectric constants in C/m² (``e31, e33,
#: e15``), dielectric constant ε₁₁ in C/(V·m) (``eps11``). The simulator takes them as its
#: default material (:class:`PiezoPatch`); ``tests/test_paper.py`` checks them against the
#: paper's data in :mod:`cvib.book.paper`, so the two copies cannot drift apart.
TABLE1 = {
    "c11": 12.6e10,
    "c12": 5.5e10,
    "c13": 5.3e10,
    "c33": 11.7e10,
    "c44": 3.53e10,
    "e31": -6.5,
    "e33": 23.3,
    "e15": 17.0,
    "eps11": 1.51e-8,
}


def cantilever_roots(n_modes: int) -> np.ndarray:
    """First ``n_modes`` roots ``β_r L`` of the clamped–free equation ``cos x · cosh x = −1``.

    Solved as ``cos x + 1 / cosh x = 0`` (well scaled for large ``x``) by Brent's method in
    the bracket ``[(r − ½)π − ½, (r − ½)π + ½]``.

    Parameters
    ----------
    n_modes : int
        Number of roots (>= 1).

    Returns
    -------
    numpy.ndarray
        ``[1.8751…, 4.6941…, 7.8548…, …]``.

    Examples
    --------
    >>> import math
    >>> roots = cantilever_roots(3)
    >>> roots.round(4).tolist()
    [1.8751, 4.6941, 7.8548]
    >>> [round(math.cos(x) * math.cosh(x), 9) for x in roots]
    [-1.0, -1.0, -1.0]
    """
    n_modes = check_integer("n_modes", n_modes, minimum=1)

    def g(x: float) -> float:
        return math.cos(x) + 1.0 / math.cosh(x)

    roots = []
    for r in range(1, n_modes + 1):
        guess = (r - 0.5) * math.pi
        roots.append(scipy.optimize.brentq(g, guess - 0.5, guess + 0.5, xtol=1e-15))
    return np.array(roots)


#: The first three clamped–free roots β_r L.
BETA_L = tuple(float(b) for b in cantilever_roots(3))


@dataclass(frozen=True)
class PiezoPatch:
    """A piezo ceramic patch bonded on one face of the beam, poled through its thickness.

    Parameters
    ----------
    position : float
        Distance in m from the clamp edge to the patch's clamp-side end (>= 0: a patch may
        not reach over the clamp).
    length, width, thickness : float
        Patch dimensions in m (> 0). Defaults :data:`PATCH_LENGTH`, :data:`PATCH_WIDTH`,
        :data:`PATCH_THICKNESS` are assumptions.
    density : float
        Ceramic density in kg/m³ (assumption :data:`PATCH_DENSITY`).
    c11, c12, c13, c33, c44 : float
        Elastic constants at constant field in N/m² (Table 1).
    e31, e33, e15 : float
        Piezoelectric stress constants in C/m² (Table 1).
    eps11 : float
        Dielectric constant in C/(V·m) (Table 1; not needed by the beam model).

    Notes
    -----
    The ceramic is transversely isotropic about its poling axis 3 (``c22 = c11``,
    ``c23 = c13``). In a beam the patch is free of stress across its width and thickness
    (``T₂ = T₃ = 0``); eliminating ``S₂, S₃`` from ``T = c^E S − eᵀ E`` leaves
    ``T₁ = Y₁₁ S₁ − ê₃₁ E₃`` with the effective modulus :attr:`youngs_modulus` ``Y₁₁`` and the
    effective stress coefficient :attr:`effective_e31` ``ê₃₁``.
    """

    position: float = EXCITER_POSITION
    length: float = PATCH_LENGTH
    width: float = PATCH_WIDTH
    thickness: float = PATCH_THICKNESS
    density: float = PATCH_DENSITY
    c11: float = TABLE1["c11"]
    c12: float = TABLE1["c12"]
    c13: float = TABLE1["c13"]
    c33: float = TABLE1["c33"]
    c44: float = TABLE1["c44"]
    e31: float = TABLE1["e31"]
    e33: float = TABLE1["e33"]
    e15: float = TABLE1["e15"]
    eps11: float = TABLE1["eps11"]

    def __post_init__(self) -> None:
        check_positive("position", self.position, strict=False)
        for name in ("length", "width", "thickness", "density", "c11", "c33", "c44", "eps11"):
            check_positive(name, getattr(self, name))
        for name in ("c12", "c13", "e31", "e33", "e15"):
            check_real(name, getattr(self, name))
        # the reduced 3×3 block (c11, c12, c13; c12, c11, c13; c13, c13, c33) must be PD
        if np.linalg.eigvalsh(self._c_block)[0] <= 0:
            raise ValueError("c11, c12, c13, c33 must form a positive definite stiffness")

    @property
    def end(self) -> float:
        """Position of the patch's tip-side end in m from the clamp edge."""
        return self.position + self.length

    @property
    def _c_block(self) -> np.ndarray:
        return np.array(
            [
                [self.c11, self.c12, self.c13],
                [self.c12, self.c11, self.c13],
                [self.c13, self.c13, self.c33],
            ]
        )

    @property
    def youngs_modulus(self) -> float:
        """Beam-theory modulus ``Y₁₁ = 1 / s₁₁^E`` in Pa (stress-free across width and depth)."""
        s = np.linalg.inv(self._c_block)
        return float(1.0 / s[0, 0])

    @property
    def d31(self) -> float:
        """Piezoelectric strain constant ``d₃₁ = Σ_j e₃ⱼ s_j1`` in m/V (from Table 1)."""
        s = np.linalg.inv(self._c_block)
        e3 = np.array([self.e31, self.e31, self.e33])
        return float(e3 @ s[:, 0])

    @property
    def effective_e31(self) -> float:
        """Beam-theory stress coefficient ``ê₃₁ = d₃₁ · Y₁₁`` in C/m² (i.e. N/(V·m))."""
        return self.d31 * self.youngs_modulus

    def moved(self, position: float) -> PiezoPatch:
        """A copy of the patch moved along the beam.

        Parameters
        ----------
        position : float
            New position of the patch's clamp-side end, in m from the clamp edge.
        """
        return dataclasses.replace(self, position=position)


@dataclass(frozen=True)
class ModalModel:
    """Modal data of a beam: what :meth:`CantileverBeam.state_space` is built from.

    Attributes
    ----------
    frequencies_hz : numpy.ndarray
        Undamped natural frequencies ``f_k`` in Hz, shape ``(n_modes,)``.
    damping_ratios : numpy.ndarray
        Modal damping ratios ``ζ_k`` (dimensionless).
    input_gains : numpy.ndarray
        Shape ``(n_modes, n_inputs)``: modal force per unit input, such that
        ``q̈_k + 2ζ_kω_k q̇_k + ω_k² q_k = Σ_j input_gains[k, j] · v_j``. For a patch
        (``v_j`` in V after the amplifier) it is ``M_p/V · (φ_k'(x₂) − φ_k'(x₁))`` in
        N/(V·√kg); for the optional point force (N) it is ``φ_k(x_F)`` in 1/√kg.
    output_gains : numpy.ndarray
        Shape ``(n_modes,)``: sensor displacement per unit modal coordinate, in µm·√kg
        (``1e6 · φ_k(x_sensor)``).
    input_names : tuple of str
    """

    frequencies_hz: np.ndarray
    damping_ratios: np.ndarray
    input_gains: np.ndarray
    output_gains: np.ndarray
    input_names: tuple[str, ...]

    @property
    def omegas(self) -> np.ndarray:
        """Natural angular frequencies in rad/s."""
        return 2.0 * np.pi * self.frequencies_hz


@dataclass(frozen=True)
class CantileverBeam:
    """The paper's steel cantilever with an exciter patch, a control patch and a sensor.

    All defaults reproduce the paper's beam (§2); values the paper does not give are the
    module's named assumptions.

    Parameters
    ----------
    length_total : float, default 0.250
        Overall beam length in m, including the clamped part.
    clamped_length : float, default 0.030
        Length held in the clamp, m (0 <= clamped_length < length_total).
    width, thickness : float, default 0.025, 0.002
        Cross-section in m.
    youngs_modulus : float, default :data:`STEEL_YOUNGS_MODULUS`
        Beam material's Young's modulus in Pa (assumption: stainless steel).
    density : float, default :data:`STEEL_DENSITY`
        Beam material's density in kg/m³ (assumption).
    exciter : PiezoPatch
        The patch that excites the beam (input 0 of :meth:`state_space`).
    control : PiezoPatch
        The patch that controls it (input 1).
    sensor_from_tip : float, default 0.010
        Distance of the laser spot from the free end, m.
    damping_ratios : tuple of float, default :data:`DAMPING_RATIOS`
        Modal damping ratios (>= 0); modes beyond the tuple take its last value.
    include_patch_dynamics : bool, default False
        Add the patches' mass and bending stiffness to the beam (Rayleigh–Ritz). Off by
        default: the patches then act only as moment actuators (thin-patch assumption).
    n_ritz : int, default 24
        Number of bare-beam modes in the Rayleigh–Ritz basis when the patch dynamics are
        included.

    Raises
    ------
    ValueError
        Non-positive dimensions, a sensor or a patch outside the free length, a patch over
        the clamp, overlapping patches, or negative damping.
    """

    length_total: float = 0.250
    clamped_length: float = 0.030
    width: float = 0.025
    thickness: float = 0.002
    youngs_modulus: float = STEEL_YOUNGS_MODULUS
    density: float = STEEL_DENSITY
    exciter: PiezoPatch = field(default_factory=lambda: PiezoPatch(position=EXCITER_POSITION))
    control: PiezoPatch = field(default_factory=lambda: PiezoPatch(position=CONTROL_POSITION))
    sensor_from_tip: float = SENSOR_FROM_TIP
    damping_ratios: tuple[float, ...] = DAMPING_RATIOS
    include_patch_dynamics: bool = False
    n_ritz: int = 24

    def __post_init__(self) -> None:
        for name in ("length_total", "width", "thickness", "youngs_modulus", "density"):
            check_positive(name, getattr(self, name))
        check_positive("clamped_length", self.clamped_length, strict=False)
        if self.clamped_length >= self.length_total:
            raise ValueError(
                f"clamped_length must be shorter than length_total ({self.length_total:g} m), "
                f"got {self.clamped_length:g} m"
            )
        L = self.free_length
        for name in ("exciter", "control"):
            patch = getattr(self, name)
            if not isinstance(patch, PiezoPatch):
                raise TypeError(f"{name} must be a PiezoPatch, got {type(patch).__name__}")
            if patch.position < 0:  # pragma: no cover - PiezoPatch already rejects it
                raise ValueError(f"{name} patch lies over the clamp")
            if patch.end > L * (1 + 1e-12):
                raise ValueError(
                    f"{name} patch must lie on the free length [0, {L:g}] m, but it ends at "
                    f"{patch.end:g} m"
                )
        a, b = self.exciter, self.control
        if a.position < b.end and b.position < a.end:
            raise ValueError(
                f"exciter ({a.position:g}–{a.end:g} m) and control "
                f"({b.position:g}–{b.end:g} m) patches overlap"
            )
        s = check_positive("sensor_from_tip", self.sensor_from_tip, strict=False)
        if s >= L:
            raise ValueError(
                f"sensor_from_tip must put the sensor on the free length (< {L:g} m from the "
                f"tip), got {s:g} m"
            )
        zetas = self.damping_ratios
        if isinstance(zetas, int | float):
            zetas = (zetas,)
        zetas = tuple(check_real("damping_ratios", z) for z in zetas)
        if len(zetas) == 0:
            raise ValueError("damping_ratios must hold at least one value")
        if any(z < 0 for z in zetas):
            raise ValueError(f"damping_ratios must be >= 0, got {zetas}")
        if any(z >= 1 for z in zetas):
            raise ValueError(f"damping_ratios must be < 1 (under-damped modes), got {zetas}")
        object.__setattr__(self, "damping_ratios", zetas)
        check_integer("n_ritz", self.n_ritz, minimum=1)
        if not isinstance(self.include_patch_dynamics, bool):
            raise TypeError("include_patch_dynamics must be a bool")

    # --- geometry -----------------------------------------------------------------------

    @property
    def free_length(self) -> float:
        """Vibrating length ``L = length_total − clamped_length`` in m."""
        return self.length_total - self.clamped_length

    @property
    def sensor_position(self) -> float:
        """Sensor position in m from the clamp edge."""
        return self.free_length - self.sensor_from_tip

    @property
    def area(self) -> float:
        """Beam cross-section area in m²."""
        return self.width * self.thickness

    @property
    def second_moment(self) -> float:
        """Second moment of area ``b h³ / 12`` in m⁴."""
        return self.width * self.thickness**3 / 12.0

    @property
    def bending_stiffness(self) -> float:
        """Bare-beam bending stiffness ``EI`` in N·m²."""
        return self.youngs_modulus * self.second_moment

    @property
    def mass_per_length(self) -> float:
        """Bare-beam mass per length ``ρA`` in kg/m."""
        return self.density * self.area

    def patched_section(self, patch: PiezoPatch) -> dict[str, float]:
        """Composite section of beam + patch (patch on one face), Euler–Bernoulli.

        Parameters
        ----------
        patch : PiezoPatch
            The patch bonded over the section.

        Returns
        -------
        dict
            ``neutral_axis`` (m above the beam's mid-plane), ``bending_stiffness`` (N·m² of
            the composite about its neutral axis), ``added_stiffness`` (N·m², composite
            minus bare), ``added_mass`` (kg/m), ``moment_arm`` (m, patch mid-plane to the
            neutral axis used for actuation). When ``include_patch_dynamics`` is False the
            patch adds nothing and the moment arm is measured to the beam's mid-plane.

        Examples
        --------
        >>> thin = CantileverBeam()
        >>> thin.patched_section(thin.exciter)["added_mass"]
        0.0
        >>> patched = CantileverBeam(include_patch_dynamics=True)
        >>> round(patched.patched_section(patched.exciter)["added_mass"], 4)  # kg/m
        0.078
        """
        return self._modes.section(patch)

    def patch_moment_per_volt(self, patch: PiezoPatch) -> float:
        """Bending moment ``M_p / V = −ê₃₁ · b_p · d`` in N·m/V of a patch voltage.

        Sign convention: a positive voltage (along the poling direction) makes a patch with
        ``e31 < 0`` contract, which bends the beam towards the patch side; we count that
        moment, and the displacement it produces, as positive.

        Parameters
        ----------
        patch : PiezoPatch
            The actuating patch.
        """
        arm = self.patched_section(patch)["moment_arm"]
        return -patch.effective_e31 * patch.width * arm

    # --- modes --------------------------------------------------------------------------

    def _bare_shapes(self, n: int, x: np.ndarray, derivative: int = 0) -> np.ndarray:
        """Mass-normalised bare modes ψ_r^(derivative)(x), shape ``(n, len(x))``."""
        L = self.free_length
        beta = cantilever_roots(n)[:, None] / L
        bl = beta * L
        bx = beta * x[None, :]
        # σ = (cosh βL + cos βL) / (sinh βL + sin βL); use 1 − σ in a stable form
        one_minus_sigma = (np.sin(bl) - np.cos(bl) - np.exp(-bl)) / (np.sinh(bl) + np.sin(bl))
        sigma = 1.0 - one_minus_sigma
        ex_p, ex_m = np.exp(bx - bl), np.exp(-bx)
        # cosh βx − σ sinh βx = ((1 + σ) e^{−βx} + (1 − σ) e^{βx}) / 2 (stable)
        grow = 0.5 * one_minus_sigma * np.exp(bl) * ex_p  # (1 − σ) e^{βx} / 2
        decay = 0.5 * (1.0 + sigma) * ex_m  # (1 + σ) e^{−βx} / 2
        c, s = np.cos(bx), np.sin(bx)
        d = derivative % 4
        if derivative > 3:
            raise ValueError("derivative must be 0, 1, 2 or 3")
        # d^k/dx^k of (grow + decay) alternate: grow' = β grow, decay' = −β decay
        hyper = grow + (-1) ** d * decay
        trig = {0: -c + sigma * s, 1: s + sigma * c, 2: c - sigma * s, 3: -s - sigma * c}[d]
        shape = beta**d * (hyper + trig)
        # ψ_r(L) = 2 (−1)^(r+1) in this form: flip even modes so that every tip value is > 0
        sign = np.where(np.arange(1, n + 1) % 2 == 0, -1.0, 1.0)[:, None]
        return sign * shape / math.sqrt(self.mass_per_length * L)

    def _bare_omega2(self, n: int) -> np.ndarray:
        """``ω_r² = (β_r L / L)⁴ · EI / ρA`` in (rad/s)² of the first ``n`` bare-beam modes."""
        return (cantilever_roots(n) / self.free_length) ** 4 * (
            self.bending_stiffness / self.mass_per_length
        )

    @cached_property
    def _modes(self) -> _ThinPatchModes | _PatchedModes:
        """The beam's modes, chosen once by ``include_patch_dynamics``."""
        return _PatchedModes(self) if self.include_patch_dynamics else _ThinPatchModes(self)

    def _check_modes(self, n_modes: int) -> int:
        n_modes = check_integer("n_modes", n_modes, minimum=1)
        self._modes.check(n_modes)
        return n_modes

    def natural_frequencies(self, n_modes: int = 3) -> np.ndarray:
        """Undamped natural frequencies ``f_k = ω_k / 2π`` in Hz, lowest first.

        Parameters
        ----------
        n_modes : int, default 3
            Number of modes (>= 1).

        Returns
        -------
        numpy.ndarray
            Shape ``(n_modes,)``, in Hz. For the bare beam these are exactly
            ``(β_k L)² / (2π L²) · √(EI / ρA)``.
        """
        n_modes = self._check_modes(n_modes)
        return np.sqrt(self._modes.omega2(n_modes)) / (2.0 * np.pi)

    def mode_shape(self, k: int, x: float | np.ndarray, *, derivative: int = 0) -> np.ndarray:
        """Mass-normalised mode shape ``φ_k(x)`` (or its ``derivative``-th x-derivative).

        ``∫₀ᴸ m(x) φ_j φ_k dx = δ_jk`` with ``m(x)`` the mass per length (beam, plus the
        patches when ``include_patch_dynamics``); the sign is fixed by ``φ_k(L) > 0``.

        Parameters
        ----------
        k : int
            Mode number, 1-based (``k = 1`` is the fundamental).
        x : float or array_like
            Positions in m from the clamp edge, within ``[0, L]``.
        derivative : int, default 0
            0 for the shape (1/√kg), 1 for the slope (1/(m·√kg)), 2 for the curvature,
            3 for its gradient.

        Returns
        -------
        numpy.ndarray
            Same shape as ``x``.
        """
        k = check_integer("k", k, minimum=1)
        self._check_modes(k)
        xa = np.asarray(x, dtype=float)
        if not np.all(np.isfinite(xa)):
            raise ValueError("x must be finite")
        L = self.free_length
        if np.any(xa < -1e-12 * L) or np.any(xa > L * (1 + 1e-12)):
            raise ValueError(f"x must lie on the free length [0, {L:g}] m")
        derivative = check_integer("derivative", derivative, minimum=0)
        out = self._modes.shape(k, np.atleast_1d(xa).ravel(), derivative)
        return out.reshape(xa.shape)

    def modal_model(self, n_modes: int = 3, *, force_at: float | None = None) -> ModalModel:
        """Modal frequencies, damping, input and output gains of the first ``n_modes`` modes.

        Parameters
        ----------
        n_modes : int, default 3
        force_at : float, optional
            If given, a third input: a transverse point force in N at this position (m from
            the clamp edge).

        Returns
        -------
        ModalModel
        """
        n_modes = self._check_modes(n_modes)
        names = ["exciter_V", "control_V"]
        gains = []
        for patch in (self.exciter, self.control):
            m_per_v = self.patch_moment_per_volt(patch)
            slope = [
                self.mode_shape(k, np.array([patch.position, patch.end]), derivative=1)
                for k in range(1, n_modes + 1)
            ]
            gains.append([m_per_v * (s[1] - s[0]) for s in slope])
        if force_at is not None:
            xf = check_real("force_at", force_at)
            if not 0 <= xf <= self.free_length:
                raise ValueError(
                    f"force_at must lie on the free length [0, {self.free_length:g}] m, got {xf:g}"
                )
            gains.append([float(self.mode_shape(k, xf)) for k in range(1, n_modes + 1)])
            names.append("force_N")
        zetas = np.array(
            [self.damping_ratios[min(k, len(self.damping_ratios) - 1)] for k in range(n_modes)]
        )
        out = np.array(
            [1e6 * float(self.mode_shape(k, self.sensor_position)) for k in range(1, n_modes + 1)]
        )
        return ModalModel(
            frequencies_hz=self.natural_frequencies(n_modes),
            damping_ratios=zetas,
            input_gains=np.array(gains).T,
            output_gains=out,
            input_names=tuple(names),
        )

    def state_space(
        self, n_modes: int = 3, *, force_at: float | None = None
    ) -> control.StateSpace:
        """Continuous modal state-space model from patch voltages to the sensor (µm).

        States ``[q₁, q̇₁, q₂, q̇₂, …]`` (mass-normalised modal coordinates, m·√kg and
        m·√kg/s); ``A`` is block-diagonal with blocks ``[[0, 1], [−ω_k², −2ζ_kω_k]]``.

        Parameters
        ----------
        n_modes : int, default 3
            Number of modes kept.
        force_at : float, optional
            Adds a third input, a point force in N at ``force_at`` m from the clamp edge. The
            book's default disturbance route is the exciter patch itself (input 0), which
            stands for the vibration the robot arm feeds into the end-effector's root.

        Returns
        -------
        control.StateSpace
            Inputs ``exciter_V``, ``control_V`` (patch voltages in V, *after* the ×30
            amplifier) and optionally ``force_N``; output ``sensor_um``, the displacement
            at the sensor in µm; ``D = 0``.
        """
        mm = self.modal_model(n_modes, force_at=force_at)
        n_in = mm.input_gains.shape[1]
        A = np.zeros((2 * n_modes, 2 * n_modes))
        B = np.zeros((2 * n_modes, n_in))
        C = np.zeros((1, 2 * n_modes))
        for k, (w, z) in enumerate(zip(mm.omegas, mm.damping_ratios, strict=True)):
            A[2 * k : 2 * k + 2, 2 * k : 2 * k + 2] = [[0.0, 1.0], [-(w**2), -2.0 * z * w]]
            B[2 * k + 1] = mm.input_gains[k]
            C[0, 2 * k] = mm.output_gains[k]
        states = [s for k in range(1, n_modes + 1) for s in (f"q{k}", f"qdot{k}")]
        return control.ss(
            A,
            B,
            C,
            np.zeros((1, n_in)),
            inputs=list(mm.input_names),
            outputs=["sensor_um"],
            states=states,
            name="cantilever",
        )

    def discrete(
        self, fs: float, n_modes: int = 3, *, force_at: float | None = None
    ) -> control.StateSpace:
        """ZOH discretisation of :meth:`state_space` at sample rate ``fs`` (dt = 1 / fs).

        Parameters
        ----------
        fs : float
            Sample rate in Hz (> 0). Warns if below twice the highest retained mode.
        n_modes : int, default 3
        force_at : float, optional
            See :meth:`state_space`.

        Returns
        -------
        control.StateSpace
            Discrete, ``dt = 1 / fs``; same inputs, states and output as the continuous one.
        """
        fs = check_positive("fs", fs)
        sys = self.state_space(n_modes, force_at=force_at)
        _check_aliasing(fs, self.natural_frequencies(n_modes), stacklevel=3)
        return sys.sample(1.0 / fs, method="zoh")

    def static_deflection(self, x: float | np.ndarray, force: float, at: float, n_modes: int):
        """Modal approximation of the static deflection (m) under a point force.

        ``w(x) = Σ_k φ_k(x) φ_k(a) F / ω_k²``; it converges to the beam's static solution
        (``F L³ / 3EI`` at the tip of a bare beam loaded at the tip) as modes are added.

        Parameters
        ----------
        x : float or array_like
            Where the deflection is evaluated, m from the clamp edge.
        force : float
            Force ``F`` in N.
        at : float
            Its position ``a`` in m from the clamp edge.
        n_modes : int
            Number of modes in the sum.

        Returns
        -------
        numpy.ndarray
            Deflection in m, shape of ``x``.
        """
        n_modes = self._check_modes(n_modes)
        check_real("force", force)
        om2 = (2 * np.pi * self.natural_frequencies(n_modes)) ** 2
        xa = np.asarray(x, dtype=float)
        total = np.zeros_like(xa)
        for k in range(1, n_modes + 1):
            total = total + self.mode_shape(k, xa) * float(self.mode_shape(k, at)) / om2[k - 1]
        return force * total


# ---------------------------------------------------------------------------------------
# The two kinds of modes: the choice CantileverBeam._modes makes once
# ---------------------------------------------------------------------------------------


class _ThinPatchModes:
    """Modes of the bare beam: the patches are massless, stiffless moment actuators.

    Closed-form Euler–Bernoulli modes, any number of them; a patch's moment arm is measured
    to the beam's mid-plane.
    """

    def __init__(self, beam: CantileverBeam) -> None:
        self._beam = beam

    def section(self, patch: PiezoPatch) -> dict[str, float]:
        """The bare section: the patch adds nothing (:meth:`CantileverBeam.patched_section`)."""
        beam = self._beam
        return {
            "neutral_axis": 0.0,
            "bending_stiffness": beam.bending_stiffness,
            "added_stiffness": 0.0,
            "added_mass": 0.0,
            "moment_arm": beam.thickness / 2 + patch.thickness / 2,
        }

    def check(self, n_modes: int) -> None:
        """Every number of modes is available."""

    def omega2(self, n_modes: int) -> np.ndarray:
        """``ω_k²`` in (rad/s)² of the first ``n_modes`` modes."""
        return self._beam._bare_omega2(n_modes)

    def shape(self, k: int, x: np.ndarray, derivative: int) -> np.ndarray:
        """``φ_k^(derivative)(x)`` on the 1-D positions ``x``."""
        return self._beam._bare_shapes(k, x, derivative)[k - 1]


class _PatchedModes:
    """Modes of the beam with the patches' mass and bending stiffness, by Rayleigh–Ritz.

    The basis is the first ``n_ritz`` bare-beam modes; only its lower half is trusted.
    """

    def __init__(self, beam: CantileverBeam) -> None:
        self._beam = beam

    def section(self, patch: PiezoPatch) -> dict[str, float]:
        """The composite section beam + patch (see :meth:`CantileverBeam.patched_section`)."""
        beam = self._beam
        E, b, h = beam.youngs_modulus, beam.width, beam.thickness
        Y, bp, tp = patch.youngs_modulus, patch.width, patch.thickness
        zp = h / 2 + tp / 2  # patch mid-plane above the beam mid-plane
        ea_b, ea_p = E * b * h, Y * bp * tp
        zn = ea_p * zp / (ea_b + ea_p)
        ei = E * (b * h**3 / 12 + b * h * zn**2) + Y * (bp * tp**3 / 12 + bp * tp * (zp - zn) ** 2)
        return {
            "neutral_axis": zn,
            "bending_stiffness": ei,
            "added_stiffness": ei - beam.bending_stiffness,
            "added_mass": patch.density * bp * tp,
            "moment_arm": zp - zn,
        }

    def check(self, n_modes: int) -> None:
        """Only the lower half of the Ritz basis is converged."""
        n_ritz = self._beam.n_ritz
        if n_modes > n_ritz // 2:
            raise ValueError(
                f"n_modes must be <= n_ritz // 2 = {n_ritz // 2} for converged "
                f"Rayleigh–Ritz modes, got {n_modes}; raise n_ritz"
            )

    @cached_property
    def _ritz(self) -> tuple[np.ndarray, np.ndarray]:
        """Rayleigh–Ritz solution: ω² and the coefficients V, shape ``(n_ritz, n_ritz)``."""
        beam = self._beam
        n = beam.n_ritz
        M = np.eye(n)
        K = np.diag(beam._bare_omega2(n))
        xg, wg = np.polynomial.legendre.leggauss(96)
        for patch in (beam.exciter, beam.control):
            sec = self.section(patch)
            x = patch.position + (xg + 1) * patch.length / 2
            w = wg * patch.length / 2
            psi = beam._bare_shapes(n, x)
            psi2 = beam._bare_shapes(n, x, 2)
            M += sec["added_mass"] * (psi * w) @ psi.T
            K += sec["added_stiffness"] * (psi2 * w) @ psi2.T
        lam, vec = scipy.linalg.eigh(K, M)
        # fix the sign so that every mode's tip displacement is positive
        tip = beam._bare_shapes(n, np.array([beam.free_length]))[:, 0] @ vec
        vec = vec * np.where(tip < 0, -1.0, 1.0)
        return lam, vec

    def omega2(self, n_modes: int) -> np.ndarray:
        """``ω_k²`` in (rad/s)² of the first ``n_modes`` modes of the patched beam."""
        return self._ritz[0][:n_modes]

    def shape(self, k: int, x: np.ndarray, derivative: int) -> np.ndarray:
        """``φ_k^(derivative)(x)``: the Ritz combination of the bare shapes."""
        psi = self._beam._bare_shapes(self._beam.n_ritz, x, derivative)
        return self._ritz[1][:, k - 1] @ psi


def _check_aliasing(fs: float, frequencies_hz: np.ndarray, *, stacklevel: int = 2) -> None:
    """Warn when ``fs`` (Hz) is below twice the highest of ``frequencies_hz`` (Hz).

    The warning names the mode and the frequency it aliases to in the samples.
    """
    f_max = float(np.max(frequencies_hz))
    if fs < 2.0 * f_max:
        warnings.warn(
            f"fs = {fs:g} Hz is below twice the highest retained mode ({f_max:.1f} Hz): that "
            f"mode aliases to {abs(f_max - fs * round(f_max / fs)):.1f} Hz in the samples",
            stacklevel=stacklevel,
        )
