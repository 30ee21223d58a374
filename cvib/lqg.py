r"""Discrete LQG (and LQI) design as a linear controller.

python-control has ``dlqr`` and ``dlqe`` but no ``lqg``/``lqi``, its ``dlqe`` returns only the
*predictor* gain, and its estimator block carries covariance states (it is nonlinear), so an
LQG loop assembled from it has no frequency response. This module builds the observer-based
controller explicitly as a linear :class:`control.StateSpace`, and the closed loop by
appending plant and controller (:func:`control.append`) and closing them with a static
feedback (:func:`control.feedback`), which solves the algebraic loop of a biproper
controller on a biproper plant. The loop is analysed (sensitivity, margins, suppression) by
:mod:`cvib.loop`.

The plant (discrete, sample time ``dt`` in s) and the noise model are

.. math::

    x[k+1] = A x[k] + B u[k] + w[k], \qquad y[k] = C x[k] + D u[k] + v[k],

with :math:`E\{w w^T\} = Q_N`, :math:`E\{v v^T\} = R_N` and :math:`E\{w v^T\} = N_N` (zero
unless the noise model of an identification is used, ``design(..., noise=fit)``).

Names
-----
python-control's names, as in :func:`control.dlqr` and :func:`control.dlqe`: ``K`` is the
**regulator gain** and ``Q``, ``R`` are the LQ **weights**; ``L`` (predictor) and ``M``
(current, filter) are the **Kalman gains** and ``QN``, ``RN``, ``NN`` the process,
measurement and cross **noise covariances** (``dlqe(sys, QN, RN, NN)``).
:class:`cvib.subspace.IdentifiedModel` uses the same names, so with ``noise=fit`` the
design takes ``QN = fit.QN``, ``RN = fit.RN``, ``NN = fit.NN`` and then ``L = fit.L``.
The older names ``W``, ``V``, ``S`` of the noise covariances (``design(..., W=, V=)``,
``kalman_gains(..., W=, V=, S=)``, ``LQGDesign.W``, ``.V``, ``.S``) still work for one
release, with a ``DeprecationWarning``.
``estimator`` (``"current"`` or ``"predictor"``) is the form of the Kalman *filter* in the
controller, not an identification estimator (the ``estimator`` of :func:`cvib.n4sid`).

Sign convention
---------------
**Negative feedback**: :attr:`LQGDesign.controller` is :math:`F(z)` with
:math:`u = -F(z)\,y` (the book's notation: :math:`G` the plant, :math:`F` the controller),
so that the loop gain is :math:`G F`, the output sensitivity is :math:`S = (I + G F)^{-1}`
and :math:`T = G F (I + G F)^{-1}`. MATLAB's ``lqg`` returns the controller for *positive*
feedback, i.e. :math:`-F(z)`; :attr:`LQGDesign.controller_positive` is that form.

Disturbance model
-----------------
``design(..., disturbance_hz=(35.0,))`` adds, for each frequency, an undamped oscillator
whose output adds to the plant input (the internal-model principle): the Kalman filter
estimates the disturbance, the regulator subtracts the estimate, and the controller has
poles at :math:`e^{\pm j 2\pi f dt}`, so that :math:`S = 0` there on any plant the loop is
stable with.

Examples
--------
A four-state beam model identified at 200 Hz (input: exciter voltage, output: sensor):

>>> import numpy as np, control, cvib
>>> A = [[0.4933, -0.8513, 0.0474, -0.0366], [0.8514, 0.5098, 0.0324, -0.0139],
...      [-0.1372, 0.0714, 0.3828, 0.3508], [0.0797, -0.0527, 0.0799, 0.8603]]
>>> B = [[-0.0061], [-0.0034], [-0.0288], [0.0157]]
>>> plant = control.ss(A, B, [[313.457, -221.691, -53.6114, -4.8011]], 0.0, 0.005)  # 200 Hz
>>> C, B = plant.C, plant.B
>>> d = cvib.lqg.design(plant, 1e-3 * C.T @ C, 1.0, 1e3 * B @ B.T, 1.0)
>>> bool(np.all(np.abs(d.closed_loop_poles) < 1))
True
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import control
import numpy as np
import scipy.linalg

from ._lti import _check_discrete, _connect, check_delay, check_system, with_input_delay
from ._validate import (
    check_choice,
    check_in_range,
    check_positive,
    check_square,
    check_symmetric_psd,
    counted,
    noun,
    renamed,
)
from .subspace import IdentifiedModel

__all__ = ["LQGDesign", "design", "kalman_gains", "output_weighting"]

ESTIMATORS = ("current", "predictor")

#: Relative tolerance of the PBH rank tests for stabilisability and detectability.
_PBH_RTOL = 1e-9


# --------------------------------------------------------------------------- validation
def _uncontrollable_modes(A, B, threshold=1.0):
    """Eigenvalues with ``|λ| >= threshold`` that fail the PBH rank test ``[A - λI, B]``."""
    n = A.shape[0]
    # a diagonal similarity (powers of two, exact) first: in a badly scaled basis (a
    # sampled transfer function's states can differ by 10⁷) the rank test's tolerance
    # would flag modes that are well controllable
    _, (scale, _) = scipy.linalg.matrix_balance(A, permute=False, separate=True)
    A, B = A * scale[None, :] / scale[:, None], B / scale[:, None]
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

    Names as in python-control (module docstring): ``K``, ``Q``, ``R`` are the regulator's
    gain and weights, ``L`` and ``M`` the Kalman gains, ``QN``, ``RN``, ``NN`` the noise
    covariances, the names :class:`cvib.subspace.IdentifiedModel` uses too. The old names
    ``W``, ``V``, ``S`` of the covariances still read, with a ``DeprecationWarning``.

    The controller estimates the state of the *estimator model*: the plant, followed (with
    ``disturbance_hz``) by two states per frequency and input, an oscillator whose first
    state adds to the plant input (:attr:`disturbance_states` says where they are), and
    (with integral action) the integrator states last.

    Attributes
    ----------
    model : control.StateSpace
        The plant the controller was designed for (inputs ``u``, outputs ``y``), without
        the computation delay.
    delay_samples : int or float
        The computation delay, in samples, the controller was designed for: the command
        it computes from ``y[k]`` reaches the plant at ``t[k + delay_samples]`` (a float
        for a fractional delay, :func:`cvib._lti.with_input_delay`). The
        regulator and the Kalman filter act on :attr:`design_model`, the plant preceded
        by this delay (its shift-register states after the plant's), and every loop
        function of :mod:`cvib.loop` closes the loop through it
        (:meth:`loop_plant`). 0: the command is applied when computed.
    washout_hz : float or None
        Corner frequency (Hz) of the first-order washout (high-pass) the controller applies
        to the reading before its Kalman filter, ``W(z) = g (z - 1) / (z - a)`` with
        ``a = exp(-2π f_w dt)`` and ``g = (1 + a) / 2`` (unit gain at the Nyquist
        frequency): the controller then does not act on the reading's static value (a
        sensor's stand-off) or on drift slower than ``f_w``, so it runs on the raw
        reading. Its state is the controller's last. None: no washout (the reading must
        be zeroed, as a detrended record is).
    Q, R : numpy.ndarray
        Regulator weights: state weight (``n × n``, or ``(n + p) × (n + p)`` with integral
        action, the integrator states last) and input weight (``m × m``), in the model's
        units. The disturbance states are not weighted (the regulator cannot move them).
    QN, RN, NN : numpy.ndarray
        Noise covariances of the estimator model: process noise (``n_e × n_e`` with
        ``n_e = n + 2 m k`` states for ``k`` disturbance frequencies; the disturbance block
        is ``disturbance_variance × I``), measurement noise (``p × p``) and their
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
        Predictor Kalman gain ``(A P C^T + N_N)(C P C^T + R_N)^{-1}`` (``n_e × p``), the ``L``
        of the paper's eq. (9) and of :func:`control.dlqe`; equals ``fit.L`` with
        ``noise=fit``.
    M : numpy.ndarray
        Current (filter) Kalman gain ``P C^T (C P C^T + R_N)^{-1}``, used in
        ``x̂[k|k] = x̂[k|k-1] + M (y[k] - C x̂[k|k-1] - D u[k])``.
        ``L = A M + N_N (C P C^T + R_N)^{-1}``.
    estimator : str
        The Kalman filter's form in the controller: ``"current"`` (``u[k]`` uses
        ``x̂[k|k]``, i.e. ``y[k]``) or ``"predictor"`` (``u[k]`` uses ``x̂[k|k-1]``, one
        sample of extra delay). Not an identification estimator.
    integral : bool
        Whether integral action is included: ``x_i[k+1] = x_i[k] + dt (r[k] - y[k])``.
    disturbance_hz : tuple of float
        Frequencies (Hz) of the disturbance model; empty for plain LQG.
    disturbance_damping : float
        Damping ratio of the disturbance oscillators (0: undamped, a perfect notch).
    disturbance_variance : float
        Variance per sample of the noise driving each disturbance state, in (input unit)²
        (0 without a disturbance model).
    regulator_poles, estimator_poles : numpy.ndarray
        Eigenvalues of ``A - B K`` (plant, with the integrator if present) and of
        ``A_e - L C_e`` (the estimator model). By the separation principle the closed-loop
        poles are their union. Neither depends on ``estimator``.
    controller : control.StateSpace
        ``F(z)`` from ``y`` to ``-u`` for **negative** feedback, ``u = -F(z) y``
        (reference ``r = 0``). States ``[x̂[k|k-1]; d̂[k|k-1]; x_i; w]`` (``w`` the
        washout's, with ``washout_hz``).
    anti_windup_input : numpy.ndarray
        Column(s) ``B_aw`` (``n_c × m``, in the controller's state basis) through which the
        command the plant actually received enters the Kalman filter: a target whose
        actuator clips the command ``u`` to ``u_a`` runs
        ``ξ[k+1] = A_F ξ[k] + B_F y[k] + B_aw (u_a[k] - u[k])`` (``A_F``, ``B_F`` of
        :attr:`controller`), so the filter's model sees the command applied and does not
        wind up (the observer form of anti-windup, Åström and Wittenmark). Zero rows for
        the integrator and washout states. Without clipping ``u_a = u`` and the term
        vanishes.
    controller_positive : control.StateSpace
        The same controller for positive feedback, ``u = F₊(z) y`` with ``F₊ = -F``
        (MATLAB's ``lqg`` convention).
    closed_loop : control.StateSpace
        Plant and controller connected (appended by :func:`control.append` and closed by a
        static :func:`control.feedback`). Inputs ``d_u`` (disturbance added to the plant
        input, same units as ``u``), ``d_y`` (disturbance added to the measured output) and,
        with integral action, ``r`` (reference); outputs ``y`` and ``u``. States: the
        plant's, then the controller's.

    Notes
    -----
    ``controller``, ``controller_positive`` and ``closed_loop`` are not arguments: they are
    built from the other fields when the design is made, so a copy with one field changed
    (:func:`dataclasses.replace`, as :meth:`with_estimator` does) is built consistently.
    """

    model: control.StateSpace
    Q: np.ndarray
    R: np.ndarray
    QN: np.ndarray
    RN: np.ndarray
    NN: np.ndarray
    K: np.ndarray
    X: np.ndarray
    P: np.ndarray
    L: np.ndarray
    M: np.ndarray
    estimator: str
    integral: bool
    disturbance_hz: tuple[float, ...]
    disturbance_damping: float
    disturbance_variance: float
    regulator_poles: np.ndarray = field(repr=False)
    estimator_poles: np.ndarray = field(repr=False)
    delay_samples: int | float = 0
    washout_hz: float | None = None
    controller: control.StateSpace = field(init=False, repr=False)
    anti_windup_input: np.ndarray = field(init=False, repr=False)
    controller_positive: control.StateSpace = field(init=False, repr=False)
    closed_loop: control.StateSpace = field(init=False, repr=False)

    def __post_init__(self):
        em = _estimator_model(self.design_model, self.disturbance_hz, self.disturbance_damping)
        ctrl_pos, ctrl_neg, b_aw = _controllers(
            em, self.K, self.L, self.M, self.integral, self.estimator, self.dt, self.washout_hz
        )
        object.__setattr__(self, "controller", ctrl_neg)
        object.__setattr__(self, "anti_windup_input", b_aw)
        object.__setattr__(self, "controller_positive", ctrl_pos)
        object.__setattr__(self, "closed_loop", _close(self.design_model, ctrl_pos, self.integral))

    @property
    def design_model(self) -> control.StateSpace:
        """:attr:`model` preceded by :attr:`delay_samples` of delay at its input: the plant
        the regulator and the Kalman filter were designed for (its states first)."""
        return with_input_delay(self.model, self.delay_samples)

    def loop_plant(self, plant: control.StateSpace | None = None) -> control.StateSpace:
        """The plant as this controller meets it: ``plant`` behind the design's delay.

        The loop functions (:mod:`cvib.loop`, :func:`cvib.validation.robustness_over`,
        the export's check) close ``u = -F(z) y`` around this, so a design made for a
        computation delay is always analysed with it.

        Parameters
        ----------
        plant : control.StateSpace, optional
            The physical plant (e.g. the true beam's control channel); default
            :attr:`model`.

        Returns
        -------
        control.StateSpace
            ``plant`` preceded by :attr:`delay_samples` samples of delay (``plant`` itself
            for a design without delay).

        Examples
        --------
        >>> import control, cvib
        >>> plant = control.ss([[0.9]], [[1.0]], [[1.0]], 0, 0.01)
        >>> d = cvib.design(plant, 1.0, 1.0, 1.0, 0.1, delay_samples=1)
        >>> d.model.nstates, d.loop_plant().nstates, d.controller.nstates
        (1, 2, 2)
        """
        p = self.model if plant is None else plant  # (a built plant's own rule for a fraction)
        return with_input_delay(p, self.delay_samples, follow_rule=True)

    @property
    def dt(self) -> float:
        """Sample time in s."""
        return float(self.model.dt)

    W = renamed("W", "QN", " (python-control's name of the noise covariance)")
    V = renamed("V", "RN", " (python-control's name of the noise covariance)")
    S = renamed("S", "NN", " (python-control's name of the noise covariance)")

    @property
    def closed_loop_poles(self) -> np.ndarray:
        """Eigenvalues of the closed-loop state matrix."""
        return np.linalg.eigvals(self.closed_loop.A)

    @property
    def disturbance_states(self) -> slice:
        """Where the disturbance model's states sit in the controller state (and in ``K``,
        ``L``, ``M``, ``QN``, ``P``): ``slice(n, n + 2 m k)``, empty for plain LQG."""
        n = self.design_model.nstates
        return slice(n, self.L.shape[0])

    @property
    def estimator_model(self) -> control.StateSpace:
        """The model the Kalman filter runs on: the plant with the disturbance oscillators
        at its input (the plant itself for plain LQG). Inputs ``u``, outputs ``y``."""
        em = _estimator_model(self.design_model, self.disturbance_hz, self.disturbance_damping)
        return control.ss(em.A, em.B, em.C, em.D, self.dt)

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
        >>> import numpy as np, control, cvib
        >>> wn = 2 * np.pi * 30.0  # one mode at 30 Hz, 2 % damping, sampled at 500 Hz
        >>> m = control.ss(control.tf([wn**2], [1, 0.04 * wn, wn**2])).sample(0.002)
        >>> d = cvib.lqg.design(m, *cvib.lqg.output_weighting(m, 1.0, 1e4))
        >>> d.with_estimator("predictor").controller.D.item()
        0.0
        """
        estimator = check_choice("estimator", estimator, ESTIMATORS)
        if estimator == self.estimator:
            return self
        return dataclasses.replace(self, estimator=estimator)


def kalman_gains(
    model, QN=None, RN=None, NN=None, **old_names
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Steady Kalman gains of a discrete plant, in predictor and current form.

    With correlated noise (``NN ≠ 0``) the predictor is
    ``x̂[k+1|k] = A x̂[k|k] + B u[k] + N_N (C P C^T + R_N)^{-1} e[k]`` with the innovation
    ``e[k] = y[k] - C x̂[k|k-1] - D u[k]``: the measurement update ``M`` is unchanged, and
    ``L = A M + N_N (C P C^T + R_N)^{-1}``.

    Parameters
    ----------
    model : control.StateSpace
        Discrete plant ``(A, B, C, D)``.
    QN : array_like
        Process-noise covariance, ``n × n``, symmetric positive semi-definite (the noise
        enters the state equation directly, ``x[k+1] = A x + B u + w``).
    RN : array_like
        Measurement-noise covariance, ``p × p``, symmetric positive definite.
    NN : array_like, optional
        Cross-covariance ``E{w v^T}``, ``n × p`` (default zero).
    **old_names
        ``W=``, ``V=``, ``S=``: the old names of `QN`, `RN`, `NN`, accepted for one release
        with a ``DeprecationWarning``.

    Returns
    -------
    L : numpy.ndarray
        Predictor gain ``(A P C^T + N_N)(C P C^T + R_N)^{-1}`` (eq. (9) of the paper for
        ``NN = 0``).
    M : numpy.ndarray
        Current (filter) gain ``P C^T (C P C^T + R_N)^{-1}``.
    P : numpy.ndarray
        A priori error covariance, the stabilising solution of
        ``P = A P A^T - (A P C^T + N_N)(C P C^T + R_N)^{-1}(A P C^T + N_N)^T + Q_N``.

    Examples
    --------
    >>> import numpy as np, control
    >>> from cvib.lqg import kalman_gains
    >>> sys = control.ss([[0.9]], [[1.0]], [[1.0]], 0, 0.01)
    >>> L, M, P = kalman_gains(sys, [[1.0]], [[1.0]])
    >>> bool(np.isclose(P.item(), 1 + 0.81 * P.item() / (P.item() + 1)))  # scalar Riccati
    True
    """
    QN, RN, NN = _renamed_arguments(
        "kalman_gains", {"QN": QN, "RN": RN, "NN": NN}, old_names
    ).values()
    model = _check_discrete("model", model)
    n, p = model.nstates, model.noutputs
    for name, value in (("QN", QN), ("RN", RN)):
        if value is None:
            raise TypeError(f"kalman_gains() needs {name}")
    QN = check_symmetric_psd("QN", QN, n)
    RN = check_symmetric_psd("RN", RN, p, definite=True)
    NN = _check_cross("NN", NN, n, p)
    return _kalman(np.asarray(model.A, float), np.asarray(model.C, float), QN, RN, NN)


#: The noise covariances' old names (``W``, ``V``, ``S``) and python-control's.
_OLD_NAMES = {"W": "QN", "V": "RN", "S": "NN"}


def _renamed_arguments(func: str, values: dict, old_names: dict) -> dict:
    """``values`` (new name -> value) with the deprecated keywords of ``old_names`` moved in.

    Accepts ``W=``, ``V=``, ``S=`` for the parameters of ``values`` they are the old names
    of, with a ``DeprecationWarning``; any other keyword is a ``TypeError``, as Python's.
    """
    values = dict(values)
    for old, value in old_names.items():
        new = _OLD_NAMES.get(old)
        if new not in values:
            raise TypeError(f"{func}() got an unexpected keyword argument {old!r}")
        if values[new] is not None:
            raise TypeError(f"{func}() got both {old}= and {new}= ({old} is the old {new})")
        warnings.warn(
            f"{func}({old}=) is now {func}({new}=) (python-control's name of the noise "
            "covariance)",
            DeprecationWarning,
            stacklevel=3,
        )
        values[new] = value
    return values


def _check_cross(name, S, n, p) -> np.ndarray:
    if S is None:
        return np.zeros((n, p))
    S = np.atleast_2d(np.asarray(S, dtype=float))
    if S.shape != (n, p) or not np.all(np.isfinite(S)):
        raise ValueError(f"{name} must be a finite array of shape ({n}, {p}), got {S.shape}")
    return S


def _kalman(A, C, QN, RN, NN):
    try:
        P = scipy.linalg.solve_discrete_are(A.T, C.T, QN, RN, s=NN)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ValueError(
            "the estimator Riccati equation has no stabilising solution: check that (A, C) is "
            f"detectable and that QN excites every mode on the unit circle ({exc})"
        ) from None
    Re_inv = np.linalg.inv(C @ P @ C.T + RN)
    M = P @ C.T @ Re_inv
    return A @ M + NN @ Re_inv, M, P


def output_weighting(model, q: float, w: float) -> tuple[np.ndarray, ...]:
    """The one-knob-each weights ``Q = q CᵀC, R = I, QN = w BBᵀ, RN = I`` for :func:`design`.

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
        (input unit / output unit)², like ``q``.

    Returns
    -------
    (Q, R, QN, RN) : tuple of numpy.ndarray
        LQ weights and noise covariances, in :func:`design`'s order.

    Examples
    --------
    >>> import numpy as np, control, cvib
    >>> wn = 2 * np.pi * 30.0  # one mode at 30 Hz, 2 % damping, sampled at 500 Hz
    >>> m = control.ss(control.tf([wn**2], [1, 0.04 * wn, wn**2])).sample(0.002)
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


class _EstimatorModel(NamedTuple):
    """The plant with the disturbance oscillators at its input (:func:`_estimator_model`)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    Cd: np.ndarray  # m × (n_e - n): which oscillator states add to which plant input


def _estimator_model(model, disturbance_hz, damping) -> _EstimatorModel:
    """``(A_e, B_e, C_e, D_e, C_d)``: the plant with ``m`` oscillators per frequency at its
    input (the plant itself, and an empty ``C_d``, without ``disturbance_hz``).

    State ``[x; ξ]``; the disturbance at input ``i`` is ``d_i = Σ_f ξ_{f,i,0}`` (the first
    state of each oscillator), so the plant input is ``u + C_d ξ``.
    """
    A, B, C, D = (np.asarray(x, dtype=float) for x in control.ssdata(model))
    n, m = B.shape
    if not disturbance_hz:
        return _EstimatorModel(A, B, C, D, np.zeros((m, 0)))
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
    return _EstimatorModel(Ae, Be, Ce, D, Cd)


def _default_disturbance_variance(A, B, C, QN, freqs, dt) -> float:
    """The input-noise variance that ``QN`` represents at the disturbance frequencies.

    At each frequency ``f``, the output spectrum of the process noise ``QN`` over that of
    unit-variance noise at the inputs, ``tr(G QN Gᴴ) / tr(G B Bᵀ Gᴴ)`` with
    ``G = C (e^{j2πf dt} I - A)⁻¹``, averaged over ``freqs``. Both spectra are output
    quantities, so the ratio does not depend on the state basis; ``QN = w BBᵀ`` gives ``w``.
    """
    n = A.shape[0]
    values = []
    for f in freqs:
        z = np.exp(2j * np.pi * f * dt)
        G = C @ np.linalg.solve(z * np.eye(n) - A, np.eye(n))
        den = float(np.real(np.trace(G @ B @ B.T @ G.conj().T)))
        if den > 0 and np.isfinite(den):
            values.append(float(np.real(np.trace(G @ QN @ G.conj().T))) / den)
    return float(np.mean(values)) if values else 0.0


def design(
    model,
    Q,
    R,
    QN=None,
    RN=None,
    *,
    noise=None,
    integral: bool = False,
    estimator: str = "current",
    disturbance_hz: float | Sequence[float] = (),
    disturbance_damping: float = 0.0,
    disturbance_variance: float | None = None,
    delay_samples: float = 0,
    washout_hz: float | None = None,
    **old_names,
) -> LQGDesign:
    """Design a discrete LQG (or, with ``integral=True``, LQI) controller.

    The regulator minimises :math:`J = \\sum_k z^T Q z + u^T R u` with :math:`z = x` (or
    :math:`z = [x; x_i]` with integral action) by :func:`control.dlqr`; the state is estimated
    by the steady Kalman filter for the noise covariances ``QN``, ``RN`` (and ``NN``).

    **Identified noise model.** With ``noise=fit`` (an ``IdentifiedModel`` of
    :func:`cvib.n4sid`), the estimator uses the noise model of the identification:
    ``QN = fit.QN``, ``RN = fit.RN`` and the cross-covariance ``NN = fit.NN``, so that the
    predictor gain ``L`` equals the identified Kalman gain ``fit.L``. With ``NN ≠ 0`` the
    current-form estimator is

    .. math::

        \\begin{aligned}
        \\hat x[k|k] &= \\hat x[k|k-1] + M e[k], \\\\
        \\hat x[k+1|k] &= A \\hat x[k|k] + B u[k] + N_N (C P C^T + R_N)^{-1} e[k],
        \\end{aligned}

    with the innovation :math:`e[k] = y[k] - C \\hat x[k|k-1] - D u[k]`, because ``w[k]``
    is correlated with ``v[k]`` but not with ``x[k]``: the measurement update
    ``M = P C^T (C P C^T + R_N)^{-1}`` is unchanged and the time update adds the part of
    ``w[k]`` that ``e[k]`` predicts. Hence ``L = A M + N_N (C P C^T + R_N)^{-1}``.

    **Disturbance model** (``disturbance_hz``). For each frequency ``f`` and each input the
    estimator model gets an oscillator ``ξ[k+1] = A_f ξ[k] + w_ξ[k]`` (``A_f`` a rotation by
    ``2π f dt``, damped by ``disturbance_damping``) whose first state adds to the plant
    input, ``x[k+1] = A x + B (u + C_d ξ)``. The Kalman filter estimates ``ξ`` (its noise
    ``w_ξ`` of variance ``disturbance_variance`` sets how fast, i.e. the notch width). The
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
    QN : array_like, optional
        Process-noise covariance, ``n × n``, symmetric positive semi-definite. For noise that
        enters with the input, ``w * B @ B.T``. Required unless ``noise`` is given.
    RN : array_like or float, optional
        Measurement-noise covariance, ``p × p``, symmetric positive definite. Required unless
        ``noise`` is given.
    noise : IdentifiedModel, optional
        An identification of ``model`` (``noise.model`` must have its ``A``, ``C``, shapes
        and ``dt``): its ``QN``, ``RN``, ``NN`` are the noise covariances. Not together with
        ``QN`` or ``RN``.
    integral : bool, optional
        Add integral action as MATLAB's ``lqi`` does for discrete systems:
        ``x_i[k+1] = x_i[k] + dt (r[k] - y[k])``, with ``dt`` the model's sample time.
    estimator : {"current", "predictor"}, optional
        The Kalman filter's form (not an identification estimator): ``"current"`` feeds
        back ``x̂[k|k]`` (uses ``y[k]``; the controller is biproper);
        ``"predictor"`` feeds back ``x̂[k|k-1]`` of eq. (9) (strictly proper controller).
    disturbance_hz : float or sequence of float, optional
        Frequencies in Hz of a disturbance model at the plant input (default none: plain
        LQG), each strictly between 0 and the Nyquist frequency ``1 / (2 dt)``.
    disturbance_damping : float, optional
        Damping ratio of the disturbance oscillators, in ``[0, 1)``; 0 (default) nulls
        ``|S|`` at ``disturbance_hz`` exactly, a positive value widens and flattens the notch.
    disturbance_variance : float, optional
        Variance per sample of the noise driving each disturbance state, in (input unit)²,
        > 0. Default: the input-noise variance that ``QN`` represents at the disturbance
        frequencies, the output spectrum of ``QN`` over that of unit input noise,
        ``tr(G QN Gᴴ) / tr(G B Bᵀ Gᴴ)`` with ``G = C (zI - A)⁻¹`` at ``z = e^{j2πf dt}``,
        averaged over ``disturbance_hz`` (that is ``w`` for ``QN = w BBᵀ``). Being a ratio
        of output quantities it does not change with the state basis, as no default of
        this function does (``bᵀ QN b / (bᵀb)²``, an earlier rule, did).
    delay_samples : int or float, optional
        Computation delay to design for, in samples (>= 0, default 0), whole or
        fractional: the computation takes 3 ms at 200 Hz,
        ``delay_samples=cvib.loop.delay_in_samples(0.003, 1 / 200)`` (0.6; exact for the
        held command, :func:`cvib._lti.with_input_delay`; a fraction needs a model with no
        pole at ``z = 0`` or on the negative real axis). With ``k > 0`` the controller
        computes from ``y[k]`` the command that reaches the plant ``k`` samples later:
        regulator and Kalman filter act on the plant preceded by ``k`` samples of delay
        (:attr:`LQGDesign.design_model`; the weights `Q`, `QN`, `NN` and `noise` are
        given for `model` and padded with zeros for the delay states, which are known
        exactly: they hold the controller's own past commands). A controller designed
        for no delay and run with one can be unstable (chapter 11 of the book); this one
        is designed for it.
    washout_hz : float, optional
        Corner frequency in Hz of a first-order washout (high-pass) on the reading, ahead
        of the Kalman filter (:attr:`LQGDesign.washout_hz`), strictly between 0 and the
        Nyquist frequency: the controller then ignores the reading's static value and
        drift slower than it, and runs on a raw (not zeroed) reading. Put it well below
        the first mode to be controlled (:func:`cvib.design_for_budget` chooses a
        twentieth of it, at most 1 Hz): at a mode ``f`` it adds a phase lead of about
        ``f_w / f`` rad. Not with ``integral=True`` (an integrator of a washed-out
        reading has nothing to integrate). Default: none.
    **old_names
        ``W=``, ``V=``: the old names of `QN`, `RN`, accepted for one release with a
        ``DeprecationWarning``.

    Returns
    -------
    LQGDesign
        Gains, Riccati solutions, controller (negative-feedback convention ``u = -F(z) y``)
        and closed loop.

    Raises
    ------
    TypeError
        If ``model`` is not a ``control.StateSpace``, ``noise`` is not an
        ``IdentifiedModel``, or ``QN``, ``RN`` are missing without ``noise``.
    ValueError
        If ``model`` is continuous, a weight has the wrong shape, is not symmetric, or is
        indefinite; the plant is not stabilisable / not detectable; ``noise`` is given with
        ``QN`` or ``RN``, or its model does not match ``model``; a disturbance frequency is
        not in ``(0, Nyquist)`` or is a transmission zero of the plant.

    Examples
    --------
    >>> import numpy as np, control, cvib
    >>> A = [[0.4933, -0.8513, 0.0474, -0.0366], [0.8514, 0.5098, 0.0324, -0.0139],
    ...      [-0.1372, 0.0714, 0.3828, 0.3508], [0.0797, -0.0527, 0.0799, 0.8603]]
    >>> B = [[-0.0061], [-0.0034], [-0.0288], [0.0157]]
    >>> m = control.ss(A, B, [[313.457, -221.691, -53.6114, -4.8011]], 0.0, 0.005)  # 200 Hz
    >>> Q, R, QN, RN = cvib.lqg.output_weighting(m, 1e-3, 1e3)
    >>> d = cvib.lqg.design(m, Q, R, QN, RN, disturbance_hz=35.0)
    >>> d.disturbance_states, round(float(abs(cvib.loop.sensitivity(d, [35.0])[0])), 9)
    (slice(4, 6, None), 0.0)
    """
    QN, RN = _renamed_arguments("design", {"QN": QN, "RN": RN}, old_names).values()
    model = _check_discrete("model", model)
    if not isinstance(integral, bool):
        raise TypeError(f"integral must be a bool, got {type(integral).__name__}")
    estimator = check_choice("estimator", estimator, ESTIMATORS)
    n, m, p = model.nstates, model.ninputs, model.noutputs
    Q = _check_q(Q, n + p if integral else n, integral, n, p)
    R = check_symmetric_psd("R", R, m, definite=True)
    QN, RN, NN = _noise_covariances(model, QN, RN, noise)
    freqs, damping = _check_disturbance(disturbance_hz, disturbance_damping, float(model.dt))
    delay_samples = check_delay("delay_samples", delay_samples)
    if washout_hz is not None:
        washout_hz = check_positive("washout_hz", washout_hz)
        if washout_hz >= 0.5 / float(model.dt):
            raise ValueError(
                f"washout_hz must be below the Nyquist frequency {0.5 / float(model.dt):g} "
                f"Hz, got {washout_hz:g}"
            )
        if integral:
            raise ValueError(
                "washout_hz with integral=True: the washout removes the static reading the "
                "integrator would act on; use one or the other"
            )
    plant = model
    if delay_samples:
        model = with_input_delay(plant, delay_samples)
        k = model.nstates - n
        Q = np.insert(np.insert(Q, [n] * k, 0.0, axis=0), [n] * k, 0.0, axis=1)
        QN = scipy.linalg.block_diag(QN, np.zeros((k, k)))
        NN = np.vstack([NN, np.zeros((k, p))])
        n = model.nstates
    _check_stabilisable_and_detectable(model)
    Aa, Ba = _regulator_model(model, integral)
    Kz, X = _regulator_gain(Aa, Ba, Q, R)
    em = _estimator_model(model, freqs, damping)
    QN, NN, disturbance_variance = _estimator_noise(model, em, QN, NN, freqs, disturbance_variance)
    L, M, P = _kalman(em.A, em.C, QN, RN, NN)
    return LQGDesign(
        model=plant,
        Q=Q,
        R=R,
        QN=QN,
        RN=RN,
        NN=NN,
        # Regulator: plant (and integrator) gain, plus the cancellation u = -C_d ξ̂.
        K=np.hstack([Kz[:, :n], em.Cd, Kz[:, n:]]),
        X=X,
        P=P,
        L=L,
        M=M,
        estimator=estimator,
        integral=integral,
        disturbance_hz=freqs,
        disturbance_damping=damping,
        disturbance_variance=disturbance_variance,
        regulator_poles=np.linalg.eigvals(Aa - Ba @ Kz),
        estimator_poles=np.linalg.eigvals(em.A - L @ em.C),
        delay_samples=delay_samples,
        washout_hz=washout_hz,
    )


def _check_stabilisable_and_detectable(model) -> None:
    """Raise if a mode on or outside the unit circle is not moved by ``u`` or not seen in ``y``."""
    A, B, C = (np.asarray(x, dtype=float) for x in (model.A, model.B, model.C))
    bad = _uncontrollable_modes(A, B)
    if bad:
        raise ValueError(
            f"model is not stabilisable: the {noun(len(bad), 'mode')} {_fmt_poles(bad)} on or "
            "outside the unit circle cannot be moved by the input"
        )
    bad = _uncontrollable_modes(A.T, C.T)
    if bad:
        raise ValueError(
            f"model is not detectable: the {noun(len(bad), 'mode')} {_fmt_poles(bad)} on or "
            f"outside the unit circle {'is' if len(bad) == 1 else 'are'} not seen by the output"
        )


def _regulator_model(model, integral: bool) -> tuple[np.ndarray, np.ndarray]:
    """``(A, B)`` the regulator acts on: the plant, with the integrator states last if
    ``integral`` (``x_i[k+1] = x_i[k] + dt (r[k] - y[k])``)."""
    A, B = np.asarray(model.A, float), np.asarray(model.B, float)
    if not integral:
        return A, B
    C, D = np.asarray(model.C, float), np.asarray(model.D, float)
    n, p, dt = A.shape[0], C.shape[0], float(model.dt)
    Aa = np.block([[A, np.zeros((n, p))], [-dt * C, np.eye(p)]])
    Ba = np.vstack([B, -dt * D])
    if _uncontrollable_modes(Aa, Ba):
        raise ValueError(
            "model is not stabilisable with integral action: the plant has a transmission "
            "zero at z = 1 (zero DC gain), so the integrator cannot be controlled; use "
            "integral=False"
        )
    return Aa, Ba


def _regulator_gain(Aa, Ba, Q, R) -> tuple[np.ndarray, np.ndarray]:
    """The LQ gain and Riccati solution ``(K, X)`` of :func:`control.dlqr`."""
    try:
        Kz, X, _ = control.dlqr(Aa, Ba, Q, R)
    except (np.linalg.LinAlgError, ValueError, control.ControlArgument) as exc:
        raise ValueError(
            "the regulator Riccati equation has no stabilising solution: check that Q "
            f"penalises every mode on the unit circle ({exc})"
        ) from None
    return np.asarray(Kz, dtype=float), np.asarray(X, dtype=float)


def _blind_at(model, z: complex, rtol: float = 1e-9) -> bool:
    """Whether some input's column of the plant's response ``G(z)`` vanishes, to ``rtol`` of
    that column's peak over the unit circle: a transmission zero that hides a disturbance
    entering at that input from every output."""
    A, B, C, D = (np.asarray(x, dtype=float) for x in control.ssdata(model))
    eye = np.eye(A.shape[0])

    def columns(w: complex) -> np.ndarray:
        try:
            return np.linalg.norm(C @ np.linalg.solve(w * eye - A, B) + D, axis=0)
        except np.linalg.LinAlgError:  # z is a pole of the plant: its gain is unbounded
            return np.full(B.shape[1], np.inf)

    peak = np.max([columns(w) for w in np.exp(1j * np.linspace(0.0, np.pi, 257))], axis=0)
    return bool(np.any(columns(z) <= rtol * np.maximum(peak, np.finfo(float).tiny)))


def _estimator_noise(model, em: _EstimatorModel, QN, NN, freqs, disturbance_variance):
    """``(QN, NN, disturbance_variance)`` of the estimator model ``em``.

    Without ``freqs`` the plant's own (and a variance of 0); with them, ``QN`` grows by the
    block ``disturbance_variance × I`` (its default from :func:`_default_disturbance_variance`)
    and ``NN`` by zero rows, after checking that the disturbance states are observable.
    """
    if not freqs:
        return QN, NN, 0.0
    dt = float(model.dt)
    if disturbance_variance is None:
        A, B, C = (np.asarray(x, dtype=float) for x in (model.A, model.B, model.C))
        disturbance_variance = _default_disturbance_variance(A, B, C, QN, freqs, dt)
        if disturbance_variance <= 0:
            raise ValueError(
                "QN puts no noise on the output at disturbance_hz, so disturbance_variance "
                "has no default: give disturbance_variance > 0"
            )
    disturbance_variance = check_positive("disturbance_variance", disturbance_variance)
    # the rank test flags near-repeated eigenvalues in a badly scaled basis (a disturbance
    # on a lightly damped mode of a sampled transfer function): a disturbance mode it flags
    # is confirmed by the plant's own response there, which is basis-free
    oscillators = np.exp(2j * np.pi * np.asarray(freqs, dtype=float) * dt)
    bad = [
        z
        for z in _uncontrollable_modes(em.A.T, em.C.T)
        if np.min(np.abs(oscillators - complex(z).real - 1j * abs(complex(z).imag))) > 1e-6
        or _blind_at(model, complex(z))
    ]
    if bad:
        f_bad = sorted({round(float(abs(np.angle(z))) / (2 * np.pi * dt), 6) for z in bad})
        raise ValueError(
            f"disturbance_hz: the disturbance model at {f_bad} Hz is not observable from "
            "the output (the plant has a transmission zero there): it cannot be estimated"
        )
    n_d, p = em.A.shape[0] - model.nstates, model.noutputs
    QN = scipy.linalg.block_diag(QN, disturbance_variance * np.eye(n_d))
    NN = np.vstack([NN, np.zeros((n_d, p))])
    return QN, NN, float(disturbance_variance)


def _noise_covariances(model, QN, RN, noise):
    """``(QN, RN, NN)`` from the arguments or from an identified noise model."""
    n, p = model.nstates, model.noutputs
    if noise is None:
        if QN is None or RN is None:
            missing = " and ".join(name for name, x in (("QN", QN), ("RN", RN)) if x is None)
            raise TypeError(f"design() needs {missing}, or noise= (an IdentifiedModel)")
        QN = check_symmetric_psd("QN", QN, n)
        RN = check_symmetric_psd("RN", RN, p, definite=True)
        return QN, RN, np.zeros((n, p))
    if not isinstance(noise, IdentifiedModel):
        raise TypeError(
            f"noise must be an IdentifiedModel (from cvib.n4sid), got {type(noise).__name__}"
        )
    if QN is not None or RN is not None:
        raise ValueError(
            "give either noise= (the identified QN = noise.QN, RN = noise.RN, NN = noise.NN) "
            "or QN and RN, not both"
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
    QN = check_symmetric_psd("noise.QN", (noise.QN + noise.QN.T) / 2, n)
    RN = check_symmetric_psd("noise.RN", (noise.RN + noise.RN.T) / 2, p, definite=True)
    NN = _check_cross("noise.NN", noise.NN, n, p)
    return QN, RN, NN


def _controllers(em: _EstimatorModel, K, L, M, integral, estimator, dt, washout_hz=None):
    """The controller from ``y`` to ``u`` in its positive and negative form, and ``B_aw``."""
    Ac, Bc, Cc, Dc, Bu = _controller_matrices(em, K, L, M, dt, integral, estimator)
    (m, p), n_e, n_d = Dc.shape, em.A.shape[0], em.Cd.shape[1]
    states = [f"xhat[{i}]" for i in range(n_e - n_d)] + [f"dhat[{i}]" for i in range(n_d)]
    states += [f"xi[{i}]" for i in range(Ac.shape[0] - n_e)]
    b_aw = np.vstack([Bu, np.zeros((Ac.shape[0] - n_e, m))])
    if washout_hz is not None:
        Ac, Bc, Cc, Dc = _washout_series(Ac, Bc, Cc, Dc, washout_hz, dt)
        states += [f"w[{i}]" for i in range(p)]
        b_aw = np.vstack([b_aw, np.zeros((p, m))])
    yn, un = _labels("y", p), _labels("u", m)
    ctrl_pos = control.ss(Ac, Bc, Cc, Dc, dt, inputs=yn, outputs=un, states=states)
    ctrl_neg = control.ss(Ac, Bc, -Cc, -Dc, dt, inputs=yn, outputs=un, states=states)
    return ctrl_pos, ctrl_neg, b_aw


def _washout_series(Ac, Bc, Cc, Dc, washout_hz: float, dt: float):
    """``(A, B, C, D)`` of the controller ``(Ac, Bc, Cc, Dc)`` behind a washout on each input.

    ``W(z) = g (z - 1) / (z - a)``, ``a = exp(-2π f_w dt)``, ``g = (1 + a) / 2``, realised
    as ``w[k+1] = a w[k] + y[k]``, ``y_w = g (a - 1) w + g y``; the washout states are
    appended after the controller's.
    """
    a = math.exp(-2.0 * math.pi * washout_hz * dt)
    g = 0.5 * (1.0 + a)
    p = Bc.shape[1]
    n = Ac.shape[0]
    Cw, Dw = g * (a - 1.0) * np.eye(p), g * np.eye(p)
    A = np.block([[Ac, Bc @ Cw], [np.zeros((p, n)), a * np.eye(p)]])
    B = np.vstack([Bc @ Dw, np.eye(p)])
    C = np.hstack([Cc, Dc @ Cw])
    return A, B, C, Dc @ Dw


def _labels(name: str, count: int) -> list[str]:
    return [f"{name}[{i}]" for i in range(count)] if count > 1 else [name]


def _check_q(Q, nz, integral, n, p) -> np.ndarray:
    """Check the state weight, with a hint when its size is for the other ``integral``."""
    shape = check_square("Q", Q).shape
    if shape != (nz, nz):
        hint = ""
        if integral and shape == (n, n):
            hint = f": with integral=True, Q also weights the {counted(p, 'integrator state')}"
        elif not integral and shape == (n + p, n + p):
            hint = ": a Q of this size is for integral=True"
        raise ValueError(f"Q must have shape ({nz}, {nz}), got {shape}{hint}")
    return check_symmetric_psd("Q", Q, nz)


def _controller_matrices(em: _EstimatorModel, K, L, M, dt, integral, estimator):
    """Controller ``(Ac, Bc, Cc, Dc)`` from y to u in the positive form ``u = Cc ξ + Dc y``,
    and ``Bu``, the column through which the applied command enters the estimator states.

    ``em`` is the estimator model (state ``x̂``, ``n_e`` states), ``K`` the gain on
    ``[x̂; x_i]``. Both forms share the time update
    ``x̂[k+1|k] = A x̂[k|k-1] + B u + L e`` with ``e = y - C x̂[k|k-1] - D u``; they differ
    in the state fed back: ``x̂[k|k-1]`` (predictor) or ``x̂[k|k] = x̂[k|k-1] + M e``
    (current).
    """
    A, B, C, D = em.A, em.B, em.C, em.D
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
    return Ac, Bc, Cc, Fy, Bu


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
