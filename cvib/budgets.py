r"""LQG weights from budgets: the actuator's voltage limit and the measured noise.

The book's replication chapters tune the LQG weights until the paper's suppression is
reached. On a structure of one's own there is no such target; what is known is what the
amplifier can deliver and what the sensor's noise is. :func:`design_for_budget` turns
those into weights by a stated rule:

1. **Scales (Bryson's rule).** The output is scaled by the expected disturbance's open-loop
   amplitude ``a`` at the sensor, the input by the budget ``u_b``:
   ``Q = Cᵀ C / a²`` and ``R = ρ / u_b²``, with one free number ``ρ``.
2. **Noise.** The measurement-noise covariance ``V`` is the measured noise (the variance
   of the one-step prediction errors on held-back data,
   :attr:`cvib.validation.ResidualTest.residual_covariance`); the process noise is an input
   disturbance ``W = w B Bᵀ`` with the variance ``w = a² / (2 |P(f_d)|²)`` of the input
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

The result reports what the design achieves: the command's RMS and peak, ``|S|`` at the
disturbance frequency and its peak over frequency (the modulus margin is its inverse).
The controller is then the budget's most aggressive one for this disturbance; check its
margins (:func:`cvib.margins`) and its behaviour on other plants before the hardware.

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
from ._validate import check_choice, check_integer, check_positive
from .lqg import LQGDesign, design
from .subspace import IdentifiedModel

__all__ = ["BudgetDesign", "design_for_budget"]

#: The peak command counts this many standard deviations of its noise part (a Gaussian
#: exceeds 3 σ in 0.27 % of the samples).
PEAK_SIGMAS = 3.0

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
        The controller (:attr:`cvib.lqg.LQGDesign.controller`, ``u = -C(z) y``).
    rho : float
        The free number of the rule, ``R = ρ / u_b²`` (dimensionless).
    Q, R, W, V : numpy.ndarray
        The weights and covariances the design used (also in :attr:`design`).
    budget : float
        The command budget ``u_b`` (input unit).
    budget_kind : str
        ``"rms"`` or ``"peak"``.
    binding : bool
        Whether the budget limits the design. False when even the cheapest control tried
        (``rho_range[0]``) stays within the budget.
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
    W: np.ndarray = field(repr=False)
    V: np.ndarray = field(repr=False)
    budget: float
    budget_kind: str
    binding: bool
    u_rms: float
    u_peak: float
    u_disturbance_amplitude: float
    u_noise_rms: float
    disturbance_hz: float
    disturbance_amplitude: float
    s_at_disturbance: float
    s_peak: float
    s_peak_hz: float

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
            ("budget binding", float(self.binding), "—"),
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
    estimator: str = "current",
    rho_range: tuple[float, float] = (1e-8, 1e8),
    n_points: int = 4001,
) -> BudgetDesign:
    """LQG weights from a command budget and the measured noise (the module's rule).

    Give exactly one of `u_rms` and `u_peak`. The rule (module docstring): Bryson scales
    ``Q = CᵀC / a²``, ``R = ρ / u_b²``; ``V`` the measured noise variance,
    ``W = a² / (2 |P(f_d)|²) · B Bᵀ``; ``ρ`` by bisection on ``log10 ρ`` within
    `rho_range` until the steady-state command (disturbance sinusoid plus sensor noise,
    computed exactly from ``|C S|`` and ``‖C S‖₂``) meets the budget. The returned design
    meets it (within the bisection's 0.02 % on ρ, on the feasible side).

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
        `rho_range`, or a budget that even ``rho_range[1]`` (the most expensive control)
        exceeds.

    Warns
    -----
    UserWarning
        When the budget does not bind within `rho_range`: the design is the cheapest
        control tried, with command to spare.

    Examples
    --------
    >>> import numpy as np, control, cvib
    >>> wn = 2 * np.pi * 30.0
    >>> plant = control.ss(control.tf([wn**2], [1, 0.04 * wn, wn**2])).sample(0.002)
    >>> b = cvib.design_for_budget(plant, u_peak=1.0, disturbance_hz=30.0,
    ...                            disturbance_amplitude=1.0, noise_variance=1e-4)
    >>> round(b.u_peak, 4), b.budget_kind, bool(b.s_peak > 1)
    (1.0, 'peak', True)
    """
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

    gain = abs(complex(frequency_response(plant, f_d)))
    if not gain > 0:
        raise ValueError(f"the plant has no gain at disturbance_hz = {f_d:g} Hz")
    B, C = np.asarray(plant.B, float), np.asarray(plant.C, float)
    Q = C.T @ C / a**2
    W = a**2 / (2 * gain**2) * (B @ B.T)
    Vm = np.array([[V]])

    def evaluate(rho: float):
        R = np.array([[rho / budget**2]])
        d = design(plant, Q, R, W, Vm, estimator=estimator)
        amp, noise_rms = _command(plant, d, f_d, a, V)
        value = (
            math.hypot(amp / math.sqrt(2), noise_rms)
            if kind == "rms"
            else (amp + PEAK_SIGMAS * noise_rms)
        )
        return value, d, R, amp, noise_rms

    top = evaluate(hi)
    if top[0] > budget:
        raise ValueError(
            f"even rho = {hi:g} (the most expensive control tried) needs a command {kind} "
            f"of {top[0]:.4g} > the budget {budget:.4g}: raise rho_range[1], or the budget"
        )
    bottom = evaluate(lo)
    binding = bottom[0] > budget
    if not binding:
        warnings.warn(
            f"the budget does not bind: even rho = {lo:g} (the cheapest control tried) "
            f"needs only a command {kind} of {bottom[0]:.4g} <= {budget:.4g}; the design "
            "is that of rho_range[0]",
            UserWarning,
            stacklevel=2,
        )
        best, rho = bottom, lo
    else:
        log_lo, log_hi, best = math.log10(lo), math.log10(hi), top
        while log_hi - log_lo > LOG_RHO_TOLERANCE:
            mid = 0.5 * (log_lo + log_hi)
            trial = evaluate(10.0**mid)
            if trial[0] <= budget:
                log_hi, best = mid, trial
            else:
                log_lo = mid
        rho = 10.0**log_hi
    _, d, R, amp, noise_rms = best
    f = np.unique(np.append(np.linspace(0.0, 0.5 / dt, n_points), f_d))
    s = np.abs(_sensitivity(plant, d, f))
    k = int(np.argmax(s))
    return BudgetDesign(
        design=d,
        rho=float(rho),
        Q=Q,
        R=R,
        W=W,
        V=Vm,
        budget=budget,
        budget_kind=kind,
        binding=bool(binding),
        u_rms=float(math.hypot(amp / math.sqrt(2), noise_rms)),
        u_peak=float(amp + PEAK_SIGMAS * noise_rms),
        u_disturbance_amplitude=float(amp),
        u_noise_rms=float(noise_rms),
        disturbance_hz=f_d,
        disturbance_amplitude=a,
        s_at_disturbance=float(abs(_sensitivity(plant, d, np.array([f_d]))[0])),
        s_peak=float(s[k]),
        s_peak_hz=float(f[k]),
    )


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


def _sensitivity(plant: control.StateSpace, d: LQGDesign, f: np.ndarray) -> np.ndarray:
    """``S = 1 / (1 + P C)`` at ``f`` Hz (negative feedback ``u = -C y``)."""
    loop = frequency_response(plant, f) * frequency_response(d.controller, f)
    return 1.0 / (1.0 + loop)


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
