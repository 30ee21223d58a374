r"""LQG weights from budgets: the actuator's voltage limit and the measured noise.

The book's replication chapters tune the LQG weights until the paper's suppression is
reached. On a structure of one's own there is no such target; what is known is what the
amplifier can deliver, what the sensor's noise is and, often, a record of the disturbance
itself. :func:`design_for_budget` turns those into weights by a stated rule:

1. **Scales (Bryson's rule).** The output is scaled by the expected disturbance's open-loop
   amplitude ``a`` at the sensor, the input by the budget ``u_b``:
   ``Q = Cᵀ C / a²`` and ``R = ρ / u_b²``, with one free number ``ρ``. With ``modes=``
   only the chosen modes' part of the output is weighted, ``Q = (C Π)ᵀ (C Π) / a²`` with
   ``Π`` the spectral projector of ``A`` onto those modes (basis-free), so the weights do
   not chase the strongest modes instead of the ones to be damped.
2. **Noise.** The measurement-noise covariance ``RN = V`` is the measured noise variance
   ``V`` (of the one-step prediction errors on held-back data,
   :attr:`cvib.validation.ResidualTest.residual_covariance`); the process noise is an input
   disturbance ``QN = w B Bᵀ`` with the variance ``w = a² / (2 |P(f_d)|²)`` of the input
   sinusoid that gives the expected amplitude ``a`` at the sensor at ``f_d``.
3. **Budget.** ``ρ`` is found by bisection on ``log ρ`` so that the closed loop's command
   just meets the budget. For the **sinusoid** form (``disturbance_hz``,
   ``disturbance_amplitude``) the steady-state command is the sinusoid of amplitude
   ``|C S|(f_d) · a`` (the same whether the disturbance enters at the plant input or at
   its output, since its open-loop amplitude at the sensor is ``a`` either way) plus the
   response ``-C S v`` to the sensor noise, of variance ``V ‖C S‖₂²`` (H2 norm, from a
   discrete Lyapunov equation). So

   .. math::

       u_\mathrm{rms} = \sqrt{\tfrac12 |CS(f_d)|^2 a^2 + V \|CS\|_2^2},
       \qquad u_\mathrm{peak} = |CS(f_d)|\, a + 3 \sqrt{V \|CS\|_2^2}

   (the peak counts three standard deviations of the noise part,
   :data:`PEAK_SIGMAS`). For a **measured** disturbance (``disturbance=``, the sensor's
   record with the loop open, which already holds the sensor noise) the command is that
   record replayed through ``-C S``, and its peak and RMS are those of the replay:
   ``a = √2 · std`` of the record, and ``f_d`` its spectral peak unless given. A larger
   ``ρ`` means more expensive control and less command; the bisection keeps the end that
   meets the budget.
4. **Robustness.** A budget alone does not keep the loop robust: with a quiet sensor and
   a generous budget the cheapest control drives the peak of ``|S|`` (the inverse of the
   modulus margin) far above 1 (above 100 for the measured robot arm of
   ``cvib/datasets/external``). So ``ρ`` must also keep ``max |S| <= max_sensitivity`` (default
   :data:`MAX_SENSITIVITY` = 2, i.e. 6 dB).
5. **Implementation.** What survives the book's chain study (chapter 13), by default:
   the design is made for one sample of **computation delay** (``delay_samples=1``: the
   target writes the command computed from ``y[k]`` at ``t[k+1]``,
   :attr:`cvib.lqg.LQGDesign.delay_samples`), the **controller is stable**
   (``stable_controller=True``: an unstable controller's loop is at best conditionally
   stable, and it runs away when the loop is opened or saturates), and the loop must be
   stable on every model of ``check_models`` too, with its peak ``|S|`` within the same
   bound (e.g. the models of neighbouring orders,
   :func:`cvib.validation.neighbouring_models`).

With one actuator and several sensors the same rule holds with the sensors' noise
covariance, and the ``|S|`` of the checks is the input sensitivity ``S_i = 1 / (1 + F P)``
(:func:`design_for_budget`, *Several sensors, one actuator*).

The design is the most aggressive ``ρ`` that meets all of these, and the report says which
one limits it, with the command's RMS and peak, ``|S|`` at the disturbance frequency, its
peak over frequency, and the radii of the controller and of the loops. Check its margins
(:func:`cvib.margins`) and its behaviour on other plants before the hardware;
:func:`cvib.export_controller` checks the exported loop again.

Examples
--------
>>> import numpy as np, control, cvib
>>> wn = 2 * np.pi * 30.0
>>> plant = control.ss(control.tf([wn**2], [1, 0.04 * wn, wn**2])).sample(0.002)
>>> b = cvib.design_for_budget(plant, u_rms=0.5, disturbance_hz=30.0,
...                            disturbance_amplitude=1.0, noise_variance=1e-4,
...                            disturbance_model=False)
>>> b.limited_by, b.delay_samples, bool(b.controller_radius < 1)  # |S| <= 2 binds first
('sensitivity', 1, True)
>>> bool(b.u_rms < 0.5 and b.s_at_disturbance < 0.05)  # resonance damped more than 20×
True
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field

import control
import numpy as np
import pandas as pd
import scipy.linalg
import scipy.signal

from ._lti import check_delay, check_system, frequency_response, simulate
from ._spectra import default_nperseg
from ._validate import check_choice, check_integer, check_positive, renamed
from .lqg import LQGDesign, design
from .subspace import IdentifiedModel

__all__ = ["MAX_WASHOUT_HZ", "BudgetDesign", "auto_washout_hz", "design_for_budget"]

#: The peak command counts this many standard deviations of its noise part (a Gaussian
#: exceeds 3 σ in 0.27 % of the samples).
PEAK_SIGMAS = 3.0

#: Default bound on the peak of ``|S|``: 2 (6 dB), a modulus margin of 0.5. It guarantees
#: only that the loop stays stable for gain factors in ``[2/3, 2]`` (``1 / (1 ± 0.5)``) and
#: for a phase change below 29° (``2 arcsin(0.25)``), each alone; and, since
#: ``|S - 1/2| <= |S| + 1/2``, a balanced disk margin of at least 0.4.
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
        The controller (:attr:`cvib.lqg.LQGDesign.controller`, ``u = -F(z) y``), made for
        :attr:`delay_samples` of computation delay.
    rho : float
        The free number of the rule, ``R = ρ / u_b²`` (dimensionless).
    Q, R, QN, RN : numpy.ndarray
        The LQ weights and the noise covariances the design used, for the model's states
        (python-control's names, as in :mod:`cvib.lqg`). The old names ``W``, ``V`` of the
        covariances still read, with a ``DeprecationWarning``.
    budget : float
        The command budget ``u_b`` (input unit).
    budget_kind : str
        ``"rms"`` or ``"peak"``.
    limited_by : str
        What stopped ``ρ`` from going lower (more aggressive control): ``"budget"`` (the
        command would exceed it), ``"sensitivity"`` (the peak of ``|S|`` would exceed
        `max_sensitivity`), ``"controller stability"`` (the controller would have a pole
        on or outside the unit circle), ``"check_models"`` (the loop on one of them would
        be unstable, or its peak ``|S|`` above the bound), ``"loop stability"`` (the
        loop on the model itself would) or ``"rho_range"`` (none of them, within the
        bracket).
    max_sensitivity : float or None
        The bound on the peak of ``|S|`` that was imposed (None: none).
    delay_samples : int
        The computation delay the design is made for, in samples.
    disturbance_kind : str
        ``"sinusoid"`` (``disturbance_hz``, ``disturbance_amplitude``) or ``"record"``
        (``disturbance=``, replayed).
    u_rms, u_peak : float
        RMS and peak of the command (input unit): steady state of the sinusoid and the
        noise (``PEAK_SIGMAS`` rule), or of the replayed record.
    u_disturbance_amplitude : float
        Amplitude of the command's sinusoid at ``f_d``, ``|C S|(f_d) · a`` (NaN for a
        record).
    u_noise_rms : float
        RMS of the command's response to the sensor noise, ``√(V ‖C S‖₂²)`` (NaN for a
        record, whose replay holds its own noise).
    disturbance_hz, disturbance_amplitude : float
        ``f_d`` (Hz) and the open-loop amplitude ``a`` at the sensor (output unit); for a
        record ``a = √2 · std`` and ``f_d`` its spectral peak unless given.
    modes_hz : tuple of float
        Natural frequencies (Hz) of the model's modes that ``Q`` weights (``modes=``);
        empty when the whole output is weighted.
    s_at_disturbance : float
        ``|S(f_d)|``: the closed-loop amplitude at the sensor is ``|S(f_d)| · a``.
    s_peak, s_peak_hz : float
        ``max |S|`` over 0 … Nyquist and its frequency (Hz); ``1 / s_peak`` is the modulus
        margin.
    controller_radius : float
        Largest ``|pole|`` of the controller (below 1: a stable controller).
    closed_loop_radius : float
        Largest ``|pole|`` of the loop on the model, through the delay.
    check_radii : tuple of float
        The same on each of ``check_models``, in order.
    performance_output : int
        The sensor whose open-loop amplitude is ``a`` (0 for one sensor). With several
        sensors, ``S`` in ``s_at_disturbance`` and ``s_peak`` is the input sensitivity
        ``S_i = 1 / (1 + F P)`` (:func:`design_for_budget`).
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
    delay_samples: int = 1
    disturbance_kind: str = "sinusoid"
    modes_hz: tuple[float, ...] = ()
    performance_output: int = 0
    controller_radius: float = math.nan
    closed_loop_radius: float = math.nan
    check_radii: tuple[float, ...] = ()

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
        ...                            disturbance_amplitude=1.0, noise_variance=0.01,
        ...                            disturbance_model=False)
        >>> b.summary()["quantity"].tolist()[:3]
        ['command budget (rms)', 'command RMS', 'command peak']
        """
        rows = [
            (f"command budget ({self.budget_kind})", self.budget, "u"),
            ("command RMS", self.u_rms, "u"),
            ("command peak", self.u_peak, "u"),
            ("command amplitude at f_d", self.u_disturbance_amplitude, "u"),
            ("command RMS from sensor noise", self.u_noise_rms, "u"),
            ("disturbance", self.disturbance_kind, "—"),
            ("disturbance frequency f_d", self.disturbance_hz, "Hz"),
            ("open-loop amplitude at f_d", self.disturbance_amplitude, "y"),
            ("|S(f_d)|", self.s_at_disturbance, "—"),
            ("peak |S|", self.s_peak, "—"),
            ("frequency of peak |S|", self.s_peak_hz, "Hz"),
            ("computation delay", self.delay_samples, "samples"),
            ("disturbance model", bool(self.design.disturbance_hz), "—"),
            ("washout (raw reading)", _or_nan(self.design.washout_hz), "Hz"),
            ("controller radius (max |pole|)", self.controller_radius, "—"),
            ("closed-loop radius on the model", self.closed_loop_radius, "—"),
            (
                "largest closed-loop radius on check_models",
                max(self.check_radii, default=math.nan),
                "—",
            ),
            ("rho (R = rho / budget²)", self.rho, "—"),
            ("bound on peak |S|", _or_nan(self.max_sensitivity), "—"),
            ("limited by", self.limited_by, "—"),
        ]
        return pd.DataFrame(rows, columns=["quantity", "value", "unit"])


def design_for_budget(
    model: control.StateSpace | IdentifiedModel,
    *,
    noise_variance: float,
    u_rms: float | None = None,
    u_peak: float | None = None,
    disturbance_hz: float | None = None,
    disturbance_amplitude: float | None = None,
    disturbance: np.ndarray | None = None,
    modes: Sequence[float] | None = None,
    disturbance_model: bool | None = None,
    delay_samples: int = 1,
    washout_hz: float | str | None = "auto",
    stable_controller: bool = True,
    check_models: Sequence[control.StateSpace | IdentifiedModel] = (),
    max_sensitivity: float | None = MAX_SENSITIVITY,
    estimator: str = "current",
    rho_range: tuple[float, float] = (1e-8, 1e8),
    n_points: int = 4001,
    performance_output: int = 0,
) -> BudgetDesign:
    """LQG weights from a command budget and the measured noise (the module's rule).

    Give exactly one of `u_rms` and `u_peak`, and the disturbance either as a sinusoid
    (`disturbance_hz` and `disturbance_amplitude`) or as a record (`disturbance`). The
    rule (module docstring): Bryson scales ``Q = CᵀC / a²`` (only the chosen `modes`'
    part of the output with ``modes=``), ``R = ρ / u_b²``; ``RN = V`` the measured noise
    variance, ``QN = a² / (2 |P(f_d)|²) · B Bᵀ``; the design made for `delay_samples` of
    computation delay; ``ρ`` the smallest in `rho_range` (bisection on ``log10 ρ``) for
    which the command (the sinusoid and the noise, exact; or the record replayed) meets
    the budget, the peak of ``|S|`` stays at most `max_sensitivity`, the controller is
    stable (`stable_controller`) and the loop is stable on the model and on each of
    `check_models`. The bisection assumes that these fail only below some ``ρ``; the
    returned design meets them all (it is the feasible end of the final bracket, 0.02 %
    wide in ρ).

    **Several sensors, one actuator.** The budget is the one command's. The disturbance
    enters with the actuator (the structure's vibration: an input disturbance ``d_u``),
    scaled so that its open-loop amplitude at `performance_output` ``k`` is ``a``; each
    sensor ``j`` then sees ``P_j d_u``. ``Q = Cᵀ C / a²`` weights every sensor alike (one
    output unit), ``QN`` uses ``|P_k(f_d)|``, ``RN`` is the sensors' noise covariance. The
    command is ``-T_i d_u - F S_o v`` (``T_i = 1 - S_i``), its noise part from ``RN``
    (an H2 norm, exact). Every ``|S|`` here is the **input sensitivity**
    ``S_i = 1 / (1 + F P)``: since ``P S_i = S_o P`` the disturbance is reduced by
    ``|S_i|`` at every sensor, and ``1 / max |S_i|`` is the modulus margin of the loop
    broken at the actuator (:func:`cvib.loop.margins`). ``check_models`` must have the
    model's shape; a record ``disturbance`` holds every sensor's column. A SISO model
    gives exactly what it gave before this option existed.

    Parameters
    ----------
    model : control.StateSpace or IdentifiedModel
        Discrete plant (``dt`` > 0, in s) from the command (e.g. V before the ×30
        amplifier) to the sensor (e.g. µm), or to ``p`` sensors in one unit (one
        actuator: see *Several sensors*); an identified model's ``.model`` is used.
    noise_variance : float, or (for ``p`` sensors) p floats or a (p, p) array
        Variance of the sensor noise ``V`` (output unit squared), > 0: e.g.
        ``residual_test(fit, u_val, y_val).residual_covariance.item()``. With several
        sensors a number is each sensor's (independent), ``p`` numbers one per sensor,
        a matrix their covariance (``residual_covariance`` itself).
    u_rms : float, optional
        Budget for the command's RMS (input unit), > 0.
    u_peak : float, optional
        Budget for its peak (input unit), > 0: the amplifier's voltage limit divided by
        its gain, for a command before the amplifier.
    disturbance_hz : float, optional
        Frequency ``f_d`` of the expected disturbance in Hz, in ``(0, Nyquist)``. Required
        for the sinusoid form; with `disturbance` it overrides the record's spectral peak.
    disturbance_amplitude : float, optional
        Open-loop amplitude ``a`` of the sinusoid at the sensor (output unit), > 0; not
        with `disturbance`.
    disturbance : array_like, shape (N,) or (N, 1), or (N, p), optional
        The sensor's (each sensor's) record with the loop open (the disturbance the
        structure really has, with the sensor noise), at the model's sample time, in the
        model's output unit, offset removed, ``N >= 64``. The budget is then met by the
        command of this record replayed through the closed loop.
    modes : sequence of float, optional
        Frequencies (Hz) of the modes to damp: ``Q`` weights only the output of the
        model's modes nearest to them (each within 10 %). Default: the whole output.
    disturbance_model : bool or None, default None
        Add an undamped model of the disturbance at ``f_d`` (:func:`cvib.lqg.design`'s
        ``disturbance_hz``, the internal-model principle): ``|S(f_d)| = 0`` on every plant
        the loop is stable with, for a command ``a / |P(f_d)|`` at ``f_d`` that no ``ρ``
        changes. For a disturbance of known, steady frequency; its two controller poles
        on the unit circle are intended and not counted by `stable_controller`. None: with
        it for a sinusoid (`disturbance_hz` and `disturbance_amplitude`), unless no ``ρ``
        then meets the constraints (its notch beside a lightly damped mode can raise the
        peak of ``|S|`` above `max_sensitivity` at every ``ρ``) or the model cannot carry
        it (a transmission zero at ``f_d``): then without it, with a ``UserWarning``
        saying why; without it for a record.
    delay_samples : int, default 1
        Computation delay of the target, in samples (:func:`cvib.lqg.design`); 0 only for
        a target that applies ``u[k]`` within the sample that measured ``y[k]``.
    washout_hz : float, "auto" or None, default "auto"
        Corner (Hz) of the washout on the reading (:func:`cvib.lqg.design`), so the
        controller runs on the raw reading (a sensor's stand-off and slow drift included)
        and has no loop gain at 0 Hz, where an identified model's gain is least certain.
        ``"auto"``: :func:`auto_washout_hz`, a twentieth of the lowest of the weighted
        modes (all the model's modes without `modes`) and `disturbance_hz`, at most
        :data:`MAX_WASHOUT_HZ`. None: none (then zero the reading first).
    stable_controller : bool, default True
        Require a stable controller (all poles strictly inside the unit circle, apart
        from those of the disturbance model).
    check_models : sequence of control.StateSpace or IdentifiedModel, default ()
        Further SISO plants with the model's sample time (e.g. the models of neighbouring
        orders, :func:`cvib.validation.neighbouring_models`) on which the loop, through
        the delay, must be stable too, with its peak ``|S|`` within `max_sensitivity`
        (a loop stable by a hair is no test passed).
    max_sensitivity : float or None, default 2.0
        Bound on the peak of ``|S|`` over 0 … Nyquist (> 1); None for none.
    estimator : {"current", "predictor"}, default "current"
        Kalman filter form, as in :func:`cvib.lqg.design`.
    rho_range : (float, float), default (1e-8, 1e8)
        Bracket of ``ρ`` for the bisection.
    n_points : int, default 4001
        Frequencies from 0 to Nyquist on which the peak of ``|S|`` is sought.
    performance_output : int, default 0
        With several sensors: the one whose open-loop amplitude the disturbance's is
        (``disturbance_amplitude``, or the record's column).

    Returns
    -------
    BudgetDesign
        The design and the report (command RMS and peak, ``|S(f_d)|``, peak ``|S|``, radii).

    Raises
    ------
    TypeError
        `model` or a check model not a state-space model or an ``IdentifiedModel``.
    ValueError
        Neither or both budgets; the disturbance given in neither or both forms;
        non-positive values; a model with several inputs, or continuous; a check model
        or a record of another shape; ``f_d`` outside
        ``(0, Nyquist)``; a plant with no gain at ``f_d``; a record with a non-finite
        sample (its index named), fewer than 64 samples, several columns or no variation;
        a mode with no model mode within 10 %; a check model with another sample time; a
        bad `rho_range`; ``max_sensitivity <= 1``; or constraints that even
        ``rho_range[1]`` (the most expensive control) violates.

    Warns
    -----
    UserWarning
        When no constraint binds within `rho_range`: the design is the cheapest control
        tried, with command to spare.

    Examples
    --------
    >>> import numpy as np, control, cvib
    >>> wn = 2 * np.pi * 30.0
    >>> plant = control.ss(control.tf([wn**2], [1, 0.04 * wn, wn**2])).sample(0.002)
    >>> b = cvib.design_for_budget(plant, u_peak=1.0, disturbance_hz=30.0,
    ...                            disturbance_amplitude=1.0, noise_variance=1e-4,
    ...                            disturbance_model=False)
    >>> round(b.u_peak, 4), b.limited_by, bool(1 < b.s_peak <= 2)
    (1.0, 'budget', True)

    A measured disturbance (here a simulated one: a 30 Hz tone and broadband noise,
    through the plant), replayed:

    >>> rng = np.random.default_rng(0)
    >>> t = np.arange(20000) * 0.002
    >>> d = np.sin(2 * np.pi * 30.0 * t) + 0.3 * rng.standard_normal(t.size)
    >>> r = cvib.design_for_budget(plant, u_peak=1.0, disturbance=d, noise_variance=1e-4)
    >>> r.disturbance_kind, round(r.disturbance_hz), bool(r.u_peak <= 1.0)
    ('record', 30, True)

    The same actuator read by a second sensor of half the gain and four times the noise:
    the budget is the one command's, ``|S|`` the input sensitivity.

    >>> two = control.ss(plant.A, plant.B, np.vstack([plant.C, 0.5 * plant.C]),
    ...                  np.zeros((2, 1)), 0.002)
    >>> b2 = cvib.design_for_budget(two, u_peak=1.0, disturbance_hz=30.0,
    ...                             disturbance_amplitude=1.0, noise_variance=[1e-4, 4e-4],
    ...                             disturbance_model=False)
    >>> round(b2.u_peak, 4), b2.limited_by, bool(b2.s_peak <= 2), cvib.margins(b2.design).at
    (1.0, 'budget', True, 'input (SISO: one actuator)')
    """
    args = _check_budget_arguments(
        model,
        disturbance_hz=disturbance_hz,
        disturbance_amplitude=disturbance_amplitude,
        disturbance=disturbance,
        modes=modes,
        noise_variance=noise_variance,
        u_rms=u_rms,
        u_peak=u_peak,
        max_sensitivity=max_sensitivity,
        estimator=estimator,
        rho_range=rho_range,
        n_points=n_points,
        delay_samples=delay_samples,
        stable_controller=stable_controller,
        check_models=check_models,
        disturbance_model=disturbance_model,
        washout_hz=washout_hz,
        performance_output=performance_output,
    )
    plant, f_d, a = args.plant, args.disturbance_hz, args.disturbance_amplitude
    B = np.asarray(plant.B, float)
    Cq = args.weighted_output
    Q = Cq.T @ Cq / a**2
    QN = a**2 / (2 * args.gain**2) * (B @ B.T)
    RN = np.array([[args.noise_variance]]) if plant.noutputs == 1 else args.noise_variance
    f = np.unique(np.append(np.linspace(0.0, 0.5 / float(plant.dt), args.n_points), f_d))
    if args.disturbance_model is None:  # the internal model for a sinusoid, if feasible
        with_model = dataclasses.replace(args, disturbance_model=args.record is None)
        try:
            best, limited_by = _bisect_rho(with_model, Q, QN, RN, f)
        except ValueError as exc:
            if not with_model.disturbance_model:
                raise
            why = (
                f"even the most expensive control gives {exc.failure}"
                if isinstance(exc, _Infeasible)
                else str(exc)
            )
            warnings.warn(
                f"designed without a disturbance model at {f_d:g} Hz: with it, {why}; pass "
                "disturbance_model=True (and relax what it fails) to keep it",
                UserWarning,
                stacklevel=2,
            )
            best, limited_by = _bisect_rho(
                dataclasses.replace(args, disturbance_model=False), Q, QN, RN, f
            )
    else:
        best, limited_by = _bisect_rho(args, Q, QN, RN, f)
    k = int(np.argmax(best.s))
    record = args.record is not None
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
        u_rms=best.u_rms,
        u_peak=best.u_peak,
        u_disturbance_amplitude=math.nan if record else float(best.amp),
        u_noise_rms=math.nan if record else float(best.noise_rms),
        disturbance_hz=f_d,
        disturbance_amplitude=a,
        s_at_disturbance=float(best.s[np.searchsorted(f, f_d)]),
        s_peak=float(best.s[k]),
        s_peak_hz=float(f[k]),
        delay_samples=args.delay_samples,
        disturbance_kind="record" if record else "sinusoid",
        modes_hz=args.modes_hz,
        controller_radius=best.controller_radius,
        closed_loop_radius=best.radius,
        check_radii=best.check_radii,
        performance_output=args.performance_output,
    )


@dataclass(frozen=True)
class _BudgetArguments:
    """The checked arguments of :func:`design_for_budget`, and what follows from them."""

    plant: control.StateSpace
    kind: str  # "rms" or "peak"
    budget: float
    disturbance_hz: float
    disturbance_amplitude: float
    record: np.ndarray | None  # the disturbance record, or None for the sinusoid
    noise_variance: float
    estimator: str
    n_points: int
    rho_range: tuple[float, float]
    max_sensitivity: float | None
    gain: float  # |P(f_d)|
    weighted_output: np.ndarray  # C, or C Π for the chosen modes
    modes_hz: tuple[float, ...]
    delay_samples: int
    stable_controller: bool
    check_models: tuple[control.StateSpace, ...]
    disturbance_model: bool | None
    washout_hz: float | None
    performance_output: int = 0


def _as_plant(name, model, shape=None) -> control.StateSpace:
    """The checked plant: discrete, one actuator (and, if given, ``shape``'s sensors)."""
    if isinstance(model, IdentifiedModel):
        model = model.model
    plant = check_system(name, model, discrete=True)
    if plant.ninputs != 1:
        raise ValueError(
            f"{name} must be single-input single-output or single-input with several "
            f"sensors (the budget is one actuator's), got {plant.ninputs} inputs and "
            f"{plant.noutputs} outputs: select the actuator, e.g. {name}[:, 0]"
        )
    if shape is not None and (plant.noutputs, plant.ninputs) != shape:
        raise ValueError(
            f"{name} must have the model's shape {shape} (outputs × inputs), got "
            f"({plant.noutputs}, {plant.ninputs})"
        )
    return plant


def _check_budget_arguments(
    model,
    *,
    disturbance_hz,
    disturbance_amplitude,
    disturbance,
    modes,
    noise_variance,
    u_rms,
    u_peak,
    max_sensitivity,
    estimator,
    rho_range,
    n_points,
    delay_samples,
    stable_controller,
    check_models,
    disturbance_model,
    washout_hz,
    performance_output=0,
) -> _BudgetArguments:
    """Validate :func:`design_for_budget`'s arguments (its Raises section), in its order."""
    plant = _as_plant("model", model)
    if plant.nstates < 1:
        raise ValueError("model must have at least one state, got a static gain")
    n_out = plant.noutputs
    k_out = check_integer("performance_output", performance_output, minimum=0)
    if k_out >= n_out:
        raise ValueError(
            f"performance_output must name one of the model's {n_out} outputs "
            f"(0 … {n_out - 1}), got {k_out}"
        )
    if (u_rms is None) == (u_peak is None):
        raise ValueError("give exactly one budget: u_rms= or u_peak=")
    kind = "rms" if u_rms is not None else "peak"
    budget = check_positive(f"u_{kind}", u_rms if u_rms is not None else u_peak)
    dt = float(plant.dt)
    record = None
    if disturbance is not None:
        if disturbance_amplitude is not None:
            raise ValueError(
                "give the disturbance as a sinusoid (disturbance_hz=, disturbance_amplitude=) "
                "or as a record (disturbance=), not both: a record's amplitude is "
                "sqrt(2) * its std"
            )
        record = _check_record(disturbance, n_out)
        column = record if n_out == 1 else record[:, k_out]
        a = float(math.sqrt(2.0) * np.std(column))
        if disturbance_hz is None:
            disturbance_hz = _spectral_peak_hz(column, dt)
    elif disturbance_hz is None or disturbance_amplitude is None:
        raise ValueError(
            "give the disturbance: disturbance_hz= and disturbance_amplitude= (a sinusoid), "
            "or disturbance= (the sensor's record with the loop open)"
        )
    else:
        a = check_positive("disturbance_amplitude", disturbance_amplitude)
    f_d = check_positive("disturbance_hz", disturbance_hz)
    if f_d >= 0.5 / dt:
        raise ValueError(
            f"disturbance_hz must be below the Nyquist frequency {0.5 / dt:g} Hz, got {f_d:g}"
        )
    V = (
        check_positive("noise_variance", noise_variance)
        if n_out == 1
        else _noise_covariance(noise_variance, n_out)
    )
    estimator = check_choice("estimator", estimator, ("current", "predictor"))
    n_points = check_integer("n_points", n_points, minimum=16)
    lo, hi = _check_range(rho_range)
    s_max = None if max_sensitivity is None else check_positive("max_sensitivity", max_sensitivity)
    if s_max is not None and s_max <= 1.0:
        raise ValueError(
            f"max_sensitivity must exceed 1 (the Bode integral forbids |S| < 1 everywhere), "
            f"got {s_max:g}"
        )
    if n_out == 1:
        gain = abs(complex(frequency_response(plant, f_d)))
    else:
        gain = float(abs(frequency_response(plant, [f_d])[0, k_out, 0]))
    if not gain > 0:
        where = "" if n_out == 1 else f" at performance_output {k_out}"
        raise ValueError(f"the plant has no gain{where} at disturbance_hz = {f_d:g} Hz")
    weighted, modes_hz = _weighted_output(plant, modes)
    delay = check_delay("delay_samples", delay_samples)
    if disturbance_model is not None and not isinstance(disturbance_model, bool):
        raise TypeError(
            f"disturbance_model must be a bool or None, got {type(disturbance_model).__name__}"
        )
    if not isinstance(stable_controller, bool):
        raise TypeError(
            f"stable_controller must be a bool, got {type(stable_controller).__name__}"
        )
    checks = []
    for i, other in enumerate(check_models):
        p = _as_plant(f"check_models[{i}]", other, (n_out, 1))
        if not math.isclose(float(p.dt), dt, rel_tol=1e-9):
            raise ValueError(
                f"check_models[{i}] must have the model's sample time {dt:g} s, "
                f"got {float(p.dt):g} s"
            )
        checks.append(p)
    if isinstance(washout_hz, str):
        if washout_hz != "auto":
            raise ValueError(f'washout_hz must be a number, "auto" or None, got {washout_hz!r}')
        washout_hz = auto_washout_hz(plant, modes_hz or None, f_d)
    elif washout_hz is not None:
        washout_hz = check_positive("washout_hz", washout_hz)
    return _BudgetArguments(
        plant, kind, budget, f_d, a, record, V, estimator, n_points, (lo, hi), s_max, gain,
        weighted, modes_hz, delay, stable_controller, tuple(checks), disturbance_model,
        washout_hz, k_out,
    )  # fmt: skip


#: Largest washout corner :func:`auto_washout_hz` chooses, Hz: thermal drift and a
#: sensor's stand-off are far slower.
MAX_WASHOUT_HZ = 1.0


def auto_washout_hz(plant, modes_hz=None, disturbance_hz=None) -> float:
    """The washout corner :func:`design_for_budget` chooses: ``min(f) / 20``, at most 1 Hz.

    ``f`` runs over `modes_hz` (default: the natural frequencies of the plant's complex
    poles) and `disturbance_hz`. A first-order washout at ``f / 20`` changes the loop at
    ``f`` by a gain of ``0.9988`` and a phase lead of ``2.9°``; thermal drift and a
    stand-off, far slower, are removed.

    Parameters
    ----------
    plant : control.StateSpace
        Discrete plant.
    modes_hz : sequence of float, optional
        The frequencies of the modes to be controlled, Hz.
    disturbance_hz : float, optional
        The disturbance's frequency, Hz.

    Returns
    -------
    float
        The corner in Hz.

    Examples
    --------
    >>> import numpy as np, control
    >>> wn = 2 * np.pi * 30.0
    >>> plant = control.ss(control.tf([wn**2], [1, 0.04 * wn, wn**2])).sample(0.002)
    >>> round(auto_washout_hz(plant), 3), auto_washout_hz(plant, disturbance_hz=35.0)
    (1.0, 1.0)
    >>> round(auto_washout_hz(plant, modes_hz=[10.0]), 3)
    0.5
    """
    freqs = list(modes_hz) if modes_hz else []
    if not freqs:
        dt = float(plant.dt)
        z = np.linalg.eigvals(np.asarray(plant.A, dtype=float))
        z = z[(z.imag > 0) & (np.abs(z) > 0)]
        freqs = list(np.abs(np.log(z)) / (2 * np.pi * dt))
    if disturbance_hz is not None:
        freqs.append(float(disturbance_hz))
    return float(min([MAX_WASHOUT_HZ, *(f / 20.0 for f in freqs if f > 0)]))


def _check_record(disturbance, n_out: int = 1) -> np.ndarray:
    d = np.asarray(disturbance, dtype=float)
    if n_out > 1:
        if d.ndim != 2 or d.shape[1] != n_out:
            raise ValueError(
                f"disturbance must hold the record of each of the model's {n_out} sensors, "
                f"shape (N, {n_out}), got shape {d.shape}"
            )
        return _check_columns(d)
    if d.ndim == 2 and d.shape[1] == 1:
        d = d[:, 0]
    if d.ndim != 1:
        raise ValueError(
            "disturbance must be the single sensor's record, shape (N,) or (N, 1), "
            f"got shape {d.shape}"
        )
    if d.size < 64:
        raise ValueError(f"disturbance must have at least 64 samples, got {d.size}")
    bad = np.flatnonzero(~np.isfinite(d))
    if bad.size:
        raise ValueError(
            f"disturbance has {bad.size} non-finite samples, the first at index {bad[0]}"
        )
    if not np.std(d) > 0:
        raise ValueError("disturbance is constant: no disturbance to reject")
    return d - np.mean(d)


def _check_columns(d: np.ndarray) -> np.ndarray:
    """A several-sensor record's checks, as :func:`_check_record`'s, naming the sensor."""
    if len(d) < 64:
        raise ValueError(f"disturbance must have at least 64 samples, got {len(d)}")
    bad = np.argwhere(~np.isfinite(d))
    if bad.size:
        raise ValueError(
            f"disturbance has {len(bad)} non-finite samples, the first at index {bad[0, 0]} "
            f"of sensor {bad[0, 1]}"
        )
    if not np.all(np.std(d, axis=0) > 0):
        j = int(np.flatnonzero(~(np.std(d, axis=0) > 0))[0])
        raise ValueError(f"disturbance of sensor {j} is constant: check that sensor")
    return d - np.mean(d, axis=0)


def _noise_covariance(noise_variance, p: int) -> np.ndarray:
    """``RN`` (``p × p``) from a variance for every sensor, one per sensor, or a matrix."""
    v = np.asarray(noise_variance, dtype=float)
    if v.ndim == 0:
        v = np.full(p, float(v))
    if v.ndim == 1:
        if v.size != p:
            raise ValueError(
                f"noise_variance must have one variance per sensor ({p}), got {v.size}"
            )
        for j, x in enumerate(v):
            check_positive(f"noise_variance[{j}]", x)
        return np.diag(v)
    if v.shape != (p, p) or not np.all(np.isfinite(v)) or not np.allclose(v, v.T):
        raise ValueError(
            f"noise_variance must be a number, {p} variances or a symmetric ({p}, {p}) "
            f"covariance, got shape {v.shape}"
        )
    if np.min(np.linalg.eigvalsh(v)) <= 0:
        raise ValueError("noise_variance must be a positive-definite covariance")
    return v


def _spectral_peak_hz(record: np.ndarray, dt: float) -> float:
    """Frequency of the largest Welch PSD value above 0 Hz (cvib's segment rule)."""
    f, p = scipy.signal.welch(record, fs=1.0 / dt, nperseg=default_nperseg(record.size))
    k = 1 + int(np.argmax(p[1:-1]))
    return float(f[k])


def _weighted_output(plant, modes) -> tuple[np.ndarray, tuple[float, ...]]:
    """``C``, or ``C Π`` with ``Π`` the spectral projector onto the modes nearest `modes`."""
    C = np.asarray(plant.C, dtype=float)
    if modes is None:
        return C, ()
    wanted = [check_positive("modes", f) for f in np.atleast_1d(np.asarray(modes, float))]
    if not wanted:
        raise ValueError("modes must name at least one frequency in Hz (or be None)")
    A = np.asarray(plant.A, dtype=float)
    dt = float(plant.dt)
    lam, vec = np.linalg.eig(A)
    with np.errstate(divide="ignore"):
        f_n = np.abs(np.log(lam.astype(complex))) / (2 * np.pi * dt)
    pairs = np.flatnonzero(lam.imag > 0)
    if not pairs.size:
        raise ValueError("modes: the model has no complex pole pair (no mode) to weight")
    chosen = set()
    for f in wanted:
        j = pairs[int(np.argmin(np.abs(f_n[pairs] - f)))]
        if abs(f_n[j] - f) > 0.1 * f:
            have = ", ".join(f"{x:.4g}" for x in sorted(f_n[pairs]))
            raise ValueError(
                f"modes: no mode of the model within 10 % of {f:g} Hz (its modes: {have} Hz)"
            )
        chosen.add(int(j))
    keep = np.zeros(lam.size, dtype=bool)
    for j in chosen:  # the pair and its conjugate
        keep |= np.isclose(lam, lam[j]) | np.isclose(lam, np.conj(lam[j]))
    Vi = np.linalg.inv(vec)
    proj = (vec[:, keep] @ Vi[keep, :]).real  # real: conjugate pairs together
    return C @ proj, tuple(sorted(float(f_n[j]) for j in chosen))


class _Infeasible(ValueError):
    """No ρ in the bracket meets the constraints; ``failure`` says what the best fails."""

    def __init__(self, failure: str, message: str):
        super().__init__(message)
        self.failure = failure


def _bisect_rho(args: _BudgetArguments, Q, QN, RN, f) -> tuple[_Trial, str]:
    """The most aggressive feasible design in ``rho_range`` and what limits it.

    Bisection on ``log10 ρ`` down to :data:`LOG_RHO_TOLERANCE`, keeping the feasible end
    (every constraint of :func:`design_for_budget` met). Raises if even the most
    expensive control is infeasible; warns, and returns the cheapest, if even that is
    feasible (``limited_by = "rho_range"``).
    """
    lo, hi = args.rho_range
    top = _evaluate(args, Q, QN, RN, f, hi)
    if top.failure:
        raise _Infeasible(
            top.failure,
            f"even rho = {hi:g} (the most expensive control tried) gives {top.failure}: "
            "raise rho_range[1], the budget or max_sensitivity"
            + (", or drop that check model" if top.failed == "check_models" else ""),
        )
    bottom = _evaluate(args, Q, QN, RN, f, lo)
    if not bottom.failure:
        warnings.warn(
            f"no constraint binds: even rho = {lo:g} (the cheapest control tried) needs only "
            f"a command {args.kind} of {bottom.value:.4g} <= {args.budget:.4g}; the design "
            "is that of rho_range[0]",
            UserWarning,
            stacklevel=3,
        )
        return bottom, "rho_range"
    log_lo, log_hi, best, last_fail = math.log10(lo), math.log10(hi), top, bottom
    while log_hi - log_lo > LOG_RHO_TOLERANCE:
        mid = 0.5 * (log_lo + log_hi)
        trial = _evaluate(args, Q, QN, RN, f, 10.0**mid)
        if trial.failure:
            log_lo, last_fail = mid, trial
        else:
            log_hi, best = mid, trial
    return best, last_fail.failed


def _evaluate(args: _BudgetArguments, Q, QN, RN, f, rho: float) -> _Trial:
    """The design at ``ρ`` and the first constraint it fails (in the order checked)."""
    R = np.array([[rho / args.budget**2]])
    d = design(
        args.plant, Q, R, QN, RN, estimator=args.estimator, delay_samples=args.delay_samples,
        disturbance_hz=(args.disturbance_hz,) if args.disturbance_model else (),
        washout_hz=args.washout_hz,
    )  # fmt: skip
    nan = math.nan
    trial = dict(rho=rho, design=d, R=R, amp=nan, noise_rms=nan, value=math.inf)
    trial |= dict(u_rms=nan, u_peak=nan, s=np.full(f.shape, nan))
    c_radius = _controller_radius(d)
    radius = _radius(d.loop_plant(), d)
    trial |= dict(controller_radius=c_radius, radius=radius, check_radii=())
    if radius >= 1.0:
        return _Trial(**trial, failed="loop stability", failure=f"an unstable loop on the model "
                      f"(closed-loop radius {radius:.6g})")  # fmt: skip
    looped = d.loop_plant()
    if args.record is None:
        amp, noise_rms = _command(looped, d, args.disturbance_hz, args.disturbance_amplitude,
                                  args.noise_variance, args.gain)  # fmt: skip
        u_rms = math.hypot(amp / math.sqrt(2), noise_rms)
        u_peak = amp + PEAK_SIGMAS * noise_rms
    else:
        amp, noise_rms = nan, nan
        u = simulate(_command_system(looped, d), args.record)[:, 0]
        u_rms, u_peak = float(np.sqrt(np.mean(u**2))), float(np.max(np.abs(u)))
    value = u_rms if args.kind == "rms" else u_peak
    with np.errstate(all="ignore"):  # the internal model's pole on the grid: |C| = inf
        c_f = frequency_response(d.controller, f)
        s = _sensitivity_magnitude(frequency_response(looped, f), c_f, f, d.disturbance_hz)
    check_radii, check_peaks = [], []
    for p in args.check_models:
        lp = d.loop_plant(p)
        check_radii.append(_radius(lp, d))
        with np.errstate(all="ignore"):
            check_peaks.append(
                float(
                    np.max(
                        _sensitivity_magnitude(frequency_response(lp, f), c_f, f, d.disturbance_hz)
                    )
                )
            )
    check_radii = tuple(check_radii)
    trial |= dict(amp=amp, noise_rms=noise_rms, value=value, u_rms=u_rms, u_peak=u_peak, s=s)
    trial["check_radii"] = check_radii
    failed, failure = "", ""
    if value > args.budget:
        failed, failure = (
            "budget",
            f"a command {args.kind} of {value:.4g} > the budget {args.budget:.4g}",
        )
    elif args.max_sensitivity is not None and np.max(s) > args.max_sensitivity:
        failed = "sensitivity"
        failure = f"a peak |S| of {np.max(s):.4g} > max_sensitivity = {args.max_sensitivity:g}"
    elif args.stable_controller and c_radius >= 1.0:
        failed = "controller stability"
        failure = f"an unstable controller (pole radius {c_radius:.6g})"
    elif check_radii and max(check_radii) >= 1.0:
        i = int(np.argmax(check_radii))
        failed = "check_models"
        failure = (
            f"an unstable loop on check_models[{i}] (closed-loop radius {check_radii[i]:.6g})"
        )
    elif args.max_sensitivity is not None and max(check_peaks, default=0.0) > args.max_sensitivity:
        i = int(np.argmax(check_peaks))
        failed = "check_models"
        failure = (
            f"a peak |S| of {check_peaks[i]:.4g} > max_sensitivity = {args.max_sensitivity:g} "
            f"on check_models[{i}]"
        )
    return _Trial(**trial, failed=failed, failure=failure)


@dataclass(frozen=True, eq=False)
class _Trial:
    """One design of the bisection, what it gives, and the constraint it fails ("": none)."""

    rho: float
    design: LQGDesign
    R: np.ndarray
    amp: float
    noise_rms: float
    value: float
    u_rms: float
    u_peak: float
    s: np.ndarray
    controller_radius: float
    radius: float
    check_radii: tuple[float, ...]
    failed: str
    failure: str


def _sensitivity_magnitude(p_f, c_f, f, notch_hz) -> np.ndarray:
    """``|1 / (1 + P C)|`` on the grid ``f`` (Hz): 0 where the controller is not finite at
    a frequency of its disturbance model (``notch_hz``: its pole on the unit circle, where
    the internal model nulls ``S``), and ``inf`` (a failed constraint, never a skipped
    one) wherever else it is not finite."""
    if np.ndim(c_f) == 3:  # one actuator, several sensors: S_i = 1 / (1 + F P), a scalar
        with np.errstate(invalid="ignore"):
            s = np.abs(1.0 / (1.0 + (c_f @ p_f)[:, 0, 0]))
        c_finite = np.all(np.isfinite(c_f), axis=(1, 2))
    else:
        s = np.abs(1.0 / (1.0 + p_f * c_f))
        c_finite = np.isfinite(c_f)
    at_notch = np.isin(f, np.asarray(notch_hz, dtype=float)) & ~c_finite
    s = np.where(at_notch, 0.0, s)
    return np.where(np.isfinite(s), s, np.inf)


def _controller_radius(d: LQGDesign) -> float:
    """Largest ``|pole|`` of the controller, leaving out its disturbance model's poles
    ``e^{±j2πf dt}`` (intended on the unit circle, the internal model)."""
    poles = np.linalg.eigvals(np.asarray(d.controller.A, dtype=float))
    for f in d.disturbance_hz:
        z = np.exp(2j * np.pi * f * d.dt)
        for target in (z, np.conj(z)):
            if poles.size:
                k = int(np.argmin(np.abs(poles - target)))
                if abs(poles[k] - target) < 1e-6:
                    poles = np.delete(poles, k)
    return float(np.max(np.abs(poles), initial=0.0))


def _radius(looped: control.StateSpace, d: LQGDesign) -> float:
    closed = control.feedback(looped, d.controller)
    return float(np.max(np.abs(np.linalg.eigvals(np.asarray(closed.A, dtype=float)))))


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
    """``-C S``: from a disturbance at the sensor (or the sensor noise) to the command.

    ``plant`` is the plant as the controller meets it (:meth:`LQGDesign.loop_plant`)."""
    return control.feedback(-d.controller, plant, sign=1)  # u = -C (v + P u)


def _command(plant, d, f_d, a, V, gain=None) -> tuple[float, float]:
    """Amplitude of the command's sinusoid and RMS of its noise part (exact, steady).

    With several sensors ``V`` is their noise covariance ``RN`` and the sinusoid enters
    at the actuator, ``a / gain`` (``gain = |P_k(f_d)|``, the performance output's), so
    that the command is ``-F S_o P d_u = -T_i d_u``."""
    cs = _command_system(plant, d)
    A, B, C, D = (np.asarray(x, dtype=float) for x in control.ssdata(cs))
    if plant.noutputs > 1:
        h = frequency_response(cs, [f_d])[0] @ frequency_response(plant, [f_d])[0]
        amp = float(abs(h[0, 0])) * a / gain
        _, (scale, _) = scipy.linalg.matrix_balance(A, permute=False, separate=True)
        A, B, C = A * scale[None, :] / scale[:, None], B / scale[:, None], C * scale[None, :]
        X = scipy.linalg.solve_discrete_lyapunov(A, B @ V @ B.T)
        var = float((C @ X @ C.T + D @ V @ D.T)[0, 0])
        return amp, math.sqrt(max(var, 0.0))
    amp = abs(complex(frequency_response(cs, f_d))) * a
    # a diagonal scaling by powers of two first (exact): the loop's states can differ by
    # orders of magnitude in scale, which the Kronecker solve of small systems dislikes
    _, (scale, _) = scipy.linalg.matrix_balance(A, permute=False, separate=True)
    A, B, C = A * scale[None, :] / scale[:, None], B / scale[:, None], C * scale[None, :]
    X = scipy.linalg.solve_discrete_lyapunov(A, B @ B.T)
    h2_sq = float((C @ X @ C.T + D @ D.T)[0, 0])
    return amp, math.sqrt(max(V * h2_sq, 0.0))
