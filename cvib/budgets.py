r"""LQG weights from budgets: the actuator's voltage limit and the measured noise.

The book's replication chapters tune the LQG weights until the paper's suppression is
reached. On a structure of one's own there is no such target; what is known is what the
amplifier can deliver and what the sensor's noise is. :func:`design_for_budget` turns
those into weights by a stated rule:

1. **Scales (Bryson's rule).** The output is scaled by the expected disturbance's open-loop
   amplitude ``a`` at the sensor, the input by the budget ``u_b``:
   ``Q = Cᵀ C / a²`` and ``R = ρ / u_b²``, with one free number ``ρ``.
2. **Noise.** The measurement-noise covariance ``RN = V`` is the measured noise variance
   ``V`` (of the one-step prediction errors on held-back data,
   :attr:`cvib.validation.ResidualTest.residual_covariance`); the process noise is an input
   disturbance ``QN = w B Bᵀ`` with the variance ``w = a² / (2 |P(f_d)|²)`` of the input
   sinusoid that gives the expected amplitude ``a`` at the sensor at ``f_d``.
3. **Budget.** ``ρ`` is found by bisection on ``log ρ`` so that the closed loop's command
   just meets the budget: the steady-state command is the sinusoid of amplitude
   ``|C S|(f_d) · a`` (the same whether the disturbance enters at the plant input or at
   its output, since its open-loop amplitude at the sensor is ``a`` either way) plus the
   response ``-C S v`` to the sensor noise, of variance ``V ‖C S‖₂²`` (H2 norm, from a
   discrete Lyapunov equation). So

   .. math::

       u_\mathrm{rms} = \sqrt{\tfrac12 |CS(f_d)|^2 a^2 + V \|CS\|_2^2},
       \qquad u_\mathrm{peak} = |CS(f_d)|\, a + 3 \sqrt{V \|CS\|_2^2}

   (the peak counts three standard deviations of the noise part,
   :data:`PEAK_SIGMAS`). A larger ``ρ`` means more expensive control and less command;
   the bisection keeps the end that meets the budget.
4. **Robustness.** A budget alone does not keep the loop robust: with a quiet sensor and
   a generous budget the cheapest control drives the peak of ``|S|`` (the inverse of the
   modulus margin) far above 1 (above 100 for the measured robot arm of
   ``data/external``). So ``ρ`` must also keep ``max |S| <= max_sensitivity`` (default
   :data:`MAX_SENSITIVITY` = 2, i.e. 6 dB): the design is the most aggressive one that
   meets both, and the report says which one limits it.

The result reports what the design achieves: the command's RMS and peak, ``|S|`` at the
disturbance frequency and its peak over frequency. Check its margins
(:func:`cvib.margins`) and its behaviour on other plants before the hardware.

Examples
--------
>>> import numpy as np, control, cvib
>>> wn = 2 * np.pi * 30.0
>>> plant = control.ss(control.tf([wn**2], [1, 0.04 * wn, wn**2])).sample(0.002)
>>> b = cvib.design_for_budget(plant, u_rms=0.5, disturbance_hz=30.0,
...                            disturbance_amplitude=1.0, noise_variance=1e-4)
>>> round(b.u_rms, 4), round(b.s_at_disturbance, 2)  # budget met, resonance damped 50×
(0.5, 0.02)
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import control
import numpy as np
import pandas as pd
import scipy.linalg

from ._lti import check_system, frequency_response
from ._validate import check_choice, check_integer, check_positive, renamed
from .lqg import LQGDesign, design
from .subspace import IdentifiedModel

__all__ = ["BudgetDesign", "design_for_budget"]

#: The peak command counts this many standard deviations of its noise part (a Gaussian
#: exceeds 3 σ in 0.27 % of the samples).
PEAK_SIGMAS = 3.0

#: Default bound on the peak of ``|S|``: 2 (6 dB), a modulus margin of 0.5, which
#: guarantees a gain margin of at least 2 and a phase margin of at least 29°.
MAX_SENSITIVITY = 2.0

#: Bisection on ``log10 ρ`` stops when the bracket is narrower than this (a relative
#: change of ρ of 0.02 %).
LOG_RHO_TOLERANCE = 1e-4


@dataclass(frozen=True, eq=False)
class BudgetDesign:
    """An LQG design whose weights come from a command budget (:func:`design_for_budget`).

    Units: ``u`` in the model's input unit (e.g. V before the amplifier), ``y`` in its
    output unit (e.g. µm).

    Attributes
    ----------
    design : LQGDesign
        The controller (:attr:`cvib.lqg.LQGDesign.controller`, ``u = -F(z) y``).
    rho : float
        The free number of the rule, ``R = ρ / u_b²`` (dimensionless).
    Q, R, QN, RN : numpy.ndarray
        The LQ weights and the noise covariances the design used (also in :attr:`design`;
        python-control's names, as in :mod:`cvib.lqg`). The old names ``W``, ``V`` of the
        covariances still read, with a ``DeprecationWarning``.
    budget : float
        The command budget ``u_b`` (input unit).
    budget_kind : str
        ``"rms"`` or ``"peak"``.
    limited_by : str
        What stopped ``ρ`` from going lower (more aggressive control): ``"budget"`` (the
        command would exceed it), ``"sensitivity"`` (the peak of ``|S|`` would exceed
        `max_sensitivity`) or ``"rho_range"`` (neither, within the bracket).
    max_sensitivity : float or None
        The bound on the peak of ``|S|`` that was imposed (None: none).
    u_rms, u_peak : float
        Steady-state RMS and peak (``PEAK_SIGMAS`` rule) of the command (input unit).
    u_disturbance_amplitude : float
        Amplitude of the command's sinusoid at ``f_d``, ``|C S|(f_d) · a``.
    u_noise_rms : float
        RMS of the command's response to the sensor noise, ``√(V ‖C S‖₂²)``.
    disturbance_hz, disturbance_amplitude : float
        ``f_d`` (Hz) and its open-loop amplitude ``a`` at the sensor (output unit).
    s_at_disturbance : float
        ``|S(f_d)|``: the closed-loop amplitude at the sensor is ``|S(f_d)| · a``.
    s_peak, s_peak_hz : float
        ``max |S|`` over 0 … Nyquist and its frequency (Hz); ``1 / s_peak`` is the modulus
        margin.
    """

    design: LQGDesign = field(repr=False)
    rho: float
    Q: np.ndarray = field(repr=False)
    R: np.ndarray = field(repr=False)
    QN: np.ndarray = field(repr=False)
    RN: np.ndarray = field(repr=False)
    budget: float
    budget_kind: str
    limited_by: str
    max_sensitivity: float | None
    u_rms: float
    u_peak: float
    u_disturbance_amplitude: float
    u_noise_rms: float
    disturbance_hz: float
    disturbance_amplitude: float
    s_at_disturbance: float
    s_peak: float
    s_peak_hz: float

    W = renamed("W", "QN", " (python-control's name of the noise covariance)")
    V = renamed("V", "RN", " (python-control's name of the noise covariance)")

    def summary(self) -> pd.DataFrame:
        """The report as a table: quantity, value, unit.

        Returns
        -------
        pandas.DataFrame
            Columns ``quantity``, ``value``, ``unit``.

        Examples
        --------
        >>> import numpy as np, control, cvib
        >>> plant = control.ss([[0.9]], [[1.0]], [[1.0]], [[0.0]], 0.01)
        >>> b = cvib.design_for_budget(plant, u_rms=0.1, disturbance_hz=5.0,
        ...                            disturbance_amplitude=1.0, noise_variance=0.01)
        >>> b.summary()["quantity"].tolist()[:3]
        ['command budget (rms)', 'command RMS', 'command peak']
        """
        rows = [
            (f"command budget ({self.budget_kind})", self.budget, "u"),
            ("command RMS", self.u_rms, "u"),
            ("command peak", self.u_peak, "u"),
            ("command amplitude at f_d", self.u_disturbance_amplitude, "u"),
            ("command RMS from sensor noise", self.u_noise_rms, "u"),
            ("disturbance frequency f_d", self.disturbance_hz, "Hz"),
            ("open-loop amplitude at f_d", self.disturbance_amplitude, "y"),
            ("|S(f_d)|", self.s_at_disturbance, "—"),
            ("peak |S|", self.s_peak, "—"),
            ("frequency of peak |S|", self.s_peak_hz, "Hz"),
            ("rho (R = rho / budget²)", self.rho, "—"),
            ("bound on peak |S|", _or_nan(self.max_sensitivity), "—"),
            ("limited by", self.limited_by, "—"),
        ]
        return pd.DataFrame(rows, columns=["quantity", "value", "unit"])


def design_for_budget(
    model: control.StateSpace | IdentifiedModel,
    *,
    disturbance_hz: float,
    disturbance_amplitude: float,
    noise_variance: float,
    u_rms: float | None = None,
    u_peak: float | None = None,
    max_sensitivity: float | None = MAX_SENSITIVITY,
    estimator: str = "current",
    rho_range: tuple[float, float] = (1e-8, 1e8),
    n_points: int = 4001,
) -> BudgetDesign:
    """LQG weights from a command budget and the measured noise (the module's rule).

    Give exactly one of `u_rms` and `u_peak`. The rule (module docstring): Bryson scales
    ``Q = CᵀC / a²``, ``R = ρ / u_b²``; ``RN = V`` the measured noise variance,
    ``QN = a² / (2 |P(f_d)|²) · B Bᵀ``; ``ρ`` the smallest in `rho_range` (found by
    bisection on ``log10 ρ``) for which the steady-state command (disturbance sinusoid
    plus sensor noise, computed exactly from ``|C S|`` and ``‖C S‖₂``) meets the budget
    and the peak of ``|S|`` stays at most `max_sensitivity`. The bisection assumes that
    both grow as ``ρ`` falls; the returned design meets both (it is the feasible end of
    the final bracket, 0.02 % wide in ρ).

    Parameters
    ----------
    model : control.StateSpace or IdentifiedModel
        Single-input single-output discrete plant (``dt`` > 0, in s), from the command
        (e.g. V before the ×30 amplifier) to the sensor (e.g. µm); an identified model's
        ``.model`` is used.
    disturbance_hz : float
        Frequency ``f_d`` of the expected disturbance in Hz, in ``(0, Nyquist)``.
    disturbance_amplitude : float
        Its open-loop amplitude ``a`` at the sensor (output unit), > 0.
    noise_variance : float
        Variance of the sensor noise ``V`` (output unit squared), > 0: e.g.
        ``residual_test(fit, u_val, y_val).residual_covariance.item()``.
    u_rms : float, optional
        Budget for the command's steady-state RMS (input unit), > 0.
    u_peak : float, optional
        Budget for its peak (input unit), > 0: the amplifier's voltage limit divided by
        its gain, for a command before the amplifier.
    max_sensitivity : float or None, default 2.0
        Bound on the peak of ``|S|`` over 0 … Nyquist (> 1); None for none (the budget
        alone).
    estimator : {"current", "predictor"}, default "current"
        Kalman filter form, as in :func:`cvib.lqg.design`.
    rho_range : (float, float), default (1e-8, 1e8)
        Bracket of ``ρ`` for the bisection.
    n_points : int, default 4001
        Frequencies from 0 to Nyquist on which the peak of ``|S|`` is sought.

    Returns
    -------
    BudgetDesign
        The design and the report (command RMS and peak, ``|S(f_d)|``, peak ``|S|``).

    Raises
    ------
    TypeError
        `model` not a state-space model or an ``IdentifiedModel``.
    ValueError
        Neither or both budgets, non-positive values, a MIMO or continuous model,
        ``f_d`` outside ``(0, Nyquist)``, a plant with no gain at ``f_d``, a bad
        `rho_range`, ``max_sensitivity <= 1``, or a budget or bound that even
        ``rho_range[1]`` (the most expensive control) violates.

    Warns
    -----
    UserWarning
        When neither the budget nor `max_sensitivity` binds within `rho_range`: the design
        is the cheapest control tried, with command to spare.

    Examples
    --------
    >>> import numpy as np, control, cvib
    >>> wn = 2 * np.pi * 30.0
    >>> plant = control.ss(control.tf([wn**2], [1, 0.04 * wn, wn**2])).sample(0.002)
    >>> b = cvib.design_for_budget(plant, u_peak=1.0, disturbance_hz=30.0,
    ...                            disturbance_amplitude=1.0, noise_variance=1e-4)
    >>> round(b.u_peak, 4), b.limited_by, bool(1 < b.s_peak <= 2)
    (1.0, 'budget', True)
    """
    args = _check_budget_arguments(
        model,
        disturbance_hz=disturbance_hz,
        disturbance_amplitude=disturbance_amplitude,
        noise_variance=noise_variance,
        u_rms=u_rms,
        u_peak=u_peak,
        max_sensitivity=max_sensitivity,
        estimator=estimator,
        rho_range=rho_range,
        n_points=n_points,
    )
    plant, f_d, a = args.plant, args.disturbance_hz, args.disturbance_amplitude
    B, C = np.asarray(plant.B, float), np.asarray(plant.C, float)
    Q = C.T @ C / a**2
    QN = a**2 / (2 * args.gain**2) * (B @ B.T)
    RN = np.array([[args.noise_variance]])
    f = np.unique(np.append(np.linspace(0.0, 0.5 / float(plant.dt), args.n_points), f_d))
    best, limited_by = _bisect_rho(args, Q, QN, RN, f)
    amp, noise_rms, s = best.amp, best.noise_rms, best.s
    k = int(np.argmax(s))
    return BudgetDesign(
        design=best.design,
        rho=float(best.rho),
        Q=Q,
        R=best.R,
        QN=QN,
        RN=RN,
        budget=args.budget,
        budget_kind=args.kind,
        limited_by=limited_by,
        max_sensitivity=args.max_sensitivity,
        u_rms=float(math.hypot(amp / math.sqrt(2), noise_rms)),
        u_peak=float(amp + PEAK_SIGMAS * noise_rms),
        u_disturbance_amplitude=float(amp),
        u_noise_rms=float(noise_rms),
        disturbance_hz=f_d,
        disturbance_amplitude=a,
        s_at_disturbance=float(s[np.searchsorted(f, f_d)]),
        s_peak=float(s[k]),
        s_peak_hz=float(f[k]),
    )


@dataclass(frozen=True)
class _BudgetArguments:
    """The checked arguments of :func:`design_for_budget`, and the plant's gain at ``f_d``."""

    plant: control.StateSpace
    kind: str  # "rms" or "peak"
    budget: float
    disturbance_hz: float
    disturbance_amplitude: float
    noise_variance: float
    estimator: str
    n_points: int
    rho_range: tuple[float, float]
    max_sensitivity: float | None
    gain: float  # |P(f_d)|


def _check_budget_arguments(
    model,
    *,
    disturbance_hz,
    disturbance_amplitude,
    noise_variance,
    u_rms,
    u_peak,
    max_sensitivity,
    estimator,
    rho_range,
    n_points,
) -> _BudgetArguments:
    """Validate :func:`design_for_budget`'s arguments (its Raises section), in its order."""
    if isinstance(model, IdentifiedModel):
        model = model.model
    plant = check_system("model", model, discrete=True, siso=True)
    if plant.nstates < 1:
        raise ValueError("model must have at least one state, got a static gain")
    if (u_rms is None) == (u_peak is None):
        raise ValueError("give exactly one budget: u_rms= or u_peak=")
    kind = "rms" if u_rms is not None else "peak"
    budget = check_positive(f"u_{kind}", u_rms if u_rms is not None else u_peak)
    dt = float(plant.dt)
    f_d = check_positive("disturbance_hz", disturbance_hz)
    if f_d >= 0.5 / dt:
        raise ValueError(
            f"disturbance_hz must be below the Nyquist frequency {0.5 / dt:g} Hz, got {f_d:g}"
        )
    a = check_positive("disturbance_amplitude", disturbance_amplitude)
    V = check_positive("noise_variance", noise_variance)
    estimator = check_choice("estimator", estimator, ("current", "predictor"))
    n_points = check_integer("n_points", n_points, minimum=16)
    lo, hi = _check_range(rho_range)
    s_max = None if max_sensitivity is None else check_positive("max_sensitivity", max_sensitivity)
    if s_max is not None and s_max <= 1.0:
        raise ValueError(
            f"max_sensitivity must exceed 1 (the Bode integral forbids |S| < 1 everywhere), "
            f"got {s_max:g}"
        )
    gain = abs(complex(frequency_response(plant, f_d)))
    if not gain > 0:
        raise ValueError(f"the plant has no gain at disturbance_hz = {f_d:g} Hz")
    return _BudgetArguments(
        plant, kind, budget, f_d, a, V, estimator, n_points, (lo, hi), s_max, gain
    )


def _bisect_rho(args: _BudgetArguments, Q, QN, RN, f) -> tuple[_Trial, str]:
    """The most aggressive feasible design in ``rho_range`` and what limits it.

    Bisection on ``log10 ρ`` down to :data:`LOG_RHO_TOLERANCE`, keeping the feasible end
    (command within the budget, peak ``|S|`` within the bound). Raises if even the most
    expensive control is infeasible; warns, and returns the cheapest, if even that is
    feasible (``limited_by = "rho_range"``).
    """
    plant, budget, kind, s_max = args.plant, args.budget, args.kind, args.max_sensitivity
    f_d, a, V = args.disturbance_hz, args.disturbance_amplitude, args.noise_variance
    p_f = frequency_response(plant, f)

    def evaluate(rho: float) -> _Trial:
        R = np.array([[rho / budget**2]])
        d = design(plant, Q, R, QN, RN, estimator=args.estimator)
        amp, noise_rms = _command(plant, d, f_d, a, V)
        value = (
            math.hypot(amp / math.sqrt(2), noise_rms)
            if kind == "rms"
            else (amp + PEAK_SIGMAS * noise_rms)
        )
        s = np.abs(1.0 / (1.0 + p_f * frequency_response(d.controller, f)))
        return _Trial(rho, d, R, amp, noise_rms, value, s)

    def feasible(trial: _Trial) -> bool:
        return trial.value <= budget and (s_max is None or trial.s_peak <= s_max)

    lo, hi = args.rho_range
    top = evaluate(hi)
    if not feasible(top):
        what = (
            f"a command {kind} of {top.value:.4g} > the budget {budget:.4g}"
            if top.value > budget
            else f"a peak |S| of {top.s_peak:.4g} > max_sensitivity = {s_max:g}"
        )
        raise ValueError(
            f"even rho = {hi:g} (the most expensive control tried) gives {what}: raise "
            "rho_range[1], the budget or max_sensitivity"
        )
    bottom = evaluate(lo)
    if feasible(bottom):
        warnings.warn(
            f"neither the budget nor max_sensitivity binds: even rho = {lo:g} (the cheapest "
            f"control tried) needs only a command {kind} of {bottom.value:.4g} <= "
            f"{budget:.4g}; the design is that of rho_range[0]",
            UserWarning,
            stacklevel=3,
        )
        return bottom, "rho_range"
    log_lo, log_hi, best, last_fail = math.log10(lo), math.log10(hi), top, bottom
    while log_hi - log_lo > LOG_RHO_TOLERANCE:
        mid = 0.5 * (log_lo + log_hi)
        trial = evaluate(10.0**mid)
        if feasible(trial):
            log_hi, best = mid, trial
        else:
            log_lo, last_fail = mid, trial
    return best, "budget" if last_fail.value > budget else "sensitivity"


@dataclass(frozen=True, eq=False)
class _Trial:
    """One design of the bisection and what it gives."""

    rho: float
    design: LQGDesign
    R: np.ndarray
    amp: float
    noise_rms: float
    value: float
    s: np.ndarray

    @property
    def s_peak(self) -> float:
        return float(np.max(self.s))


def _or_nan(x: float | None) -> float:
    return math.nan if x is None else float(x)


def _check_range(rho_range) -> tuple[float, float]:
    try:
        lo, hi = (float(x) for x in rho_range)
    except (TypeError, ValueError):
        raise TypeError("rho_range must be two numbers (low, high)") from None
    if not (0 < lo < hi < math.inf):
        raise ValueError(f"rho_range must satisfy 0 < low < high < inf, got {rho_range}")
    return lo, hi


def _command_system(plant: control.StateSpace, d: LQGDesign) -> control.StateSpace:
    """``-C S``: from a disturbance at the sensor (or the sensor noise) to the command."""
    return control.feedback(-d.controller, plant, sign=1)  # u = -C (v + P u)


def _command(plant, d, f_d, a, V) -> tuple[float, float]:
    """Amplitude of the command's sinusoid and RMS of its noise part (exact, steady)."""
    cs = _command_system(plant, d)
    A, B, C, D = (np.asarray(x, dtype=float) for x in control.ssdata(cs))
    if np.max(np.abs(np.linalg.eigvals(A))) >= 1.0:
        raise ValueError("the closed loop is unstable: no steady command")
    amp = abs(complex(frequency_response(cs, f_d))) * a
    # a diagonal scaling by powers of two first (exact): the loop's states can differ by
    # orders of magnitude in scale, which the Kronecker solve of small systems dislikes
    _, (scale, _) = scipy.linalg.matrix_balance(A, permute=False, separate=True)
    A, B, C = A * scale[None, :] / scale[:, None], B / scale[:, None], C * scale[None, :]
    X = scipy.linalg.solve_discrete_lyapunov(A, B @ B.T)
    h2_sq = float((C @ X @ C.T + D @ D.T)[0, 0])
    return amp, math.sqrt(max(V * h2_sq, 0.0))
