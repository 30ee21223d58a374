r"""Robust stability certificates: Vinnicombe's ν-gap and the generalised stability margin.

Two numbers from the frequency responses of discrete SISO systems, both in [0, 1]:

- :func:`nu_gap` — the ν-gap ``δν(P1, P2)`` between two plants: the largest chordal
  distance of their frequency responses on the unit circle, provided a winding-number
  condition holds, else 1;
- :func:`stability_margin` — the generalised stability margin ``b(P, F)`` of the loop
  ``u = −F y`` (the sign convention of :mod:`cvib.loop`), 0 if that loop is unstable.

**The certificate** (Vinnicombe, 2001, ch. 3): a controller ``F`` with
``b(P0, F) > δν(P0, P1)`` stabilises ``P1`` too, with
``b(P1, F) ≥ sin(arcsin b(P0, F) − arcsin δν(P0, P1))``. :func:`certify` applies it to a
design and a list of plants.

**Both depend on the units of the signals.** The plants are compared, and the loop is
measured, in scaled units ``ỹ = y / output_scale`` and ``ũ = u / input_scale``: the plant
``P̃ = P · input_scale / output_scale`` and the controller ``F̃ = F · output_scale /
input_scale`` (so ``P̃ F̃ = P F``: stability does not change, the margin does). For
example ``output_scale=40.0`` with a model in µm/V reads the outputs in units of 40 µm.
Use one scaling for ``b`` and ``δν`` when they are compared: the certificate holds in
any scaling, but how much it certifies depends on it. The book uses :data:`BOOK_SCALES`:
outputs in units of 40 µm, commands in V before the ×30 amplifier.

Reference: G. Vinnicombe, *Uncertainty and Feedback: H∞ loop-shaping and the ν-gap
metric*, Imperial College Press, 2001, ch. 3 (continuous time; discrete: :func:`nu_gap`).

Examples
--------
>>> import control, cvib
>>> p0 = control.ss([[0.9]], [[1.0]], [[0.1]], 0, 0.01)   # pole at z = 0.9
>>> p1 = control.ss([[1.02]], [[1.0]], [[0.1]], 0, 0.01)  # unstable: pole at z = 1.02
>>> round(cvib.nu_gap(p0, p1), 3)  # close in gain, apart in the ν-gap
0.832
"""

from __future__ import annotations

import math
from typing import Any

import control
import numpy as np
import pandas as pd
import scipy.linalg
import scipy.optimize

from ._lti import check_system, frequency_response
from ._validate import check_integer, check_positive
from .lqg import LQGDesign
from .subspace import IdentifiedModel

__all__ = ["BOOK_SCALES", "certify", "closed_loop_radius", "nu_gap", "stability_margin"]

#: The scaling the book compares its plants in: ``output_scale`` 40 µm (outputs in units
#: of 40 µm) and ``input_scale`` 1 V (commands in V before the ×30 amplifier).
BOOK_SCALES = {"output_scale": 40.0, "input_scale": 1.0}

#: Roots within this distance of the unit circle count as on it (|z| = 1 ± tolerance).
_CIRCLE_TOL = 1e-9


def _plant(name: str, p: Any) -> control.StateSpace:
    """A checked discrete SISO plant (an IdentifiedModel gives its ``.model``)."""
    if isinstance(p, IdentifiedModel):
        p = p.model
    sys = check_system(name, p, discrete=True, siso=True)
    if sys.dt is None:  # a static gain without a time base
        raise ValueError(f"{name} must be a discrete-time system (dt > 0 s), got dt=None")
    return sys


def _scales(output_scale: float, input_scale: float) -> float:
    """The factor ``input_scale / output_scale`` that scales a plant."""
    return check_positive("input_scale", input_scale) / check_positive(
        "output_scale", output_scale
    )


def _scaled(sys: control.StateSpace, k: float) -> tuple[np.ndarray, ...]:
    """``(A, B, C, D)`` of ``k · sys``, as float arrays."""
    A, B, C, D = (np.asarray(m, dtype=float) for m in control.ssdata(sys))
    return A, B * k, C, D * k


def _grid(n_points: int, nyquist: float, *systems: np.ndarray) -> np.ndarray:
    """``n_points`` uniform frequencies (Hz) on [0, Nyquist], plus the systems' pole angles."""
    f = np.linspace(0.0, nyquist, n_points)
    for A in systems:
        if A.size:
            lam = np.linalg.eigvals(A)
            f = np.concatenate([f, np.abs(np.angle(lam)) / np.pi * nyquist])
    return np.unique(np.clip(f, 0.0, nyquist))


def _sup(fun, f: np.ndarray, nyquist: float, *, maximise: bool) -> float:
    """Extremum of ``fun`` over [0, Nyquist]: the grid's, refined around its 3 best points."""
    v = fun(f)
    sign = -1.0 if maximise else 1.0
    best = float(np.min(sign * v))
    for i in np.argsort(sign * v)[:3]:
        lo, hi = f[max(i - 1, 0)], f[min(i + 1, f.size - 1)]
        if hi <= lo:
            continue
        res = scipy.optimize.minimize_scalar(
            lambda x: float(sign * fun(np.array([x]))[0]),
            bounds=(lo, hi),
            method="bounded",
            options={"xatol": 1e-9 * nyquist},
        )
        best = min(best, float(res.fun))
    return sign * best


def _count(roots: np.ndarray, where: str) -> int:
    """How many ``roots`` lie inside (``"in"``, |z| < 1), on or outside the unit circle."""
    r = np.abs(roots[np.isfinite(roots)])
    if where == "in":
        return int(np.sum(r < 1.0 - _CIRCLE_TOL))
    if where == "on":
        return int(np.sum(np.abs(r - 1.0) <= _CIRCLE_TOL))
    return int(np.sum(r > 1.0 + _CIRCLE_TOL))


def _winding_condition(s1: tuple, s2: tuple) -> bool:
    """Vinnicombe's condition ``wno(1 + P2~ P1) + η(P1) − η(P2) − η0(P2) = 0``, discrete.

    ``g(z) = 1 + P2(1/z) P1(z)`` equals ``1 + conj(P2) P1`` on the unit circle. In discrete
    time the D-contour is the unit circle, indented outward around poles on it (which so
    count as stable), and ``wno`` is the number of encirclements of the origin counted
    like the Nyquist criterion's, zeros minus poles of ``g`` *outside* the disc; as all
    zeros and poles of the rational ``g`` add up to zero on the Riemann sphere,
    ``wno = (poles of g in |z| ≤ 1) − (zeros of g in |z| ≤ 1)``, the clockwise winding
    of ``g(e^{jω})`` as ω runs from −π to π. Both are counted by eigenvalues (no
    polynomials): the poles are those of ``P1`` and the reciprocals of those of ``P2``,
    the zeros the finite generalised eigenvalues of the system pencil of ``g``.
    """
    A1, B1, C1, D1 = s1
    A2, B2, C2, D2 = s2
    n1, n2 = A1.shape[0], A2.shape[0]
    lam1, lam2 = (np.linalg.eigvals(A) if A.size else np.zeros(0) for A in (A1, A2))
    eta1 = _count(lam1, "out")
    eta2, eta02 = _count(lam2, "out"), _count(lam2, "on")
    # poles of g in the closed disc: P1's there, and 1/λ of P2's λ with |λ| ≥ 1
    poles_in = n1 - eta1 + eta2 + eta02
    # pencil z E − M in (x1, x2, u): z x1 = A1 x1 + B1 u; x2 = z (A2 x2 + B2 y1);
    # 0 = u + C2 x2 + D2 y1 with y1 = C1 x1 + D1 u
    n = n1 + n2 + 1
    E, M = np.zeros((n, n)), np.zeros((n, n))
    E[:n1, :n1] = np.eye(n1)
    M[:n1, :n1], M[:n1, -1:] = A1, B1
    E[n1:-1, :n1], E[n1:-1, n1:-1], E[n1:-1, -1:] = B2 @ C1, A2, B2 @ D1
    M[n1:-1, n1:-1] = np.eye(n2)
    M[-1:, :n1], M[-1:, n1:-1], M[-1:, -1:] = -D2 @ C1, -C2, -(1.0 + D2 @ D1)
    alpha, beta = scipy.linalg.eigvals(M, E, homogeneous_eigvals=True)
    finite = np.abs(beta) > 1e-12 * np.maximum(np.abs(alpha), 1.0)
    z = alpha[finite] / beta[finite]
    zeros_in = _count(z, "in") + _count(z, "on")
    wno = poles_in - zeros_in
    return wno + eta1 - eta2 - eta02 == 0


def nu_gap(
    p1: Any,
    p2: Any,
    *,
    output_scale: float = 1.0,
    input_scale: float = 1.0,
    n_points: int = 4001,
) -> float:
    r"""Vinnicombe's ν-gap ``δν(P1, P2)`` of two discrete SISO plants, in [0, 1].

    .. math::

        δ_ν = \max_{|z|=1} \frac{|P_1 − P_2|}{\sqrt{1 + |P_1|^2}\,\sqrt{1 + |P_2|^2}}

    if ``1 + conj(P2) P1 ≠ 0`` on the unit circle and the winding-number condition
    ``wno(1 + P2~ P1) + η(P1) − η(P2) − η0(P2) = 0`` holds (η: poles outside the unit
    disc, η0: poles on it; ``P2~(z) = P2(1/z)``; the winding number counted clockwise as
    ``z = e^{jω}`` runs counter-clockwise, the contour indented outward around poles on
    the circle), else 1. Two plants are close in the ν-gap when one controller
    stabilises both with about the same closed loop: see :func:`stability_margin` and
    :func:`certify`.

    Parameters
    ----------
    p1, p2 : control.StateSpace or control.TransferFunction or IdentifiedModel
        Discrete single-input single-output plants with the same sample time ``dt`` (s);
        for an :class:`~cvib.subspace.IdentifiedModel` its ``.model``. Their poles count
        for η as given: pass minimal realisations.
    output_scale, input_scale : float, default 1.0
        The plants are compared as ``P · input_scale / output_scale``: outputs in units of
        ``output_scale`` (e.g. ``output_scale=40.0`` for a model in µm: units of 40 µm),
        inputs in units of ``input_scale``. The ν-gap depends on them; the book uses
        :data:`BOOK_SCALES`.
    n_points : int, default 4001
        Frequencies of the uniform grid on [0, fs/2] (Hz), to which the plants' pole
        frequencies are added; the maximum is refined by a bounded scalar search
        around the grid's three largest values.

    Returns
    -------
    float
        ``δν`` in [0, 1]: 0 for equal plants, 1 when the winding condition fails.

    Raises
    ------
    TypeError
        If a plant is not an LTI system or an IdentifiedModel.
    ValueError
        If a plant is continuous, not SISO or not finite, the sample times differ, a scale
        is not > 0, or ``n_points`` < 2.

    Examples
    --------
    Two constant gains: ``δν = |k1 − k2| / √((1 + k1²)(1 + k2²))``.

    >>> import control
    >>> from cvib.certificate import nu_gap
    >>> round(nu_gap(control.ss([], [], [], 2.0, 0.01), control.ss([], [], [], 3.0, 0.01)), 4)
    0.1414
    >>> nu_gap(control.ss([], [], [], 1.0, 0.01), control.ss([], [], [], -1.0, 0.01))
    1.0

    A reversed sign is as far as a plant can be, and the scaling matters: the same two
    plants compared with their outputs in units of 10.

    >>> p = control.ss([[0.9]], [[1.0]], [[1.0]], 0, 0.01)  # pole at z = 0.9
    >>> q = control.ss([[0.8]], [[1.0]], [[1.0]], 0, 0.01)  # pole at z = 0.8
    >>> nu_gap(p, -p)
    1.0
    >>> round(nu_gap(p, q), 3), round(nu_gap(p, q, output_scale=10.0), 3)
    (0.098, 0.316)
    """
    sys1, sys2 = _plant("p1", p1), _plant("p2", p2)
    if not math.isclose(float(sys1.dt), float(sys2.dt), rel_tol=1e-9):
        raise ValueError(
            f"p1 and p2 must have the same sample time, got p1.dt = {float(sys1.dt):g} s "
            f"and p2.dt = {float(sys2.dt):g} s"
        )
    k = _scales(output_scale, input_scale)
    n_points = check_integer("n_points", n_points, minimum=2)
    s1, s2 = _scaled(sys1, k), _scaled(sys2, k)
    g1, g2 = control.ss(*s1, sys1.dt), control.ss(*s2, sys1.dt)
    nyq = 0.5 / float(sys1.dt)

    def chordal(f):
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
            a, b = frequency_response(g1, f), frequency_response(g2, f)
            d = np.abs(a - b) / np.sqrt((1 + np.abs(a) ** 2) * (1 + np.abs(b) ** 2))
        ia, ib = ~np.isfinite(a), ~np.isfinite(b)  # on a pole: the point at infinity
        d[ia & ib] = 0.0
        d[ia & ~ib] = 1.0 / np.sqrt(1 + np.abs(b[ia & ~ib]) ** 2)
        d[ib & ~ia] = 1.0 / np.sqrt(1 + np.abs(a[ib & ~ia]) ** 2)
        return np.clip(d, 0.0, 1.0)

    kappa = _sup(chordal, _grid(n_points, nyq, s1[0], s2[0]), nyq, maximise=True)
    if kappa >= 1.0 - 1e-12 or not _winding_condition(s1, s2):
        return 1.0
    return float(kappa)


def _check_design(design: Any, plant: Any) -> tuple[LQGDesign, control.StateSpace]:
    """The design and the plant its loop is closed around (the design's model if None)."""
    if not isinstance(design, LQGDesign):
        raise TypeError(f"design must be an LQGDesign, got {type(design).__name__}")
    if design.controller.ninputs != 1 or design.controller.noutputs != 1:
        raise ValueError("design must be single-input single-output")
    p = _plant("plant", design.model if plant is None else plant)
    if not math.isclose(float(p.dt), design.dt, rel_tol=1e-9):
        raise ValueError(
            f"plant must have the design's sample time {design.dt:g} s, got {float(p.dt):g} s"
        )
    return design, p


def closed_loop_radius(design: LQGDesign, plant: Any = None) -> float:
    """Largest |pole| of the loop ``u = −F y`` of ``design`` around ``plant`` (default: its
    model), behind the design's delay (:meth:`~cvib.lqg.LQGDesign.loop_plant`).

    Parameters
    ----------
    design : LQGDesign
    plant : control.StateSpace or IdentifiedModel, optional

    Returns
    -------
    float
        The closed loop's spectral radius; the loop is stable if it is < 1.

    Examples
    --------
    >>> import control, cvib
    >>> from cvib.certificate import closed_loop_radius
    >>> p = control.ss([[0.9]], [[1.0]], [[1.0]], 0, 0.01)
    >>> d = cvib.design(p, 1.0, 1.0, 1.0, 1.0)
    >>> closed_loop_radius(d) < 1.0
    True
    """
    design, p = _check_design(design, plant)
    closed = control.feedback(design.loop_plant(p), design.controller)
    A = np.asarray(closed.A, dtype=float)
    return float(np.max(np.abs(np.linalg.eigvals(A)))) if A.size else 0.0


def stability_margin(
    design: LQGDesign,
    *,
    plant: Any = None,
    output_scale: float = 1.0,
    input_scale: float = 1.0,
    n_points: int = 4001,
) -> float:
    r"""The generalised stability margin ``b(P, F)`` of the loop ``u = −F y``, in [0, 1].

    .. math::

        b = \frac{1}{\left\| \begin{bmatrix} P \\ 1 \end{bmatrix} (1 + F P)^{-1}
            \begin{bmatrix} F & 1 \end{bmatrix} \right\|_\infty}
          = \min_{|z|=1} \frac{|1 + P F|}{\sqrt{1 + |P|^2}\,\sqrt{1 + |F|^2}}

    for a stable closed loop (every closed-loop eigenvalue inside the unit circle), and 0
    for an unstable one. ``P`` is the plant as the controller meets it, behind the
    design's computation delay (:meth:`~cvib.lqg.LQGDesign.loop_plant`); a common delay
    does not change a ν-gap, so the certificate compares it with ``δν`` of the plants
    themselves. ``b`` is the loop's distance from instability in the ν-gap: every
    plant ``P1`` with ``δν(P, P1) < b`` is stabilised by ``F`` (:func:`nu_gap`,
    :func:`certify`).

    Parameters
    ----------
    design : LQGDesign
        A SISO design; ``F`` is its ``controller`` (negative feedback, :mod:`cvib.loop`).
    plant : control.StateSpace or IdentifiedModel, optional
        The plant ``P`` the loop is closed around (same sample time); default the design's
        model.
    output_scale, input_scale : float, default 1.0
        The loop is measured in scaled units: ``P · input_scale / output_scale`` and
        ``F · output_scale / input_scale`` (the loop gain is unchanged, ``b`` is not). Use
        the scaling of the :func:`nu_gap` it is compared with; the book's is
        :data:`BOOK_SCALES`.
    n_points : int, default 4001
        Frequencies of the uniform grid on [0, fs/2] (Hz), plus the pole frequencies of
        plant and controller; the minimum is refined by a bounded scalar search.

    Returns
    -------
    float
        ``b(P, F)`` in [0, 1]; 0 if the loop is unstable.

    Raises
    ------
    TypeError
        If ``design`` is not an LQGDesign or ``plant`` not an LTI system.
    ValueError
        As :func:`nu_gap`, and if the plant's sample time is not the design's.

    Examples
    --------
    >>> import control, cvib
    >>> from cvib.certificate import stability_margin
    >>> p = control.ss([[0.9]], [[1.0]], [[1.0]], 0, 0.01)
    >>> d = cvib.design(p, 1.0, 1.0, 1.0, 1.0)
    >>> round(stability_margin(d), 3), round(stability_margin(d, output_scale=10.0), 3)
    (0.443, 0.239)
    >>> stability_margin(d, plant=-p)  # the sign reversed: unstable
    0.0
    """
    design, p = _check_design(design, plant)
    k = _scales(output_scale, input_scale)
    n_points = check_integer("n_points", n_points, minimum=2)
    if closed_loop_radius(design, p) >= 1.0:
        return 0.0
    ps = control.ss(*_scaled(design.loop_plant(p), k), p.dt)  # behind the design's delay
    fs = control.ss(*_scaled(design.controller, 1.0 / k), p.dt)
    nyq = 0.5 / float(p.dt)

    def ratio(f):
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
            a, c = frequency_response(ps, f), frequency_response(fs, f)
            r = np.abs(1 + a * c) / np.sqrt((1 + np.abs(a) ** 2) * (1 + np.abs(c) ** 2))
        return np.nan_to_num(r, nan=1.0)  # at a pole of P or F: the rank-one term's limit

    b = _sup(ratio, _grid(n_points, nyq, np.asarray(ps.A), np.asarray(fs.A)), nyq, maximise=False)
    return float(np.clip(b, 0.0, 1.0))


def certify(
    design: LQGDesign,
    plants: dict[str, Any],
    *,
    output_scale: float = 1.0,
    input_scale: float = 1.0,
    n_points: int = 4001,
) -> pd.DataFrame:
    """The ν-gap certificate of ``design`` for each of ``plants``, beside its actual loop.

    With ``b = b(P0, F)`` on the design's model ``P0`` (:func:`stability_margin`), a plant
    ``P1`` is **certified** if ``b > δν(P0, P1)`` (:func:`nu_gap`): then the loop on
    ``P1`` is stable, with ``b(P1, F) ≥ sin(arcsin b − arcsin δν)`` (Vinnicombe, 2001,
    ch. 3). A plant not certified may still be stable: the certificate is sufficient,
    not necessary.

    Parameters
    ----------
    design : LQGDesign
    plants : dict of str to control.StateSpace or IdentifiedModel
        The plants, by name (same sample time as the design).
    output_scale, input_scale, n_points
        As :func:`nu_gap` (one scaling for both numbers).

    Returns
    -------
    pandas.DataFrame
        One row per plant, indexed by name: ``nu_gap``, ``b_model`` (``b(P0, F)``, the same
        in every row), ``certified`` (bool), ``b_bound`` (the guaranteed ``b(P1, F)``, 0
        where not certified), ``b_plant`` (the actual ``b(P1, F)``), ``radius`` (the
        actual closed loop's largest |pole| on the plant) and ``stable``.

    Examples
    --------
    >>> import control, cvib
    >>> from cvib.certificate import certify
    >>> p = control.ss([[0.9]], [[1.0]], [[1.0]], 0, 0.01)
    >>> d = cvib.design(p, 1.0, 1.0, 1.0, 1.0)
    >>> t = certify(d, {"gain 1.2": 1.2 * p, "reversed": -p})
    >>> t[["certified", "stable"]].to_dict("index")
    {'gain 1.2': {'certified': True, 'stable': True}, 'reversed': {'certified': False, \
'stable': False}}
    """
    if not isinstance(plants, dict):
        raise TypeError(f"plants must be a dict of name to plant, got {type(plants).__name__}")
    scales = {"output_scale": output_scale, "input_scale": input_scale, "n_points": n_points}
    b0 = stability_margin(design, **scales)
    rows = {}
    for name, p1 in plants.items():
        gap = nu_gap(design.model, p1, **scales)
        ok = b0 > gap
        bound = math.sin(math.asin(b0) - math.asin(gap)) if ok else 0.0
        rad = closed_loop_radius(design, p1)
        rows[name] = {
            "nu_gap": gap,
            "b_model": b0,
            "certified": ok,
            "b_bound": bound,
            "b_plant": stability_margin(design, plant=p1, **scales),
            "radius": rad,
            "stable": rad < 1.0,
        }
    return pd.DataFrame.from_dict(rows, orient="index")
