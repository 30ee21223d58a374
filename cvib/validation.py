r"""Checking an identified model before it is used: the residual test (MATLAB's ``resid``).

A model that describes the data leaves *one-step prediction errors* that are white (no
structure left to predict) and independent of the past inputs (nothing the input caused is
left unexplained). :func:`residual_test` computes those errors on a record — ideally one
the model was not identified on — and tests both:

- **whiteness**: the Ljung–Box portmanteau statistic (for several outputs its
  multivariate form, Hosking 1980)

  .. math::

      Q = N (N + 2) \sum_{\tau=1}^{M} \frac{\operatorname{tr}\!\left(
          C_\tau^T C_0^{-1} C_\tau C_0^{-1}\right)}{N - \tau},
      \qquad C_\tau = \frac{1}{N} \sum_k e[k]\, e[k-\tau]^T,

  against the ``confidence`` quantile of :math:`\chi^2(l^2 M)`;
- **independence of past inputs**: with :math:`\varphi[k] = [u[k]; u[k-1]; \dots;
  u[k-M]]`, :math:`\hat r = \tfrac{1}{N'} \sum_k \varphi[k]\, e[k]^T` and
  :math:`R_\varphi = \tfrac{1}{N'} \sum_k \varphi[k] \varphi[k]^T`, the statistic

  .. math::

      \zeta = N' \operatorname{tr}\!\left(\Sigma_e^{-1}\, \hat r^T R_\varphi^{-1} \hat r\right)

  is :math:`\chi^2(l\, m (M + 1))` when ``e`` is white and independent of ``u``
  (Ljung, *System Identification*, 2nd ed., 1999, §16.6). It accounts for a coloured
  input, which the per-lag bounds alone do not.

**Reading the verdicts** (Ljung, §16.6). ``independent`` tests the dynamics from ``u`` to
``y`` (poles, ``B``, ``D``); ``white`` tests them *and* the noise model (the Kalman gain
``L``). A model whose dynamics are right but whose ``L`` is off fails ``white`` only. On
long records the test sees even the estimation error of ``L``: for the two-mode structure
of the tests (white output noise, so the true ``L`` is 0), n4sid's ``C L`` is about 0.03,
which leaves a lag-1 autocorrelation of about −0.03, twice the band at 5,000 samples;
tested on the 1,250 held-back samples of such a record the right order passes. Test on
held-back data, as for the simulation fit.

One joint test each, rather than "every lag inside its band", because with 25 lags at
99 % one lag in five records would stray outside by chance. The per-lag correlations and
their bands are returned too, for the plot (:meth:`ResidualTest.plot`), as MATLAB shows
them: :math:`\pm z/\sqrt{N}` for the autocorrelation and, for the cross-correlation,
:math:`\pm z \sqrt{\sum_{|k| \le M} \rho_{ee}(k) \rho_{uu}(k) / N}` (Bartlett's formula,
which widens the band for a coloured input), with :math:`z` the two-sided normal quantile
of ``confidence``.

**Many outputs** (a modal test with dozens of accelerometers): the joint verdict says
*whether*, the table :attr:`ResidualTest.outputs` says *where*. It repeats both tests on
each output's errors alone (``Q_i`` against ``χ²(M)``, ``ζ_i`` against ``χ²(m (M + 1))``)
at the level ``1 − (1 − confidence) / l``, so that a model that describes the data passes
on all ``l`` outputs together with probability at least ``confidence``;
:attr:`ResidualTest.message` names the outputs that fail and what to try next, and
:meth:`ResidualTest.plot` draws small multiples, one panel per output.

The errors come from the model's innovation form, the Kalman predictor
``x̂[k+1] = A x̂[k] + B u[k] + L (y[k] − C x̂[k] − D u[k])`` (the Kalman gain ``L`` of the
:class:`~cvib.subspace.IdentifiedModel`; a plain state-space model has no noise model and
gives its simulation errors). Its initial state is unknown; by default it is fitted by
least squares (what MATLAB's ``resid`` does with ``InitialCondition='estimate'``), or the
first samples, until the predictor's slowest mode has decayed to 1 %, are discarded.

**A model set from one record.** One identification is one draw; how far could another
noise realisation have moved it? :func:`bootstrap_models` answers from the record itself,
by a residual bootstrap: the one-step prediction errors are resampled in blocks and fed,
with the same input, through the model's innovation form, and each new record is
identified again with the same options (:class:`ModelSet`). :func:`robustness_over`
closes a controller designed on the nominal model around every member: its worst disk
margin over the set and the fraction it destabilises (:class:`Robustness`), figures known
before the loop meets the structure. The set holds the estimation error of the model
structure, not what the structure lacks (another actuator, an unmodelled mode).
:func:`asymptotic_models` is the textbook alternative: models drawn from the asymptotic
(prediction-error) covariance of the model's ARMAX parameters.

Examples
--------
>>> import numpy as np, control, cvib
>>> true = control.ss([[0.9, 0.2], [-0.2, 0.9]], [[1.0], [0.0]], [[1.0, 0.5]], [[0.0]], 1.0)
>>> rng = np.random.default_rng(0)
>>> u = rng.standard_normal(3000)
>>> y = control.forced_response(true, U=u).outputs + 0.1 * rng.standard_normal(3000)
>>> fit = cvib.n4sid(u[:2000], y[:2000], 2, dt=1.0)
>>> result = cvib.residual_test(fit, u[2000:], y[2000:])
>>> result.white, result.independent
(True, True)
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import control
import numpy as np
import pandas as pd
import scipy.signal
import scipy.stats

from . import _mimo
from ._lti import check_system, observability_rows, simulate, state_trajectory
from ._residuals import (
    EXPLAINED_MIN,  # noqa: F401  (re-exported: the message's threshold)
    INPUT_RANK_RTOL,  # noqa: F401  (re-exported)
    cross_correlation,
    independence,
    per_output,
    plot_grid,
    verdict_message,
    whiteness,
)
from ._validate import (
    check_array,
    check_choice,
    check_in_range,
    check_integer,
    check_real,
    check_rng,
    counted,
)
from .loop import sensitivity
from .lqg import LQGDesign
from .subspace import IdentifiedModel, n4sid

__all__ = [
    "ModelSet",
    "ResidualTest",
    "Robustness",
    "asymptotic_models",
    "bootstrap_models",
    "neighbouring_models",
    "residual_test",
    "robustness_over",
]

INITIAL = ("fit", "discard")

#: With ``initial="discard"``, samples are dropped until the predictor's slowest mode has
#: decayed to this fraction of its initial value.
DISCARD_DECAY = 0.01

#: The initial state is fitted on the first samples only, until the predictor's slowest
#: mode has decayed to this fraction (the rest of the free response is below rounding).
FIT_DECAY = 1e-12

#: :meth:`ResidualTest.plot` draws one panel per output (a grid of small multiples)
#: instead of one row per correlation when there would be more rows than this.
STACK_ROWS_MAX = 8

PLOT_LAYOUTS = ("auto", "stack", "grid")


@dataclass(frozen=True, eq=False)
class ResidualTest:
    """Result of :func:`residual_test`: the two verdicts, their statistics, the correlations.

    Attributes
    ----------
    white : bool
        The prediction errors pass the whiteness (Ljung–Box) test at :attr:`confidence`.
    independent : bool
        The prediction errors pass the test of independence of past inputs.
    confidence : float
        Confidence level of both tests and of the bands (e.g. 0.99).
    max_lag : int
        Largest lag ``M`` in samples.
    lags : numpy.ndarray
        ``0, 1, …, M`` (samples); multiply by ``dt`` for s.
    autocorrelation : numpy.ndarray, shape (M + 1, l, l)
        ``C_τ[i, j] / sqrt(C_0[i, i] C_0[j, j])``: the normalised autocorrelation of the
        errors (1 on the diagonal at lag 0).
    autocorrelation_bound : float
        Half-width of the band ``z / sqrt(N)`` for lags ≥ 1.
    cross_correlation : numpy.ndarray, shape (M + 1, l, m)
        Normalised correlation of output error ``i`` at ``k`` with input ``j`` at ``k − τ``.
    cross_correlation_bound : numpy.ndarray, shape (M + 1, l, m)
        Half-width of its band (Bartlett's formula; the same at every lag).
    whiteness_statistic, whiteness_threshold : float
        ``Q`` and the ``confidence`` quantile of ``χ²(whiteness_dof)``.
    whiteness_dof : int
        ``l² M``.
    independence_statistic, independence_threshold : float
        ``ζ`` and the ``confidence`` quantile of ``χ²(independence_dof)``.
    independence_dof : int
        ``l m (M + 1)`` (fewer when the input does not excite every lag direction).
    initial : str
        How the initial transient was handled: ``"fit"`` (initial state of the predictor
        estimated by least squares, every sample kept) or ``"discard"`` (zero initial
        state, the first :attr:`n_discarded` samples dropped).
    n_discarded : int
        Samples dropped at the start (0 with ``initial="fit"``).
    residuals : numpy.ndarray, shape (N, l)
        The one-step prediction errors tested, in the output's units.
    residual_covariance : numpy.ndarray, shape (l, l)
        Their covariance ``C_0`` (output units squared): an estimate of the measurement
        noise the controller will see (``V`` of an LQG design).
    x0 : numpy.ndarray or None
        The fitted initial state of the predictor (None with ``initial="discard"``).
    outputs : pandas.DataFrame
        One row per output (``output``: its column of ``y``, from 0), the two tests on
        that output's errors alone: ``whiteness_statistic`` (the univariate Ljung–Box
        ``Q_i``) against ``whiteness_threshold`` (``χ²(M)``), ``white``;
        ``independence_statistic`` (``ζ_i``, Ljung's statistic of ``e_i`` against the
        past inputs) against ``independence_threshold`` (``χ²(m (M + 1))``),
        ``independent``; ``passed`` (both); ``explained`` (``1 − var(e_i) / var(y_i)``,
        the share of the output the predictor explains) and ``constant_run`` (the longest
        stretch, in samples, over which ``y_i`` repeats one value while the input moves,
        when it reaches 64, ``DEAD_RUN``; else 0) and ``clipped`` (samples in runs of 3
        or more at the output's own maximum or minimum, as :func:`cvib.load_record` calls
        a channel clipped: a saturated sensor or converter). Each output is tested at
        the level ``1 − (1 − confidence) / l`` (Bonferroni), so that all ``l`` outputs
        of a model that describes the data pass together with probability at least
        ``confidence``; with one output the row is the joint test.
        ``attrs["confidence_per_output"]`` holds that level.
    message : str
        The verdict in words: the outputs that fail which test, and what to try next.
    """

    white: bool
    independent: bool
    confidence: float
    max_lag: int
    lags: np.ndarray = field(repr=False)
    autocorrelation: np.ndarray = field(repr=False)
    autocorrelation_bound: float = field(repr=False)
    cross_correlation: np.ndarray = field(repr=False)
    cross_correlation_bound: np.ndarray = field(repr=False)
    whiteness_statistic: float
    whiteness_threshold: float
    whiteness_dof: int
    independence_statistic: float
    independence_threshold: float
    independence_dof: int
    initial: str
    n_discarded: int
    residuals: np.ndarray = field(repr=False)
    residual_covariance: np.ndarray = field(repr=False)
    x0: np.ndarray | None = field(repr=False)
    outputs: pd.DataFrame | None = field(default=None, repr=False)
    message: str = field(default="", repr=False)

    @property
    def passed(self) -> bool:
        """Both tests passed: the model leaves nothing the data could still explain."""
        return bool(self.white and self.independent)

    def plot(self, *, dt: float | None = None, layout: str = "auto"):
        """The correlations with their bands, as MATLAB's ``resid`` draws them.

        ``layout="stack"``: one panel per output for the autocorrelation (lags 1 … M),
        then one per output–input pair for the cross-correlation (lags 0 … M); the shaded
        band is the per-lag ``confidence`` band, the title gives the two joint tests.

        ``layout="grid"``, for many outputs: small multiples, one panel per output, with
        every correlation divided by its band (the band is ±1 in every panel): the
        autocorrelation as stems, the cross-correlation with each input as a line. A
        panel's title gives the output and its two statistics over their thresholds
        (:attr:`outputs`), in red when the output fails.

        Parameters
        ----------
        dt : float, optional
            Sample time in s: the lag axis is then in s instead of samples.
        layout : {"auto", "stack", "grid"}, default "auto"
            ``"auto"`` stacks the panels when there are at most
            :data:`STACK_ROWS_MAX` (8) of them (``l + l m``), else draws the grid.

        Returns
        -------
        matplotlib.figure.Figure
            A figure not registered with pyplot (display it in Jupyter as the last
            expression of a cell, or ``fig.savefig(...)``).

        Examples
        --------
        >>> import numpy as np, control, cvib
        >>> sys = control.ss([[0.5]], [[1.0]], [[1.0]], [[0.0]], 1.0)
        >>> rng = np.random.default_rng(1)
        >>> u = rng.standard_normal(500)
        >>> y = control.forced_response(sys, U=u).outputs + 0.1 * rng.standard_normal(500)
        >>> fit = cvib.n4sid(u, y, 1, dt=1.0, horizon=5, feedthrough=False)
        >>> fig = cvib.residual_test(fit, u, y).plot()
        >>> len(fig.axes)
        2
        """
        from matplotlib.figure import Figure

        layout = check_choice("layout", layout, PLOT_LAYOUTS)
        scale, unit = (1.0, "samples") if dt is None else (check_real("dt", dt), "s")
        l, m = self.cross_correlation.shape[1:]  # noqa: E741
        rows = l + l * m
        if layout == "grid" or (layout == "auto" and rows > STACK_ROWS_MAX):
            return plot_grid(self, scale, unit)
        fig = Figure(figsize=(7.5, 1.7 * rows + 0.9), layout="constrained")
        axes = fig.subplots(rows, 1, squeeze=False)[:, 0]
        lags = self.lags * scale
        for i in range(l):
            ax = axes[i]
            bound = self.autocorrelation_bound
            ax.axhspan(-bound, bound, color="C0", alpha=0.15, lw=0)
            ax.stem(lags[1:], self.autocorrelation[1:, i, i], basefmt="k-", markerfmt="C0.")
            ax.set_ylabel(f"auto e{i}" if l > 1 else "auto e")
        for i in range(l):
            for j in range(m):
                ax = axes[l + i * m + j]
                bound = float(self.cross_correlation_bound[0, i, j])
                ax.axhspan(-bound, bound, color="C1", alpha=0.15, lw=0)
                ax.stem(lags, self.cross_correlation[:, i, j], basefmt="k-", markerfmt="C1.")
                ax.set_ylabel(f"e{i}, u{j}" if l * m > 1 else "e, u")
        axes[-1].set_xlabel(f"lag ({unit}; input leads the error)")
        fig.suptitle(self._title(), fontsize="medium")
        return fig

    def _title(self) -> str:
        verdict = {True: "passes", False: "fails"}
        return (
            f"whiteness {verdict[self.white]} (Q = {self.whiteness_statistic:.3g} vs "
            f"{self.whiteness_threshold:.3g}); independence {verdict[self.independent]} "
            f"(ζ = {self.independence_statistic:.3g} vs {self.independence_threshold:.3g}); "
            f"{100 * self.confidence:g} %"
        )


def residual_test(
    fit: IdentifiedModel | control.StateSpace,
    u: Any,
    y: Any,
    *,
    max_lag: int = 25,
    confidence: float = 0.99,
    initial: str = "fit",
) -> ResidualTest:
    """Test the one-step prediction errors of a model for whiteness and independence.

    The check before a model is used for design, as MATLAB's ``resid``: run it on data
    held back from the identification (:meth:`cvib.records.Record.split`). See the module
    docstring for the two statistics and the bands. A model of too low an order leaves
    structure in the errors (a missing resonance rings in them: not white) that the input
    explains (not independent); an over-fitted model can pass on the identification data
    and fail on fresh data.

    Parameters
    ----------
    fit : IdentifiedModel or control.StateSpace
        The model: an :class:`~cvib.subspace.IdentifiedModel` (its innovation form, Kalman
        gain ``fit.L``, gives the predictor) or a discrete ``control.StateSpace`` (no noise
        model: the errors are its simulation errors, ``L = 0``).
    u : array_like, shape (N,) or (N, m)
        Input record, at the model's sample time (same units as in identification).
    y : array_like, shape (N,) or (N, l)
        Output record, same length.
    max_lag : int, default 25
        Largest lag ``M`` in samples (``>= 1``, and below ``N / 4``).
    confidence : float, default 0.99
        Confidence level of the tests and bands, in ``(0.5, 1)``.
    initial : {"fit", "discard"}, default "fit"
        The predictor's initial state: ``"fit"`` estimates it by least squares from the
        record (every sample kept); ``"discard"`` starts from zero and drops the samples
        until the predictor's slowest mode has decayed to :data:`DISCARD_DECAY` (1 %).

    Returns
    -------
    ResidualTest
        ``white``, ``independent``, the statistics, the correlations and their bands, the
        errors and their covariance; ``.outputs`` (the two tests on each output alone, a
        table for many sensors), ``.message`` (the outputs that fail and what to try
        next); ``.plot()`` (small multiples for many outputs).

    Raises
    ------
    TypeError
        `fit` neither an ``IdentifiedModel`` nor a ``StateSpace``; a non-integer `max_lag`.
    ValueError
        A continuous model, `u` or `y` of the wrong width or length, NaN or Inf, a
        `max_lag` too large for the record, `confidence` outside ``(0.5, 1)``, an unknown
        `initial`, errors that are identically zero.

    Warns
    -----
    UserWarning
        An unstable predictor (``A − L C`` with a pole on or outside the unit circle): its
        errors grow and the test says little.

    Examples
    --------
    A two-mode model tested with the right order and with one mode missing:

    >>> import numpy as np, control, cvib
    >>> modes = [control.tf([w**2], [1, 0.04 * w, w**2]) for w in (2 * np.pi * 5, 2 * np.pi * 17)]
    >>> true = control.ss(control.parallel(*modes)).sample(0.01)
    >>> rng = np.random.default_rng(2)
    >>> u = rng.standard_normal(5000)
    >>> y0 = control.forced_response(true, U=u).outputs
    >>> y = y0 + 0.1 * np.std(y0) * rng.standard_normal(5000)
    >>> for order in (4, 2):
    ...     fit = cvib.n4sid(u[:3750], y[:3750], order, dt=0.01)
    ...     r = cvib.residual_test(fit, u[3750:], y[3750:])
    ...     print(order, r.white, r.independent)
    4 True True
    2 False False

    The table has one row per output (here one), the message says what to try next:

    >>> r.outputs.loc[0, ["white", "independent", "passed"]].tolist()
    [False, False, False]
    >>> r.message.split(". Next: ")[1][:43]
    'the input still explains part of the errors'
    """
    model, K = _predictor_gain(fit)
    initial = check_choice("initial", initial, INITIAL)
    confidence = check_in_range("confidence", confidence, 0.5, 1.0, low_open=True, high_open=True)
    max_lag = check_integer("max_lag", max_lag, minimum=1)
    u2 = _columns("u", u, model.ninputs)
    y2 = _columns("y", y, model.noutputs)
    if len(u2) != len(y2):
        raise ValueError(f"u and y must have the same length, got {len(u2)} and {len(y2)}")
    A, B, C, D = (np.asarray(x, dtype=float) for x in control.ssdata(model))
    Ap = A - K @ C
    radius = _predictor_radius(Ap)
    e, x0, n_discarded = _prediction_errors(Ap, B, C, D, K, u2, y2, initial, radius)
    u_used = u2[n_discarded:]
    n = len(e)
    _check_max_lag(max_lag, n, u2.shape[1], n_discarded)
    C0 = e.T @ e / n
    if np.any(np.diag(C0) <= 0):
        raise ValueError("the prediction errors are identically zero: nothing to test")
    z = float(scipy.stats.norm.ppf(0.5 + confidence / 2))
    auto_n, q_stat, q_dof = whiteness(e, C0, max_lag)
    q_limit = float(scipy.stats.chi2.ppf(confidence, q_dof))
    cross_n, cross_bound = cross_correlation(e, u_used, C0, auto_n, max_lag, z)
    zeta, zeta_dof, zeta_each = independence(e, u_used, max_lag)
    zeta_limit = float(scipy.stats.chi2.ppf(confidence, zeta_dof))
    outputs = per_output(
        auto_n,
        n,
        max_lag,
        zeta_each,
        zeta_dof // e.shape[1],
        confidence,
        e,
        y2[n_discarded:],
        u_used,
    )
    white, independent = bool(q_stat <= q_limit), bool(zeta <= zeta_limit)
    return ResidualTest(
        white=white,
        independent=independent,
        confidence=confidence,
        max_lag=max_lag,
        lags=np.arange(max_lag + 1),
        autocorrelation=auto_n,
        autocorrelation_bound=z / math.sqrt(n),
        cross_correlation=cross_n,
        cross_correlation_bound=cross_bound,
        whiteness_statistic=q_stat,
        whiteness_threshold=q_limit,
        whiteness_dof=q_dof,
        independence_statistic=zeta,
        independence_threshold=zeta_limit,
        independence_dof=zeta_dof,
        initial=initial,
        n_discarded=n_discarded,
        residuals=e,
        residual_covariance=C0,
        x0=x0,
        outputs=outputs,
        message=verdict_message(fit, white, independent, outputs, confidence),
    )


def _predictor_gain(fit) -> tuple[control.StateSpace, np.ndarray]:
    """The model and its predictor gain: ``fit.L`` of an identification, else 0."""
    if isinstance(fit, IdentifiedModel):
        model = check_system("fit.model", fit.model, discrete=True)
        return model, np.asarray(fit.L, dtype=float)
    if isinstance(fit, control.StateSpace | control.TransferFunction):
        model = check_system("fit", fit, discrete=True)
        return model, np.zeros((model.nstates, model.noutputs))
    raise TypeError(
        "fit must be an IdentifiedModel (from cvib.n4sid) or a discrete "
        f"control.StateSpace, got {type(fit).__name__}"
    )


def _predictor_radius(Ap: np.ndarray) -> float:
    """Spectral radius of the predictor ``A − K C``; warns (for the caller's caller) if >= 1."""
    radius = float(np.max(np.abs(np.linalg.eigvals(Ap)))) if Ap.size else 0.0
    if radius >= 1.0:
        warnings.warn(
            f"the predictor A − K C is unstable (spectral radius {radius:.4g}): its errors "
            "grow over the record, and the residual test says little; identify a stable "
            "model (n4sid(..., stable=True)) or check K",
            UserWarning,
            stacklevel=3,
        )
    return radius


def _check_max_lag(max_lag: int, n: int, m: int, n_discarded: int) -> None:
    """Raise if ``n`` errors (``m`` inputs) are too few for lags up to ``max_lag``."""
    if n < 4 * max_lag or n - max_lag < m * (max_lag + 1) + 1:
        raise ValueError(
            f"max_lag={max_lag} is too large for {n} samples"
            + (f" (after discarding {n_discarded})" if n_discarded else "")
            + f": use max_lag <= {max(1, n // 4 - 1)} or a longer record"
        )


def _columns(name: str, value: Any, width: int) -> np.ndarray:
    arr = check_array(name, value, ndim=(1, 2), min_length=2)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.shape[1] != width:
        raise ValueError(
            f"{name} must have {counted(width, 'channel')} like the model, got {arr.shape}"
        )
    return arr


def _decay_samples(radius: float, fraction: float, cap: int) -> int:
    """Samples for a mode of spectral radius ``radius`` to decay to ``fraction``."""
    if radius <= 0.0:
        return 1
    if radius >= 1.0:
        return cap
    return min(cap, max(1, math.ceil(math.log(fraction) / math.log(radius))))


def _prediction_errors(Ap, B, C, D, K, u2, y2, initial, radius):
    """One-step prediction errors ``y − ŷ[k|k-1]``, the fitted x0, samples discarded."""
    n_y = C.shape[0]
    predictor = control.ss(
        Ap, np.hstack([B - K @ D, K]), C, np.hstack([D, np.zeros((n_y, n_y))]), 1.0
    )
    uy = np.hstack([u2, y2])
    e = y2 - simulate(predictor, uy)  # from a zero initial state
    N, n = len(y2), Ap.shape[0]
    if initial == "discard":
        k = _decay_samples(radius, DISCARD_DECAY, N // 2)
        return e[k:], None, k
    if n == 0:
        return e, np.zeros(0), 0
    k = _decay_samples(radius, FIT_DECAY, N)
    O = observability_rows(Ap, C, k).reshape(k * n_y, n)  # noqa: E741
    x0, *_ = np.linalg.lstsq(O, e[:k].reshape(-1), rcond=None)
    e = e.copy()
    e[:k] -= (O @ x0).reshape(k, n_y)
    return e, x0, 0


# --------------------------------------------------------------------------------------
# A model set from one record, and a controller's robustness over it
# --------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class ModelSet:
    """Models the data allow: re-identifications of bootstrap records (:func:`bootstrap_models`).

    Attributes
    ----------
    nominal : IdentifiedModel
        The model the bootstrap records were made from.
    models : tuple of IdentifiedModel
        The members: one re-identification per bootstrap record that succeeded (and, with
        ``stable_only``, has a stable ``A``).
    n_records : int
        Bootstrap records made (``n_models``).
    n_failed : int
        Re-identifications that raised (no model).
    n_unstable : int
        Re-identifications left out because their ``A`` has an eigenvalue on or outside
        the unit circle (``stable_only=True``; else 0).
    block_length : int
        Length of the resampled blocks of prediction errors, samples (0 for
        :func:`asymptotic_models`: no resampling).
    options : dict
        The :func:`cvib.n4sid` keyword arguments of every re-identification (for
        :func:`asymptotic_models`: ``parametrisation``, ``n_parameters``, ``sigma2``,
        ``n_discarded``).
    """

    nominal: IdentifiedModel
    models: tuple[IdentifiedModel, ...]
    n_records: int
    n_failed: int
    n_unstable: int
    block_length: int
    options: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.models)


def _bootstrap_options(fit: IdentifiedModel, options: dict) -> dict:
    """:func:`cvib.n4sid` options that reproduce ``fit``'s structure, updated by ``options``."""
    D = np.asarray(fit.model.D, dtype=float)
    base = {
        "order": fit.order,
        "dt": fit.dt,
        "horizon": fit.horizon,
        "weighting": fit.weighting,
        "estimator": fit.estimator,
        "feedthrough": bool(np.any(D != 0.0)),
    }
    return {**base, **options}


def _fit_first(fit, u, y) -> tuple[Any, Any, Any]:
    """``(fit, u, y)``, also from :func:`bootstrap_models`' old order ``(u, y, fit)``."""
    if isinstance(y, IdentifiedModel) and not isinstance(fit, IdentifiedModel):
        warnings.warn(
            "bootstrap_models(u, y, fit) is now bootstrap_models(fit, u, y), the order of "
            "residual_test(fit, u, y); the old order is accepted for one release",
            DeprecationWarning,
            stacklevel=3,
        )
        return y, fit, u
    return fit, u, y


def bootstrap_models(
    fit: IdentifiedModel,
    u: Any,
    y: Any,
    *,
    n_models: int = 50,
    rng: np.random.Generator | int | None,
    block_length: int | None = None,
    stable_only: bool = True,
    **options: Any,
) -> ModelSet:
    r"""A set of models from one record: a residual (innovation) bootstrap of an identification.

    The record is not resampled as it is (a chirp's blocks would carry different frequency
    bands); its *prediction errors* are. With the one-step prediction errors ``e`` of
    ``fit`` on ``(u, y)`` (its Kalman predictor, initial state fitted: the innovations of
    eq. ``x[k+1] = A x[k] + B u[k] + L e[k]``, ``y[k] = C x[k] + D u[k] + e[k]``), each
    bootstrap record keeps the input ``u`` and replaces the output by the innovation form
    of ``fit`` driven by ``u`` and a resampled error sequence ``e*`` (moving blocks of
    ``block_length`` samples drawn with replacement, centred; zero initial state):

    .. math::

        x^*[k+1] = A x^*[k] + B u[k] + L e^*[k], \qquad y^*[k] = C x^*[k] + D u[k] + e^*[k].

    :func:`cvib.n4sid` then identifies each bootstrap record with the options of ``fit``
    (order, horizon, weighting, estimator, feedthrough; ``options`` override them). The
    spread of the members is the estimation error of the identification *for this model
    structure and this input*: it sees the noise, not a structure the model lacks
    (unmodelled modes, another actuator channel), nor the bias the true system would add.
    A user who knows the structure is stable (a passive beam) keeps only stable members
    (``stable_only``).

    The arguments come in :func:`residual_test`'s order, ``(fit, u, y)``; the old order
    ``(u, y, fit)`` is accepted for one release, with a ``DeprecationWarning``.

    Parameters
    ----------
    fit : IdentifiedModel
        The identification of ``(u, y)`` (:func:`cvib.n4sid`); its ``A`` must be stable,
        for its innovation form is simulated.
    u : array_like, shape (n_samples,) or (n_samples, n_inputs)
        The identification record's input (e.g. V before the ×30 amplifier).
    y : array_like, shape (n_samples,) or (n_samples, n_outputs)
        Its output (e.g. µm).
    n_models : int, default 50
        Bootstrap records (``>= 1``).
    rng : numpy.random.Generator or int
        Source of the resampling.
    block_length : int, optional
        Samples per resampled block (``>= 1``); default ``ceil(n_samples ** (1/3))``, which
        keeps a short correlation the errors may have left.
    stable_only : bool, default True
        Leave out members whose ``A`` has an eigenvalue on or outside the unit circle.
    **options
        Keyword arguments of :func:`cvib.n4sid` for the re-identifications, overriding
        those taken from ``fit`` (``order``, ``dt``, ``horizon``, ``weighting``,
        ``estimator``, ``feedthrough``: ``D = 0`` if ``fit``'s is); e.g. ``stable=False``.

    Returns
    -------
    ModelSet

    Raises
    ------
    TypeError
        If ``fit`` is not an :class:`~cvib.subspace.IdentifiedModel`.
    ValueError
        If ``fit``'s ``A`` is unstable, ``u``/``y`` do not match it, or ``n_models`` or
        ``block_length`` is below 1.

    Warns
    -----
    UserWarning
        If no member is left.

    Examples
    --------
    >>> import numpy as np, control, cvib
    >>> true = control.ss([[0.9, 0.3], [-0.3, 0.9]], [[1.0], [0.0]], [[1.0, 0.0]], 0, 0.01)
    >>> gen = np.random.default_rng(0)
    >>> u = gen.standard_normal(2000)
    >>> y = control.forced_response(true, U=u).outputs + 0.3 * gen.standard_normal(2000)
    >>> fit = cvib.n4sid(u, y, 2, dt=0.01, horizon=10, feedthrough=False)
    >>> models = cvib.validation.bootstrap_models(fit, u, y, n_models=10, rng=1)
    >>> len(models), models.n_failed, models.n_unstable
    (10, 0, 0)
    >>> poles = np.array([np.sort_complex(m.poles) for m in models.models])
    >>> bool(np.all(np.abs(poles - np.sort_complex(fit.poles)) < 0.05))  # near the fit's
    True
    """
    fit, u, y = _fit_first(fit, u, y)
    if not isinstance(fit, IdentifiedModel):
        raise TypeError(f"fit must be an IdentifiedModel, got {type(fit).__name__}")
    n_models = check_integer("n_models", n_models, minimum=1)
    gen = check_rng("rng", rng, allow_none=True)
    radius = float(np.max(np.abs(fit.poles)))
    if radius >= 1.0:
        raise ValueError(
            f"fit must have a stable A for a residual bootstrap (it simulates the model), "
            f"got a pole of modulus {radius:.6g}; identify with stable=True"
        )
    A, B, C, D = (
        np.asarray(x, dtype=float) for x in (fit.model.A, fit.model.B, fit.model.C, fit.model.D)
    )
    u2 = _columns("u", u, B.shape[1])
    y2 = _columns("y", y, C.shape[0])
    if len(u2) != len(y2):
        raise ValueError(f"u and y must have the same length, got {len(u2)} and {len(y2)}")
    n = len(u2)
    if block_length is None:
        block_length = math.ceil(n ** (1.0 / 3.0))
    block_length = check_integer("block_length", block_length, minimum=1)
    block_length = min(block_length, n)
    e = y2 - fit.predict(u2, y2).reshape(y2.shape)
    opts = _bootstrap_options(fit, options)
    order = opts.pop("order")
    n_blocks = math.ceil(n / block_length)
    offsets = np.arange(block_length)
    BK = np.hstack([B, np.asarray(fit.L, dtype=float)])
    models, failed, unstable = [], 0, 0
    for _ in range(n_models):
        starts = gen.integers(0, n - block_length + 1, size=n_blocks)
        e_star = e[(starts[:, None] + offsets).reshape(-1)[:n]]
        e_star = e_star - e_star.mean(axis=0)
        X = state_trajectory(A, BK, np.hstack([u2, e_star]))
        y_star = X @ C.T + u2 @ D.T + e_star
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)  # the fit's own notes, again
                member = n4sid(u2, y_star, order, **opts)
        except (ValueError, np.linalg.LinAlgError):
            failed += 1
            continue
        if stable_only and np.max(np.abs(member.poles)) >= 1.0:
            unstable += 1
            continue
        models.append(member)
    if not models:
        warnings.warn(
            f"no member left of {n_models} bootstrap records ({failed} failed, "
            f"{unstable} unstable)",
            stacklevel=2,
        )
    return ModelSet(
        nominal=fit,
        models=tuple(models),
        n_records=n_models,
        n_failed=failed,
        n_unstable=unstable,
        block_length=block_length,
        options={"order": order, **opts},
    )


def _armax(A, B, C, D, L) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``a, b, c`` (powers of z⁻¹, ``a, c`` monic) of ``a(q) y = b(q) u + c(q) e``.

    The innovation form ``x⁺ = A x + B u + L e``, ``y = C x + D u + e``: ``a = det(zI − A)``,
    ``b = D a + det(zI − A + BC) − a`` (the numerator of ``C (zI − A)⁻¹ B + D``) and
    ``c = det(zI − A + LC)`` (the predictor's poles), each divided by ``zⁿ``.
    """
    a = np.poly(A) if A.size else np.ones(1)
    c = np.poly(A - L @ C) if A.size else np.ones(1)
    b = float(D[0, 0]) * a + ((np.poly(A - B @ C) - a) if A.size else 0.0)
    return a, np.atleast_1d(b), c


def _from_armax(a, b, c, dt) -> tuple[control.StateSpace, np.ndarray]:
    """The observer canonical form of ARMAX polynomials: the model and its gain ``L``."""
    n = len(a) - 1
    A = np.zeros((n, n))
    A[:, 0] = -a[1:]
    A[:-1, 1:] = np.eye(n - 1)
    d = b[0]
    B = (b[1:] - d * a[1:])[:, None]
    L = (c[1:] - a[1:])[:, None]
    C = np.zeros((1, n))
    C[0, 0] = 1.0
    return control.ss(A, B, C, [[d]], dt), L


def asymptotic_models(
    fit: IdentifiedModel,
    u: Any,
    y: Any,
    *,
    n_models: int = 20,
    rng: np.random.Generator | int | None,
    stable_only: bool = True,
) -> ModelSet:
    r"""A set of models from the asymptotic (prediction-error) covariance of an identification.

    The standard alternative to :func:`bootstrap_models`. The innovation form of a SISO
    ``fit`` is written, basis-free, as the ARMAX model ``a(q) y = b(q) u + c(q) e`` of its
    input-output behaviour (``a`` the poles, ``b`` the numerator of ``G``, ``c`` the
    predictor's poles ``det(zI − A + LC)``; ``3n`` parameters θ, ``3n + 1`` with a
    feedthrough). Its one-step prediction errors ``ε(θ) = (a/c) y − (b/c) u`` on the record
    have the Jacobian ``J = ∂ε/∂θ`` in closed form (the filtered ``y``, ``u`` and ``ε``,
    delayed), and the asymptotic covariance of a prediction-error estimate at θ̂ is
    (Ljung, *System Identification*, 1999, eq. 9.17)

    .. math::

        \operatorname{cov} θ̂ ≈ σ^2 (J^T J)^{-1}, \qquad
        σ^2 = \frac{ε^T ε}{N_e − d},

    with ``N_e`` the errors used (the first samples, until the predictor's slowest mode has
    decayed to 0.1 %, are left out: zero initial conditions) and ``d`` the parameters. The
    members are drawn from ``N(θ̂, cov θ̂)`` and returned in observer canonical form, as
    :class:`~cvib.subspace.IdentifiedModel` objects with the drawn noise model
    (``L``, ``RN = σ²``, ``QN = L σ² Lᵀ``, ``NN = L σ²``). The set is centred on the
    subspace estimate, and it is a linearisation: it describes the noise of *this* model
    structure, like the bootstrap, and says nothing about what the structure lacks.

    Parameters
    ----------
    fit : IdentifiedModel
        A single-input single-output identification of ``(u, y)`` (:func:`cvib.n4sid`)
        whose predictor ``A − LC`` is stable.
    u, y : array_like, shape (n_samples,)
        The identification record (e.g. V before the ×30 amplifier, and µm).
    n_models : int, default 20
        Models drawn (``>= 1``).
    rng : numpy.random.Generator or int
        Source of the draws.
    stable_only : bool, default True
        Leave out draws whose ``A`` has an eigenvalue on or outside the unit circle.

    Returns
    -------
    ModelSet
        As :func:`bootstrap_models`, with ``n_failed = 0``, ``block_length = 0`` and
        ``options`` holding ``parametrisation`` (``"armax"``), ``n_parameters``,
        ``sigma2`` (σ², the output's units squared) and ``n_discarded``.

    Raises
    ------
    TypeError
        If ``fit`` is not an IdentifiedModel.
    ValueError
        If ``fit`` is not SISO, its predictor is unstable, ``u``/``y`` do not match, the
        record has fewer samples than twice the parameters, or ``n_models`` < 1.

    Examples
    --------
    >>> import numpy as np, control, cvib
    >>> true = control.ss([[0.9, 0.3], [-0.3, 0.9]], [[1.0], [0.0]], [[1.0, 0.0]], 0, 0.01)
    >>> gen = np.random.default_rng(0)
    >>> u = gen.standard_normal(2000)
    >>> y = control.forced_response(true, U=u).outputs + 0.3 * gen.standard_normal(2000)
    >>> fit = cvib.n4sid(u, y, 2, dt=0.01, horizon=10, feedthrough=False)
    >>> models = cvib.validation.asymptotic_models(fit, u, y, n_models=10, rng=1)
    >>> len(models), models.options["n_parameters"]
    (10, 6)
    >>> poles = np.array([np.sort_complex(m.poles) for m in models.models])
    >>> bool(np.all(np.abs(poles - np.sort_complex(fit.poles)) < 0.05))  # near the fit's
    True
    """
    if not isinstance(fit, IdentifiedModel):
        raise TypeError(f"fit must be an IdentifiedModel, got {type(fit).__name__}")
    n_models = check_integer("n_models", n_models, minimum=1)
    gen = check_rng("rng", rng, allow_none=True)
    model = check_system("fit.model", fit.model, discrete=True, siso=True)
    A, B, C, D = (np.asarray(x, dtype=float) for x in control.ssdata(model))
    L = np.asarray(fit.L, dtype=float)
    u1 = _columns("u", u, 1)[:, 0]
    y1 = _columns("y", y, 1)[:, 0]
    if len(u1) != len(y1):
        raise ValueError(f"u and y must have the same length, got {len(u1)} and {len(y1)}")
    radius = float(np.max(np.abs(np.linalg.eigvals(A - L @ C)))) if A.size else 0.0
    if radius >= 1.0:
        raise ValueError(
            f"fit's predictor A − L C must be stable, got a pole of modulus {radius:.6g}"
        )
    a, b, c = _armax(A, B, C, D, L)
    n = len(a) - 1
    feed = bool(np.any(D != 0.0))
    b_free = b if feed else b[1:]
    d = 2 * n + len(b_free)
    N = len(y1)
    skip = _decay_samples(radius, 1e-3, N // 4)
    if N - skip < 2 * d:
        raise ValueError(f"u and y must have at least {2 * d + skip} samples, got {N}")
    e = scipy.signal.lfilter(a, c, y1) - scipy.signal.lfilter(b, c, u1)
    yf, uf, ef = (scipy.signal.lfilter([1.0], c, x) for x in (y1, u1, e))

    def delayed(x, i):
        return np.concatenate([np.zeros(i), x[: N - i]])

    cols = [delayed(yf, i) for i in range(1, n + 1)]
    cols += [-delayed(uf, i) for i in range(0 if feed else 1, n + 1)]
    cols += [-delayed(ef, i) for i in range(1, n + 1)]
    J = np.column_stack(cols)[skip:]
    e = e[skip:]
    sigma2 = float(e @ e) / (len(e) - d)
    # cov = σ² (JᵀJ)⁻¹ by the SVD of J (column-scaled: the parameters differ in size)
    scale = np.linalg.norm(J, axis=0)
    scale[scale == 0.0] = 1.0
    _, sv, Vt = np.linalg.svd(J / scale, full_matrices=False)
    root = (Vt.T / sv) / scale[:, None] * math.sqrt(sigma2)  # cov = root rootᵀ
    theta = np.concatenate([a[1:], b_free, c[1:]])
    models, unstable = [], 0
    for _ in range(n_models):
        t = theta + root @ gen.standard_normal(d)
        a_k = np.concatenate([[1.0], t[:n]])
        b_k = t[n : n + len(b_free)]
        b_k = b_k if feed else np.concatenate([[0.0], b_k])
        c_k = np.concatenate([[1.0], t[n + len(b_free) :]])
        sys, L_k = _from_armax(a_k, b_k, c_k, model.dt)
        if stable_only and np.max(np.abs(np.linalg.eigvals(sys.A))) >= 1.0:
            unstable += 1
            continue
        RN = np.array([[sigma2]])
        member = dataclasses.replace(
            fit,
            model=sys,
            L=L_k,
            QN=L_k @ RN @ L_k.T,
            RN=RN,
            NN=L_k @ RN,
            noise_covariance=RN,
            order_selection=None,
        )
        models.append(member)
    if not models:
        warnings.warn(f"no member left of {n_models} draws ({unstable} unstable)", stacklevel=2)
    options = {"parametrisation": "armax", "n_parameters": d, "sigma2": sigma2}
    return ModelSet(
        nominal=fit,
        models=tuple(models),
        n_records=n_models,
        n_failed=0,
        n_unstable=unstable,
        block_length=0,
        options=options | {"n_discarded": skip},
    )


@dataclass(frozen=True, eq=False)
class Robustness:
    """A controller over a set of plant models (:func:`robustness_over`).

    Attributes
    ----------
    disk_margins : numpy.ndarray, shape (n_models,)
        Balanced disk margin ``α = 1 / max |S − 1/2|`` of the loop with each member
        (dimensionless, on a grid from 0 to Nyquist); 0 where the loop is unstable. With
        several sensors, at the actuator(s): ``S = S_i``, and for several actuators the
        multi-loop ``α`` (:class:`cvib.loop.MultiLoopMargins`).
    unstable : numpy.ndarray of bool, shape (n_models,)
        The loop with the member is unstable (closed-loop spectral radius ``>= 1``).
    nominal_disk_margin : float
        The same figure on the design's own model.
    """

    disk_margins: np.ndarray
    unstable: np.ndarray
    nominal_disk_margin: float

    @property
    def n_models(self) -> int:
        """Members of the set."""
        return int(self.disk_margins.size)

    @property
    def unstable_fraction(self) -> float:
        """Fraction of the members the controller destabilises (NaN for an empty set)."""
        return float(np.mean(self.unstable)) if self.n_models else math.nan

    @property
    def worst_disk_margin(self) -> float:
        """Least disk margin over the set (0 if a member is destabilised; NaN if empty)."""
        return float(np.min(self.disk_margins)) if self.n_models else math.nan

    def disk_margin_quantile(self, q: float) -> float:
        """A quantile of the disk margins over the set.

        Parameters
        ----------
        q : float
            Probability, 0 to 1 (0.05: the disk margin 95 % of the members exceed).

        Returns
        -------
        float
            The quantile (linear interpolation), NaN for an empty set.
        """
        q = check_in_range("q", q, 0.0, 1.0)
        return float(np.quantile(self.disk_margins, q)) if self.n_models else math.nan


def _loop_disk_margin(design, plant, f) -> tuple[bool, float]:
    """(unstable, α on the grid ``f``) of ``plant`` under ``design``'s controller; with
    several sensors at the actuator(s) (:func:`cvib._mimo.actuator_disk_margin`)."""
    closed = control.feedback(design.loop_plant(plant), design.controller)
    if np.max(np.abs(np.linalg.eigvals(np.asarray(closed.A, dtype=float)))) >= 1.0:
        return True, 0.0
    if plant.ninputs == 1 and plant.noutputs == 1:
        s = sensitivity(design, f, plant=plant)
        return False, float(1.0 / np.max(np.abs(s - 0.5)))
    return False, _mimo.actuator_disk_margin(design, plant, f)


def _member_plant(k: int, m, design) -> control.StateSpace:
    """Member ``k`` of a model set as a plant of the design's shape, or an error naming it."""
    plant = m.model if isinstance(m, IdentifiedModel) else m
    if not isinstance(plant, control.StateSpace):
        raise TypeError(f"models[{k}] must be an IdentifiedModel or a control.StateSpace, "
                        f"got {type(m).__name__}")  # fmt: skip
    _mimo.check_shapes(design, plant, f"models[{k}]")
    return plant


def robustness_over(
    design: LQGDesign,
    models: ModelSet | Iterable[IdentifiedModel | control.StateSpace],
    *,
    n_points: int = 801,
) -> Robustness:
    """Disk margin and stability of one controller over a set of plant models.

    For each member ``P_k`` the loop ``P_k C`` (negative feedback, the controller of
    ``design`` unchanged) is tested for stability by the eigenvalues of the state-space
    loop, and its balanced disk margin ``α_k = 1 / max |S_k − 1/2|`` is read on
    ``n_points`` frequencies from 0 to Nyquist (a grid: a peak between grid points is
    missed, so ``α_k`` can be a little high at a sharp resonance; :func:`cvib.loop.margins`
    refines it for one loop). A design made on one identified model and checked over the
    models the data allow (:func:`bootstrap_models`) says, before it meets the structure,
    how much of its margin the estimation error could take away.

    Parameters
    ----------
    design : LQGDesign
        A design (:func:`cvib.lqg.design`), SISO or with several sensors or actuators:
        its margin is then taken at the actuator(s) (the loop broken at one actuator is
        SISO, ``S_i = 1 / (1 + F P)``; for several, the multi-loop disk margin).
    models : ModelSet or iterable
        The plants: a :class:`ModelSet`, or :class:`~cvib.subspace.IdentifiedModel` or
        discrete ``control.StateSpace`` objects with the design's sample time and the
        shape of its model.
    n_points : int, default 801
        Frequencies of the grid from 0 to Nyquist (``>= 2``).

    Returns
    -------
    Robustness

    Raises
    ------
    TypeError
        If ``design`` is not an LQGDesign.
    ValueError
        If a member has another shape (both named) or another sample time.

    Examples
    --------
    >>> import numpy as np, control, cvib
    >>> true = control.ss([[0.9, 0.3], [-0.3, 0.9]], [[1.0], [0.0]], [[1.0, 0.0]], 0, 0.01)
    >>> gen = np.random.default_rng(0)
    >>> u = gen.standard_normal(2000)
    >>> y = control.forced_response(true, U=u).outputs + 0.3 * gen.standard_normal(2000)
    >>> fit = cvib.n4sid(u, y, 2, dt=0.01, horizon=10, feedthrough=False)
    >>> d = cvib.design(fit.model, *cvib.lqg.output_weighting(fit.model, 1.0, 1.0)[:2],
    ...                 noise=fit)
    >>> rob = cvib.validation.robustness_over(
    ...     d, cvib.validation.bootstrap_models(fit, u, y, n_models=10, rng=1))
    >>> rob.n_models, rob.unstable_fraction
    (10, 0.0)
    >>> a0, worst = rob.nominal_disk_margin, rob.worst_disk_margin
    >>> bool(0.5 * a0 < worst <= 1.2 * a0)
    True
    """
    if not isinstance(design, LQGDesign):
        raise TypeError(f"design must be an LQGDesign, got {type(design).__name__}")
    n_points = check_integer("n_points", n_points, minimum=2)
    members = models.models if isinstance(models, ModelSet) else tuple(models)
    f = np.linspace(0.0, 0.5 / design.dt, n_points)
    unstable, alphas = [], []
    for k, m in enumerate(members):
        bad, alpha = _loop_disk_margin(design, _member_plant(k, m, design), f)
        unstable.append(bad)
        alphas.append(alpha)
    _, nominal = _loop_disk_margin(design, design.model, f)
    return Robustness(
        disk_margins=np.asarray(alphas, dtype=float),
        unstable=np.asarray(unstable, dtype=bool),
        nominal_disk_margin=nominal,
    )


# --------------------------------------------------------------------------------------
# Models of neighbouring orders
# --------------------------------------------------------------------------------------
def neighbouring_models(
    fit: IdentifiedModel,
    u: Any,
    y: Any,
    u_val: Any,
    y_val: Any,
    *,
    order_steps: Iterable[int] = (-2, 2),
    min_fit_percent: float = 90.0,
    **options: Any,
) -> tuple[IdentifiedModel, ...]:
    """The models of neighbouring orders that validate as well: a controller's test set.

    An order chosen from data is one of several that describe the record: models a few
    states smaller or larger often fit held-out data as well, and a controller that is
    stable on only one of them relies on what the data cannot decide. This re-identifies
    ``(u, y)`` at ``fit.order + step`` for each of `order_steps`, with ``fit``'s horizon,
    weighting, estimator and feedthrough (``options`` override them), and keeps each model
    that succeeds, has a stable ``A`` and fits the validation record
    (:meth:`~cvib.subspace.IdentifiedModel.fit_percent`, simulation) by at least
    `min_fit_percent` (%). Hand them to :func:`cvib.design_for_budget` as
    ``check_models``.

    Parameters
    ----------
    fit : IdentifiedModel
        The chosen model (:func:`cvib.n4sid`).
    u, y : array_like
        Its identification record.
    u_val, y_val : array_like
        A validation record (not used for the identification).
    order_steps : iterable of int, default (-2, 2)
        Order differences to try; orders below 1 are skipped.
    min_fit_percent : float, default 90.0
        Least held-out fit (%) of a kept model (of its worst output).
    **options
        Further :func:`cvib.n4sid` keyword arguments.

    Returns
    -------
    tuple of IdentifiedModel
        The kept models, in the order of `order_steps` (possibly empty).

    Examples
    --------
    >>> import numpy as np, control, cvib
    >>> sys = control.ss([[0.9, 0.3], [-0.3, 0.9]], [[1.0], [0.0]], [[1.0, 0.0]], 0, 0.01)
    >>> rng = np.random.default_rng(0)
    >>> u = rng.standard_normal(4000)
    >>> y = control.forced_response(sys, U=u).outputs + 0.01 * rng.standard_normal(4000)
    >>> fit = cvib.n4sid(u[:3000], y[:3000], 2, dt=0.01, horizon=10, feedthrough=False)
    >>> near = cvib.validation.neighbouring_models(fit, u[:3000], y[:3000], u[3000:],
    ...                                            y[3000:], order_steps=(1, 2))
    >>> [m.order for m in near]
    [3, 4]
    """
    if not isinstance(fit, IdentifiedModel):
        raise TypeError(f"fit must be an IdentifiedModel, got {type(fit).__name__}")
    steps = [check_integer("order_steps", s) for s in order_steps]
    min_fit = check_real("min_fit_percent", min_fit_percent)
    base = _bootstrap_options(fit, options)
    kept = []
    for step in steps:
        order = fit.order + step
        if order < 1 or step == 0:
            continue
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)
                cand = n4sid(u, y, **{**base, "order": order})
        except (ValueError, np.linalg.LinAlgError):
            continue
        if np.max(np.abs(cand.poles)) >= 1.0:
            continue
        score = float(np.min(np.atleast_1d(cand.fit_percent(u_val, y_val))))
        if score >= min_fit:
            kept.append(cand)
    return tuple(kept)
