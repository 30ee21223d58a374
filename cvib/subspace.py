r"""Subspace identification (N4SID / MOESP / CVA) of discrete state-space models.

The model identified is the innovation form of the paper's eqs. (1)–(2)::

    x[k+1] = A x[k] + B u[k] + L e[k]
    y[k]   = C x[k] + D u[k] + e[k],        E[e eᵀ] = noise_covariance

with ``L`` the *predictor* (innovation-form) Kalman gain, the gain of the one-step predictor
``x̂[k+1|k] = A x̂[k|k-1] + B u[k] + L (y[k] − C x̂[k|k-1] − D u[k])``:
``L = (A P Cᵀ + NN)(C P Cᵀ + RN)⁻¹`` with ``P`` the stabilising solution of the filter
Riccati equation and ``QN``, ``RN``, ``NN`` the noise covariances (python-control's names).
With ``NN = 0`` this is the ``L`` that ``control.dlqe`` returns; the current-form
(filter) gain would be ``P Cᵀ (C P Cᵀ + R)⁻¹`` instead.

Algorithm. References: [VODM] P. Van Overschee, B. De Moor, *Subspace Identification for
Linear Systems*, Kluwer 1996 (page numbers as cited in the authors' own MATLAB code);
[VV] M. Verhaegen, V. Verdult, *Filtering and System Identification*, Cambridge 2007.
:func:`n4sid` runs these steps, one private function each:

1. :func:`_hankel_factor`. Block Hankel matrices of ``2 i`` block rows (``i`` =
   ``horizon``) of inputs and outputs, ``U_{0|2i-1}`` and ``Y_{0|2i-1}``, split into past
   ``U_p, Y_p`` and future ``U_f, Y_f`` halves (the paper's eq. (6)). They are never formed:
   only the triangular factor ``R`` of ``H = [U_{0|2i-1}; Y_{0|2i-1}]ᵀ = Q R`` is computed
   ([VODM] chapter 6, Figure 6.1, p. 169; [VV] p. 329), either by a sequential Householder
   QR over blocks of samples (``method="qr"``) or from the correlation matrix ``HᵀH``
   assembled from lagged products of the signals and factored by Cholesky
   (``method="correlation"``, like SLICOT IB01MD's ``ALG='C'``). Every row-space operation
   is then carried out on the rows of ``L = Rᵀ``: inner products between Hankel rows equal
   inner products between rows of ``L``, so projections and singular values are exact, and
   memory is ``O(((m+l) i)²)``, independent of the number of samples.
2. :func:`_oblique_projections`. ``O_i = Y_f /_{U_f} W_p`` with ``W_p = [U_p; Y_p]`` and its
   shifted twin ``O_{i-1} = Y_f⁻ /_{U_f⁻} W_p⁺`` ([VODM] eq. (6.1), p. 166), computed as the
   ``W_p`` part of the least-squares regression of ``Y_f`` on ``[W_p; U_f]`` with a
   rank-revealing (SVD) solve.
3. :func:`_weighted_svd`. ``W₁ O_i W₂ = U S Vᵀ`` ([VODM] chapter 4, combined algorithm 1,
   Figure 4.6, p. 121): ``"n4sid"``: ``W₁ = I, W₂ = I``; ``"moesp"``: ``W₁ = I,
   W₂ = Π_{U_f⊥}`` (PI/PO-MOESP, [VV] §9.6; these are the singular values SLICOT IB01AD
   prints); ``"cva"``: ``W₁ = ((Y_f/U_f⊥)(Y_f/U_f⊥)ᵀ)^{-1/2}, W₂ = Π_{U_f⊥}``. The order
   ``n`` is the number of singular values kept; the extended observability matrix of the
   paper's eq. (5) is ``Γ_i = W₁⁻¹ U₁ S₁^{1/2}``.
4. :func:`_system_matrices`. ``estimator="states"`` (the paper's eq. (8)): state sequences
   ``X_i = Γ_i^† O_i`` and ``X_{i+1} = Γ_{i-1}^† O_{i-1}`` (the paper's eq. (7);
   deterministic version: [VODM] algorithm 1, p. 52), then the least squares
   ``[X_{i+1}; Y_{i|i}] = [A B; C D] [X_i; U_{i|i}] + [ρ_w; ρ_v]``.
   ``estimator="shift"``: ``A, C`` from the shift invariance of ``Γ_i``
   (``Γ_{i-1} A = Γ_i`` without its first block row, ``C`` = its first block row; [VV]
   §9.2, as SLICOT IB01BD with ``METH='M'`` or ``'C'``), then ``B, D`` from the regression
   on the orthogonal projections ``Z_i = Y_f / [W_p; U_f]``, ``Z_{i+1}`` and eq. (4.53),
   p. 119 of [VODM] (their combined algorithm 1, Figure 4.6, p. 121; see
   :func:`_bd_from_projections`).
   ``estimator="output-error"`` (default): ``A, C`` (and the residuals of step 5) exactly
   as with ``"shift"``, then ``B, D`` by output-error least squares on the whole record
   with ``A, C`` fixed (:func:`output_error_bd`): ``ŷ[k] = C A^k x₀ + Σ_{q<k} C A^(k-1-q)
   B u[q] + D u[k]`` is linear in ``(x₀, B, D)``, so ``Σ ‖y − ŷ‖²`` is minimised by one
   linear least-squares solve, and ``x₀`` is discarded. This is the step SLICOT IB01CD
   and MATLAB's ``n4sid`` offer; unlike the regressions above it needs only that the input
   excite every mode of ``A``, not that it be persistently exciting of order ``2 i``.
5. :func:`_noise_model`. Residual covariances ``[QN NN; NNᵀ RN] = ρ ρᵀ / j`` of the
   regression and ``L`` from the discrete Riccati equation of the innovation form
   (``scipy.linalg.solve_discrete_are`` with the cross term ``NN``). For ``"shift"`` and
   ``"output-error"`` ``ρ`` is the residual of the *unstructured* regression of the
   left-hand side of [VODM] Figure 4.6 on ``U_f``, which does not involve ``B, D``; so
   ``"output-error"`` has the same ``QN, RN, NN, L`` as ``"shift"``, and only its
   deterministic part differs.

Defaults (chosen for measured records, see :func:`n4sid`): MOESP weighting, ``A, C`` by
shift invariance and ``B, D`` by output error; the horizon from the slowest resonance seen
in the data (:func:`default_horizon`); the order and the feedthrough from the validation fit
on a held-back tail of the record (:func:`n4sid`, ``order=None``); the stable construction
of ``A`` (``stable="auto"``) only where there would be no usable model otherwise. The
paper's own method, eq. (8), is ``weighting="n4sid", estimator="states",
feedthrough=False`` with an explicit horizon.

Example
-------
>>> import numpy as np, control, cvib
>>> rng = np.random.default_rng(0)
>>> true = control.ss([[0.9, 0.2], [-0.2, 0.9]], [[1.0], [0.0]], [[1.0, 0.5]], [[0.0]], 1.0)
>>> u = rng.standard_normal(2000)
>>> y = control.forced_response(true, U=u).outputs
>>> fit = cvib.n4sid(u, y, 2, dt=1.0)
>>> np.allclose(np.sort_complex(np.linalg.eigvals(fit.model.A)),
...             np.sort_complex(np.linalg.eigvals(true.A)))
True
"""

from __future__ import annotations

import dataclasses
import functools
import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, TypeVar

import control
import numpy as np
import pandas as pd
import scipy.fft
import scipy.linalg
import scipy.signal
from threadpoolctl import threadpool_limits

from ._lti import _powers, check_system, observability_rows, state_trajectory
from ._validate import check_array, check_choice, check_integer, check_positive, counted

__all__ = [
    "IdentifiedModel",
    "default_horizon",
    "n4sid",
    "output_error_bd",
    "select_order",
    "slowest_resonance",
    "suggest_horizon",
]

WEIGHTINGS = ("n4sid", "moesp", "cva")
ESTIMATORS = ("states", "shift", "output-error")
METHODS = ("auto", "qr", "correlation")

#: ``method="auto"`` uses the sequential QR while ``n_samples · p²`` (``p = 2 i (m + l)``,
#: the number of Hankel rows) stays below this many multiply-adds, the lagged-product
#: correlation above it. A choice of speed against rounding: see :func:`n4sid`.
AUTO_QR_LIMIT = 2.0e8

#: The correlation method's lagged products ``Σ_k z[k] z[k + lag]ᵀ`` for all ``h = 2 i``
#: lags come from blocks of ``h`` samples (:func:`_lag_products`, two matrix products)
#: unless ``h > BLOCK_LAG_ROWS`` and ``N < FFT_SAMPLES_PER_LAG · h · d`` (``d = m + l``
#: channels; short records with long horizons, where the blocks' ``(h d)²`` products
#: outweigh the record) and ``N · d² <= FFT_MAX`` (the FFTs' memory, ``~ 16 N d²`` bytes):
#: then from FFT cross-correlations. Crossover measured in benchmarks/bench_lags.py.
BLOCK_LAG_ROWS = 40
FFT_SAMPLES_PER_LAG = 50
FFT_MAX = 2**21

#: Samples per block in the sequential QR and the lagged products (memory ~ block · p · 8 B).
BLOCK_SAMPLES = 8192

#: A singular value of the weighted projection below this multiple of the median of the
#: singular values beyond it is said to lie in the noise floor (warning).
NOISE_FLOOR_FACTOR = 1.5

#: Reciprocal condition number of the input block Hankel matrix below which the input is
#: called not persistently exciting (warning).
PE_RCOND = 1e-8

#: What the output-error step's error for an unstable ``A`` (whose responses grow as
#: ``|λ|^N`` over the record) advises.
_OE_FIX = 'pass stable=True, a lower order, or estimator="shift"'

#: Default horizon: bounds and fallback. The horizon spans :data:`HORIZON_PERIODS` periods
#: of the slowest resonance found in the data (:func:`default_horizon`), at least
#: :data:`MIN_HORIZON` block rows, at most :data:`MAX_HORIZON` (cost grows as its square)
#: and at most ``n_samples / (HORIZON_SAMPLES_PER_ROW · (m + l))`` (enough Hankel columns
#: per row for the statistics). With no resonance found it is :data:`MIN_HORIZON`.
HORIZON_PERIODS = 2.5
MIN_HORIZON = 10
MAX_HORIZON = 100
HORIZON_SAMPLES_PER_ROW = 20

#: A spectral peak counts as a resonance when it stands this many dB above its surroundings
#: (``scipy.signal.find_peaks`` prominence of the H1 magnitude in dB) at a frequency where
#: the input has power within :data:`INPUT_BAND_DB` of its maximum.
RESONANCE_PROMINENCE_DB = 6.0
INPUT_BAND_DB = 30.0
#: An input with power within :data:`INPUT_BAND_DB` of its peak at less than this fraction
#: of the frequencies is called band-limited in the warnings' diagnosis.
BAND_LIMITED_COVERAGE = 0.5

#: Automatic order and feedthrough (``order=None`` or ``feedthrough="auto"``): the last
#: :data:`VALIDATION_FRACTION` of the record is held back; candidates ``1 …
#: min(MAX_AUTO_ORDER, horizon · l − 1)`` (more while the fit still improves, see
#: :data:`VALUES_PER_PARAMETER`) get ``B, D`` on the rest and are simulated on it.
#: Chosen: the smallest order (``D = 0`` before ``D`` free) whose held-back misfit
#: ``100 − fit`` (percent) is at most ``1 + 1/√(n_val · l)`` times the best stable
#: candidate's (a difference within the relative sampling scatter of a misfit estimated from
#: ``n_val · l`` values is not counted) plus :data:`ORDER_FIT_TOLERANCE` percentage points.
VALIDATION_FRACTION = 0.25
MAX_AUTO_ORDER = 12
#: The candidates' grid starts at ``1 … MAX_AUTO_ORDER`` and doubles while the held-back
#: fit still improves at its top, up to :func:`_order_cap`: ``horizon · l − 1`` and the
#: order whose output-error fit has this many values per unknown.
VALUES_PER_PARAMETER = 20
ORDER_FIT_TOLERANCE = 0.05
#: Long records: the candidates' B, D are fitted on the last this-many samples before the
#: held-back part and scored on its first this-many samples (A, C use the whole first part).
SELECTION_SAMPLES = 10_000
#: Records of at least this many values, ``n_samples · n_outputs`` (with
#: ``estimator="output-error"``), identify the
#: candidates' ``A, C`` from the factor and SVD of the whole record, which the final model
#: uses too (one factorization, one SVD); shorter ones from the first 75 % alone, so that
#: nothing of the score is fitted on the held-back part. The optimism of ``A, C`` fitted
#: on the held-back 25 % too falls as ``1 / (n_samples · l)``; below this it changed the
#: decisions (the 600-sample robot arm of tests/test_measured.py chose ``D = 0``, within
#: the tolerance, where its acceleration output has a feedthrough), above it the second
#: factorization is what costs.
SHARED_SVD_VALUES = 4 * SELECTION_SAMPLES
#: Fewest held-back samples for which the validation is run (else: largest gap only).
MIN_VALIDATION_SAMPLES = 50
#: Candidates tried on the whole record, best first, until one gives a stable model.
MAX_ORDER_ATTEMPTS = 3
#: A held-back simulation fit (percent) below this gives a "fits poorly" warning.
POOR_FIT_PERCENT = 50.0

_F = TypeVar("_F", bound=Callable[..., Any])


def _one_blas_thread(func: _F) -> _F:
    """Run ``func`` with one BLAS thread (threadpoolctl).

    cvib's kernels are small dense products, QR factors and SVDs (a few hundred rows);
    OpenBLAS threads cost more than they gain on them, and far more on a busy machine
    (benchmarks/README.md, "BLAS threads"). The limit is undone on return.
    """

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        with threadpool_limits(limits=1, user_api="blas"):
            return func(*args, **kwargs)

    return wrapper  # type: ignore[return-value]


# --------------------------------------------------------------------------------------
# Result
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class IdentifiedModel:
    """A discrete state-space model identified by :func:`n4sid`, with its diagnostics.

    The model is the innovation form ``x[k+1] = A x + B u + K e``, ``y = C x + D u + e``.

    **Names** (python-control's, as in :func:`control.lqe`): ``L`` is the predictor *Kalman
    gain* and ``QN``, ``RN``, ``NN`` the process, measurement and cross *noise covariances*
    of the identified model. ``K``, ``Q`` and ``R`` are kept for the regulator gain and the
    LQ weights of :func:`cvib.lqg.design`, where ``design(fit.model, Q, R, noise=fit)`` takes
    ``QN``, ``RN`` and ``NN`` from here, so that its predictor gain ``L`` equals this ``L``.
    The old names ``K``, ``Q``, ``R``, ``S`` of these four still read, with a
    ``DeprecationWarning``.

    Parameters
    ----------
    model : control.StateSpace
        The deterministic part ``(A, B, C, D)`` with sample time ``dt`` (s).
    order : int
        State dimension ``n``.
    singular_values : ndarray, shape (horizon · n_outputs,)
        Singular values of the weighted oblique projection ``W₁ O_i W₂`` (unscaled: they grow
        as the square root of the number of Hankel columns; divide by ``sqrt(n_columns)``
        for a record-length-free scale). With ``weighting="moesp"`` they are the ones
        SLICOT IB01AD prints.
    horizon : int
        Number of block rows ``i`` of the past and of the future Hankel matrices.
    weighting : str
        ``"n4sid"``, ``"moesp"`` or ``"cva"``.
    L : ndarray, shape (n, n_outputs)
        Predictor (innovation-form) Kalman gain (not a regulator gain).
    noise_covariance : ndarray, shape (n_outputs, n_outputs)
        Covariance of the innovation ``e`` (output units squared, e.g. µm²).
    QN : ndarray, shape (n, n)
        Covariance of the state residual ``ρ_w`` of the regression (process noise; not an
        LQ weight).
    RN : ndarray, shape (n_outputs, n_outputs)
        Covariance of the output residual ``ρ_v`` (measurement noise; not an LQ weight).
    NN : ndarray, shape (n, n_outputs)
        Cross-covariance of ``ρ_w`` and ``ρ_v``.
    estimator : str, default "output-error"
        ``"output-error"`` (``A, C`` by the shift invariance of ``Γ``, ``B, D`` by
        output-error least squares; :func:`n4sid`'s default), ``"shift"`` (all four from
        ``Γ`` and the projections) or ``"states"`` (the paper's eq. (8)).
    n_columns : int
        Number of Hankel columns ``j = n_samples − 2 i + 1`` used.
    order_selection : pandas.DataFrame or None
        With ``order=None`` or ``feedthrough="auto"``: the table of the candidates, one row
        per order (``A, C`` from the whole record or the first 75 %, ``B, D`` from the
        rest before the held-back part; see :func:`n4sid`): ``order``, ``singular value``,
        ``log10 gap`` (to the next one), ``largest gap`` (the order :func:`select_order`
        picks), ``max |pole|``, ``stable``, ``fit, D = 0 (%)`` and ``fit, D free (%)`` (the
        simulation fit on the held-back last 25 %; NaN when unstable or not tried),
        ``chosen`` and ``chosen, D free``. None when order and feedthrough were both given
        or the record was too short to hold data back.
    """

    model: control.StateSpace
    order: int
    singular_values: np.ndarray
    horizon: int
    weighting: str
    L: np.ndarray
    noise_covariance: np.ndarray
    QN: np.ndarray = field(repr=False)
    RN: np.ndarray = field(repr=False)
    NN: np.ndarray = field(repr=False)
    estimator: str = "output-error"
    n_columns: int = 0
    order_selection: pd.DataFrame | None = field(default=None, repr=False, compare=False)

    @property
    def dt(self) -> float:
        """Sample time in s."""
        return float(self.model.dt)

    K = property(lambda self: self._renamed("K", "L"), doc="Deprecated name of :attr:`L`.")
    Q = property(lambda self: self._renamed("Q", "QN"), doc="Deprecated name of :attr:`QN`.")
    R = property(lambda self: self._renamed("R", "RN"), doc="Deprecated name of :attr:`RN`.")
    S = property(lambda self: self._renamed("S", "NN"), doc="Deprecated name of :attr:`NN`.")

    def _renamed(self, old: str, new: str) -> np.ndarray:
        warnings.warn(
            f"IdentifiedModel.{old} is now IdentifiedModel.{new} (python-control's name; "
            f"{old} is kept for the regulator's gain and weights in cvib.lqg)",
            DeprecationWarning,
            stacklevel=3,
        )
        return getattr(self, new)

    @property
    def poles(self) -> np.ndarray:
        """Eigenvalues of ``A`` (discrete poles, dimensionless)."""
        return np.linalg.eigvals(self.model.A)

    def predictor(self) -> control.StateSpace:
        """The one-step predictor as a state-space system.

        Returns
        -------
        control.StateSpace
            ``x̂[k+1] = (A − K C) x̂ + [B − K D, K] [u; y]``, ``ŷ = C x̂ + [D, 0] [u; y]``:
            inputs ``[u, y]``, output the one-step prediction of ``y``.

        Examples
        --------
        >>> import numpy as np, control, cvib
        >>> sys = control.ss([[0.5]], [[1.0]], [[1.0]], [[0.0]], 1.0)
        >>> u = np.random.default_rng(1).standard_normal(300)
        >>> y = control.forced_response(sys, U=u).outputs
        >>> fit = cvib.n4sid(u, y, 1, dt=1.0, horizon=5, feedthrough=False)
        >>> fit.predictor().ninputs, fit.predictor().noutputs
        (2, 1)
        """
        A, B, C, D = _matrices(self.model)
        K = self.L
        n_y = C.shape[0]
        return control.ss(
            A - K @ C,
            np.hstack([B - K @ D, K]),
            C,
            np.hstack([D, np.zeros((n_y, n_y))]),
            self.dt,
        )

    def simulate(self, u: Any, y: Any = None, *, x0: Any = None) -> np.ndarray:
        """Simulate the deterministic model (no output feedback) from an input record.

        Parameters
        ----------
        u : array_like, shape (n_samples,) or (n_samples, n_inputs)
            Input, sampled at :attr:`dt` (same units as in identification).
        y : array_like, optional
            Measured output of the same length. When given, the initial state is estimated
            by least squares so that the simulation matches `y` best (what MATLAB's
            ``compare`` does); when omitted, the initial state is `x0` (default zero).
        x0 : array_like, shape (n,), optional
            Initial state, used only when `y` is None.

        Returns
        -------
        ndarray
            Simulated output, shape ``(n_samples,)`` for a single output, else
            ``(n_samples, n_outputs)``.

        Examples
        --------
        >>> import numpy as np, control, cvib
        >>> sys = control.ss([[0.8]], [[1.0]], [[2.0]], [[0.0]], 0.01)
        >>> u = np.random.default_rng(2).standard_normal(400)
        >>> y = control.forced_response(sys, U=u, X0=[3.0]).outputs  # off a zero state
        >>> fit = cvib.n4sid(u, y, 1, dt=0.01, horizon=5, feedthrough=False)
        >>> bool(np.allclose(fit.simulate(u, y), y, atol=1e-8))  # x0 estimated from y
        True
        """
        A, B, C, D = _matrices(self.model)
        u2 = _as_columns("u", u, B.shape[1])
        target = None if y is None else _as_columns("y", y, C.shape[0], length=len(u2))
        if target is None and x0 is not None:
            x0 = check_array("x0", x0, shape=(A.shape[0],))
        out, _ = _simulate(A, B, C, D, u2, target, x0)
        return out[:, 0] if out.shape[1] == 1 else out

    def predict(self, u: Any, y: Any, steps: int = 1) -> np.ndarray:
        """k-step-ahead prediction of the output with the Kalman predictor.

        ``ŷ[t | t − steps]``: the one-step predictor (gain :attr:`L`) uses ``y`` up to
        ``t − steps``, then the model runs open loop (known input) for ``steps − 1`` samples.
        The predictor's initial state is estimated by least squares from the data. For the
        first ``steps − 1`` samples, which have no output that old, the prediction is the
        open-loop response from that initial state.

        Parameters
        ----------
        u : array_like, shape (n_samples,) or (n_samples, n_inputs)
            Input record.
        y : array_like, shape (n_samples,) or (n_samples, n_outputs)
            Measured output record.
        steps : int, default 1
            Prediction horizon in samples, ``>= 1``.

        Returns
        -------
        ndarray
            Predicted output, same shape convention as :meth:`simulate`.

        Examples
        --------
        >>> import numpy as np, control, cvib
        >>> # innovation form: x+ = 0.9 x + u + 0.6 e, y = x + e (inputs u and e)
        >>> sys = control.ss([[0.9]], [[1.0, 0.6]], [[1.0]], [[0.0, 1.0]], 1.0)
        >>> rng = np.random.default_rng(3)
        >>> u, e = rng.standard_normal(4000), 0.5 * rng.standard_normal(4000)
        >>> y = control.forced_response(sys, U=[u, e]).outputs.reshape(-1)
        >>> fit = cvib.n4sid(u, y, 1, dt=1.0, horizon=10, feedthrough=False)
        >>> round(float(fit.model.C[0, 0] * fit.L[0, 0]), 1)  # C L: the 0.6 of the noise model
        0.6
        >>> bool(fit.fit_percent(u, y, steps=1) > fit.fit_percent(u, y, steps=5))
        True
        """
        steps = check_integer("steps", steps, minimum=1)
        A, B, C, D = _matrices(self.model)
        u2 = _as_columns("u", u, B.shape[1])
        y2 = _as_columns("y", y, C.shape[0], length=len(u2))
        K = self.L
        # one-step predictor with estimated initial state: states x̂[t|t-1], t = 0..N-1
        Ap, Bp = A - K @ C, np.hstack([B - K @ D, K])
        uy = np.hstack([u2, y2])
        _, x0 = _simulate(
            Ap, Bp, C, np.hstack([D, np.zeros((C.shape[0], C.shape[0]))]), uy, y2, None
        )
        X = state_trajectory(Ap, Bp, uy, x0)  # (N, n), X[t] = x̂[t|t-1]
        bu = u2 @ B.T
        for _ in range(steps - 1):  # X[t] <- A X[t-1] + B u[t-1]: one more open-loop step
            new = np.empty_like(X)
            new[0] = x0
            new[1:] = X[:-1] @ A.T + bu[:-1]
            X = new
        out = X @ C.T + u2 @ D.T
        return out[:, 0] if out.shape[1] == 1 else out

    def fit_percent(self, u: Any, y: Any, steps: int | None = None) -> float | np.ndarray:
        """Percentage fit (:func:`cvib.metrics.nrmse_fit`) of simulation or prediction.

        ``100 · (1 − ‖y − ŷ‖ / ‖y − mean(y)‖)`` per output, with ``ŷ`` the simulation
        (:meth:`simulate`, initial state fitted to `y`) or, with `steps`, the
        ``steps``-ahead prediction (:meth:`predict`): say which one you report.

        Parameters
        ----------
        u : array_like
            Input record.
        y : array_like
            Measured output record.
        steps : int, optional
            None (default) for the simulation fit (initial state estimated), else the fit of
            the ``steps``-ahead prediction.

        Returns
        -------
        float or ndarray
            Fit in percent (one value per output channel for several outputs).

        Examples
        --------
        >>> import numpy as np, control, cvib
        >>> sys = control.ss([[0.5]], [[1.0]], [[1.0]], [[0.0]], 1.0)
        >>> u = np.random.default_rng(4).standard_normal(300)
        >>> y = control.forced_response(sys, U=u).outputs
        >>> fit = cvib.n4sid(u, y, 1, dt=1.0, horizon=5, feedthrough=False)
        >>> round(float(fit.fit_percent(u, y)), 6)
        100.0
        """
        from .metrics import nrmse_fit

        y_hat = self.simulate(u, y) if steps is None else self.predict(u, y, steps)
        y_arr = np.asarray(y, dtype=float)
        return nrmse_fit(y_arr.reshape(y_hat.shape), y_hat)


# --------------------------------------------------------------------------------------
# Public helpers
# --------------------------------------------------------------------------------------
def suggest_horizon(slowest_frequency_hz: float, dt: float, *, periods: float = 2.5) -> int:
    """Number of block rows whose time span covers a few periods of the slowest mode.

    A lightly damped mode is identified well only when the future horizon ``i · dt`` spans
    a good part of its period; this returns ``ceil(periods / (slowest_frequency_hz · dt))``
    (at least 2). For the beam's 32.8 Hz mode at 1 kHz it gives 77 block rows.

    Parameters
    ----------
    slowest_frequency_hz : float
        Frequency of the slowest mode to identify, in Hz (``> 0``).
    dt : float
        Sample time in s (``> 0``).
    periods : float, default 2.5
        How many periods of that mode the horizon should span.

    Returns
    -------
    int
        Suggested ``horizon`` for :func:`n4sid`.

    Examples
    --------
    >>> from cvib.subspace import suggest_horizon
    >>> suggest_horizon(32.8, 0.001), suggest_horizon(32.8, 0.005)
    (77, 16)
    """
    f = check_positive("slowest_frequency_hz", slowest_frequency_hz)
    dt = check_positive("dt", dt)
    periods = check_positive("periods", periods)
    return max(2, math.ceil(periods / (f * dt) - 1e-9))


def slowest_resonance(u: Any, y: Any, *, dt: float) -> float | None:
    """Frequency of the slowest resonance the data show, in Hz, or None.

    The H1 estimate ``|S_uy / S_uu|`` (Welch, about 8 segments, summed over all
    input-output pairs) is searched for peaks standing at least
    :data:`RESONANCE_PROMINENCE_DB` (6 dB) above their surroundings, at frequencies where the
    input has power within :data:`INPUT_BAND_DB` (30 dB) of its maximum; the lowest such peak
    above 0 Hz is returned.

    Parameters
    ----------
    u : array_like, shape (n_samples,) or (n_samples, n_inputs)
        Input record.
    y : array_like, shape (n_samples,) or (n_samples, n_outputs)
        Output record, same length.
    dt : float
        Sample time in s (``> 0``).

    Returns
    -------
    float or None
        The resonance frequency in Hz; None if no peak qualifies (e.g. a first-order
        system) or the record has fewer than 64 samples.

    Examples
    --------
    >>> import numpy as np, control
    >>> from cvib.subspace import slowest_resonance
    >>> wn, zeta = 2 * np.pi * 30.0, 0.02
    >>> beam = control.ss(control.tf([wn**2], [1, 2 * zeta * wn, wn**2])).sample(0.001)
    >>> u = np.random.default_rng(0).standard_normal(20000)
    >>> y = control.forced_response(beam, U=u).outputs
    >>> round(slowest_resonance(u, y, dt=0.001))
    30
    """
    dt = check_positive("dt", dt)
    u2 = _as_columns("u", u)
    y2 = _as_columns("y", y, length=len(u2))
    n_samples = len(u2)
    if n_samples < 64:
        return None
    nperseg = min(n_samples, max(64, 2 ** int(np.log2(n_samples / 8))))
    kw = {"fs": 1.0 / dt, "nperseg": nperseg}
    f, s_uu = scipy.signal.welch(u2, axis=0, **kw)  # (k, m)
    _, s_uy = scipy.signal.csd(u2.T[:, None, :], y2.T[None, :, :], **kw)  # (m, l, k), one call
    s_in = s_uu.T[:, None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        gain = np.where(s_in > 0, np.abs(s_uy / s_in) ** 2, 0.0).sum(axis=(0, 1))
    power = s_uu.sum(axis=1)
    band = power >= power.max() * 10 ** (-INPUT_BAND_DB / 10) if power.max() > 0 else power > 0
    band &= (f > 0) & (gain > 0)
    if not np.any(band):
        return None
    db = 10 * np.log10(np.maximum(gain, np.max(gain) * 1e-30))
    db[0] = db[1]  # the DC bin is no neighbour: a low-pass response has no peak at f[1]
    peaks, _ = scipy.signal.find_peaks(db, prominence=RESONANCE_PROMINENCE_DB)
    peaks = peaks[band[peaks]]
    return float(f[peaks[0]]) if peaks.size else None


def default_horizon(u: Any, y: Any, *, dt: float, order: int | None = None) -> int:
    """The horizon :func:`n4sid` uses when none is given, from the data.

    ``suggest_horizon(f, dt, periods=2.5)`` for the slowest resonance ``f`` of
    :func:`slowest_resonance` (so that the horizon spans 2.5 of its periods), bounded below
    by ``max(10, 2 · order)`` and above by 100 and by ``n_samples / (20 · (m + l))``, and in
    any case by the record length (``n_samples − 2 i + 1 >= 2 i (m + l)`` Hankel columns);
    ``max(10, 2 · order)`` when the data show no resonance.

    Parameters
    ----------
    u : array_like, shape (n_samples,) or (n_samples, n_inputs)
        Input record.
    y : array_like, shape (n_samples,) or (n_samples, n_outputs)
        Output record, same length.
    dt : float
        Sample time in s (``> 0``).
    order : int, optional
        Model order, if known.

    Returns
    -------
    int
        Number of block rows.

    Examples
    --------
    >>> import numpy as np, control
    >>> from cvib.subspace import default_horizon
    >>> wn, zeta = 2 * np.pi * 30.0, 0.02
    >>> beam = control.ss(control.tf([wn**2], [1, 2 * zeta * wn, wn**2])).sample(0.001)
    >>> u = np.random.default_rng(0).standard_normal(20000)
    >>> y = control.forced_response(beam, U=u).outputs
    >>> default_horizon(u, y, dt=0.001)  # 2.5 periods of 30 Hz at 1 kHz
    84
    """
    dt = check_positive("dt", dt)
    u2 = _as_columns("u", u)
    y2 = _as_columns("y", y, length=len(u2))
    if order is not None:
        order = check_integer("order", order, minimum=1)
    return _default_horizon(u2, y2, dt, order)


def _default_horizon(u2: np.ndarray, y2: np.ndarray, dt: float, order: int | None) -> int:
    n_samples, m = u2.shape
    l = y2.shape[1]  # noqa: E741
    low = max(MIN_HORIZON, 2 * order if order is not None else 0)
    f_res = slowest_resonance(u2, y2, dt=dt)
    i = low if f_res is None else suggest_horizon(f_res, dt, periods=HORIZON_PERIODS)
    i = max(low, min(i, MAX_HORIZON, n_samples // (HORIZON_SAMPLES_PER_ROW * (m + l))))
    i = min(i, _longest_horizon(n_samples, m, l))
    if order is not None:
        i = max(i, order // l + 1)
    return i


def _longest_horizon(n_samples: int, m: int, l: int) -> int:  # noqa: E741
    """Largest i with at least as many Hankel columns as rows: N − 2i + 1 >= 2i(m + l)."""
    return (n_samples + 1) // (2 * (m + l) + 2)


def select_order(singular_values: Any, *, max_order: int | None = None) -> int:
    """Order from singular values: the index of the largest logarithmic gap.

    Returns the ``n`` (``1 <= n <= max_order``) that maximises ``σ_n / σ_{n+1}``, the rule
    SLICOT IB01AD applies with ``TOL < 0``. Zero singular values count as ``1e-300``.
    :func:`n4sid` with ``order=None`` checks this rule against a held-back validation fit.

    Parameters
    ----------
    singular_values : array_like
        Singular values in decreasing order (at least 2).
    max_order : int, optional
        Largest order allowed; default ``len(singular_values) - 1``.

    Returns
    -------
    int
        The chosen order.

    Examples
    --------
    >>> from cvib.subspace import select_order
    >>> select_order([10.0, 9.0, 1.0, 0.9, 0.8])
    2
    """
    s = check_array("singular_values", singular_values, ndim=1, min_length=2)
    top = len(s) - 1 if max_order is None else check_integer("max_order", max_order, minimum=1)
    top = min(top, len(s) - 1)
    logs = np.log(np.maximum(s, 1e-300))
    gaps = logs[:top] - logs[1 : top + 1]
    return int(np.argmax(gaps)) + 1


# --------------------------------------------------------------------------------------
# Output-error B, D
# --------------------------------------------------------------------------------------
@_one_blas_thread
def output_error_bd(
    sys: control.StateSpace,
    u: Any,
    y: Any,
    *,
    feedthrough: bool = False,
) -> control.StateSpace:
    r"""Re-estimate ``B`` (and ``D``) of a discrete model by output-error least squares.

    With ``A`` and ``C`` fixed, the simulated output

    .. math::

        \hat y_k = C A^k x_0 + \sum_{q<k} C A^{k-1-q} B u_q + D u_k

    is linear in ``(x_0, B, D)``, so minimising ``Σ_k ‖y_k − ŷ_k‖²`` over all outputs is one
    linear least squares problem (the step SLICOT IB01CD and MATLAB's subspace routines use
    for ``B, D``); ``x_0`` is estimated with them and discarded. Unlike the state-sequence
    regression of N4SID, it does not need the input to be persistently exciting of order
    ``2 · horizon``: a band-limited input (a 0–100 Hz chirp sampled at 1 kHz) determines
    ``B`` as long as it excites every mode of ``A``. Any number of inputs and outputs.

    Parameters
    ----------
    sys : control.StateSpace
        Discrete model (``dt > 0``) whose ``A`` and ``C`` are kept.
    u : array_like, shape (N,) or (N, n_inputs)
        Input record (e.g. V before the ×30 amplifier).
    y : array_like, shape (N,) or (N, n_outputs)
        Measured output record (e.g. µm), same length.
    feedthrough : bool, default False
        Estimate ``D`` too; otherwise ``D = 0``.

    Returns
    -------
    control.StateSpace
        ``(A, B_new, C, D_new)`` with the sample time of ``sys``.

    Raises
    ------
    TypeError
        `sys` not a state-space or transfer function, `feedthrough` not a bool.
    ValueError
        A continuous `sys`, `u` or `y` of the wrong width or length, too few samples for
        the number of unknowns, an unstable ``A`` whose responses overflow over the record.

    Examples
    --------
    >>> import numpy as np, control
    >>> from cvib.subspace import output_error_bd
    >>> true = control.ss([[0.9, 0.3], [-0.3, 0.9]], [[1.0], [0.5]], [[1.0, 0.0]], 0, 0.01)
    >>> wrong_b = control.ss(true.A, [[5.0], [-2.0]], true.C, 0, 0.01)
    >>> u = np.sin(0.2 * np.arange(400))
    >>> y = control.forced_response(true, U=u).outputs
    >>> fixed = output_error_bd(wrong_b, u, y)
    >>> np.allclose(fixed.B, true.B)
    True
    """
    sys = check_system("sys", sys, discrete=True)
    if not isinstance(feedthrough, (bool, np.bool_)):
        raise TypeError(f"feedthrough must be a bool, got {type(feedthrough).__name__}")
    A, _, C, _ = _matrices(sys)
    u2 = _as_columns("u", u, sys.ninputs)
    y2 = _as_columns("y", y, sys.noutputs)
    if len(u2) != len(y2):
        raise ValueError(f"u and y must have the same length, got {len(u2)} and {len(y2)}")
    n, m, l = A.shape[0], u2.shape[1], C.shape[0]  # noqa: E741
    n_par = n * m + n + (l * m if feedthrough else 0)
    if len(u2) * l < n_par:
        raise ValueError(
            f"u and y must have at least {-(-n_par // l)} samples for {n_par} unknowns, "
            f"got {len(u2)}"
        )
    factor = _output_error_factor(A, C, u2, y2, bool(feedthrough))
    if factor is None:
        radius = float(np.max(np.abs(np.linalg.eigvals(A))))
        raise ValueError(
            "the output-error step for B, D needs a stable A: the A it was given has "
            f"spectral radius {radius:.4g}, so its responses over {len(u2)} samples "
            f"overflow; {_OE_FIX}"
        )
    B, D = _output_error_solve(factor, n, m, l, bool(feedthrough))
    return control.ss(A, B, C, D, sys.dt)


#: Samples per block of the output-error least squares (divided by the number of outputs):
#: its regressors are formed and folded into a triangular factor one block at a time, so
#: its memory does not grow with the record.
OE_BLOCK_ROWS = 32768


def _output_error_regressors(
    A: np.ndarray,
    C: np.ndarray,
    u2: np.ndarray,
    carry: np.ndarray | None = None,
    *,
    need_carry: bool = True,
    free: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray | None]:
    """Columns of the output-error least squares, shape ``(N · l, n · m + n)``, and the carry.

    Column ``r · m + s`` is the output ``C x_k`` of ``x_{k+1} = A x_k + e_r u_s[k]``
    (the response to ``B[r, s] = 1``), column ``n · m + r`` the free response ``C A^k e_r``.
    Rows are sample-major, output-minor. ``carry`` (shape ``(n, n · m + n)``) holds the
    states of all these responses at the block's first sample (None: the record's start);
    the second return value is the carry for the next block (None with
    ``need_carry=False``). ``free``: the free responses ``C A^k`` of at least ``N`` samples
    (:func:`cvib._lti.observability_rows`), if the caller has them (they are the same for
    every block). For an unstable ``A`` they may overflow to inf (or NaN): the callers
    check.

    The forced responses from rest come from the dual recursion: the response of output
    ``o`` to ``B = e_r`` and input ``s``, ``Σ_q (C A^{k-1-q})[o, r] u_s[q]``, is state ``r``
    of ``z_{k+1} = Aᵀ z_k + C[o]ᵀ u_s[k]``, so one ``n``-state trajectory gives all ``n``
    columns of a pair ``(o, s)`` (``l · m`` trajectories, not ``n · m``).
    """
    n, (N, m), l = A.shape[0], u2.shape, C.shape[0]  # noqa: E741
    nm = n * m
    cols = np.empty((N, l, nm + n))
    with np.errstate(over="ignore", invalid="ignore"):
        free = _free_responses(A, C, N) if free is None else free[:N]  # (N, l, n)
        cols[:, :, :nm] = _dual_forced_responses(A, C, u2)
        if carry is None:
            cols[:, :, nm:] = free
        else:  # the carried states' free responses (one 2-D product, not N small ones)
            flat = cols.reshape(N * l, nm + n)
            fr = free.reshape(N * l, n)
            flat[:, :nm] += fr @ carry[:, :nm]
            flat[:, nm:] = fr @ carry[:, nm:]
        nxt = None
        if need_carry:
            start = np.hstack([np.zeros((n, nm)), np.eye(n)]) if carry is None else carry
            nxt = np.linalg.matrix_power(A, N) @ start
            # the forced states at the block's end: Σ_q A^(N-1-q) u_s[q], column r of input s
            nxt[:, :nm] += _power_sum(A, u2).transpose(1, 2, 0).reshape(n, nm)
    return cols.reshape(N * l, nm + n), nxt


DUAL_BLOCK = 8


def _dual_forced_responses(A: np.ndarray, C: np.ndarray, u2: np.ndarray) -> np.ndarray:
    """Forced responses of every ``(B[r, s] = 1, output o)`` pair, shape ``(N, l, n · m)``.

    Entry ``[k, o, r · m + s]`` is ``Σ_{q<k} (C A^{k-1-q})[o, r] u_s[q]``, state ``r`` of
    the dual recursion ``z_{k+1} = Aᵀ z_k + C[o]ᵀ u_s[k]`` (from rest). All ``l · m`` dual
    trajectories advance together as the columns of one ``n × (l · m)`` state per block:
    within blocks of :data:`DUAL_BLOCK` samples, one ``n × n`` matrix product per sample
    for all blocks at once; the blocks' first states follow ``Z_{b+1} = (Aᵀ)^L Z_b +
    W_b``, solved by :func:`_matrix_recursion`; each block then adds ``(Aᵀ)^t Z_b``
    (one product). The same sums as the sample-by-sample recursion, grouped differently
    (agreement to rounding). The first level is :func:`_matrix_recursion`'s, with the
    input ``C[o]ᵀ u_s[k]`` added as an outer product per step instead of formed for all
    ``N`` samples first (the same result to the bit, 15–50 % faster).
    """
    (N, m), n, l = u2.shape, A.shape[0], C.shape[0]  # noqa: E741
    L = DUAL_BLOCK
    nb = -(-N // L)
    padded = np.zeros((nb * L, m))
    padded[:N] = u2
    by_step = padded.reshape(nb, L, m).transpose(1, 0, 2)  # (L, nb, m)
    P = A.T
    Z = np.empty((L + 1, n, l, nb, m))  # the blocks' states from rest, columns (o, b, s)
    Z[0] = 0.0
    for t in range(L):
        np.matmul(P, Z[t].reshape(n, -1), out=Z[t + 1].reshape(n, -1))
        Z[t + 1] += np.multiply.outer(C.T, by_step[t])
    F = _powers(P, L + 1)
    ends = Z[L].transpose(2, 0, 1, 3).reshape(nb, n, l * m)
    starts = _matrix_recursion(F[L], ends)  # (nb, n, l m): the blocks' first states
    flat = Z[:L].reshape(L * n, -1)
    flat += F[:L].reshape(L * n, n) @ starts.reshape(nb, n, l, m).transpose(1, 2, 0, 3).reshape(
        n, -1
    )
    out = flat.reshape(L, n, l, nb, m).transpose(3, 0, 2, 1, 4).reshape(nb * L, l, n * m)
    return out[:N]


def _matrix_recursion(P: np.ndarray, W: np.ndarray) -> np.ndarray:
    """``Z[0] = 0``, ``Z[k+1] = P Z[k] + W[k]``: ``Z[0 … N-1]``, shape ``(N, n, K)``.

    Blocks of :data:`DUAL_BLOCK` steps advance together (one product per step), the
    blocks' first states by the same recursion with ``P^L``: Python loops over ``L`` steps
    per level and ``log_L N`` levels.
    """
    N, n, K = W.shape
    L = DUAL_BLOCK
    if N <= 2 * L:
        Z = np.empty_like(W)
        z = np.zeros((n, K))
        for k in range(N):
            Z[k] = z
            z = P @ z + W[k]
        return Z
    nb = -(-N // L)
    padded = np.zeros((nb * L, n, K))
    padded[:N] = W
    by_step = np.ascontiguousarray(padded.reshape(nb, L, n, K).transpose(1, 2, 0, 3))
    Z = np.empty((L + 1, n, nb, K))
    Z[0] = 0.0
    for t in range(L):
        np.matmul(P, Z[t].reshape(n, -1), out=Z[t + 1].reshape(n, -1))
        Z[t + 1] += by_step[t]
    F = _powers(P, L + 1)
    starts = _matrix_recursion(F[L], Z[L].transpose(1, 0, 2))  # (nb, n, K)
    flat = Z[:L].reshape(L * n, -1)
    flat += F[:L].reshape(L * n, n) @ starts.transpose(1, 0, 2).reshape(n, -1)
    return flat.reshape(L, n, nb, K).transpose(2, 0, 1, 3).reshape(nb * L, n, K)[:N]


def _free_responses(A: np.ndarray, C: np.ndarray, N: int) -> np.ndarray:
    """``C A^k``, ``k = 0 … N-1``, shape ``(N, l, n)``: :func:`cvib._lti.observability_rows`
    with longer blocks (``C A^r``, ``r < 256``, times ``A^(256 b)`` in one batched product),
    several times faster on the records of the output-error step."""
    n, l = A.shape[0], C.shape[0]  # noqa: E741
    L = max(1, min(256, N))
    nb = -(-N // L)
    CF = (C @ _powers(A, L + 1)[:L]).reshape(L * l, n)  # rows C A^r
    step = np.linalg.matrix_power(A, L)
    ALb = _powers(step, nb)  # (nb, n, n): A^(bL)
    return np.matmul(CF[None], ALb).reshape(nb * L, l, n)[:N]


def _power_sum(A: np.ndarray, u2: np.ndarray) -> np.ndarray:
    """``Σ_q A^(N-1-q) u_s[q]`` for each input ``s``, shape ``(m, n, n)``, loop-free in ``N``.

    With ``v_j = u[N-1-j]`` in chunks of ``c ≈ √N``: ``Σ_t (A^c)^t S_t``, ``S_t =
    Σ_{r<c} v[t c + r] A^r`` (one matrix product for all chunks), summed by Horner's rule
    over the ``N / c`` chunks.
    """
    N, m = u2.shape
    n = A.shape[0]
    c = max(1, math.isqrt(N))
    T = -(-N // c)
    v = np.zeros((T * c, m))
    v[:N] = u2[::-1]
    P = _powers(A, c + 1)  # A^0 … A^c
    S = (v.reshape(T, c, m).transpose(0, 2, 1) @ P[:c].reshape(c, n * n)).reshape(T, m, n, n)
    X = S[T - 1]
    for t in range(T - 2, -1, -1):
        X = P[c] @ X + S[t]
    return X


def _output_error_factor(
    A: np.ndarray, C: np.ndarray, u2: np.ndarray, y2: np.ndarray, with_d: bool
) -> np.ndarray | None:
    """Triangular factor ``R`` of ``[Φ_B, Φ_x0, (Φ_D), y]``, accumulated block by block.

    ``Φ = Q R`` with ``Q`` orthonormal, so every least squares over a subset of the columns
    of ``Φ`` against ``y`` has the same solution on the rows of ``R`` (the ``D = 0``
    problem drops the ``Φ_D`` columns). Memory ``O(OE_BLOCK_ROWS · (n · m + n + l · m))``,
    independent of the record's length. None where the responses of ``A`` overflow.
    """
    N, l = u2.shape[0], y2.shape[1]  # noqa: E741
    step = max(1, OE_BLOCK_ROWS // l)
    with np.errstate(over="ignore", invalid="ignore"):
        free = _free_responses(A, C, min(N, step))  # the same for every block
    R = None
    carry = None
    for start in range(0, N, step):
        stop = min(N, start + step)
        Phi, carry = _output_error_regressors(
            A, C, u2[start:stop], carry, need_carry=stop < N, free=free
        )
        block = _with_d_and_y(
            u2[start:stop], y2[start:stop], with_d, Phi.reshape(stop - start, l, -1)
        )
        if not np.all(np.isfinite(block)):
            return None
        stacked = block if R is None else np.vstack([R, block])
        try:
            R = np.linalg.qr(stacked, mode="r")
        except np.linalg.LinAlgError:
            return None
        if not np.all(np.isfinite(R)):
            return None
    return R


def _with_d_and_y(u2: np.ndarray, y2: np.ndarray, with_d: bool, *parts: np.ndarray) -> np.ndarray:
    """``[Φ, (Φ_D), y]``: the regressors with the columns of ``D`` (if `with_d`) and ``y``.

    ``parts``: the regressors' columns, each of shape ``(N, l, k)``, side by side (one copy).
    Column ``width + o · m + s`` (for ``D[o, s]``) is ``u_s[k]`` in the rows of output
    ``o`` and zero elsewhere.
    """
    (N, m), l = u2.shape, y2.shape[1]  # noqa: E741
    width = sum(part.shape[2] for part in parts)
    block = np.zeros((N, l, width + (l * m if with_d else 0) + 1))
    start = 0
    for part in parts:
        block[:, :, start : start + part.shape[2]] = part
        start += part.shape[2]
    if with_d:
        for o in range(l):
            block[:, o, width + o * m : width + (o + 1) * m] = u2
    block[:, :, -1] = y2
    return block.reshape(N * l, -1)


def _output_error_solve(
    R: np.ndarray,
    n: int,
    m: int,
    l: int,  # noqa: E741
    feedthrough: bool,
) -> tuple[np.ndarray, np.ndarray]:
    """B, D (x₀ dropped) from the factor of :func:`_output_error_factor`.

    ``R`` from ``with_d=True`` serves both ``feedthrough`` values; one from ``with_d=False``
    only ``feedthrough=False``.
    """
    width = n * m + n
    cols = list(range(width + (l * m if feedthrough else 0)))
    G, rhs = R[:, cols], R[:, -1]
    with np.errstate(over="ignore", invalid="ignore"):
        scale = np.linalg.norm(G, axis=0)
    scale[scale == 0] = 1.0
    try:
        theta, *_ = np.linalg.lstsq(G / scale, rhs, rcond=None)
    except np.linalg.LinAlgError:  # responses so large that LAPACK's SVD gives up
        raise ValueError(
            "the output-error least squares for B, D failed: the responses of the A it was "
            f"given grow too large over the record (an unstable A); {_OE_FIX}"
        ) from None
    theta = theta / scale
    B = theta[: n * m].reshape(n, m)
    D = theta[width:].reshape(l, m) if feedthrough else np.zeros((l, m))
    return B, D


# --------------------------------------------------------------------------------------
# n4sid
# --------------------------------------------------------------------------------------
@_one_blas_thread
def n4sid(
    u: Any,
    y: Any,
    order: int | None = None,
    *,
    dt: float,
    horizon: int | None = None,
    weighting: str = "moesp",
    feedthrough: bool | str = "auto",
    stable: bool | str = "auto",
    estimator: str = "output-error",
    method: str = "auto",
) -> IdentifiedModel:
    """Identify a discrete state-space model from input/output data by subspace methods.

    See the module docstring for the algorithm and the page of Van Overschee & De Moor
    (1996) that each step follows. The data are used as given: remove means and trends
    before calling. The call runs with one BLAS thread (its kernels are too small to gain
    from more; see benchmarks/README.md).

    The defaults are chosen to work on measured records (tests/test_measured.py): MOESP
    weighting, ``A, C`` by shift invariance and ``B, D`` by output error, which stay right
    for band-limited inputs (sweeps, chirps) where the state regression of the paper's
    eq. (8) returns a wrong ``B`` or an unstable ``A``; a horizon from the data; the order
    and the feedthrough from a held-back validation fit. The paper's method is
    ``weighting="n4sid", estimator="states", feedthrough=False`` with a given `horizon`.

    Parameters
    ----------
    u : array_like, shape (n_samples,) or (n_samples, n_inputs)
        Input samples (e.g. V before the ×30 amplifier), taken every `dt` seconds.
    y : array_like, shape (n_samples,) or (n_samples, n_outputs)
        Output samples (e.g. µm), same length as `u`.
    order : int, optional
        State dimension ``n`` (``1 <= n < horizon · n_outputs``). None (default): the last
        25 % of the record is held back, candidate models of orders ``1 … min(12,
        horizon · l − 1)`` get ``B, D`` fitted on the rest and are simulated on it
        (initial state fitted), and the smallest order whose held-back misfit ``100 −
        fit`` (%) is at most ``1 + 1/√n_val`` times the best stable candidate's (+ 0.05) is
        chosen, ``n_val`` the number of held-back values (unstable candidates are out);
        the model is then identified on the whole record with that order. While the fit
        at the grid's top order is significantly better (by the same tolerance) than two
        orders below it, the grid doubles, up to the order cap: ``horizon · l − 1``, and
        the order whose output-error fit has 20 values per unknown. With the default
        horizon, orders beyond 12 are tried up to ``horizon · l / 2``; where the fit
        still improves there, the horizon doubles (within its bounds) and the selection
        runs again. The table is :attr:`IdentifiedModel.order_selection`; its ``largest
        gap`` column marks the order :func:`select_order` (largest singular-value gap)
        would pick. The candidates' ``B, D`` use the last 10 000 samples before the
        held-back part and are scored on its first 10 000. Their ``A, C``: on records of
        at least 40 000 values (samples × outputs), from the Hankel factor and SVD of the
        whole record, which the final model reuses (one factorization for all); on
        shorter records from the first 75 % alone. Records too short to hold back 50
        samples use the largest gap alone.
    dt : float
        Sample time in s (``> 0``).
    horizon : int, optional
        Number of block rows ``i`` of the past and the future (the "block rows" of SLICOT,
        ``i`` of Van Overschee & De Moor). Default :func:`default_horizon`: 2.5 periods of
        the slowest resonance in the data, between ``max(10, 2 · order)`` and 100. A
        horizon too long for the record is shortened, with a warning.
    weighting : {"moesp", "n4sid", "cva"}, default "moesp"
        Weighting matrices of the SVD (module docstring, step 3).
    feedthrough : bool or "auto", default "auto"
        Estimate ``D`` (True) or set ``D = 0`` (False). ``"auto"``: decided from the data
        by the same held-back fit as `order` (``D = 0`` is preferred at equal fit within
        the tolerance); on a record too short to hold data back, ``D = 0``.
    stable : bool or "auto", default "auto"
        True: if the estimated ``A`` has an eigenvalue on or outside the unit circle,
        replace it by the shift-invariance estimate with a zero block appended,
        ``A = Γ_i^† [Γ_i without its first block row; 0]``, which is stable (Maciejowski,
        1995), and re-estimate ``B, D`` and the noise model for it. False: never; an
        unstable ``A`` is returned with a warning, and an ``A`` so unstable that the
        output-error step cannot run (its responses overflow over the record) is an error.
        ``"auto"``: the stable construction only where there would be no usable model
        otherwise, with a warning that names the cause: where the output-error step cannot
        run (a non-causal record, an order far too high), and, with ``order=None``, where
        no candidate order gives a stable ``A`` on the whole record. A mildly unstable
        ``A`` for an explicit `order` is returned as it is, with a warning.
    estimator : {"output-error", "shift", "states"}, default "output-error"
        How the system matrices are obtained (module docstring, step 4). ``"states"``: the
        state-sequence least squares of the paper's eq. (8). ``"shift"``: ``A, C`` from the
        shift invariance of ``Γ_i`` (as SLICOT IB01BD), ``B`` and ``D`` then by least squares
        on the projected data with ``A, C`` fixed. ``"output-error"``: ``A, C`` as
        ``"shift"``, ``B`` and ``D`` by output-error least squares on the whole record
        (:func:`output_error_bd`, SLICOT IB01CD). The first two need an input persistently
        exciting of order ``2 · horizon``; without one (a band-limited input) they can
        return a badly wrong ``B`` (and ``D``). ``"output-error"`` has the same ``K`` and
        noise covariances as ``"shift"``.
    method : {"auto", "qr", "correlation"}, default "auto"
        How the triangular factor of the Hankel data is computed. ``"qr"``: sequential
        Householder QR of blocks of Hankel columns, ``O(n_samples · p²)`` flops for
        ``p = 2 · horizon · (n_inputs + n_outputs)``, accurate to rounding error.
        ``"correlation"``: the correlation matrix from lagged products of the signals
        (``O(n_samples · horizon · (n_inputs + n_outputs)²)``) and its Cholesky factor
        (eigen-decomposition if it is singular); it squares the condition number, so
        "noise-free" directions come out at ``~1e-8`` rather than ``~1e-16`` relative, far
        below any statistical error of a noisy record. ``"auto"`` picks ``"qr"`` when
        ``n_samples · p² <= AUTO_QR_LIMIT`` (2e8, a QR of about 0.05 s), else
        ``"correlation"``: the correlation method is 2–100× faster at every shape measured
        (benchmarks/bench_method.py), so the QR is kept only where its cost is small in
        absolute terms, for its accuracy. Memory is ``O(p² + BLOCK_SAMPLES · p)`` either
        way.

    Returns
    -------
    IdentifiedModel
        The model, singular values, Kalman gain, noise covariances and (automatic order
        or feedthrough) the order-selection table.

    Raises
    ------
    TypeError
        For arguments of the wrong type (e.g. a float `order`, a non-string `weighting`).
    ValueError
        NaN or inf in the data, `u` and `y` of different lengths, a constant channel of `u`
        or of `y` (named: "y: output 1 is constant", a dead exciter or sensor), a record
        too short for any horizon that fits `order` (or, with ``order=None``, for any
        order), ``order >= horizon · n_outputs``, ``dt <= 0``, an unknown `weighting`,
        `estimator` or `method`; with ``stable=False``, an ``A`` so unstable that the
        output-error step cannot run.

    Warns
    -----
    UserWarning
        A horizon shortened to fit the record; input not persistently exciting of order
        ``2 · horizon``; the chosen order's singular value inside the noise floor; an
        unstable identified ``A`` or a poor held-back fit, with the likely cause
        (band-limited input, order too high, horizon too short, an output that leads the
        input) and the option that fixes it; the stable construction used in its place
        (``stable="auto"``), with the cause; with ``order=None``, a held-back fit still
        improving at the order cap (``horizon · n_outputs − 1``); a Riccati equation without a
        stabilising solution (``K`` set to zero).

    Examples
    --------
    >>> import numpy as np, control, cvib
    >>> sys = control.ss([[0.5]], [[1.0]], [[1.0]], [[0.0]], 0.01)
    >>> u = np.random.default_rng(1).standard_normal(500)
    >>> y = control.forced_response(sys, U=u).outputs
    >>> m = cvib.n4sid(u, y, dt=0.01)
    >>> m.order, round(float(m.model.A[0, 0]), 6), float(m.model.D[0, 0])
    (1, 0.5, 0.0)

    The paper's eq. (8) estimator, as the book's replication chapters call it:

    >>> eq8 = cvib.n4sid(u, y, 1, dt=0.01, horizon=10, weighting="n4sid",
    ...                  estimator="states", feedthrough=False)
    >>> round(float(eq8.model.A[0, 0]), 6)
    0.5
    """
    dt = check_positive("dt", dt)
    weighting = check_choice("weighting", weighting, WEIGHTINGS)
    estimator = check_choice("estimator", estimator, ESTIMATORS)
    method = check_choice("method", method, METHODS)
    if isinstance(feedthrough, str):
        feedthrough = check_choice("feedthrough", feedthrough, ("auto",))
    elif not isinstance(feedthrough, (bool, np.bool_)):
        raise TypeError(f'feedthrough must be a bool or "auto", got {type(feedthrough).__name__}')
    else:
        feedthrough = bool(feedthrough)
    if isinstance(stable, str):
        stable = check_choice("stable", stable, ("auto",))
    elif not isinstance(stable, (bool, np.bool_)):
        raise TypeError(f'stable must be a bool or "auto", got {type(stable).__name__}')
    else:
        stable = bool(stable)
    u2 = _as_columns("u", u)
    y2 = _as_columns("y", y)
    if len(u2) != len(y2):
        raise ValueError(
            f"u and y must have the same number of samples, got {len(u2)} and {len(y2)}"
        )
    _check_not_constant("u", u2)
    _check_not_constant("y", y2)
    if order is not None:
        order = check_integer("order", order, minimum=1)
    opts = _Options(dt, weighting, estimator, feedthrough, stable, method)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fit = _n4sid(u2, y2, order, horizon, opts)
    for message in dict.fromkeys((w.category, str(w.message)) for w in caught):
        warnings.warn(message[1], message[0], stacklevel=3)  # at the caller of n4sid
    return fit


@dataclass(frozen=True)
class _Options:
    """The checked options of one :func:`n4sid` call, passed down as one object.

    ``feedthrough`` and ``stable`` are True, False or ``"auto"`` as given to :func:`n4sid`;
    the steps that identify one candidate receive a copy with a bool ``feedthrough``
    (``dataclasses.replace``).
    """

    dt: float
    weighting: str
    estimator: str
    feedthrough: bool | str
    stable: bool | str
    method: str


def _check_not_constant(name: str, arr: np.ndarray) -> None:
    """Raise if a channel of ``arr`` (columns) is constant: a dead sensor or exciter."""
    what = "input" if name == "u" else "output"
    flat = np.ptp(arr, axis=0) <= 8 * np.finfo(float).eps * np.max(np.abs(arr), axis=0)
    if not np.any(flat):
        return
    channels = np.flatnonzero(flat).tolist()
    columns = ", ".join(f"{name}[:, {k}]" for k in channels)
    if len(channels) == 1:
        head = f"{what} {channels[0]} is constant (column {columns})"
    else:
        head = f"{what}s {', '.join(map(str, channels))} are constant (columns {columns})"
    if name == "u":
        why = (
            "a constant input excites no dynamics, so B cannot be identified; use a varying "
            "input (noise, PRBS, chirp) or remove the channel"
        )
    else:
        why = (
            "a constant output (a disconnected sensor?) carries no information about the "
            "dynamics and no fit can be scored on it; remove the channel"
        )
    raise ValueError(f"{name}: {head}: {why}")


def _n4sid(
    u2: np.ndarray, y2: np.ndarray, order: int | None, horizon: int | None, opts: _Options
) -> IdentifiedModel:
    """n4sid after argument checking; its warnings are re-issued by :func:`n4sid`."""
    i = _horizon(u2, y2, opts.dt, order, horizon)
    # steps 1-3 once: the candidates of the automatic order and the final model share the
    # Hankel factor and the SVD of the whole record (they do not depend on the order)
    sub = _subspace(u2, y2, i, opts.weighting, opts.method, warn=True)
    if order is not None and opts.feedthrough != "auto":
        fit, _ = _identify_or_stabilise(u2, y2, i, order, opts, sub=sub)
        return fit
    while True:
        with warnings.catch_warnings(record=True) as selection_warnings:
            warnings.simplefilter("always")
            table, ranked = _select_order(u2, y2, i, order, opts, sub, horizon is None)
        longer = _longer_horizon(u2, y2, i, table) if horizon is None else i
        if longer == i:
            break
        # the fit still improves at order horizon·l − 1: a longer horizon, as the order needs
        i = longer
        sub = _subspace(u2, y2, i, opts.weighting, opts.method, warn=True)
    for w in selection_warnings:
        warnings.warn(w.message, w.category, stacklevel=2)
    # the preferred candidate, or the next ones if it is unstable on the whole record
    attempts = ranked[:MAX_ORDER_ATTEMPTS]
    for attempt, (n, with_d) in enumerate(attempts):
        last = attempt == len(attempts) - 1
        candidate = dataclasses.replace(opts, feedthrough=with_d)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            if last:
                fit, sub = _identify_or_stabilise(u2, y2, i, n, candidate, sub=sub)
            else:
                try:
                    fit, sub = _identify(u2, y2, i, n, candidate, sub=sub)
                except _OutputErrorOverflow:
                    continue  # unstable beyond the output-error step: the next candidate
        stable_fit = np.max(np.abs(fit.poles)) < 1.0
        if stable_fit or last:
            break
    if not stable_fit and order is None and opts.stable == "auto":
        n, with_d = ranked[0]
        fit, sub, caught = _stabilised(u2, y2, i, n, with_d, fit, opts, sub)
    elif attempt > 0 and stable_fit:
        warnings.warn(
            f"order {ranked[0][0]}, the best on the held-back data, gives an unstable model "
            f"on the whole record; order {n} (the next candidate) is used",
            UserWarning,
            stacklevel=2,
        )
    for w in caught:
        warnings.warn(w.message, w.category, stacklevel=2)
    if table is not None:
        table["chosen"] = table["order"] == n
        table["chosen, D free"] = table["chosen"] & with_d
        fit = _replace(fit, order_selection=table)
        _warn_if_poor(fit, sub, u2, y2, table)
    return fit


def _longer_horizon(u2: np.ndarray, y2: np.ndarray, i: int, table: pd.DataFrame | None) -> int:
    """A longer default horizon when the automatic order is capped by the horizon.

    When the held-back fit still improves at the grid's top and the top has reached
    ``horizon · n_outputs / 2`` (above :data:`MAX_AUTO_ORDER`; the rule of
    :func:`default_horizon` for a given order, ``horizon >= 2 · order / n_outputs``), the
    horizon doubles, within the bounds of :func:`default_horizon` (:data:`MAX_HORIZON`,
    :data:`HORIZON_SAMPLES_PER_ROW` samples per block row and channel, the record); else
    ``i`` is returned.
    """
    if table is None or not table.attrs.get("horizon_short", False):
        return i
    n_samples, m = u2.shape
    l = y2.shape[1]  # noqa: E741
    bound = min(MAX_HORIZON, n_samples // (HORIZON_SAMPLES_PER_ROW * (m + l)))
    bound = min(bound, _longest_horizon(n_samples, m, l))
    return max(i, min(2 * i, bound))


def _stabilised(
    u2: np.ndarray,
    y2: np.ndarray,
    i: int,
    n: int,
    with_d: bool,
    unstable: IdentifiedModel,
    opts: _Options,
    sub: _Subspace | None = None,
) -> tuple[IdentifiedModel, _Subspace, list[warnings.WarningMessage]]:
    """The preferred candidate with the stable construction, when none is stable as it is.

    Returns the model, its subspace and the warnings to re-issue (those of the stable
    identification and one that says why and what to pass instead).
    """
    candidate = dataclasses.replace(opts, feedthrough=with_d, stable=True)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fit, sub = _identify_or_stabilise(u2, y2, i, n, candidate, sub=sub)
        radius = float(np.max(np.abs(unstable.poles)))
        causes = _leads_input(u2, y2) or _likely_causes(sub, u2, y2, opts.dt, n, opts.estimator)
        warnings.warn(
            f"no candidate order gives a stable A on the whole record (the last tried, "
            f"order {unstable.order}, has largest |eigenvalue| = {radius:.6g}); likely "
            f"cause: {causes}. The model returned, order {n}, is the stable construction "
            "(as with stable=True: A = Γ_i^† [Γ_i without its first block row; 0]); pass "
            "stable=False to get the unstable estimate, or an explicit order= and horizon=",
            stacklevel=2,
        )
    return fit, sub, list(caught)


def _replace(fit: IdentifiedModel, **changes: Any) -> IdentifiedModel:
    return dataclasses.replace(fit, **changes)


def _horizon(
    u2: np.ndarray, y2: np.ndarray, dt: float, order: int | None, horizon: int | None
) -> int:
    """The horizon: given (shortened with a warning if the record is too short) or default."""
    n_samples, m = u2.shape
    l = y2.shape[1]  # noqa: E741
    i_max = _longest_horizon(n_samples, m, l)
    if horizon is None:
        i = _default_horizon(u2, y2, dt, order)
    else:
        i = check_integer("horizon", horizon, minimum=1)
        if i > i_max and i_max >= 1 and (order is None or order < i_max * l):
            warnings.warn(
                f"horizon={i} is too long for {n_samples} samples (n_samples − 2·horizon + 1 "
                f"Hankel columns must be >= 2·horizon·(n_inputs + n_outputs)): shortened to "
                f"{i_max}; pass a longer record or horizon <= {i_max}",
                stacklevel=2,
            )
            i = i_max
    p = 2 * i * (m + l)
    j = n_samples - 2 * i + 1
    if i < 1 or j < p:
        raise ValueError(
            f"too few samples for horizon={i}: n_samples − 2·horizon + 1 = {j} Hankel columns "
            f"must be >= 2·horizon·(n_inputs + n_outputs) = {p}; need n_samples >= "
            f"{p + 2 * i - 1} or a smaller horizon"
        )
    if order is None and i * l < 2:
        need = 2 * (2 * (m + l) + 2) - 1  # the shortest record with i_max >= 2
        raise ValueError(
            f"too few samples for an automatic order: horizon={i} block rows of "
            f"{counted(l, 'output')} leave no order to choose "
            f"(order < horizon·n_outputs = {i * l}); "
            + (
                "pass horizon >= 2 or a longer record"
                if i < i_max
                else f"need u and y of at least {need} samples (got {n_samples})"
            )
        )
    if order is not None and order >= i * l:
        raise ValueError(
            f"order must be < horizon·n_outputs = {i * l}, got order={order}; increase horizon "
            f"(this record allows at most {i_max} block rows)"
        )
    return i


@dataclass(frozen=True)
class _Subspace:
    """What steps 1–3 give, for any order: the Hankel rows, projections and the SVD."""

    rows: _HankelRows
    Oi: np.ndarray
    Oim1: np.ndarray
    Us: np.ndarray
    sv: np.ndarray
    W1inv: np.ndarray | None
    excited: bool

    @functools.cached_property
    def Zi(self) -> np.ndarray:
        """Orthogonal projection ``Z_i = Y_f / [W_p; U_f]`` (order-independent)."""
        r, i = self.rows, self.rows.i
        k = 2 * i * r.m + i * r.l
        if _leading_triangular(r, k):  # the leading k rows span the first k columns
            return np.hstack([r.y(i, 2 * i)[:, :k], np.zeros((i * r.l, r.L.shape[1] - k))])
        return _project(r.y(i, 2 * i), np.vstack([r.u(0, i), r.y(0, i), r.u(i, 2 * i)]))

    @functools.cached_property
    def Zip1(self) -> np.ndarray:
        """``Z_{i+1} = Y_f⁻ / [W_p⁺; U_f⁻]`` (order-independent)."""
        r, i = self.rows, self.rows.i
        k = 2 * i * r.m + (i + 1) * r.l
        if _leading_triangular(r, k):
            rest = np.zeros(((i - 1) * r.l, r.L.shape[1] - k))
            return np.hstack([r.y(i + 1, 2 * i)[:, :k], rest])
        return _project(
            r.y(i + 1, 2 * i), np.vstack([r.u(0, i + 1), r.y(0, i + 1), r.u(i + 1, 2 * i)])
        )


def _subspace(
    u2: np.ndarray, y2: np.ndarray, i: int, weighting: str, method: str, *, warn: bool
) -> _Subspace:
    rows = _hankel_factor(u2, y2, i, method)
    excited = _check_excitation(rows.u(0, 2 * i), i, warn=warn)
    Oi, Oim1 = _oblique_projections(rows)
    Us, sv, W1inv = _weighted_svd(Oi, rows, weighting)
    return _Subspace(rows, Oi, Oim1, Us, sv, W1inv, excited)


class _OutputErrorOverflow(Exception):
    """The output-error step cannot run: the ``A`` of the candidate is too unstable."""

    def __init__(self, radius: float) -> None:
        super().__init__(f"spectral radius {radius:.4g}")
        self.radius = radius


def _identify(
    u2: np.ndarray,
    y2: np.ndarray,
    i: int,
    order: int,
    opts: _Options,
    *,
    sub: _Subspace | None = None,
) -> tuple[IdentifiedModel, _Subspace]:
    """Steps 1–5 of the module docstring for one order on the whole record.

    ``opts.feedthrough`` is a bool here. Raises :class:`_OutputErrorOverflow` when
    ``estimator="output-error"`` meets an ``A`` whose responses over the record overflow
    (see :func:`_identify_or_stabilise`). ``sub``: steps 1–3 of these data at horizon
    ``i``, if the caller has them (its excitation warning is then the caller's).
    """
    if sub is None:
        sub = _subspace(u2, y2, i, opts.weighting, opts.method, warn=True)
    _check_noise_floor(sub.sv, order)
    A, B, C, D, residual = _system_matrices(
        sub, order, opts.estimator, opts.feedthrough, opts.stable is True
    )
    K, Re, Qc, Rc, Sc = _noise_model(A, C, residual, sub.rows)
    spectral_radius = float(np.max(np.abs(np.linalg.eigvals(A))))
    if opts.estimator == "output-error":
        # B, D (x0 discarded) by output-error least squares with A, C fixed (SLICOT IB01CD);
        # Q, R, S and K above do not depend on B, D (see _bd_from_projections)
        B, D = _output_error_or_none(A, C, u2, y2, opts.feedthrough)
        if B is None:
            raise _OutputErrorOverflow(spectral_radius)
    if spectral_radius >= 1.0:
        causes = _likely_causes(sub, u2, y2, opts.dt, order, opts.estimator)
        warnings.warn(
            f"the identified A is unstable (largest |eigenvalue| = {spectral_radius:.6g}); "
            f"likely cause: {causes}; or pass stable=True",
            stacklevel=2,
        )
    return IdentifiedModel(
        model=control.ss(A, B, C, D, opts.dt),
        order=order,
        singular_values=sub.sv,
        horizon=i,
        weighting=opts.weighting,
        L=K,
        noise_covariance=Re,
        QN=Qc,
        RN=Rc,
        NN=Sc,
        estimator=opts.estimator,
        n_columns=sub.rows.n_columns,
    ), sub


def _output_error_or_none(
    A: np.ndarray, C: np.ndarray, u2: np.ndarray, y2: np.ndarray, feedthrough: bool
) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Output-error B, D, or (None, None) where an unstable A makes the step impossible."""
    with np.errstate(all="ignore"):
        factor = _output_error_factor(A, C, u2, y2, feedthrough)
    if factor is None:
        return None, None
    n, m, l = A.shape[0], u2.shape[1], y2.shape[1]  # noqa: E741
    try:
        B, D = _output_error_solve(factor, n, m, l, feedthrough)
    except ValueError:  # LAPACK gave up on responses too large
        return None, None
    if not (np.all(np.isfinite(B)) and np.all(np.isfinite(D))):
        return None, None
    return B, D


def _identify_or_stabilise(
    u2: np.ndarray,
    y2: np.ndarray,
    i: int,
    order: int,
    opts: _Options,
    *,
    sub: _Subspace | None = None,
) -> tuple[IdentifiedModel, _Subspace]:
    """:func:`_identify`; where the output-error step cannot run, the stable construction.

    An ``A`` whose responses overflow over the record (a non-causal record, an order far
    too high) leaves ``estimator="output-error"`` no ``B, D``: with ``stable="auto"``,
    rather than fail, the model is identified again with ``stable=True`` (``A = Γ_i^†
    [Γ_i without its first block row; 0]``), with a warning that names the cause and the
    options; with ``stable=False`` it is an error.
    """
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            result = _identify(u2, y2, i, order, opts, sub=sub)
        except _OutputErrorOverflow as exc:
            overflow = exc
        else:
            overflow = None
    if overflow is None:
        for w in caught:
            warnings.warn(w.message, w.category, stacklevel=2)
        return result
    if opts.stable is False:
        raise ValueError(
            "the output-error step for B, D needs a stable A: the identified A has spectral "
            f"radius {overflow.radius:.4g}, so its responses over {len(u2)} samples overflow; "
            f'pass stable=True or stable="auto", a lower order, or estimator="shift"'
        )
    stabilised = dataclasses.replace(opts, stable=True)
    try:
        fit, sub = _identify(u2, y2, i, order, stabilised, sub=sub)
    except _OutputErrorOverflow:  # not seen: the stable construction's A is stable
        shift = dataclasses.replace(stabilised, estimator="shift")
        fit, sub = _identify(u2, y2, i, order, shift, sub=sub)
    causes = _leads_input(u2, y2) or _likely_causes(sub, u2, y2, opts.dt, order, opts.estimator)
    warnings.warn(
        f"the identified A is unstable (largest |eigenvalue| = {overflow.radius:.4g}) and its "
        f"responses over {len(u2)} samples overflow, so the output-error step for B, D cannot "
        f"use it; likely cause: {causes}. The model returned is the stable construction "
        "(as with stable=True: A = Γ_i^† [Γ_i without its first block row; 0]); to keep the "
        'unstable A pass estimator="shift", or pass a lower order, or order=None',
        stacklevel=2,
    )
    return fit, sub


#: :func:`_leads_input`: lags of the two-sided FIR regression, and the share of the output's
#: energy that the future input must explain to call a record non-causal.
LEAD_LAGS = 8
LEAD_SHARE = 0.1


def _leads_input(u2: np.ndarray, y2: np.ndarray) -> str:
    """A cause if the output seems to lead the input (a non-causal record), else ``""``.

    ``y[k]`` is regressed on ``u[k − LEAD_LAGS … k]`` and then also on ``u[k + 1 … k +
    LEAD_LAGS]``; a causal system's output owes nothing to future inputs, so when they
    explain more than :data:`LEAD_SHARE` of the output's energy, the output leads.
    """
    n_samples, m = u2.shape
    p = LEAD_LAGS
    rows = n_samples - 2 * p
    if rows < 4 * (2 * p + 1) * m:
        return ""
    lags = [u2[p - q : p - q + rows] for q in range(-p, p + 1)]  # u[k - q], k = p … N-p-1
    future = np.hstack(lags[:p])  # q = -p … -1
    past = np.hstack(lags[p:])  # q = 0 … p
    target = y2[p : p + rows] - np.mean(y2[p : p + rows], axis=0)
    energy = float(np.sum(target**2))
    if energy == 0:
        return ""

    def misfit(Z: np.ndarray) -> float:
        theta, *_ = np.linalg.lstsq(Z, target, rcond=None)
        return float(np.sum((target - Z @ theta) ** 2))

    gain = misfit(past) - misfit(np.hstack([past, future]))
    if gain <= LEAD_SHARE * energy:
        return ""
    return (
        f"the output leads the input (future inputs explain {100 * gain / energy:.0f} % of "
        "its energy: a non-causal record, e.g. a centred filter or a time shift between the "
        "channels) — shift y later against u, or filter causally"
    )


def _select_order(
    u2: np.ndarray,
    y2: np.ndarray,
    i: int,
    order: int | None,
    opts: _Options,
    sub: _Subspace,
    grow: bool = False,
) -> tuple[pd.DataFrame | None, list[tuple[int, bool]]]:
    """Candidates (order, D free), best first: the scores, then the ranking rule.

    ``sub``: steps 1–3 of the whole record at horizon ``i``; ``grow``: the horizon is the
    default one (see :func:`_score_candidates`).
    """
    scored = _score_candidates(u2, y2, i, order, opts, sub, grow)
    if scored is None:  # too short to hold data back: the largest gap of the whole record
        l = y2.shape[1]  # noqa: E741
        if order is None:
            order = select_order(sub.sv, max_order=min(MAX_AUTO_ORDER, i * l - 1))
        return None, [(order, opts.feedthrough is True)]
    table, n_values = scored
    return table, _rank_candidates(table, n_values, given=order, feedthrough=opts.feedthrough)


def _score_candidates(
    u2: np.ndarray,
    y2: np.ndarray,
    i: int,
    order: int | None,
    opts: _Options,
    sub: _Subspace,
    grow: bool = False,
) -> tuple[pd.DataFrame, int] | None:
    """The candidates' table (one row per order) and the number of held-back values.

    ``grow``: the horizon is the default one, which the caller may lengthen (then the
    table's ``attrs["horizon_short"]`` says when the order is capped by the horizon).

    Each candidate's ``B, D`` are fitted on the record before the held-back last 25 % and
    scored by the simulation fit on it (initial state fitted; :func:`_score_output_error`
    for ``estimator="output-error"``). On records of at least :data:`SHARED_SVD_VALUES`
    values (samples × outputs) and with ``estimator="output-error"``, the candidates'
    ``A, C`` come from ``sub``, the SVD of the whole record that the final model uses
    too; otherwise (short
    records, and the estimators whose ``B, D`` come from the projections) they are
    identified on the first 75 % alone. None when the record is too short to hold back.
    """
    n_samples, m = u2.shape
    l = y2.shape[1]  # noqa: E741
    n_tail = round(VALIDATION_FRACTION * n_samples)
    n_head = n_samples - n_tail
    shared = opts.estimator == "output-error" and n_samples * l >= SHARED_SVD_VALUES
    i_head = i if shared else min(i, _longest_horizon(n_head, m, l))
    head = slice(max(0, n_head - SELECTION_SAMPLES), n_head)
    tail = slice(n_head, min(n_samples, n_head + SELECTION_SAMPLES))
    top = min(MAX_AUTO_ORDER, i_head * l - 1)  # the first grid
    cap = max(top, _order_cap(i_head, head.stop - head.start, m, l))
    if n_tail < MIN_VALIDATION_SAMPLES or i_head < 2 or max(top, cap) < (order or 1):
        return None
    if not shared:
        sub = _subspace(u2[:n_head], y2[:n_head], i_head, opts.weighting, opts.method, warn=False)
    # B, D of the candidates from the last SELECTION_SAMPLES of the head (`head`), fit on
    # the first SELECTION_SAMPLES of the tail (`tail`)
    d_options = [False, True] if opts.feedthrough == "auto" else [bool(opts.feedthrough)]
    estimator, stable = opts.estimator, opts.stable is True
    n_values = (tail.stop - tail.start) * l

    def score(n: int) -> dict[str, Any]:
        # output error replaces B, D: A, C alone (no projections' B, D per candidate)
        only_ac = estimator == "output-error"
        A, B, C, D, _ = _system_matrices(sub, n, estimator, False, stable, need_bd=not only_ac)
        radius = float(np.max(np.abs(np.linalg.eigvals(A))))
        fits = {}
        if radius < 1.0 and only_ac:
            fits = _score_output_error(A, C, u2, y2, head, tail, d_options)
        elif radius < 1.0:
            for with_d in d_options:
                if with_d:
                    A, B, C, D, _ = _system_matrices(sub, n, estimator, True, stable)
                fits[with_d] = _held_back_fit(A, B, C, D, u2[tail], y2[tail])
        return {
            "order": n,
            "singular value": float(sub.sv[n - 1]),
            "log10 gap": float(np.log10(max(sub.sv[n - 1], 1e-300) / max(sub.sv[n], 1e-300))),
            "largest gap": False,
            "max |pole|": radius,
            "stable": radius < 1.0,
            "fit, D = 0 (%)": fits.get(False, np.nan),
            "fit, D free (%)": fits.get(True, np.nan),
        }

    horizon_short = False
    if order is not None:
        rows = [score(order)]
        top = max(top, order)
    else:
        rows = [score(n) for n in range(1, top + 1)]
        # the grid doubles while the held-back fit still improves at its top; with the
        # default horizon, beyond MAX_AUTO_ORDER only up to horizon · l / 2 (the caller
        # then lengthens the horizon: see _longer_horizon)
        limit = min(cap, max(top, i_head * l // 2)) if grow else cap
        while True:
            table = pd.DataFrame(rows)
            table["largest gap"] = table["order"] == select_order(sub.sv, max_order=top)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                first = _rank_candidates(
                    table, n_values, given=None, feedthrough=opts.feedthrough
                )[0][0]
            if top < MAX_AUTO_ORDER or (first < top and not _still_improving(table, n_values)):
                break
            if top >= limit:
                horizon_short = top < cap
                break
            new_top = min(limit, 2 * top)
            rows += [score(n) for n in range(top + 1, new_top + 1)]
            top = new_top
    table = pd.DataFrame(rows)
    table.attrs["horizon_short"] = horizon_short
    table["largest gap"] = table["order"] == select_order(sub.sv, max_order=top)
    table.attrs["order_cap"] = cap
    return table, n_values


def _still_improving(table: pd.DataFrame, n_values: int) -> bool:
    """Whether the held-back fit improves significantly over the grid's last two orders.

    A mode adds two states, so the fit at the top order ``t`` (the better of ``D = 0`` and
    ``D`` free) is compared with that at ``t − 2``: significant when the misfit ``100 −
    fit`` at ``t − 2`` exceeds ``1 + 1/√n_values`` times the misfit at ``t`` plus
    :data:`ORDER_FIT_TOLERANCE`, the tolerance of :func:`_rank_candidates`.
    """
    best = table[["fit, D = 0 (%)", "fit, D free (%)"]].max(axis=1, skipna=True).to_numpy()
    if len(best) < 3 or not np.isfinite(best[-1]):
        return False
    below = best[-3] if np.isfinite(best[-3]) else -np.inf
    ratio = 1.0 + 1.0 / np.sqrt(n_values)
    return bool(100.0 - below > ratio * (100.0 - best[-1]) + ORDER_FIT_TOLERANCE)


def _order_cap(i: int, n_fit: int, m: int, l: int) -> int:  # noqa: E741
    """Largest candidate order of the automatic order at horizon ``i``.

    ``horizon · n_outputs − 1`` (the SVD has ``i · l`` singular values, and ``Γ_{i-1}``
    needs ``(i − 1) l >= n`` rows for the shift invariance), and at most the order whose
    output-error fit (``n · m + n + l · m`` unknowns, ``B``, ``x₀`` and ``D``) has
    :data:`VALUES_PER_PARAMETER` values per unknown among the ``n_fit · l`` it is fitted on.
    """
    by_data = (n_fit * l // VALUES_PER_PARAMETER - l * m) // (m + 1)
    return max(1, min(i * l - 1, by_data))


def _score_factor(block: np.ndarray) -> np.ndarray | None:
    """A triangular ``R`` with ``RᵀR = blockᵀ block`` for the candidates' scores.

    From the Cholesky factor of the column-equilibrated Gram matrix (several times cheaper
    than the QR for the tall regressors of many outputs; it squares their condition number,
    which moves a held-back fit far less than its sampling scatter); the Householder QR
    where the Gram matrix is not numerically positive definite. None where both fail.
    """
    gram = block.T @ block
    scale = np.sqrt(np.abs(np.diag(gram)))
    scale[scale == 0] = 1.0
    try:
        R = np.linalg.cholesky(_sym(gram / np.outer(scale, scale))).T * scale
        if np.all(np.isfinite(R)):
            return R
    except np.linalg.LinAlgError:
        pass
    try:
        return np.linalg.qr(block, mode="r")
    except np.linalg.LinAlgError:
        return None


MODAL_COND = 1e6
#: the candidates' scores in modal coordinates from this many outputs on (measured in
#: benchmarks/bench_scoring.py: below it the regressors themselves are cheaper)
MODAL_MIN_OUTPUTS = 4


def _modal_filtered(lam: np.ndarray, u2: np.ndarray) -> np.ndarray:
    """``g[k, r, s] = Σ_{q<k} λ_r^{k-1-q} u_s[q]`` and ``g[k, r, m] = λ_r^k``, complex.

    For a real ``u`` the responses of a conjugate pair are conjugate: each pair (adjacent
    in LAPACK's order, exactly conjugate) is filtered once.
    """
    N, m = u2.shape
    n = lam.size
    g = np.empty((N, n, m + 1), dtype=complex)
    r = 0
    while r < n:
        g[:, r, :m] = scipy.signal.lfilter([0.0, 1.0], [1.0, -lam[r]], u2, axis=0)
        g[0, r, m] = 1.0
        g[1:, r, m] = lam[r]
        np.cumprod(g[:, r, m], out=g[:, r, m])
        if r + 1 < n and lam[r].imag != 0 and lam[r + 1] == np.conj(lam[r]):
            g[:, r + 1] = np.conj(g[:, r])
            r += 2
        else:
            r += 1
    return g


def _score_output_error_modal(
    A: np.ndarray,
    C: np.ndarray,
    u2: np.ndarray,
    y2: np.ndarray,
    head: slice,
    tail: slice,
    d_options: list[bool],
) -> dict[bool, float] | None:
    """:func:`_score_output_error` in modal coordinates, without the regressors themselves.

    With ``A = V Λ V⁻¹`` and ``C̃ = C V``, the output-error regressor of ``B[j, s]`` at
    output ``o`` is ``Σ_r C̃[o, r] g[k, r, s] V⁻¹[r, j]`` (and that of ``x₀[j]`` the same
    with ``g[k, r, m] = λ_r^k``), where ``g`` are ``u`` filtered by the ``n`` first-order
    modes (:func:`_modal_filtered`). Their Gram matrix is therefore ``V⁻ᴴ [(C̃ᴴ C̃) ⊙ (gᴴ
    g)] V⁻¹`` (per input pair): a product over ``N`` samples of ``n (m + 1)`` columns
    instead of ``N · l`` rows of ``n (m + 1) + l m``. The rest of the scoring is that of
    :func:`_score_output_error`: the equilibrated Cholesky factor of the head's Gram
    matrix, ``B, D`` for each option, the tail's prediction with the tail's free responses
    projected out. None (the caller computes the regressors) where ``V`` is
    ill-conditioned (condition number above :data:`MODAL_COND`: near-repeated poles) or
    the Gram matrix is not numerically positive definite.
    """
    from .metrics import nrmse_fit

    n, m, l = A.shape[0], u2.shape[1], y2.shape[1]  # noqa: E741
    w = n * m + n
    with np.errstate(all="ignore"):
        lam, V = np.linalg.eig(A)
        if not np.all(np.isfinite(V)) or np.linalg.cond(V) > MODAL_COND:
            return None
        Vinv = np.linalg.inv(V)
        Ct = C @ V
        n_head, n_tail = head.stop - head.start, tail.stop - tail.start
        g = _modal_filtered(lam, u2[head.start : tail.stop])
        gh, uh, yh = g[:n_head].reshape(n_head, -1), u2[head], y2[head]
        # the column order of _output_error_regressors: B[j, s] at j·m + s, x0[j] at nm + j
        order = np.r_[
            [j * (m + 1) + s for j in range(n) for s in range(m)], np.arange(n) * (m + 1) + m
        ]
        Vh = Vinv.conj().T
        P = (gh.conj().T @ gh).reshape(n, m + 1, n, m + 1)
        Gt = ((Ct.conj().T @ Ct)[:, None, :, None] * P).transpose(1, 3, 0, 2)
        G_phi = (Vh @ Gt @ Vinv).real.transpose(2, 0, 3, 1).reshape(w, w)[np.ix_(order, order)]
        Gy = np.einsum("krs,kr->rs", g[:n_head].conj(), yh @ Ct.conj(), optimize=True)
        with_d = max(d_options)
        size = w + (l * m if with_d else 0) + 1
        gram = np.empty((size, size))
        gram[:w, :w] = G_phi
        gram[:w, -1] = gram[-1, :w] = (Vh @ Gy).real.reshape(-1)[order]
        gram[-1, -1] = np.sum(yh * yh)
        if with_d:
            Q = (gh.conj().T @ uh).reshape(n, m + 1, m)  # [r, t, s]
            X = Ct.conj().T[:, None, :, None] * Q[:, :, None, :]  # [r, t, o, s]
            G_d = (Vh @ X.reshape(n, -1)).real.reshape(w, l * m)[order]
            gram[:w, w:-1], gram[w:-1, :w] = G_d, G_d.T
            gram[w:-1, w:-1] = np.kron(np.eye(l), uh.T @ uh)
            gram[w:-1, -1] = gram[-1, w:-1] = (yh.T @ uh).reshape(-1)
        if not np.all(np.isfinite(gram)):
            return None
        scale = np.sqrt(np.abs(np.diag(gram)))
        scale[scale == 0] = 1.0
        try:
            R = np.linalg.cholesky(_sym(gram / np.outer(scale, scale))).T * scale
        except np.linalg.LinAlgError:
            return None
        y_t, u_t, g_t = y2[tail], u2[tail], g[n_head:, :, :m]
        resids = {}
        for with_d in d_options:
            try:
                B, D = _output_error_solve(R, n, m, l, with_d)
            except ValueError:
                continue
            y_b = ((g_t * (Vinv @ B)).sum(axis=2) @ Ct.T).real
            resids[with_d] = (y_t - y_b - u_t @ D.T).ravel()
        if not resids:
            return {}
        # the tail's initial state: least squares on its free responses C̃ λ^k (k <
        # n_tail, the first rows of g's last column), by their Gram matrix (C̃ᴴ C̃) ⊙ (Λᴴ Λ)
        powers = g[:n_tail, :, m]
        res = np.stack([r.reshape(n_tail, l) for r in resids.values()], axis=2)
        G_f = (Ct.conj().T @ Ct) * (powers.conj().T @ powers)
        rhs = np.einsum("kr,koc,or->rc", powers.conj(), res, Ct.conj(), optimize=True)
        d = np.sqrt(np.abs(np.diag(G_f)))
        d[d == 0] = 1.0
        x0, *_ = np.linalg.lstsq(G_f / np.outer(d, d), rhs / d[:, None], rcond=None)
        x0 = x0 / d[:, None]
        res = res - np.einsum("or,kr,rc->koc", Ct, powers, x0, optimize=True).real
        fits = {}
        for k, with_d in enumerate(resids):
            if np.all(np.isfinite(res[:, :, k])):
                fits[with_d] = float(np.mean(nrmse_fit(y_t, y_t - res[:, :, k])))
        return fits


def _tail_fits(
    free_t: np.ndarray, resids: dict[bool, np.ndarray], y_t: np.ndarray
) -> dict[bool, float]:
    """Fits (%) of the tail residuals with the tail's initial state fitted.

    The initial state is the least squares of the residuals on the tail's free responses
    ``C A^k`` (``free_t``, shape ``(n_tail · l, n)``), from their column-equilibrated
    normal equations (``n × n``; the free responses of a stable model over the tail are
    well conditioned, and a fit moves by far less than its sampling scatter).
    """
    from .metrics import nrmse_fit

    n_tail = y_t.shape[0]
    res = np.column_stack(list(resids.values()))
    gram = free_t.T @ free_t
    scale = np.sqrt(np.abs(np.diag(gram)))
    scale[scale == 0] = 1.0
    x0, *_ = np.linalg.lstsq(gram / np.outer(scale, scale), (free_t.T @ res) / scale[:, None])
    res = res - free_t @ (x0 / scale[:, None])
    fits = {}
    for k, with_d in enumerate(resids):
        if np.all(np.isfinite(res[:, k])):
            y_hat = y_t - res[:, k].reshape(n_tail, -1)
            fits[with_d] = float(np.mean(nrmse_fit(y_t, y_hat)))
    return fits


def _score_output_error(
    A: np.ndarray,
    C: np.ndarray,
    u2: np.ndarray,
    y2: np.ndarray,
    head: slice,
    tail: slice,
    d_options: list[bool],
) -> dict[bool, float]:
    """Held-back fits (%) of the output-error ``B, D`` of ``A, C``, per ``D`` option.

    One set of output-error regressors over ``head`` and ``tail`` (adjacent, from rest at
    the start of ``head``) serves both: their ``head`` rows give ``B, D`` (and an initial
    state) by least squares; on the ``tail`` rows the prediction ``Φ_B B + Φ_D D`` is
    compared with ``y`` after the free responses ``C A^k`` of the tail are projected out of
    the residual, which is the simulation fit with the tail's initial state fitted by least
    squares (what :func:`_held_back_fit` computes by simulating again). The responses from
    the start of ``head`` differ on the tail from those from the start of the tail by a
    free response, which the projection removes. An empty dict where the responses of
    ``A`` overflow.
    """
    if y2.shape[1] >= MODAL_MIN_OUTPUTS:
        fits = _score_output_error_modal(A, C, u2, y2, head, tail, d_options)
        if fits is not None:
            return fits
    n, m, l = A.shape[0], u2.shape[1], y2.shape[1]  # noqa: E741
    nm = n * m
    n_head, n_tail = head.stop - head.start, tail.stop - tail.start
    with np.errstate(all="ignore"):
        # the forced responses from rest at the start of `head` (over head and tail), the
        # free responses C A^k (the same rows serve the head's x0 and the tail's)
        forced = _dual_forced_responses(A, C, u2[head.start : tail.stop])
        free = _free_responses(A, C, n_head)
        if not (np.all(np.isfinite(forced)) and np.all(np.isfinite(free))):
            return {}
        R = _score_factor(_with_d_and_y(u2[head], y2[head], max(d_options), forced[:n_head], free))
        if R is None:
            return {}
        forced_t = forced[n_head:].reshape(n_tail * l, nm)
        y_t, u_t = y2[tail], u2[tail]
        resids = {}
        for with_d in d_options:
            try:
                B, D = _output_error_solve(R, n, m, l, with_d)
            except ValueError:
                continue
            resids[with_d] = y_t.ravel() - forced_t @ B.ravel() - (u_t @ D.T).ravel()
        if not resids:
            return {}
        # the tail's free responses C A^k, k < n_tail <= n_head
        return _tail_fits(free[:n_tail].reshape(n_tail * l, n), resids, y_t)


def _rank_candidates(
    table: pd.DataFrame, n_values: int, *, given: int | None, feedthrough: bool | str
) -> list[tuple[int, bool]]:
    """The ranking rule: candidates (order, D free) of a scored table, preferred first.

    Accepted are the candidates whose held-back misfit ``100 − fit`` is at most
    ``1 + 1/√n_values`` times the best one's plus :data:`ORDER_FIT_TOLERANCE`; they come
    first (smallest order first, ``D = 0`` before ``D`` free), then the other stable ones
    by increasing misfit. With no stable candidate: the largest singular-value gap (or the
    `given` order) alone.
    """
    scores = table[["fit, D = 0 (%)", "fit, D free (%)"]].to_numpy()
    if np.all(np.isnan(scores)):
        if given is None:
            chosen = int(table.loc[table["largest gap"], "order"].iloc[0])
        else:
            chosen = given
        d_text = "D free" if feedthrough is True else "D = 0"
        how = f"largest singular-value gap, {d_text}" if given is None else f"as given, {d_text}"
        warnings.warn(
            "no candidate gave a stable model on the first "
            f"{100 * (1 - VALIDATION_FRACTION):.0f} % of the record; order {chosen} ({how}) "
            "is used — likely cause: the horizon or the excitation; pass order=, horizon= "
            "and feedthrough= explicitly, or stable=True",
            stacklevel=2,
        )
        return [(chosen, feedthrough is True)]
    best_misfit = 100.0 - np.nanmax(scores)
    misfit = 100.0 - np.nan_to_num(scores, nan=-np.inf)
    ratio = 1.0 + 1.0 / np.sqrt(n_values)  # the misfit's sampling scatter
    ok = misfit <= ratio * best_misfit + ORDER_FIT_TOLERANCE
    ranked = [(int(table["order"].iloc[r]), bool(c == 1)) for r, c in np.argwhere(ok)]
    rest = [(r, c) for r, c in np.argwhere(~ok & np.isfinite(misfit))]
    rest.sort(key=lambda rc: misfit[rc[0], rc[1]])
    ranked += [(int(table["order"].iloc[r]), bool(c == 1)) for r, c in rest]
    top = int(table["order"].max())
    capped = top >= max(MAX_AUTO_ORDER, table.attrs.get("order_cap", MAX_AUTO_ORDER))
    improving = ranked[0][0] == top or (top > MAX_AUTO_ORDER and _still_improving(table, n_values))
    if given is None and capped and improving:
        warnings.warn(
            f"the held-back fit still improves at order {top}, the largest candidate tried "
            "(the largest the horizon and the record allow: order < horizon·n_outputs): the "
            "system may need more states (a structure with many modes) — pass a larger "
            "horizon= (or a longer record), or a larger order= explicitly and compare fits",
            stacklevel=2,
        )
    return ranked


def _held_back_fit(A, B, C, D, u_tail, y_tail) -> float:
    """Mean simulation fit (%) over the outputs on held-back data, initial state fitted."""
    from .metrics import nrmse_fit

    with np.errstate(all="ignore"):
        y_hat, _ = _simulate(A, B, C, D, u_tail, y_tail, None)
    if not np.all(np.isfinite(y_hat)):
        return np.nan
    return float(np.mean(nrmse_fit(y_tail, y_hat)))


def _likely_causes(
    sub: _Subspace, u2: np.ndarray, y2: np.ndarray, dt: float, order: int, estimator: str
) -> str:
    """The likely causes of a bad model, each with the option that fixes it."""
    causes = []
    i, l = sub.rows.i, sub.rows.l  # noqa: E741
    coverage = _input_coverage(u2)
    if not sub.excited or coverage < BAND_LIMITED_COVERAGE:
        what = (
            "not persistently exciting"
            if not sub.excited
            else (
                f"power within {INPUT_BAND_DB:g} dB of its peak at only {100 * coverage:.0f} % "
                "of the frequencies"
            )
        )
        fix = (
            'use estimator="output-error" with weighting="moesp" (the defaults)'
            if estimator != "output-error"
            else "use a smaller horizon or an input richer in frequencies"
        )
        causes.append(f"band-limited input ({what}) — {fix}")
    elif estimator != "output-error":
        causes.append(
            f'estimator="{estimator}" (its regression needs a rich input and a long record) '
            '— try estimator="output-error" with weighting="moesp" (the defaults)'
        )
    floor = float(np.median(sub.sv[order:])) if order < len(sub.sv) else 0.0
    if floor > 0 and sub.sv[order - 1] < NOISE_FLOOR_FACTOR * floor:
        gap = select_order(sub.sv, max_order=max(1, min(order, i * l - 1)))
        causes.append(
            f"order too high (singular value {order} in the noise floor) — pass a lower "
            f"order (largest gap below it at {gap}) or order=None"
        )
    f_res = slowest_resonance(u2, y2, dt=dt)
    if f_res is not None and i * dt * f_res < 1.0:
        need = suggest_horizon(f_res, dt, periods=HORIZON_PERIODS)
        longest = _longest_horizon(len(u2), sub.rows.m, l)
        fix = (
            f"pass horizon={need}"
            if need <= longest
            else f"use a longer record (this one allows at most {longest} block rows)"
        )
        causes.append(
            f"horizon too short ({i} block rows span less than one period of the "
            f"{f_res:.3g} Hz resonance) — {fix}"
        )
    return "; ".join(causes) if causes else "none recognised — check the order and the data"


def _input_coverage(u2: np.ndarray) -> float:
    """Fraction of the frequencies (0 … Nyquist) where the input has power within
    :data:`INPUT_BAND_DB` of its peak (Welch estimate, summed over the inputs); 1 for
    white noise, small for a sweep or a low-pass input."""
    n_samples = len(u2)
    nperseg = min(n_samples, max(16, 2 ** int(np.log2(max(n_samples, 2) / 8))))
    _, s_uu = scipy.signal.welch(u2, axis=0, nperseg=nperseg)
    power = s_uu.sum(axis=1)[1:]
    if power.size == 0 or power.max() <= 0:
        return 0.0
    return float(np.mean(power >= power.max() * 10 ** (-INPUT_BAND_DB / 10)))


def _warn_if_poor(
    fit: IdentifiedModel, sub: _Subspace, u2: np.ndarray, y2: np.ndarray, table: pd.DataFrame
) -> None:
    if not table["chosen"].any():
        return
    row = table[table["chosen"]].iloc[0]
    held_back = row["fit, D free (%)"] if row["chosen, D free"] else row["fit, D = 0 (%)"]
    if np.isfinite(held_back) and held_back < POOR_FIT_PERCENT:
        causes = _likely_causes(sub, u2, y2, fit.dt, fit.order, fit.estimator)
        warnings.warn(
            f"the model fits the held-back last {100 * VALIDATION_FRACTION:.0f} % of the "
            f"record poorly ({held_back:.1f} % simulation fit); likely cause: {causes}",
            stacklevel=2,
        )


# --------------------------------------------------------------------------------------
# The steps of n4sid
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _HankelRows:
    """Rows of the compressed block Hankel matrices (``L = Rᵀ`` of step 1)."""

    L: np.ndarray
    m: int
    l: int  # noqa: E741
    i: int
    n_columns: int

    def u(self, a: int, b: int) -> np.ndarray:
        """``U_{a|b-1}``: input block rows a … b−1."""
        return self.L[a * self.m : b * self.m]

    def y(self, a: int, b: int) -> np.ndarray:
        """``Y_{a|b-1}``: output block rows a … b−1."""
        off = 2 * self.i * self.m
        return self.L[off + a * self.l : off + b * self.l]


def _hankel_factor(u2: np.ndarray, y2: np.ndarray, i: int, method: str) -> _HankelRows:
    """Step 1: the triangular factor of the Hankel data, as rows ``L = Rᵀ``."""
    n_samples, m = u2.shape
    l = y2.shape[1]  # noqa: E741
    if method == "auto":
        method = _auto_method(n_samples, m, l, i)
    R = _r_factor_qr(u2, y2, i) if method == "qr" else _r_factor_correlation(u2, y2, i)
    return _HankelRows(R.T, m, l, i, n_samples - 2 * i + 1)


#: The triangular shortcut of the projections (:func:`_leading_triangular`) is taken while
#: the leading diagonal of ``L`` stays above this multiple of its largest entry.
TRIANGULAR_RCOND = 1e-10


def _leading_triangular(rows: _HankelRows, k: int) -> bool:
    """Whether the first ``k`` rows of ``L`` span the first ``k`` coordinates.

    ``L = Rᵀ`` from the QR or the Cholesky factor is lower triangular, and the Hankel rows
    ``[U_{0|2i-1}; Y_{0|i-1}]`` (``[W_p; U_f]``) and ``[U; Y_{0|i}]`` (``[W_p⁺; U_f⁻]``) are
    its leading rows: with a well-conditioned diagonal, a regression on them is a
    triangular solve and the orthogonal projection on them keeps the first ``k`` columns.
    False for the eigen-decomposition fallback of a singular correlation matrix and for a
    nearly singular diagonal (an input not persistently exciting), where the
    rank-revealing SVD solves are used.
    """
    Lk = rows.L[:k, :k]
    d = np.abs(np.diag(Lk))
    return k > 0 and d.min() > TRIANGULAR_RCOND * d.max() and not np.any(np.triu(Lk, 1))


def _triangular_oblique(rows: _HankelRows, target: np.ndarray, past: list[range], k: int):
    """``target /_{U_f} W_p`` where ``[W_p; U_f]`` are the leading ``k`` rows of ``L``."""
    M = scipy.linalg.solve_triangular(
        rows.L[:k, :k], target[:, :k].T, lower=True, trans="T", check_finite=False
    ).T  # target[:, :k] = M L[:k, :k]
    idx = np.concatenate([np.arange(r.start, r.stop) for r in past])
    return M[:, idx] @ rows.L[idx]


def _auto_method(n_samples: int, m: int, l: int, i: int) -> str:  # noqa: E741
    """``method="auto"``: ``"qr"`` while ``n_samples · p² <= AUTO_QR_LIMIT``, else
    ``"correlation"`` (``p = 2 i (m + l)``)."""
    p = 2 * i * (m + l)
    return "qr" if n_samples * p * p <= AUTO_QR_LIMIT else "correlation"


def _oblique_projections(rows: _HankelRows) -> tuple[np.ndarray, np.ndarray]:
    """Step 2: ``O_i = Y_f /_{U_f} W_p`` and ``O_{i-1} = Y_f⁻ /_{U_f⁻} W_p⁺``."""
    i, m, l = rows.i, rows.m, rows.l  # noqa: E741
    off = 2 * i * m
    k, k1 = off + i * l, off + (i + 1) * l
    if _leading_triangular(rows, k1):
        Oi = _triangular_oblique(rows, rows.y(i, 2 * i), [range(i * m), range(off, k)], k)
        Oim1 = _triangular_oblique(
            rows, rows.y(i + 1, 2 * i), [range((i + 1) * m), range(off, k1)], k1
        )
        return Oi, Oim1
    Wp = np.vstack([rows.u(0, i), rows.y(0, i)])
    Oi = _oblique(rows.y(i, 2 * i), rows.u(i, 2 * i), Wp)
    Wp_plus = np.vstack([rows.u(0, i + 1), rows.y(0, i + 1)])
    Oim1 = _oblique(rows.y(i + 1, 2 * i), rows.u(i + 1, 2 * i), Wp_plus)
    return Oi, Oim1


def _weighted_svd(
    Oi: np.ndarray, rows: _HankelRows, weighting: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Step 3: left singular vectors, singular values of ``W₁ O_i W₂`` and ``W₁⁻¹``."""
    i = rows.i
    Uf, Yf = rows.u(i, 2 * i), rows.y(i, 2 * i)
    if weighting == "n4sid":
        weighted, W1inv = Oi, None
    else:
        weighted = Oi - _lstsq_rows(Oi, Uf) @ Uf  # O_i Π_{Uf⊥}
        W1inv = None
        if weighting == "cva":
            Yperp = Yf - _lstsq_rows(Yf, Uf) @ Uf
            W1, W1inv = _inv_sqrt(Yperp @ Yperp.T)
            weighted = W1 @ weighted
    Us, sv, _ = np.linalg.svd(weighted, full_matrices=False)
    return Us, sv, W1inv


def _system_matrices(
    sub: _Subspace,
    n: int,
    estimator: str,
    feedthrough: bool,
    stable: bool,
    *,
    need_bd: bool = True,
) -> tuple[np.ndarray, ...]:
    """Step 4: ``A, B, C, D`` and the residual ``[ρ_w; ρ_v]`` for order ``n``.

    For ``"output-error"`` the ``B, D`` returned are those of ``"shift"``; the caller
    replaces them by the output-error estimate (the residual does not depend on them).
    ``need_bd=False`` (``"shift"`` and ``"output-error"`` only): ``B, D`` and the residual
    are not computed (None), for callers that need only ``A, C``.
    """
    rows, i, l = sub.rows, sub.rows.i, sub.rows.l  # noqa: E741
    U1 = sub.Us[:, :n] * np.sqrt(sub.sv[:n])
    Gam = U1 if sub.W1inv is None else sub.W1inv @ U1  # Γ_i, paper's eq. (5)
    Gam_m = Gam[: (i - 1) * l]  # Γ_{i-1}
    Uii, Yii = rows.u(i, i + 1), rows.y(i, i + 1)
    if estimator == "states":
        Xi = _lstsq_cols(Gam, sub.Oi)  # the paper's eq. (7)
        Xip1 = _lstsq_cols(Gam_m, sub.Oim1)
        A, B, C, D = _regress_states(Xi, Xip1, Uii, Yii, feedthrough)  # eq. (8)
        residual = np.vstack([Xip1 - A @ Xi - B @ Uii, Yii - C @ Xi - D @ Uii])
        from_projections = False
    else:  # "shift" and "output-error"
        A = _lstsq_cols(Gam_m, Gam[l:])
        C = Gam[:l]
        from_projections = True
    if stable and np.max(np.abs(np.linalg.eigvals(A))) >= 1.0:
        A = _lstsq_cols(Gam, np.vstack([Gam[l:], np.zeros((l, n))]))
        C = Gam[:l]
        from_projections = True
    if from_projections and not need_bd:
        return A, None, C, None, None
    if from_projections:
        # B, D (and the residuals) as in [VODM] Figure 4.6 (p. 121): orthogonal projections
        # Z_i = Y_f / [W_p; U_f], Z_{i+1} = Y_f⁻ / [W_p⁺; U_f⁻]
        B, D, residual = _bd_from_projections(
            A, C, Gam, sub.Zi, sub.Zip1, rows.u(i, 2 * i), Yii, rows.m, feedthrough
        )
    return A, B, C, D, residual


def _noise_model(
    A: np.ndarray, C: np.ndarray, residual: np.ndarray, rows: _HankelRows
) -> tuple[np.ndarray, ...]:
    """Step 5: covariances ``Q, R, S`` of the residual and the Kalman gain ``K``."""
    n, j, i = A.shape[0], rows.n_columns, rows.i
    rho_w, rho_v = residual[:n], residual[n:]
    Qc = _sym(rho_w @ rho_w.T) / j
    Rc = _sym(rho_v @ rho_v.T) / j
    Sc = rho_w @ rho_v.T / j
    Yii = rows.y(i, i + 1)
    K, Re = _kalman_gain(A, C, Qc, Rc, Sc, scale=float(np.sum(Yii * Yii)) / j)
    return K, Re, Qc, Rc, Sc


# --------------------------------------------------------------------------------------
# Internals
# --------------------------------------------------------------------------------------
def _as_columns(
    name: str, value: Any, width: int | None = None, length: int | None = None
) -> np.ndarray:
    arr = check_array(name, value, ndim=(1, 2), min_length=1)
    if arr.ndim == 1:
        arr = arr[:, None]
    if width is not None and arr.shape[1] != width:
        raise ValueError(f"{name} must have {counted(width, 'channel')}, got shape {arr.shape}")
    if length is not None and arr.shape[0] != length:
        raise ValueError(f"{name} must have {length} samples like u, got {arr.shape[0]}")
    return np.ascontiguousarray(arr)


def _matrices(sys: control.StateSpace) -> tuple[np.ndarray, ...]:
    return tuple(np.asarray(x, dtype=float) for x in (sys.A, sys.B, sys.C, sys.D))


def _hankel_block(u: np.ndarray, y: np.ndarray, i: int, start: int, stop: int) -> np.ndarray:
    """Rows ``start..stop-1`` of Hᵀ = [U_{0|2i-1}; Y_{0|2i-1}]ᵀ (lag-major, channel-minor)."""
    h = 2 * i
    us = np.lib.stride_tricks.sliding_window_view(u[start : stop + h - 1], h, axis=0)
    ys = np.lib.stride_tricks.sliding_window_view(y[start : stop + h - 1], h, axis=0)
    k = stop - start
    # window views have shape (k, channels, h): make (k, h, channels) then flatten
    return np.hstack([us.transpose(0, 2, 1).reshape(k, -1), ys.transpose(0, 2, 1).reshape(k, -1)])


def _r_factor_qr(u: np.ndarray, y: np.ndarray, i: int) -> np.ndarray:
    """Triangular factor of Hᵀ by sequential QR over blocks of Hankel columns."""
    j = len(u) - 2 * i + 1
    p = 2 * i * (u.shape[1] + y.shape[1])
    block = max(BLOCK_SAMPLES, 2 * p)
    R = np.zeros((0, p))
    for start in range(0, j, block):
        stop = min(j, start + block)
        stacked = np.vstack([R, _hankel_block(u, y, i, start, stop)])
        R = scipy.linalg.qr(stacked, mode="r", overwrite_a=True, check_finite=False)[0][:p]
    return R


def _lag_products(z: np.ndarray, j: int, h: int) -> np.ndarray:
    """``P[s, τ, s'] = Σ_{k<j} z[k, s] z[k + τ, s']`` for lags ``τ < h``, shape ``(d, h, d)``.

    One pass over the record instead of ``h``: with ``x_b`` the ``b``-th block of ``h``
    samples flattened, the products ``Σ_b x_b x_bᵀ`` and ``Σ_b x_b x_{b+1}ᵀ`` (two
    matrix products of ``h · d`` columns) hold every lag: side by side as ``W = [same |
    next]`` (``h × 2h`` per channel pair), lag ``τ`` is the sum of ``W[r, r + τ]`` over
    ``r`` (one strided view). The samples after the last whole block are added from their
    small Hankel matrix.
    """
    n_s, d = z.shape
    nb = min(j, n_s - h) // h  # whole blocks with a successor inside the record
    out = np.zeros((d, d, h))
    if nb > 0:
        X = z[: (nb + 1) * h].reshape(nb + 1, h * d)
        W = np.empty((d, d, h, 2 * h))
        W[..., :h] = (X[:nb].T @ X[:nb]).reshape(h, d, h, d).transpose(1, 3, 0, 2)
        W[..., h:] = (X[:nb].T @ X[1:]).reshape(h, d, h, d).transpose(1, 3, 0, 2)
        s0, s1, s2, s3 = W.strides
        diagonals = np.lib.stride_tricks.as_strided(
            W, shape=(d, d, h, h), strides=(s0, s1, s2 + s3, s3), writeable=False
        )
        out += diagonals.sum(axis=2)
    start = nb * h
    if start < j:  # the rest: z[k] z[k + τ]ᵀ for start <= k < j
        windows = np.lib.stride_tricks.sliding_window_view(z[start : j + h - 1], h, axis=0)
        out += np.einsum("ks,kuh->suh", z[start:j], windows)
    return out.transpose(0, 2, 1)


def _r_factor_correlation(u: np.ndarray, y: np.ndarray, i: int) -> np.ndarray:
    """A factor F with FᵀF = HᵀH, from lagged products (the Hankel matrix is never formed)."""
    z = np.hstack([u, y])  # (N, d)
    n_s, d = z.shape
    h = 2 * i
    j = n_s - h + 1
    # G4[r, s, r', s'] = Σ_{k<j} z[k+r, s] z[k+r', s'].  Row r = 0 by dot products:
    G4 = np.empty((h, d, h, d))
    head = z[:j]
    if h > BLOCK_LAG_ROWS and n_s < FFT_SAMPLES_PER_LAG * h * d and n_s * d * d <= FFT_MAX:
        # all lags at once as FFT cross-correlations (cheaper for long horizons)
        nf = scipy.fft.next_fast_len(n_s + h)
        Z = scipy.fft.rfft(z, nf, axis=0)
        Zh = np.conj(scipy.fft.rfft(head, nf, axis=0))
        corr = scipy.fft.irfft(Zh[:, :, None] * Z[:, None, :], nf, axis=0)[:h]  # (h, d, d)
        G4[0] = corr.transpose(1, 0, 2)
    else:
        G4[0] = _lag_products(z, j, h)

    # rows r > 0 for r' >= r: lag δ = r' - r of the window shifted by r, i.e. G4[0] plus
    # the r samples entering minus the r leaving (a cumulative sum over the shift); the
    # rows r' < r by symmetry
    def windows(rows: np.ndarray) -> np.ndarray:  # [q, s', δ]: rows[q + δ], zero past the end
        padded = np.vstack([rows, np.zeros((h, d))])
        return np.lib.stride_tricks.sliding_window_view(padded, h, axis=0)[: h - 1]

    enter = np.einsum("qs,qtu->qsut", z[j : j + h - 1], windows(z[j:]))
    leave = np.einsum("qs,qtu->qsut", z[: h - 1], windows(z[: 2 * h]))
    shifted = np.empty((h, d, h, d))  # [r, s, δ, s']
    shifted[0] = G4[0]
    shifted[1:] = G4[0] + np.cumsum(enter - leave, axis=0)
    r, rp = np.meshgrid(np.arange(h), np.arange(h), indexing="ij")
    upper = shifted[np.minimum(r, rp), :, np.abs(rp - r), :]  # [r, r', s, s'] of row min
    lower = rp < r
    upper[lower] = upper[lower].transpose(0, 2, 1)  # G4[r, s, r', s'] = G4[r', s', r, s]
    G4 = upper.transpose(0, 2, 1, 3)
    # reorder (lag, signal) -> [U lags x m channels, Y lags x l channels]
    m = u.shape[1]
    order = [r * d + s for r in range(h) for s in range(m)] + [
        r * d + s for r in range(h) for s in range(m, d)
    ]
    G = G4.reshape(h * d, h * d)[np.ix_(order, order)]
    G = _sym(G)
    try:
        return scipy.linalg.cholesky(G, lower=False, check_finite=False)
    except np.linalg.LinAlgError:
        w, V = np.linalg.eigh(G)
        return np.sqrt(np.maximum(w, 0.0))[:, None] * V.T


def _tol(s: np.ndarray, shape: tuple[int, int]) -> float:
    return max(shape) * np.finfo(float).eps * (s[0] if s.size else 0.0)


def _lstsq_rows(Y: np.ndarray, Z: np.ndarray) -> np.ndarray:
    """Θ minimising ‖Y − Θ Z‖_F (rows are Hankel rows), by a rank-revealing SVD of Z."""
    if Z.shape[0] == 0:
        return np.zeros((Y.shape[0], 0))
    U, s, Vt = np.linalg.svd(Z, full_matrices=False)
    keep = s > _tol(s, Z.shape)
    return ((Y @ Vt[keep].T) / s[keep]) @ U[:, keep].T


def _lstsq_cols(G: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """X minimising ‖rhs − G X‖_F, rank-revealing (G has full column rank in practice)."""
    return _lstsq_rows(rhs.T, G.T).T


def _oblique(Yf: np.ndarray, Uf: np.ndarray, Wp: np.ndarray) -> np.ndarray:
    """Oblique projection Yf /_{Uf} Wp: the Wp part of the regression of Yf on [Wp; Uf]."""
    theta = _lstsq_rows(Yf, np.vstack([Wp, Uf]))
    return theta[:, : Wp.shape[0]] @ Wp


def _inv_sqrt(G: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(G^{-1/2}, G^{1/2}) on the numerical range of a PSD matrix."""
    w, V = np.linalg.eigh(_sym(G))
    keep = w > max(G.shape) * np.finfo(float).eps * max(w.max(), 0.0)
    r = np.sqrt(w[keep])
    return (V[:, keep] / r) @ V[:, keep].T, (V[:, keep] * r) @ V[:, keep].T


def _sym(M: np.ndarray) -> np.ndarray:
    return (M + M.T) / 2


def _regress_states(Xi, Xip1, Uii, Yii, feedthrough):
    n, m = Xi.shape[0], Uii.shape[0]
    Z = np.vstack([Xi, Uii])
    top = _lstsq_rows(Xip1, Z)
    A, B = top[:, :n], top[:, n:]
    if feedthrough:
        bottom = _lstsq_rows(Yii, Z)
        C, D = bottom[:, :n], bottom[:, n:]
    else:
        C, D = _lstsq_rows(Yii, Xi), np.zeros((Yii.shape[0], m))
    return A, B, C, D


def _project(Y: np.ndarray, Z: np.ndarray) -> np.ndarray:
    """Orthogonal projection Y / Z of the row space of Y on that of Z."""
    return _lstsq_rows(Y, Z) @ Z


def _block_toeplitz(markov: np.ndarray, r: int) -> np.ndarray:
    """Lower block-Toeplitz H_r from Markov parameters markov[k] (D, CB, CAB, ...)."""
    _, l, m = markov.shape  # noqa: E741
    lag = np.arange(r)[:, None] - np.arange(r)[None, :]
    H4 = np.where((lag >= 0)[:, :, None, None], markov[np.maximum(lag, 0)], 0.0)
    return H4.transpose(0, 2, 1, 3).reshape(r * l, r * m)


def _bd_from_projections(A, C, Gam, Zi, Zip1, Uf, Yii, m, feedthrough):
    """B, D from the regression of [VODM] Figure 4.6 (p. 121) with A, C (and Γ_i) given.

    ``[Γ_{i-1}^† Z_{i+1} − A Γ_i^† Z_i; Y_{i|i} − C Γ_i^† Z_i] = 𝒦 U_f + ρ`` in least
    squares, where ``𝒦`` is linear in ``(B, D)`` ([VODM] eq. (4.53), p. 119):
    ``𝒦 = [[B, Γ_{i-1}^† H_{i-1}] − A Γ_i^† H_i; [D, 0] − C Γ_i^† H_i]``. Returns B, D and
    the residual ρ of the unstructured regression (used for the noise covariances).
    """
    n, l = A.shape[0], C.shape[0]  # noqa: E741
    i = Gam.shape[0] // l
    Gp = np.linalg.pinv(Gam)
    Gmp = np.linalg.pinv(Gam[: (i - 1) * l])
    Ti = Gp @ Zi
    lhs = np.vstack([Gmp @ Zip1 - A @ Ti, Yii - C @ Ti])
    kappa = _lstsq_rows(lhs, Uf)
    residual = lhs - kappa @ Uf
    CA = observability_rows(A, C, max(i - 1, 0))  # (i-1, l, n): C A^k

    def kmap(B: np.ndarray, D: np.ndarray) -> np.ndarray:
        markov = np.concatenate([D[None], CA @ B], axis=0)  # (i, l, m)
        Hi = _block_toeplitz(markov, i)
        Him = Hi[: (i - 1) * l, : (i - 1) * m]
        top = np.hstack([B, Gmp @ Him]) - A @ Gp @ Hi
        bottom = np.hstack([D, np.zeros((l, (i - 1) * m))]) - C @ Gp @ Hi
        return np.vstack([top, bottom]).ravel()

    n_par = n * m + (l * m if feedthrough else 0)
    cols = []
    for k in range(n_par):
        theta = np.zeros(n * m + l * m)
        theta[k] = 1.0
        cols.append(kmap(theta[: n * m].reshape(n, m), theta[n * m :].reshape(l, m)))
    Mmap = np.array(cols).T
    theta = _lstsq_cols(Mmap, kappa.reshape(-1, 1))[:, 0]
    B = theta[: n * m].reshape(n, m)
    D = theta[n * m :].reshape(l, m) if feedthrough else np.zeros((l, m))
    return B, D, residual


def _kalman_gain(A, C, Q, R, S, *, scale):
    """Innovation-form gain K and innovation covariance from the Riccati equation."""
    n, l = A.shape[0], C.shape[0]  # noqa: E741
    if np.trace(R) <= 1e-14 * max(scale, np.finfo(float).tiny):
        return np.zeros((n, l)), R  # deterministic data: no noise model to speak of
    try:
        P = scipy.linalg.solve_discrete_are(A.T, C.T, Q, R, s=S)
        Re = _sym(C @ P @ C.T + R)
        K = np.linalg.solve(Re, (A @ P @ C.T + S).T).T
        if np.max(np.abs(np.linalg.eigvals(A - K @ C))) >= 1.0:
            raise np.linalg.LinAlgError("predictor not stable")
        return K, Re
    except (np.linalg.LinAlgError, ValueError) as exc:
        warnings.warn(
            f"no stabilising solution of the Kalman Riccati equation ({exc}); K set to zero",
            stacklevel=2,
        )
        return np.zeros((n, l)), R


def _check_excitation(Urows: np.ndarray, i: int, *, warn: bool = True) -> bool:
    """Whether the input is persistently exciting of order 2i (warn if not and `warn`)."""
    s = np.linalg.svd(Urows, compute_uv=False)
    if s[0] == 0 or s[-1] / s[0] < PE_RCOND:
        if warn:
            rank = int(np.sum(s > PE_RCOND * max(s[0], np.finfo(float).tiny)))
            warnings.warn(
                f"the input is not persistently exciting of order 2·horizon = {2 * i}: its "
                f"block Hankel matrix has numerical rank {rank} of {len(s)} (a sine excites "
                "order 2, a band-limited input fewer than its length); the B, D of "
                'estimator="states" or "shift" are then unreliable — use '
                'estimator="output-error" (the default), a richer input or a smaller horizon',
                stacklevel=2,
            )
        return False
    return True


def _check_noise_floor(sv: np.ndarray, n: int) -> None:
    if n >= len(sv):
        return
    floor = float(np.median(sv[n:]))
    if floor > 0 and sv[n - 1] < NOISE_FLOOR_FACTOR * floor:
        warnings.warn(
            f"order {n} lies in the noise floor: singular value {n} is {sv[n - 1]:.4g}, less "
            f"than {NOISE_FLOOR_FACTOR:g}× the median {floor:.4g} of those beyond it; the "
            "extra states fit noise — consider a lower order or order=None",
            stacklevel=2,
        )


def _simulate(A, B, C, D, u, target, x0):
    """Output of (A, B, C, D) driven by u; x0 by least squares on `target` if given."""
    n = A.shape[0]
    N = len(u)
    if target is None:
        x0 = np.zeros(n) if x0 is None else np.asarray(x0, dtype=float)
        return state_trajectory(A, B, u, x0) @ C.T + u @ D.T, x0
    # forced response from 0, then the free responses C A^k of the n unit initial states
    y0 = state_trajectory(A, B, u) @ C.T + u @ D.T
    Obs = observability_rows(A, C, N).reshape(N * C.shape[0], n)  # rows C A^k
    x0 = _lstsq_cols(Obs, (target - y0).reshape(-1, 1))[:, 0]
    return y0 + (Obs @ x0).reshape(N, C.shape[0]), x0


# --------------------------------------------------------------------------------------
# A and C by three estimators (a standalone comparison, independent of n4sid's steps)
# --------------------------------------------------------------------------------------
#: The estimators of :func:`estimate_ac`.
AC_ESTIMATORS = ("gamma-shift", "two-windows", "shifted-states")


@dataclass(frozen=True)
class ACEstimate:
    """The ``A`` and ``C`` of a discrete model estimated by :func:`estimate_ac`.

    Parameters
    ----------
    A : numpy.ndarray
        State matrix, shape ``(order, order)``, dimensionless (one sample step).
    C : numpy.ndarray
        Output matrix, shape ``(l, order)``, in the unit of ``y`` per unit of state.
    poles : numpy.ndarray
        Eigenvalues of ``A`` in the z-plane (dimensionless), sorted by angle then modulus;
        :func:`cvib.analysis.pole_frequencies` turns them into Hz and damping ratios.
    singular_values : numpy.ndarray
        Singular values of the oblique projection ``O_i`` (N4SID weighting), largest first.
    estimator : str
        Which of :data:`AC_ESTIMATORS` made ``A`` and ``C``.
    horizon : int
        Block rows ``i`` of the past and of the future Hankel matrices.
    """

    A: np.ndarray
    C: np.ndarray
    poles: np.ndarray
    singular_values: np.ndarray
    estimator: str
    horizon: int


def estimate_ac(
    u: Any,
    y: Any,
    order: int,
    *,
    horizon: int,
    estimator: str = "gamma-shift",
    feedthrough: bool = False,
) -> ACEstimate:
    r"""``A`` and ``C`` from input/output data by one of three subspace estimators.

    The three share steps 1–3 of this module (Hankel matrices of ``2 i`` block rows, the
    oblique projection ``O_i = Y_f /_{U_f} W_p`` with ``W_p = [U_p; Y_p]``, its SVD with the
    N4SID weighting, ``W₁ = W₂ = I``, and ``Γ_i = U₁ S₁^{1/2}``) and differ only in how
    ``A`` and ``C`` are read from them. References: [VODM] P. Van Overschee, B. De Moor,
    *Subspace Identification for Linear Systems*, Kluwer 1996, chapter 4 (combined
    deterministic–stochastic identification, the computation of the system matrices);
    [VV] M. Verhaegen, V. Verdult, *Filtering and System Identification*, Cambridge 2007,
    chapter 9.

    - ``"gamma-shift"``: the shift invariance of the extended observability matrix,
      ``Γ_{i-1} A = Γ̄_i`` (``Γ_i`` without its first block row) by least squares and
      ``C`` = the first block row of ``Γ_i``. ``Γ_i`` is consistent for ``N → ∞`` at any
      fixed ``i`` ([VODM] chapter 4; [VV] §9.2); this is what :func:`n4sid` does with
      ``estimator="shift"`` or ``"output-error"``.
    - ``"two-windows"``: the state sequences of [VODM] chapter 4, the paper's eqs. (7)–(8),
      ``X_i = Γ_i^† O_i`` from ``i`` past block rows and ``X_{i+1} = Γ_{i-1}^† O_{i-1}``
      with ``O_{i-1} = Y_f⁻ /_{U_f⁻} W_p⁺`` from ``i + 1`` past block rows, then the least
      squares ``[X_{i+1}; Y_{i|i}] = [A B; C D] [X_i; U_{i|i}]``. [VODM] show that ``X_i``
      and ``X_{i+1}`` are outputs of one bank of non-steady Kalman filters, one step apart;
      for finite ``i`` the estimate is biased unless the input is white, the system
      deterministic or ``i → ∞``. This is :func:`n4sid` with ``estimator="states"``.
    - ``"shifted-states"``: the shortcut of sippy-unipi's ``OLSims`` and nfoursid: only
      ``X̂ = Γ_i^† O_i`` is formed, and its columns shifted by one sample stand in for
      ``X_{i+1}``: ``X̂[:, k+1] = A X̂[:, k] + B u[i+k] + ρ`` and ``y[i+k] = C X̂[:, k] +
      D u[i+k] + ρ`` by least squares over ``k = 0 … j−2``. Each column is the state from
      its own window of ``i`` past samples, so ``X̂[:, k+1]`` forgets the sample that
      ``X̂[:, k]`` starts with: the pair are not one step of a filter, and with noise the
      estimate of ``A`` is biased for finite ``i``, by more the shorter the horizon is
      against the time a mode takes to decay. Exact for noise-free data.

    Parameters
    ----------
    u : array_like
        Input, shape ``(N,)`` or ``(N, m)``, in any unit (V for the beam's actuator).
    y : array_like
        Output, shape ``(N,)`` or ``(N, l)``, same ``N``, in any unit (µm for the beam).
    order : int
        Model order ``n``, at least 1 and at most ``(horizon − 1) · l``.
    horizon : int
        Block rows ``i`` (keyword). The record must give at least as many Hankel columns
        as rows: ``N − 2 i + 1 >= 2 i (m + l)``.
    estimator : {"gamma-shift", "two-windows", "shifted-states"}
        How ``A`` and ``C`` are read from the projection (see above).
    feedthrough : bool
        Whether ``D`` is estimated alongside ``C`` (``"two-windows"`` and
        ``"shifted-states"``; nfoursid does, sippy-unipi by default does not). ``A`` does
        not depend on it; ``C`` does. ``"gamma-shift"`` ignores it.

    Returns
    -------
    ACEstimate
        ``A``, ``C``, the poles, the singular values and the settings.

    Raises
    ------
    ValueError
        If ``u`` and ``y`` differ in length, ``order`` is out of range, the record is too
        short for ``horizon``, or ``estimator`` is unknown.

    See Also
    --------
    n4sid : the full identification (B, D, noise model, order selection).

    Examples
    --------
    A noise-free second-order system: every estimator finds its poles.

    >>> import numpy as np, control
    >>> from cvib.subspace import estimate_ac
    >>> true = control.ss([[0.9, 0.2], [-0.2, 0.9]], [[1.0], [0.0]], [[1.0, 0.5]], 0, 1)
    >>> u = np.random.default_rng(0).standard_normal(2000)
    >>> y = control.forced_response(true, U=u).outputs
    >>> for name in ("gamma-shift", "two-windows", "shifted-states"):
    ...     est = estimate_ac(u, y, 2, horizon=5, estimator=name)
    ...     print(name, np.allclose(est.poles, np.sort_complex(np.linalg.eigvals(true.A))))
    gamma-shift True
    two-windows True
    shifted-states True
    """
    estimator = check_choice("estimator", estimator, AC_ESTIMATORS)
    if not isinstance(feedthrough, bool | np.bool_):
        raise TypeError(f"feedthrough must be a bool, got {type(feedthrough).__name__}")
    u2 = _ac_columns("u", u)
    y2 = _ac_columns("y", y)
    if len(y2) != len(u2):
        raise ValueError(f"y must have {len(u2)} samples like u, got {len(y2)}")
    i = check_integer("horizon", horizon, minimum=2)
    n_samples, m = u2.shape
    l = y2.shape[1]  # noqa: E741
    n = check_integer("order", order, minimum=1)
    if n > (i - 1) * l:
        raise ValueError(f"order must be at most (horizon - 1) * outputs = {(i - 1) * l}, got {n}")
    j = n_samples - 2 * i + 1
    p = 2 * i * (m + l)
    if j < p:
        raise ValueError(
            f"horizon={i} is too long for {n_samples} samples: it needs "
            f"N - 2*horizon + 1 >= 2*horizon*(m + l) = {p}"
        )
    L = _ac_hankel_rows(u2, y2, i)  # rows of the Hankel matrix, compressed (L Lᵀ = H Hᵀ)

    def U(a: int, b: int) -> np.ndarray:
        return L[a * m : b * m]

    def Y(a: int, b: int) -> np.ndarray:
        return L[2 * i * m + a * l : 2 * i * m + b * l]

    Wp = np.vstack([U(0, i), Y(0, i)])
    theta = _ac_lstsq(Y(i, 2 * i), np.vstack([Wp, U(i, 2 * i)]))[:, : Wp.shape[0]]
    Oi = theta @ Wp  # O_i = Y_f /_{U_f} W_p, as rows of L
    Us, sv, _ = np.linalg.svd(Oi, full_matrices=False)
    Gam = Us[:, :n] * np.sqrt(sv[:n])  # Γ_i
    Gam_m = Gam[: (i - 1) * l]  # Γ_{i-1}
    if estimator == "gamma-shift":
        A = _ac_lstsq(Gam[l:].T, Gam_m.T).T
        C = Gam[:l]
    elif estimator == "two-windows":
        Wp1 = np.vstack([U(0, i + 1), Y(0, i + 1)])
        theta1 = _ac_lstsq(Y(i + 1, 2 * i), np.vstack([Wp1, U(i + 1, 2 * i)]))
        Oim1 = theta1[:, : Wp1.shape[0]] @ Wp1  # O_{i-1} = Y_f⁻ /_{U_f⁻} W_p⁺
        Xi = _ac_lstsq(Oi.T, Gam.T).T
        Xip1 = _ac_lstsq(Oim1.T, Gam_m.T).T
        A, C = _ac_regress(Xi, Xip1, U(i, i + 1), Y(i, i + 1), feedthrough)
    else:  # "shifted-states": X̂ = Γ_i^† O_i as data, columns shifted by one sample
        M = _ac_lstsq(theta.T, Gam.T).T  # X̂[:, k] = M w_p[k]
        X = np.zeros((n, j))
        for r in range(i):  # w_p[k] = [u[k] … u[k+i-1]; y[k] … y[k+i-1]], lag-major
            X += M[:, r * m : (r + 1) * m] @ u2[r : r + j].T
            X += M[:, i * m + r * l : i * m + (r + 1) * l] @ y2[r : r + j].T
        u0, y0 = u2[i : i + j - 1].T, y2[i : i + j - 1].T
        A, C = _ac_regress(X[:, :-1], X[:, 1:], u0, y0, feedthrough)
    poles = np.linalg.eigvals(A)
    poles = poles[np.lexsort((np.abs(poles), np.angle(poles)))]
    return ACEstimate(
        A=A, C=np.asarray(C), poles=poles, singular_values=sv, estimator=estimator, horizon=i
    )


def _ac_columns(name: str, value: Any) -> np.ndarray:
    arr = check_array(name, value, ndim=(1, 2), min_length=1)
    return np.ascontiguousarray(arr[:, None] if arr.ndim == 1 else arr)


def _ac_hankel_rows(u2: np.ndarray, y2: np.ndarray, i: int) -> np.ndarray:
    """``L = Rᵀ`` of ``Hᵀ = Q R``, ``H = [U_{0|2i-1}; Y_{0|2i-1}]`` (sequential QR)."""
    h = 2 * i
    j = len(u2) - h + 1
    p = h * (u2.shape[1] + y2.shape[1])
    R = np.zeros((0, p))
    for start in range(0, j, 8192):
        stop = min(j, start + 8192)
        us = np.lib.stride_tricks.sliding_window_view(u2[start : stop + h - 1], h, axis=0)
        ys = np.lib.stride_tricks.sliding_window_view(y2[start : stop + h - 1], h, axis=0)
        k = stop - start
        block = np.hstack(  # window views are (k, channels, h): lag-major, channel-minor
            [us.transpose(0, 2, 1).reshape(k, -1), ys.transpose(0, 2, 1).reshape(k, -1)]
        )
        R = scipy.linalg.qr(np.vstack([R, block]), mode="r", check_finite=False)[0][:p]
    return R.T


def _ac_lstsq(Y: np.ndarray, Z: np.ndarray) -> np.ndarray:
    """Θ minimising ‖Y − Θ Z‖_F, by a rank-revealing SVD of ``Z``."""
    Uz, s, Vt = np.linalg.svd(Z, full_matrices=False)
    keep = s > max(Z.shape) * np.finfo(float).eps * (s[0] if s.size else 0.0)
    return ((Y @ Vt[keep].T) / s[keep]) @ Uz[:, keep].T


def _ac_regress(
    X0: np.ndarray, X1: np.ndarray, u0: np.ndarray, y0: np.ndarray, feedthrough: bool
) -> tuple[np.ndarray, np.ndarray]:
    """``A`` from ``X1 ≈ A X0 + B u0``; ``C`` from ``y0 ≈ C X0 (+ D u0)``."""
    n = X0.shape[0]
    Z = np.vstack([X0, u0])
    A = _ac_lstsq(X1, Z)[:, :n]
    C = _ac_lstsq(y0, Z)[:, :n] if feedthrough else _ac_lstsq(y0, X0)
    return A, C


__all__ += ["ACEstimate", "estimate_ac"]
