r"""Discrete LQG (and LQI) design as a linear controller, with loop analysis in Hz.

python-control has ``dlqr`` and ``dlqe`` but no ``lqg``/``lqi``, its ``dlqe`` returns only the
*predictor* gain, and its estimator block carries covariance states (it is nonlinear), so an
LQG loop assembled from it has no frequency response. This module builds the observer-based
controller explicitly as a linear :class:`control.StateSpace` and analyses the loop; the loop
itself is connected by :func:`control.interconnect` / :func:`control.feedback`.

The plant (discrete, sample time ``dt`` in s) and the noise model are

.. math::

    x[k+1] = A x[k] + B u[k] + w[k], \qquad y[k] = C x[k] + D u[k] + v[k],

with :math:`E\{w w^T\} = W`, :math:`E\{v v^T\} = V` and :math:`E\{w v^T\} = S` (zero unless
the noise model of an identification is used, ``design(..., noise=fit)``).

Names
-----
``K``, ``Q``, ``R`` mean different things in identification and in control. In
:class:`cvib.subspace.IdentifiedModel` ``K`` is the innovation-form **Kalman gain** and
``Q``, ``R``, ``S`` are **noise covariances**; here (as in MATLAB's ``lqr``) ``K`` is the
**regulator gain** and ``Q``, ``R`` are **weights**, while the Kalman gains are ``L`` and
``M`` and the covariances ``W``, ``V``, ``S``. With ``noise=fit``: ``W = fit.Q``,
``V = fit.R``, ``S = fit.S`` and then ``L = fit.K``.

Sign convention
---------------
**Negative feedback**: :attr:`LQGDesign.controller` is :math:`C(z)` with
:math:`u = -C(z)\,y`, so that the loop gain is :math:`L = P C`, the output sensitivity is
:math:`S = (I + P C)^{-1}` and :math:`T = P C (I + P C)^{-1}`. MATLAB's ``lqg`` returns the
controller for *positive* feedback, i.e. :math:`-C(z)`; :attr:`LQGDesign.controller_positive`
is that form.

Disturbance model
-----------------
``design(..., disturbance_hz=(35.0,))`` adds, for each frequency, an undamped oscillator
whose output adds to the plant input (the internal-model principle): the Kalman filter
estimates the disturbance, the regulator subtracts the estimate, and the controller has
poles at :math:`e^{\pm j 2\pi f dt}`, so that :math:`S = 0` there on any plant the loop is
stable with.

Examples
--------
>>> import numpy as np, cvib
>>> plant = cvib.book.paper.published_model(0.005)
>>> C, B = plant.C, plant.B
>>> d = cvib.lqg.design(plant, 1e-3 * C.T @ C, 1.0, 1e3 * B @ B.T, 1.0)
>>> bool(np.all(np.abs(d.closed_loop_poles) < 1))
True
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field

import control
import numpy as np
import scipy.linalg
import scipy.optimize

from ._docstrings import fill_doc
from ._lti import check_system, frequency_response, simulate
from ._validate import (
    check_choice,
    check_in_range,
    check_integer,
    check_positive,
    check_square,
    check_symmetric_psd,
)
from .subspace import IdentifiedModel

__all__ = [
    "LQGDesign",
    "Margins",
    "SuppressionResult",
    "band_edge",
    "bode_integral",
    "complementary_sensitivity",
    "design",
    "kalman_gains",
    "loop_gain",
    "margins",
    "output_weighting",
    "sensitivity",
    "suppression",
    "suppression_band",
]

ESTIMATORS = ("current", "predictor")

#: Relative tolerance of the PBH rank tests for stabilisability and detectability.
_PBH_RTOL = 1e-9

# Shared docstring paragraphs (see cvib._docstrings.fill_doc).
_DOCS = {
    "design": """
        design : LQGDesign
            A single-input single-output design from :func:`design`.""",
    "plant": """
        plant : control.StateSpace, optional
            SISO discrete plant from the control input to the sensor with the design's sample
            time; default the design model. Pass another plant (the true beam's control
            channel, say) to see the controller on a plant it was not designed for.""",
    "f_hz": """
        f_hz : array_like
            Frequencies in Hz, from 0 to the Nyquist frequency ``1 / (2 dt)``.""",
    "n_points": """
        n_points : int, optional
            Number of frequencies in the grid from 0 to Nyquist (default %d).""",
    "complex_response": """
        numpy.ndarray
            Complex, shape ``(len(f_hz),)``.""",
}


def _docs(**defaults: int):
    """:func:`fill_doc` with the shared paragraphs (``n_points`` filled with its default)."""
    texts = dict(_DOCS)
    if "n_points" in defaults:
        texts["n_points"] = _DOCS["n_points"] % defaults["n_points"]
    return fill_doc(**texts)


# --------------------------------------------------------------------------- validation
def _check_discrete(name: str, sys, *, siso: bool = False) -> control.StateSpace:
    """:func:`cvib._lti.check_system` for a discrete system with at least one state."""
    sys = check_system(name, sys, discrete=True, siso=siso)
    if sys.nstates < 1:
        raise ValueError(f"{name} must have at least one state, got a static gain")
    return sys


def _uncontrollable_modes(A, B, threshold=1.0):
    """Eigenvalues with ``|λ| >= threshold`` that fail the PBH rank test ``[A - λI, B]``."""
    n = A.shape[0]
    bad = []
    for lam in np.linalg.eigvals(A):
        if abs(lam) < threshold - 1e-12:
            continue
        M = np.hstack([A - lam * np.eye(n), B])
        s = np.linalg.svd(M, compute_uv=False)
        if s[-1] <= _PBH_RTOL * max(1.0, s[0]):
            bad.append(lam)
    return bad


def _fmt_poles(poles) -> str:
    return ", ".join(f"{complex(p):.4g}" for p in poles)


# --------------------------------------------------------------------------- design
@dataclass(frozen=True)
class LQGDesign:
    """An LQG (optionally LQI, optionally with a disturbance model) design, from :func:`design`.

    ``K``, ``Q``, ``R`` here are the regulator's gain and weights; in an identified model
    (:class:`cvib.subspace.IdentifiedModel`) the same letters are the Kalman gain and the
    noise covariances. The Kalman gains here are ``L`` and ``M``, the covariances ``W``,
    ``V``, ``S``.

    The controller estimates the state of the *estimator model*: the plant, followed (with
    ``disturbance_hz``) by two states per frequency and input, an oscillator whose first
    state adds to the plant input (:attr:`disturbance_states` says where they are), and
    (with integral action) the integrator states last.

    Attributes
    ----------
    model : control.StateSpace
        The plant the controller was designed for (inputs ``u``, outputs ``y``).
    Q, R : numpy.ndarray
        Regulator weights: state weight (``n × n``, or ``(n + p) × (n + p)`` with integral
        action, the integrator states last) and input weight (``m × m``), in the model's
        units. The disturbance states are not weighted (the regulator cannot move them).
    W, V, S : numpy.ndarray
        Noise covariances of the estimator model: process noise (``n_e × n_e`` with
        ``n_e = n + 2 m k`` states for ``k`` disturbance frequencies; the disturbance block
        is ``disturbance_noise × I``), measurement noise (``p × p``) and their
        cross-covariance (``n_e × p``, zero unless ``noise=`` was given).
    K : numpy.ndarray
        Regulator gain, ``u = -K [x̂; d̂; x_i]``: ``m × (n_e + p)`` with integral action,
        else ``m × n_e``. The plant and integrator part comes from :func:`control.dlqr`; the
        disturbance part is the cancellation ``u = -d̂`` (see :func:`design`).
    X : numpy.ndarray
        Solution of the regulator's discrete algebraic Riccati equation (plant and
        integrator states).
    P : numpy.ndarray
        Solution of the estimator's Riccati equation: the steady *a priori* error covariance
        ``E{(x - x̂[k|k-1])(x - x̂[k|k-1])^T}`` of the estimator model's state.
    L : numpy.ndarray
        Predictor Kalman gain ``(A P C^T + S)(C P C^T + V)^{-1}`` (``n_e × p``), the ``L``
        of the paper's eq. (9) and of :func:`control.dlqe`; equals ``fit.K`` with
        ``noise=fit``.
    M : numpy.ndarray
        Current (filter) Kalman gain ``P C^T (C P C^T + V)^{-1}``, used in
        ``x̂[k|k] = x̂[k|k-1] + M (y[k] - C x̂[k|k-1] - D u[k])``.
        ``L = A M + S (C P C^T + V)^{-1}``.
    estimator : str
        ``"current"`` (``u[k]`` uses ``x̂[k|k]``, i.e. ``y[k]``) or ``"predictor"``
        (``u[k]`` uses ``x̂[k|k-1]``, one sample of extra delay).
    integral : bool
        Whether integral action is included: ``x_i[k+1] = x_i[k] + dt (r[k] - y[k])``.
    disturbance_hz : tuple of float
        Frequencies (Hz) of the disturbance model; empty for plain LQG.
    disturbance_damping : float
        Damping ratio of the disturbance oscillators (0: undamped, a perfect notch).
    disturbance_noise : float
        Variance per sample of the noise driving each disturbance state, in (input unit)²
        (0 without a disturbance model).
    controller : control.StateSpace
        ``C(z)`` from ``y`` to ``u`` for **negative** feedback, ``u = -C(z) y``
        (reference ``r = 0``). States ``[x̂[k|k-1]; d̂[k|k-1]; x_i]``.
    controller_positive : control.StateSpace
        The same controller for positive feedback, ``u = C₊(z) y`` with ``C₊ = -C``
        (MATLAB's ``lqg`` convention).
    closed_loop : control.StateSpace
        Plant and controller connected (:func:`control.interconnect`). Inputs ``d_u``
        (disturbance added to the plant input, same units as ``u``), ``d_y`` (disturbance
        added to the measured output) and, with integral action, ``r`` (reference); outputs
        ``y`` and ``u``. States: the plant's, then the controller's.
    regulator_poles, estimator_poles : numpy.ndarray
        Eigenvalues of ``A - B K`` (plant, with the integrator if present) and of
        ``A_e - L C_e`` (the estimator model). By the separation principle the closed-loop
        poles are their union.
    """

    model: control.StateSpace
    Q: np.ndarray
    R: np.ndarray
    W: np.ndarray
    V: np.ndarray
    S: np.ndarray
    K: np.ndarray
    X: np.ndarray
    P: np.ndarray
    L: np.ndarray
    M: np.ndarray
    estimator: str
    integral: bool
    disturbance_hz: tuple[float, ...]
    disturbance_damping: float
    disturbance_noise: float
    controller: control.StateSpace = field(repr=False)
    controller_positive: control.StateSpace = field(repr=False)
    closed_loop: control.StateSpace = field(repr=False)
    regulator_poles: np.ndarray = field(repr=False)
    estimator_poles: np.ndarray = field(repr=False)

    @property
    def dt(self) -> float:
        """Sample time in s."""
        return float(self.model.dt)

    @property
    def closed_loop_poles(self) -> np.ndarray:
        """Eigenvalues of the closed-loop state matrix."""
        return np.linalg.eigvals(self.closed_loop.A)

    @property
    def disturbance_states(self) -> slice:
        """Where the disturbance model's states sit in the controller state (and in ``K``,
        ``L``, ``M``, ``W``, ``P``): ``slice(n, n + 2 m k)``, empty for plain LQG."""
        n = self.model.nstates
        return slice(n, self.L.shape[0])

    @property
    def estimator_model(self) -> control.StateSpace:
        """The model the Kalman filter runs on: the plant with the disturbance oscillators
        at its input (the plant itself for plain LQG). Inputs ``u``, outputs ``y``."""
        Ae, Be, Ce, De = _estimator_model(
            self.model, self.disturbance_hz, self.disturbance_damping
        )
        return control.ss(Ae, Be, Ce, De, self.dt)

    def with_estimator(self, estimator: str) -> LQGDesign:
        """The same gains ``K``, ``L``, ``M`` with the controller built for ``estimator``.

        Both forms share the Riccati solutions, so switching costs no new design.

        Parameters
        ----------
        estimator : {"current", "predictor"}
            Kalman filter form of the new controller.

        Returns
        -------
        LQGDesign

        Examples
        --------
        >>> import cvib
        >>> m = cvib.book.paper.published_model(0.005)
        >>> d = cvib.lqg.design(m, *cvib.lqg.output_weighting(m, 1.0, 1e4))
        >>> d.with_estimator("predictor").controller.D.item()
        0.0
        """
        estimator = check_choice("estimator", estimator, ESTIMATORS)
        if estimator == self.estimator:
            return self
        return _assemble(
            self.model,
            self.Q,
            self.R,
            self.W,
            self.V,
            self.S,
            self.K,
            self.X,
            self.P,
            self.L,
            self.M,
            estimator,
            self.integral,
            self.disturbance_hz,
            self.disturbance_damping,
            self.disturbance_noise,
        )


def kalman_gains(model, W, V, S=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Steady Kalman gains of a discrete plant, in predictor and current form.

    With correlated noise (``S ≠ 0``) the predictor is
    ``x̂[k+1|k] = A x̂[k|k] + B u[k] + S (C P C^T + V)^{-1} e[k]`` with the innovation
    ``e[k] = y[k] - C x̂[k|k-1] - D u[k]``: the measurement update ``M`` is unchanged, and
    ``L = A M + S (C P C^T + V)^{-1}``.

    Parameters
    ----------
    model : control.StateSpace
        Discrete plant ``(A, B, C, D)``.
    W : array_like
        Process-noise covariance, ``n × n``, symmetric positive semi-definite (the noise
        enters the state equation directly, ``x[k+1] = A x + B u + w``).
    V : array_like
        Measurement-noise covariance, ``p × p``, symmetric positive definite.
    S : array_like, optional
        Cross-covariance ``E{w v^T}``, ``n × p`` (default zero).

    Returns
    -------
    L : numpy.ndarray
        Predictor gain ``(A P C^T + S)(C P C^T + V)^{-1}`` (eq. (9) of the paper for S = 0).
    M : numpy.ndarray
        Current (filter) gain ``P C^T (C P C^T + V)^{-1}``.
    P : numpy.ndarray
        A priori error covariance, the stabilising solution of
        ``P = A P A^T - (A P C^T + S)(C P C^T + V)^{-1}(A P C^T + S)^T + W``.

    Examples
    --------
    >>> import numpy as np, control
    >>> from cvib.lqg import kalman_gains
    >>> sys = control.ss([[0.9]], [[1.0]], [[1.0]], 0, 0.01)
    >>> L, M, P = kalman_gains(sys, [[1.0]], [[1.0]])
    >>> bool(np.isclose(P.item(), 1 + 0.81 * P.item() / (P.item() + 1)))  # scalar Riccati
    True
    """
    model = _check_discrete("model", model)
    n, p = model.nstates, model.noutputs
    W = check_symmetric_psd("W", W, n)
    V = check_symmetric_psd("V", V, p, definite=True)
    S = _check_cross("S", S, n, p)
    return _kalman(np.asarray(model.A, float), np.asarray(model.C, float), W, V, S)


def _check_cross(name, S, n, p) -> np.ndarray:
    if S is None:
        return np.zeros((n, p))
    S = np.atleast_2d(np.asarray(S, dtype=float))
    if S.shape != (n, p) or not np.all(np.isfinite(S)):
        raise ValueError(f"{name} must be a finite array of shape ({n}, {p}), got {S.shape}")
    return S


def _kalman(A, C, W, V, S):
    try:
        P = scipy.linalg.solve_discrete_are(A.T, C.T, W, V, s=S)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ValueError(
            "the estimator Riccati equation has no stabilising solution: check that (A, C) is "
            f"detectable and that W excites every mode on the unit circle ({exc})"
        ) from None
    Re_inv = np.linalg.inv(C @ P @ C.T + V)
    M = P @ C.T @ Re_inv
    return A @ M + S @ Re_inv, M, P


def output_weighting(model, q: float, w: float) -> tuple[np.ndarray, ...]:
    """The one-knob-each weights ``Q = q CᵀC, R = I, W = w BBᵀ, V = I`` for :func:`design`.

    ``q`` weights the output against the input (large ``q``: cheap control); ``w`` is the
    variance of a noise entering with the input against unit measurement noise (large ``w``:
    a fast estimator that trusts the sensor).

    Parameters
    ----------
    model : control.StateSpace
        Discrete plant ``(A, B, C, D)``.
    q : float
        Output weight, > 0 (per unit input weight), in (input unit / output unit)².
    w : float
        Input-noise variance, > 0 (per unit measurement-noise variance), in
        (output unit / input unit)².

    Returns
    -------
    (Q, R, W, V) : tuple of numpy.ndarray

    Examples
    --------
    >>> import cvib
    >>> m = cvib.book.paper.published_model(0.005)
    >>> d = cvib.lqg.design(m, *cvib.lqg.output_weighting(m, 1.0, 1e4))
    >>> d.estimator
    'current'
    """
    model = _check_discrete("model", model)
    q = check_positive("q", q)
    w = check_positive("w", w)
    B, C = np.asarray(model.B, float), np.asarray(model.C, float)
    return q * C.T @ C, np.eye(B.shape[1]), w * B @ B.T, np.eye(C.shape[0])


def _check_disturbance(disturbance_hz, damping, dt) -> tuple[tuple[float, ...], float]:
    """Validated disturbance frequencies (Hz) and damping ratio."""
    if isinstance(disturbance_hz, str) or not isinstance(
        disturbance_hz, Sequence | np.ndarray | float | int
    ):
        raise TypeError(
            "disturbance_hz must be a frequency in Hz or a sequence of them, "
            f"got {type(disturbance_hz).__name__}"
        )
    try:
        freqs = np.atleast_1d(np.asarray(disturbance_hz, dtype=float))
    except (TypeError, ValueError):
        raise TypeError("disturbance_hz must hold real frequencies in Hz") from None
    if freqs.ndim != 1:
        raise ValueError(f"disturbance_hz must be 1-D, got shape {freqs.shape}")
    nyquist = 0.5 / dt
    for f in freqs:
        if not np.isfinite(f) or f <= 0 or f >= nyquist:
            raise ValueError(
                f"disturbance_hz must hold finite frequencies strictly between 0 and the "
                f"Nyquist frequency {nyquist:g} Hz, got {f:g}"
            )
    if len(np.unique(freqs)) < len(freqs):
        raise ValueError(f"disturbance_hz must not repeat a frequency, got {freqs.tolist()}")
    damping = float(check_in_range("disturbance_damping", damping, 0.0, 1.0))
    if damping >= 1.0:
        raise ValueError(f"disturbance_damping must be below 1, got {damping:g}")
    return tuple(float(f) for f in freqs), damping


def _oscillator(f_hz: float, damping: float, dt: float) -> np.ndarray:
    """State matrix of the sampled oscillator ``s = -ζω ± jω√(1-ζ²)``, ``z = e^{s dt}``."""
    w0 = 2 * np.pi * f_hz
    z = np.exp(complex(-damping * w0, w0 * math.sqrt(1 - damping**2)) * dt)
    r, th = abs(z), np.angle(z)
    return r * np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])


def _estimator_model(model, disturbance_hz, damping):
    """``(A_e, B_e, C_e, D_e)``: the plant with ``m`` oscillators per frequency at its input.

    State ``[x; ξ]``; the disturbance at input ``i`` is ``d_i = Σ_f ξ_{f,i,0}`` (the first
    state of each oscillator), so the plant input is ``u + C_d ξ``.
    """
    A, B, C, D = (np.asarray(x, dtype=float) for x in control.ssdata(model))
    n, m = B.shape
    if not disturbance_hz:
        return A, B, C, D
    dt = float(model.dt)
    blocks = [_oscillator(f, damping, dt) for f in disturbance_hz for _ in range(m)]
    Ad = scipy.linalg.block_diag(*blocks)
    nd = Ad.shape[0]
    Cd = np.zeros((m, nd))
    for j in range(len(blocks)):
        Cd[j % m, 2 * j] = 1.0
    Ae = np.block([[A, B @ Cd], [np.zeros((nd, n)), Ad]])
    Be = np.vstack([B, np.zeros((nd, m))])
    Ce = np.hstack([C, D @ Cd])
    return Ae, Be, Ce, D


def _disturbance_input(n_e, n, m):
    """``C_d``: which estimator states add to the plant input (rows: inputs)."""
    Cd = np.zeros((m, n_e - n))
    for j in range((n_e - n) // 2):
        Cd[j % m, 2 * j] = 1.0
    return Cd


def _default_disturbance_noise(B, W) -> float:
    """The input-noise variance ``w`` that ``W`` represents: ``W = w BBᵀ`` gives ``w``."""
    values = [float(b @ W @ b) / float(b @ b) ** 2 for b in B.T if float(b @ b) > 0]
    return float(np.mean(values)) if values else 0.0


def design(
    model,
    Q,
    R,
    W=None,
    V=None,
    *,
    noise=None,
    integral: bool = False,
    estimator: str = "current",
    disturbance_hz: float | Sequence[float] = (),
    disturbance_damping: float = 0.0,
    disturbance_noise: float | None = None,
) -> LQGDesign:
    """Design a discrete LQG (or, with ``integral=True``, LQI) controller.

    The regulator minimises :math:`J = \\sum_k z^T Q z + u^T R u` with :math:`z = x` (or
    :math:`z = [x; x_i]` with integral action) by :func:`control.dlqr`; the state is estimated
    by the steady Kalman filter for the noise covariances ``W``, ``V`` (and ``S``).

    **Identified noise model.** With ``noise=fit`` (an ``IdentifiedModel`` of
    :func:`cvib.n4sid`), the estimator uses the noise model of the identification:
    ``W = fit.Q``, ``V = fit.R`` and the cross-covariance ``S = fit.S``, so that the
    predictor gain ``L`` equals the identified Kalman gain ``fit.K``. With ``S ≠ 0`` the
    current-form estimator is

    .. math::

        \\begin{aligned}
        \\hat x[k|k] &= \\hat x[k|k-1] + M e[k], \\\\
        \\hat x[k+1|k] &= A \\hat x[k|k] + B u[k] + S (C P C^T + V)^{-1} e[k],
        \\end{aligned}

    with the innovation :math:`e[k] = y[k] - C \\hat x[k|k-1] - D u[k]`, because ``w[k]``
    is correlated with ``v[k]`` but not with ``x[k]``: the measurement update
    ``M = P C^T (C P C^T + V)^{-1}`` is unchanged and the time update adds the part of
    ``w[k]`` that ``e[k]`` predicts. Hence ``L = A M + S (C P C^T + V)^{-1}``.

    **Disturbance model** (``disturbance_hz``). For each frequency ``f`` and each input the
    estimator model gets an oscillator ``ξ[k+1] = A_f ξ[k] + w_ξ[k]`` (``A_f`` a rotation by
    ``2π f dt``, damped by ``disturbance_damping``) whose first state adds to the plant
    input, ``x[k+1] = A x + B (u + C_d ξ)``. The Kalman filter estimates ``ξ`` (its noise
    ``w_ξ`` of variance ``disturbance_noise`` sets how fast, i.e. the notch width). The
    oscillator cannot be moved by ``u``, so ``dlqr`` cannot weight it (the augmented pair is
    not stabilisable); but a disturbance at the input is cancelled exactly by
    ``u = -K_x x̂ - C_d ξ̂`` (the regulator equation ``Π A_f = A Π + B(Γ + C_d)``,
    ``C Π + D(Γ + C_d) = 0`` has the solution ``Π = 0, Γ = -C_d``), so the regulator keeps
    the plant's ``K_x`` and adds ``K_d = C_d``. The controller then has the oscillator's
    poles: with ``disturbance_damping = 0``, ``|S| = 0`` exactly at each ``f`` on every
    plant the loop is stable with (the internal-model principle).

    Parameters
    ----------
    model : control.StateSpace
        Discrete plant (``dt`` > 0, in s) with ``m`` inputs, ``p`` outputs and ``n`` states;
        it must be stabilisable and detectable.
    Q : array_like
        State weight, symmetric positive semi-definite, ``n × n`` or, with integral action,
        ``(n + p) × (n + p)`` (integrator states last). A common choice is
        ``q * C.T @ C`` (output weighting).
    R : array_like or float
        Input weight, ``m × m``, symmetric positive definite.
    W : array_like, optional
        Process-noise covariance, ``n × n``, symmetric positive semi-definite. For noise that
        enters with the input, ``w * B @ B.T``. Required unless ``noise`` is given.
    V : array_like or float, optional
        Measurement-noise covariance, ``p × p``, symmetric positive definite. Required unless
        ``noise`` is given.
    noise : IdentifiedModel, optional
        An identification of ``model`` (``noise.model`` must have its ``A``, ``C``, shapes
        and ``dt``): its ``Q``, ``R``, ``S`` become ``W``, ``V``, ``S``. Not together with
        ``W`` or ``V``.
    integral : bool, optional
        Add integral action as MATLAB's ``lqi`` does for discrete systems:
        ``x_i[k+1] = x_i[k] + dt (r[k] - y[k])``, with ``dt`` the model's sample time.
    estimator : {"current", "predictor"}, optional
        ``"current"`` feeds back ``x̂[k|k]`` (uses ``y[k]``; the controller is biproper);
        ``"predictor"`` feeds back ``x̂[k|k-1]`` of eq. (9) (strictly proper controller).
    disturbance_hz : float or sequence of float, optional
        Frequencies in Hz of a disturbance model at the plant input (default none: plain
        LQG), each strictly between 0 and the Nyquist frequency ``1 / (2 dt)``.
    disturbance_damping : float, optional
        Damping ratio of the disturbance oscillators, in ``[0, 1)``; 0 (default) nulls
        ``|S|`` at ``disturbance_hz`` exactly, a positive value widens and flattens the notch.
    disturbance_noise : float, optional
        Variance per sample of the noise driving each disturbance state, in (input unit)²,
        > 0. Default: the input-noise variance that ``W`` represents, ``bᵀWb / (bᵀb)²`` for
        each column ``b`` of ``B`` (that is ``w`` for ``W = w BBᵀ``).

    Returns
    -------
    LQGDesign
        Gains, Riccati solutions, controller (negative-feedback convention ``u = -C(z) y``)
        and closed loop.

    Raises
    ------
    TypeError
        If ``model`` is not a ``control.StateSpace``, ``noise`` is not an
        ``IdentifiedModel``, or ``W``, ``V`` are missing without ``noise``.
    ValueError
        If ``model`` is continuous, a weight has the wrong shape, is not symmetric, or is
        indefinite; the plant is not stabilisable / not detectable; ``noise`` is given with
        ``W`` or ``V``, or its model does not match ``model``; a disturbance frequency is
        not in ``(0, Nyquist)`` or is a transmission zero of the plant.

    Examples
    --------
    >>> import numpy as np, cvib
    >>> m = cvib.book.paper.published_model(0.005)
    >>> Q, R, W, V = cvib.lqg.output_weighting(m, 1e-3, 1e3)
    >>> d = cvib.lqg.design(m, Q, R, W, V, disturbance_hz=35.0)
    >>> d.disturbance_states, round(float(abs(cvib.lqg.sensitivity(d, [35.0])[0])), 9)
    (slice(4, 6, None), 0.0)
    """
    model = _check_discrete("model", model)
    if not isinstance(integral, bool):
        raise TypeError(f"integral must be a bool, got {type(integral).__name__}")
    estimator = check_choice("estimator", estimator, ESTIMATORS)
    A, B = np.asarray(model.A, float), np.asarray(model.B, float)
    C, D = np.asarray(model.C, float), np.asarray(model.D, float)
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    dt = float(model.dt)
    nz = n + p if integral else n
    Q = _check_q(Q, nz, integral, n, p)
    R = check_symmetric_psd("R", R, m, definite=True)
    W, V, S = _noise_covariances(model, W, V, noise)
    freqs, damping = _check_disturbance(disturbance_hz, disturbance_damping, dt)

    bad = _uncontrollable_modes(A, B)
    if bad:
        raise ValueError(
            f"model is not stabilisable: the mode(s) {_fmt_poles(bad)} on or outside the unit "
            "circle cannot be moved by the input"
        )
    bad = _uncontrollable_modes(A.T, C.T)
    if bad:
        raise ValueError(
            f"model is not detectable: the mode(s) {_fmt_poles(bad)} on or outside the unit "
            "circle are not seen by the output"
        )
    if integral:
        Aa = np.block([[A, np.zeros((n, p))], [-dt * C, np.eye(p)]])
        Ba = np.vstack([B, -dt * D])
        if _uncontrollable_modes(Aa, Ba):
            raise ValueError(
                "model is not stabilisable with integral action: the plant has a transmission "
                "zero at z = 1 (zero DC gain), so the integrator cannot be controlled; use "
                "integral=False"
            )
    else:
        Aa, Ba = A, B

    try:
        Kz, X, _ = control.dlqr(Aa, Ba, Q, R)
    except (np.linalg.LinAlgError, ValueError, control.ControlArgument) as exc:
        raise ValueError(
            "the regulator Riccati equation has no stabilising solution: check that Q "
            f"penalises every mode on the unit circle ({exc})"
        ) from None
    Kz = np.asarray(Kz, dtype=float)

    # Estimator model: the plant, with the disturbance oscillators at its input.
    Ae, _, Ce, _ = _estimator_model(model, freqs, damping)
    n_e = Ae.shape[0]
    if freqs:
        if disturbance_noise is None:
            disturbance_noise = _default_disturbance_noise(B, W)
            if disturbance_noise <= 0:
                raise ValueError(
                    "W puts no noise along B, so disturbance_noise has no default: give "
                    "disturbance_noise > 0"
                )
        disturbance_noise = check_positive("disturbance_noise", disturbance_noise)
        bad = _uncontrollable_modes(Ae.T, Ce.T)
        if bad:
            f_bad = sorted({round(float(abs(np.angle(z))) / (2 * np.pi * dt), 6) for z in bad})
            raise ValueError(
                f"disturbance_hz: the disturbance model at {f_bad} Hz is not observable from "
                "the output (the plant has a transmission zero there): it cannot be estimated"
            )
        W = scipy.linalg.block_diag(W, disturbance_noise * np.eye(n_e - n))
        S = np.vstack([S, np.zeros((n_e - n, p))])
        # Regulator: plant (and integrator) gain, plus the cancellation u = -C_d ξ̂.
        Kd = _disturbance_input(n_e, n, m)
        K = np.hstack([Kz[:, :n], Kd, Kz[:, n:]])
    else:
        disturbance_noise = 0.0
        K = Kz
    L, M, P = _kalman(Ae, Ce, W, V, S)
    return _assemble(
        model,
        Q,
        R,
        W,
        V,
        S,
        K,
        np.asarray(X, dtype=float),
        P,
        L,
        M,
        estimator,
        integral,
        freqs,
        damping,
        float(disturbance_noise),
    )


def _noise_covariances(model, W, V, noise):
    """``(W, V, S)`` from the arguments or from an identified noise model."""
    n, p = model.nstates, model.noutputs
    if noise is None:
        if W is None or V is None:
            missing = " and ".join(name for name, x in (("W", W), ("V", V)) if x is None)
            raise TypeError(f"design() needs {missing}, or noise= (an IdentifiedModel)")
        W = check_symmetric_psd("W", W, n)
        V = check_symmetric_psd("V", V, p, definite=True)
        return W, V, np.zeros((n, p))
    identified = IdentifiedModel
    if not isinstance(noise, identified):
        raise TypeError(
            f"noise must be an IdentifiedModel (from cvib.n4sid), got {type(noise).__name__}"
        )
    if W is not None or V is not None:
        raise ValueError(
            "give either noise= (the identified W = noise.Q, V = noise.R, S = noise.S) or "
            "W and V, not both"
        )
    fit = check_system("noise.model", noise.model, discrete=True)
    dims = (fit.nstates, fit.ninputs, fit.noutputs, float(fit.dt))
    want = (n, model.ninputs, p, float(model.dt))
    if dims[:3] != want[:3] or not math.isclose(dims[3], want[3], rel_tol=1e-9):
        raise ValueError(
            "noise does not match model: noise.model has (n, m, p, dt) = "
            f"({dims[0]}, {dims[1]}, {dims[2]}, {dims[3]:g} s), model has "
            f"({want[0]}, {want[1]}, {want[2]}, {want[3]:g} s)"
        )
    for name in ("A", "C"):
        a, b = np.asarray(getattr(fit, name), float), np.asarray(getattr(model, name), float)
        if not np.allclose(a, b, rtol=1e-9, atol=1e-12 * max(1.0, float(np.max(np.abs(b))))):
            raise ValueError(
                f"noise does not match model: noise.model.{name} differs from model.{name}; "
                "the covariances of noise are in its own state basis, so design on "
                "noise.model (its B, D may be re-estimated)"
            )
    W = check_symmetric_psd("noise.Q", (noise.Q + noise.Q.T) / 2, n)
    V = check_symmetric_psd("noise.R", (noise.R + noise.R.T) / 2, p, definite=True)
    S = _check_cross("noise.S", noise.S, n, p)
    return W, V, S


def _assemble(
    model, Q, R, W, V, S, K, X, P, L, M, estimator, integral, freqs, damping, noise_var
) -> LQGDesign:
    """Controller, closed loop and poles from the gains."""
    A, B = np.asarray(model.A, float), np.asarray(model.B, float)
    C, D = np.asarray(model.C, float), np.asarray(model.D, float)
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    dt = float(model.dt)
    Ae, Be, Ce, De = _estimator_model(model, freqs, damping)
    n_e = Ae.shape[0]
    if integral:
        Aa = np.block([[A, np.zeros((n, p))], [-dt * C, np.eye(p)]])
        Ba = np.vstack([B, -dt * D])
        Kz = np.hstack([K[:, :n], K[:, n_e:]])
    else:
        Aa, Ba, Kz = A, B, K[:, :n]
    Ac, Bc, Cc, Dc = _controller_matrices(Ae, Be, Ce, De, K, L, M, dt, integral, estimator)
    states = [f"xhat[{i}]" for i in range(n)] + [f"dhat[{i}]" for i in range(n_e - n)]
    states += [f"xi[{i}]" for i in range(Ac.shape[0] - n_e)]
    yn = _labels("y", p)
    un = _labels("u", m)
    ctrl_pos = control.ss(Ac, Bc, Cc, Dc, dt, inputs=yn, outputs=un, states=states)
    ctrl_neg = control.ss(Ac, Bc, -Cc, -Dc, dt, inputs=yn, outputs=un, states=states)
    closed = _close(model, ctrl_pos, integral)
    return LQGDesign(
        model=model,
        Q=Q,
        R=R,
        W=W,
        V=V,
        S=S,
        K=K,
        X=X,
        P=P,
        L=L,
        M=M,
        estimator=estimator,
        integral=integral,
        disturbance_hz=tuple(freqs),
        disturbance_damping=float(damping),
        disturbance_noise=float(noise_var),
        controller=ctrl_neg,
        controller_positive=ctrl_pos,
        closed_loop=closed,
        regulator_poles=np.linalg.eigvals(Aa - Ba @ Kz),
        estimator_poles=np.linalg.eigvals(Ae - L @ Ce),
    )


def _labels(name: str, count: int) -> list[str]:
    return [f"{name}[{i}]" for i in range(count)] if count > 1 else [name]


def _check_q(Q, nz, integral, n, p) -> np.ndarray:
    """Check the state weight, with a hint when its size is for the other ``integral``."""
    shape = check_square("Q", Q).shape
    if shape != (nz, nz):
        hint = ""
        if integral and shape == (n, n):
            hint = f": with integral=True, Q also weights the {p} integrator state(s)"
        elif not integral and shape == (n + p, n + p):
            hint = ": a Q of this size is for integral=True"
        raise ValueError(f"Q must have shape ({nz}, {nz}), got {shape}{hint}")
    return check_symmetric_psd("Q", Q, nz)


def _controller_matrices(A, B, C, D, K, L, M, dt, integral, estimator):
    """Controller ``(Ac, Bc, Cc, Dc)`` from y to u in the positive form ``u = Cc ξ + Dc y``.

    ``(A, B, C, D)`` is the estimator model (state ``x̂``, ``n_e`` states), ``K`` the gain
    on ``[x̂; x_i]``. Both forms share the time update
    ``x̂[k+1|k] = A x̂[k|k-1] + B u + L e`` with ``e = y - C x̂[k|k-1] - D u``; they differ
    in the state fed back: ``x̂[k|k-1]`` (predictor) or ``x̂[k|k] = x̂[k|k-1] + M e``
    (current).
    """
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    Kx, Ki = K[:, :n], K[:, n:]
    if estimator == "predictor":
        # u = -Kx x̂p - Ki xi
        Fx, Fi, Fy = -Kx, -Ki, np.zeros((m, p))
    else:
        # u = -Kx (x̂p + M (y - C x̂p - D u)) - Ki xi, solved for u
        E = np.linalg.inv(np.eye(m) - Kx @ M @ D)
        Fx, Fi, Fy = -E @ Kx @ (np.eye(n) - M @ C), -E @ Ki, -E @ Kx @ M
    Ax, By, Bu = A - L @ C, L, B - L @ D
    if integral:
        Ac = np.block([[Ax + Bu @ Fx, Bu @ Fi], [np.zeros((p, n)), np.eye(p)]])
        Bc = np.vstack([By + Bu @ Fy, -dt * np.eye(p)])
        Cc = np.hstack([Fx, Fi])
    else:
        Ac, Bc, Cc = Ax + Bu @ Fx, By + Bu @ Fy, Fx
    return Ac, Bc, Cc, Fy


def _connect(blocks, feed, inputs, outputs, dt) -> control.StateSpace:
    """Blocks closed by a static interconnection, as :func:`control.connect` does.

    The blocks are appended (:func:`control.append`; state: theirs, in order) and closed by
    :func:`control.feedback` with the static positive feedback ``feed``: block inputs
    ``u_b = e + feed y_b``. Returned: the map from the external inputs ``e[inputs]`` to
    ``outputs @ y_b``. (``control.interconnect`` resolves algebraic loops by iteration and
    fails on a biproper controller with a biproper plant; ``feedback`` solves them.)
    """
    sys = control.append(*blocks)
    closed = control.feedback(sys, control.ss([], [], [], feed), sign=1)
    A, B, C, D = (np.asarray(x, dtype=float) for x in control.ssdata(closed))
    outputs = np.asarray(outputs, dtype=float)
    return control.ss(A, B[:, inputs], outputs @ C, outputs @ D[:, inputs], dt)


def _close(model, ctrl_pos, integral) -> control.StateSpace:
    """Plant and controller (positive form) connected: inputs d_u, d_y[, r]; outputs y, u.

    Blocks: the plant (input ``u + d_u``), the controller (input ``y``, and ``r`` with
    integral action: ``x_i += dt (r - y)``) and a unit gain carrying ``d_y`` to
    ``y = y_plant + d_y``.
    """
    m, p = model.ninputs, model.noutputs
    dt = float(model.dt)
    Ac, Bc, Cc, Dc = (np.asarray(x, dtype=float) for x in control.ssdata(ctrl_pos))
    nr = p if integral else 0
    if integral:
        Br = np.zeros((Ac.shape[0], p))
        Br[-p:] = dt * np.eye(p)
        Bc, Dc = np.hstack([Bc, Br]), np.hstack([Dc, np.zeros((m, p))])
    ctrl = control.ss(Ac, Bc, Cc, Dc, dt)
    unit = control.ss([], [], [], np.eye(p), dt)
    # block inputs [u_p (m); y_c (p), r (nr); d_y (p)], outputs [y_p (p); u (m); d_y (p)]
    I_m, I_p = np.eye(m), np.eye(p)
    feed = np.zeros((m + p + nr + p, p + m + p))
    feed[:m, p : p + m] = I_m  # u_p <- u
    feed[m : m + p, :p] = I_p  # y_c <- y_p
    feed[m : m + p, p + m :] = I_p  # y_c <- d_y
    ext = list(range(m)) + list(range(m + p + nr, m + p + nr + p)) + list(range(m + p, m + p + nr))
    out = np.zeros((p + m, p + m + p))
    out[:p, :p], out[:p, p + m :], out[p:, p : p + m] = I_p, I_p, I_m  # y = y_p + d_y; u
    closed = _connect([model, ctrl, unit], feed, ext, out, dt)
    inputs = _labels("d_u", m) + _labels("d_y", p) + (_labels("r", p) if integral else [])
    return control.ss(
        *control.ssdata(closed), dt, inputs=inputs, outputs=_labels("y", p) + _labels("u", m)
    )


# --------------------------------------------------------------------------- frequency domain
def _loop_plant(design: LQGDesign, plant):
    if not isinstance(design, LQGDesign):
        raise TypeError(f"design must be an LQGDesign, got {type(design).__name__}")
    if plant is None:
        plant = design.model
    plant = _check_discrete("plant", plant, siso=True)
    if design.controller.ninputs != 1 or design.controller.noutputs != 1:
        raise ValueError("the loop analysis is for single-input single-output designs only")
    if not math.isclose(float(plant.dt), design.dt, rel_tol=1e-9):
        raise ValueError(
            f"plant must have the design's sample time {design.dt:g} s, got {float(plant.dt):g} s"
        )
    return plant


@_docs()
def loop_gain(design: LQGDesign, f_hz, *, plant=None) -> np.ndarray:
    """Loop gain ``P(z) C(z)`` (negative feedback ``u = -C y``) at the frequencies ``f_hz``.

    Parameters
    ----------
    %(design)s
    %(f_hz)s
    %(plant)s

    Returns
    -------
    %(complex_response)s

    Examples
    --------
    >>> import numpy as np, cvib
    >>> m = cvib.book.paper.published_model(0.005)
    >>> d = cvib.lqg.design(m, *cvib.lqg.output_weighting(m, 1.0, 1e4))
    >>> L = cvib.lqg.loop_gain(d, [10.0, 35.0])
    >>> bool(np.allclose(1 / (1 + L), cvib.lqg.sensitivity(d, [10.0, 35.0])))
    True
    """
    plant = _loop_plant(design, plant)
    f = np.atleast_1d(np.asarray(f_hz, dtype=float))
    if f.ndim != 1:
        raise ValueError(f"f_hz must be a 1-D array of frequencies in Hz, got shape {f.shape}")
    return frequency_response(plant, f) * frequency_response(design.controller, f)


@_docs()
def sensitivity(design: LQGDesign, f_hz, *, plant=None) -> np.ndarray:
    """Sensitivity ``S = 1 / (1 + P C)`` at the frequencies ``f_hz``.

    ``|S(f)|`` is the ratio of closed- to open-loop steady amplitude of a sinusoidal
    disturbance of frequency ``f`` at the sensor, whatever route it takes to the sensor
    (plant input, output, or a separate exciter).

    Parameters
    ----------
    %(design)s
    %(f_hz)s
    %(plant)s

    Returns
    -------
    %(complex_response)s

    Examples
    --------
    >>> import numpy as np, cvib
    >>> m = cvib.book.paper.published_model(0.005)
    >>> d = cvib.lqg.design(m, *cvib.lqg.output_weighting(m, 0.1, 1e8), estimator="predictor")
    >>> np.round(np.abs(cvib.lqg.sensitivity(d, [35.0, 50.0])), 3)
    array([0.265, 1.639])
    """
    with np.errstate(invalid="ignore"):
        lg = loop_gain(design, f_hz, plant=plant)
    # an undamped disturbance model makes P C infinite at its frequency: there S = 0
    finite = np.isfinite(lg)
    return np.where(finite, 1.0 / (1.0 + np.where(finite, lg, 0.0)), 0.0)


@_docs()
def complementary_sensitivity(design: LQGDesign, f_hz, *, plant=None) -> np.ndarray:
    """Complementary sensitivity ``T = P C / (1 + P C)`` at ``f_hz``; ``S + T = 1``.

    Parameters
    ----------
    %(design)s
    %(f_hz)s
    %(plant)s

    Returns
    -------
    %(complex_response)s

    Examples
    --------
    >>> import numpy as np, cvib
    >>> m = cvib.book.paper.published_model(0.005)
    >>> d = cvib.lqg.design(m, *cvib.lqg.output_weighting(m, 1.0, 1e4))
    >>> f = [5.0, 35.0, 80.0]
    >>> S, T = cvib.lqg.sensitivity(d, f), cvib.lqg.complementary_sensitivity(d, f)
    >>> bool(np.allclose(S + T, 1.0))
    True
    """
    return 1.0 - sensitivity(design, f_hz, plant=plant)


def _nyquist(design) -> float:
    return 0.5 / design.dt


def _grid(design, n_points):
    n_points = check_integer("n_points", n_points, minimum=16)
    return np.linspace(0.0, _nyquist(design), n_points)


def _refine_crossing(design, plant, f_lo, f_hi):
    def g(f):
        return abs(sensitivity(design, [f], plant=plant)[0]) - 1.0

    return float(scipy.optimize.brentq(g, f_lo, f_hi, xtol=1e-9))


@_docs(n_points=4001)
def suppression_band(
    design: LQGDesign, *, plant=None, f_ref: float | None = None, n_points: int = 4001
) -> tuple[float, float]:
    """Edges (Hz) of the band around ``f_ref`` (default: the deepest notch) where ``|S| < 1``.

    Starting from ``f_ref``, or from the frequency where ``|S|`` is smallest, the band extends
    down and up to where ``|S|`` reaches 1 (crossings refined by root finding on a grid of
    ``n_points`` from 0 to Nyquist). An edge is 0 or the Nyquist frequency if ``|S|`` stays
    below 1 there. If ``|S(f_ref)| >= 1`` there is no band: a warning, and ``(f_ref, f_ref)``.

    Parameters
    ----------
    %(design)s
    %(plant)s
    f_ref : float, optional
        Frequency in Hz inside the band of interest, e.g. the first natural frequency
        (default: the frequency of the smallest ``|S|`` on the grid).
    %(n_points)s

    Returns
    -------
    (f_low, f_high) : tuple of float
        Hz. ``f_high`` is :func:`band_edge`.

    Examples
    --------
    >>> import cvib
    >>> m = cvib.book.paper.published_model(0.005)
    >>> d = cvib.lqg.design(m, *cvib.lqg.output_weighting(m, 0.1, 1e8), estimator="predictor")
    >>> [round(f, 1) for f in cvib.lqg.suppression_band(d, f_ref=32.8)]
    [22.3, 39.9]
    """
    plant = _loop_plant(design, plant)
    f = _grid(design, n_points)
    if f_ref is not None:
        f_ref = check_in_range("f_ref", f_ref, 0.0, _nyquist(design))
        f = np.unique(np.append(f, f_ref))
    mag = np.abs(sensitivity(design, f, plant=plant))
    i0 = int(np.argmin(mag)) if f_ref is None else int(np.searchsorted(f, f_ref))
    if mag[i0] >= 1.0:
        where = "nowhere" if f_ref is None else f"not at f_ref = {f_ref:g} Hz"
        warnings.warn(f"|S| is {where} below 1: no suppression band", stacklevel=2)
        return float(f[i0]), float(f[i0])
    above = mag >= 1.0
    hi = np.nonzero(above[i0:])[0]
    f_high = (
        _refine_crossing(design, plant, f[i0 + hi[0] - 1], f[i0 + hi[0]])
        if hi.size
        else float(f[-1])
    )
    lo = np.nonzero(above[: i0 + 1])[0]
    f_low = _refine_crossing(design, plant, f[lo[-1]], f[lo[-1] + 1]) if lo.size else 0.0
    return f_low, f_high


@_docs(n_points=4001)
def band_edge(
    design: LQGDesign, *, plant=None, f_ref: float | None = None, n_points: int = 4001
) -> float:
    """Upper edge of the suppression band, in Hz: where ``|S|`` first rises above 1.

    Searched upwards from ``f_ref`` (default: the deepest notch of ``|S|``); the paper's
    38.7 Hz is such an edge above the first mode. See :func:`suppression_band` for both edges.

    Parameters
    ----------
    %(design)s
    %(plant)s
    f_ref : float, optional
        Frequency in Hz inside the band (default: the deepest notch of ``|S|``).
    %(n_points)s

    Returns
    -------
    float
        Hz.

    Examples
    --------
    >>> import cvib
    >>> m = cvib.book.paper.published_model(0.005)
    >>> d = cvib.lqg.design(m, *cvib.lqg.output_weighting(m, 0.1, 1e8), estimator="predictor")
    >>> round(cvib.lqg.band_edge(d, f_ref=32.8), 1)
    39.9
    """
    return suppression_band(design, plant=plant, f_ref=f_ref, n_points=n_points)[1]


@dataclass(frozen=True)
class Margins:
    """Stability margins of the loop ``P C`` (negative feedback).

    Attributes
    ----------
    gain_margin : float
        Factor (not dB) by which the loop gain may grow before instability (inf if none).
    phase_margin : float
        Degrees: ``arg L + 180°`` at the gain crossover, wrapped to ``[-180°, 180°)`` (inf if
        the loop gain never crosses 1). Its magnitude is the phase change that brings the
        Nyquist curve to -1; the sign says whether a lag (positive) or a lead (negative)
        does. A negative value does not by itself mean an unstable loop when the loop gain
        crosses 1 several times.
    gain_crossover_hz, phase_crossover_hz : float
        Frequencies of ``|PC| = 1`` and ``arg PC = -180°``, Hz (NaN if absent).
    peak_sensitivity : float
        ``max |S|``; its inverse is the modulus (disk) margin, the least distance of the
        Nyquist curve from -1.
    peak_sensitivity_hz : float
        Frequency of ``max |S|``, Hz.
    """

    gain_margin: float
    phase_margin: float
    gain_crossover_hz: float
    phase_crossover_hz: float
    peak_sensitivity: float
    peak_sensitivity_hz: float


def _closed_loop_radius(design, plant) -> float:
    """Spectral radius of ``plant`` in negative feedback with the controller."""
    return float(np.max(np.abs(control.feedback(plant, design.controller).poles())))


def _roots(fun, f, g) -> list[float]:
    """Zeros of ``fun`` between grid points ``f`` where its samples ``g`` change sign."""
    out = [float(x) for x in f[g == 0]]
    for i in np.nonzero(np.sign(g[:-1]) * np.sign(g[1:]) < 0)[0]:
        out.append(float(scipy.optimize.brentq(fun, f[i], f[i + 1], xtol=1e-12, rtol=1e-14)))
    return out


@_docs(n_points=8001)
def margins(design: LQGDesign, *, plant=None, n_points: int = 8001) -> Margins:
    """Gain, phase and modulus margins of the loop, frequencies in Hz.

    Computed on the loop gain ``L = P C`` in Hz (:func:`cvib._lti.frequency_response`, no
    transfer-function polynomials): the crossovers are located on a grid of ``n_points``
    frequencies from 0 to Nyquist and refined by root finding. The conventions are those
    of :func:`control.stability_margins`: the phase crossovers are where ``L`` is real and
    negative (0 Hz and Nyquist included, where ``L`` is real), and the gain margin
    ``1 / |L|`` reported is the one closest to 1 (a value below 1 is a gain *reduction*
    margin); the phase margin ``arg L + 180°`` (wrapped to ``(-180°, 180°]``) is the
    smallest in magnitude over the gain crossovers ``|L| = 1``. An undamped disturbance
    model makes ``|L|`` infinite at its frequency; that is no crossover.

    Parameters
    ----------
    %(design)s
    %(plant)s
    %(n_points)s

    Returns
    -------
    Margins

    Examples
    --------
    >>> import cvib
    >>> m = cvib.book.paper.published_model(0.005)
    >>> d = cvib.lqg.design(m, *cvib.lqg.output_weighting(m, 0.1, 1e8), estimator="predictor")
    >>> mg = cvib.lqg.margins(d)
    >>> round(mg.gain_margin, 2), round(mg.phase_margin), round(mg.peak_sensitivity, 2)
    (1.72, 42, 2.39)
    """
    plant = _loop_plant(design, plant)
    f = _grid(design, n_points)
    with np.errstate(invalid="ignore"):
        lg = loop_gain(design, f, plant=plant)

    def at(x):
        return complex(loop_gain(design, [x], plant=plant)[0])

    with np.errstate(invalid="ignore"):
        f_gc = _roots(lambda x: abs(at(x)) - 1.0, f, np.abs(lg) - 1.0)
        f_pc = _roots(lambda x: at(x).imag, f[1:-1], lg.imag[1:-1])
    f_pc += [float(f[k]) for k in (0, -1) if lg[k].real < 0]  # L is real at 0 and Nyquist
    f_pc = [x for x in f_pc if np.isfinite(at(x)) and at(x).real < 0]
    f_pc = [x for x in f_pc if abs(at(x).imag) <= 1e-6 * abs(at(x))]  # not a pole of L
    gm, f_gm = math.inf, math.nan
    if f_pc:
        with np.errstate(divide="ignore"):
            gms = np.array([1.0 / abs(at(x)) for x in f_pc])
        k = int(np.argmin(np.abs(np.log(gms))))
        gm, f_gm = float(gms[k]), float(f_pc[k])
    pm, f_pm = math.inf, math.nan
    if f_gc:
        pms = np.array([np.remainder(np.degrees(np.angle(at(x))), 360.0) - 180.0 for x in f_gc])
        k = int(np.argmin(np.abs(pms)))
        pm, f_pm = float(pms[k]), float(f_gc[k])
    mag = np.abs(sensitivity(design, f, plant=plant))
    i = int(np.argmax(mag))
    return Margins(
        gain_margin=gm,
        phase_margin=pm,
        gain_crossover_hz=f_pm,
        phase_crossover_hz=f_gm,
        peak_sensitivity=float(mag[i]),
        peak_sensitivity_hz=float(f[i]),
    )


@_docs(n_points=20001)
def bode_integral(design: LQGDesign, *, plant=None, n_points: int = 20001) -> tuple[float, float]:
    """Both sides of the discrete Bode sensitivity integral (Sung and Hara, 1988).

    For a stable closed loop,

    .. math::

        \\frac{1}{\\pi} \\int_0^{\\pi} \\ln |S(e^{j\\theta})| \\, d\\theta
        = \\sum_i \\ln |p_i| + \\ln |S(\\infty)|,

    the sum over the poles ``p_i`` of the loop gain ``P C`` outside the unit circle and
    ``S(∞) = 1 / (1 + P(∞) C(∞))`` (1 for a strictly proper plant). In Hz,
    ``∫_0^{f_N} ln|S| df = f_N × (left side)``, with ``f_N`` the Nyquist frequency.

    An undamped disturbance model makes ``S`` vanish at ``θ₀ = 2π f dt``: ``ln|S|`` has an
    integrable singularity there, which the trapezoidal rule would miss. It is taken out
    exactly: ``ln|S| = ln|S / q| + ln|q|`` with ``q(z) = z² − 2 cos θ₀ z + 1`` (zeros at
    ``e^{±jθ₀}``), and ``∫_0^π ln|q(e^{jθ})| dθ = 0`` (Jensen's formula), so only the
    smooth ``ln|S / q|`` is integrated numerically.

    Parameters
    ----------
    %(design)s
    %(plant)s
    n_points : int, optional
        Number of frequencies in the grid from 0 to Nyquist (trapezoidal rule; default
        20001).

    Returns
    -------
    (integral, prediction) : tuple of float
        The left side computed by the trapezoidal rule on ``n_points`` frequencies, and the
        right side from the poles. Both dimensionless (the ``1/π`` form).

    Raises
    ------
    ValueError
        If the closed loop with ``plant`` is unstable.

    Examples
    --------
    >>> import cvib
    >>> m = cvib.book.paper.published_model(0.005)
    >>> d = cvib.lqg.design(m, *cvib.lqg.output_weighting(m, 0.1, 1e8), estimator="predictor")
    >>> lhs, rhs = cvib.lqg.bode_integral(d)
    >>> f"{lhs:.1e} {rhs:.1e}"
    '9.7e-05 9.7e-05'
    """
    plant = _loop_plant(design, plant)
    if _closed_loop_radius(design, plant) >= 1.0:
        raise ValueError("the closed loop with this plant is unstable: the integral does not hold")
    f = _grid(design, n_points)
    theta = 2 * np.pi * f * design.dt
    z = np.exp(1j * theta)
    with np.errstate(divide="ignore"):
        s = np.abs(sensitivity(design, f, plant=plant))
    ln_q = np.zeros_like(theta)
    if design.disturbance_damping == 0.0:  # (errstate: a grid point may sit on the notch)
        for f0 in design.disturbance_hz:
            with np.errstate(divide="ignore"):
                ln_q += np.log(np.abs(z**2 - 2 * np.cos(2 * np.pi * f0 * design.dt) * z + 1))
    with np.errstate(divide="ignore", invalid="ignore"):
        smooth = np.log(s) - ln_q
    # at a grid point on a notch both logs are -inf: take the limit from the neighbours
    bad = ~np.isfinite(smooth)
    if np.any(bad):
        smooth[bad] = np.interp(theta[bad], theta[~bad], smooth[~bad])
    lhs = float(np.trapezoid(smooth, theta) / np.pi)
    poles = np.concatenate([np.linalg.eigvals(plant.A), np.linalg.eigvals(design.controller.A)])
    unstable = poles[np.abs(poles) > 1.0 + 1e-12]
    d_inf = float(np.asarray(plant.D)[0, 0] * np.asarray(design.controller.D)[0, 0])
    rhs = float(np.sum(np.log(np.abs(unstable))) - np.log(abs(1.0 + d_inf)))
    return lhs, rhs


# --------------------------------------------------------------------------- time domain
@dataclass(frozen=True)
class SuppressionResult:
    """Steady response to a sinusoidal disturbance, open and closed loop (:func:`suppression`).

    Attributes
    ----------
    f_hz : float
        Disturbance frequency, Hz.
    t : numpy.ndarray
        Time, s (from 0).
    y_open, y_closed : numpy.ndarray
        Sensor output without and with the controller (model units, µm for the beam).
    u_closed : numpy.ndarray
        Control input of the closed loop (model units, V for the beam).
    open_amplitude, closed_amplitude : float
        Steady amplitudes (least-squares sinusoid fit over the last ``n_measure`` samples).
    settle_samples : int
        Index of the first sample used for the fit.
    """

    f_hz: float
    t: np.ndarray = field(repr=False)
    y_open: np.ndarray = field(repr=False)
    y_closed: np.ndarray = field(repr=False)
    u_closed: np.ndarray = field(repr=False)
    open_amplitude: float
    closed_amplitude: float
    settle_samples: int

    @property
    def ratio(self) -> float:
        """Closed over open steady amplitude (equals ``|S(f)|`` in steady state)."""
        return self.closed_amplitude / self.open_amplitude

    @property
    def percent(self) -> float:
        """Suppression percentage ``100 (1 - ratio)`` (negative: amplification)."""
        return 100.0 * (1.0 - self.ratio)


def _amplitude(t, y, f_hz):
    X = np.column_stack([np.sin(2 * np.pi * f_hz * t), np.cos(2 * np.pi * f_hz * t)])
    coef, *_ = np.linalg.lstsq(X, y, rcond=None)
    return float(np.hypot(*coef))


def suppression(
    design: LQGDesign,
    f_hz: float,
    amplitude: float,
    *,
    plant=None,
    disturbance="output",
    duration: float | None = None,
    n_measure: int | None = None,
) -> SuppressionResult:
    """Open- and closed-loop steady amplitude of a sinusoidal disturbance, by simulation.

    The disturbance is scaled so that its **open-loop** amplitude at the sensor is
    ``amplitude`` (the paper's "±20 µm" is read this way). The closed loop (connected by
    :func:`control.interconnect`) is simulated from rest for ``duration`` s
    (:func:`cvib._lti.simulate`); the steady amplitude is fitted over the last
    ``n_measure`` samples. In steady state ``closed / open = |S(f)|``.

    Parameters
    ----------
    design : LQGDesign
        The controller (SISO).
    f_hz : float
        Disturbance frequency, Hz, strictly between 0 and the Nyquist frequency.
    amplitude : float
        Open-loop amplitude at the sensor (µm for the beam), > 0.
    plant : control.StateSpace, optional
        SISO plant from the control input to the sensor, same ``dt`` (default: the design
        model). Use it to run the controller on the true beam.
    disturbance : {"output", "input"} or control.StateSpace, optional
        Where the disturbance enters: ``"output"`` adds it to the sensor signal, ``"input"``
        to the plant input (as ``d_u``), or a SISO system ``G_d`` (same ``dt``) from the
        disturbance to the sensor, e.g. the beam's exciter-patch channel.
    duration : float, optional
        Simulated time in s. Default: long enough for the slowest closed-loop pole to decay
        by 10⁻⁶, plus the measuring window (at most 10⁶ samples).
    n_measure : int, optional
        Samples in the fitting window (default: 20 periods, at least 200 samples).

    Returns
    -------
    SuppressionResult

    Examples
    --------
    >>> import cvib
    >>> m = cvib.book.paper.published_model(0.005)
    >>> d = cvib.lqg.design(m, *cvib.lqg.output_weighting(m, 0.1, 1e8), estimator="predictor")
    >>> r = cvib.lqg.suppression(d, 35.0, 20.0, disturbance="input")
    >>> round(r.open_amplitude, 6), round(r.percent)
    (20.0, 74)
    """
    plant = _loop_plant(design, plant)
    nyq = _nyquist(design)
    f_hz = check_positive("f_hz", f_hz)
    if f_hz >= nyq:
        raise ValueError(f"f_hz must be below the Nyquist frequency {nyq:g} Hz, got {f_hz:g}")
    amplitude = check_positive("amplitude", amplitude)
    dt = design.dt
    if isinstance(disturbance, str):
        route = check_choice("disturbance", disturbance, ("output", "input"))
        gd = plant if route == "input" else control.ss([], [], [], [[1.0]], dt)
    else:
        gd = check_system("disturbance", disturbance, discrete=True, siso=True)
        if not math.isclose(float(gd.dt), dt, rel_tol=1e-9):
            raise ValueError(f"disturbance must have the sample time {dt:g} s")
    g_f = abs(frequency_response(gd, f_hz))
    if g_f == 0:
        raise ValueError(f"the disturbance path has zero gain at {f_hz:g} Hz")

    # The loop: y = G_d d + P u, u = C₊ y (positive form of the controller).
    # Blocks: plant (input u), disturbance path (input d), controller (input y).
    feed = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 0.0], [1.0, 1.0, 0.0]])
    out = np.array([[1.0, 1.0, 0.0], [0.0, 0.0, 1.0]])  # y = y_p + y_d; u
    loop = _connect([plant, gd, design.controller_positive], feed, [1], out, dt)
    rho = float(np.max(np.abs(np.linalg.eigvals(loop.A)))) if loop.nstates else 0.0
    if rho >= 1.0:
        raise ValueError(
            f"the closed loop is unstable (spectral radius {rho:.4g}): no steady amplitude"
        )
    period = 1.0 / f_hz
    if n_measure is None:
        n_measure = max(200, math.ceil(20 * period / dt))
    n_measure = check_integer("n_measure", n_measure, minimum=10)
    if duration is None:
        n_settle = math.ceil(math.log(1e-6) / math.log(max(rho, 1e-12)))
        n_total = min(n_settle + n_measure, 10**6)
    else:
        n_total = round(check_positive("duration", duration) / dt)
    if n_total <= n_measure:
        raise ValueError(f"duration must exceed n_measure samples ({n_measure * dt:g} s)")
    t = np.arange(n_total) * dt
    d = (amplitude / g_f) * np.sin(2 * np.pi * f_hz * t)
    yu = simulate(control.ss(*control.ssdata(loop), dt), d)
    y_ol = simulate(control.ss(*control.ssdata(gd), dt), d)[:, 0]
    k0 = n_total - n_measure
    win = slice(k0, n_total)
    return SuppressionResult(
        f_hz=f_hz,
        t=t,
        y_open=y_ol,
        y_closed=yu[:, 0],
        u_closed=yu[:, 1],
        open_amplitude=_amplitude(t[win], y_ol[win], f_hz),
        closed_amplitude=_amplitude(t[win], yu[win, 0], f_hz),
        settle_samples=k0,
    )
