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
:func:`n4sid` runs these steps, one private function each (named with its module):

1. ``_data._hankel_factor``. Block Hankel matrices of ``2 i`` block rows (``i`` =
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
2. ``_projections._oblique_projections``.
   ``O_i = Y_f /_{U_f} W_p`` with ``W_p = [U_p; Y_p]`` and its
   shifted twin ``O_{i-1} = Y_f⁻ /_{U_f⁻} W_p⁺`` ([VODM] eq. (6.1), p. 166), computed as the
   ``W_p`` part of the least-squares regression of ``Y_f`` on ``[W_p; U_f]`` with a
   rank-revealing (SVD) solve.
3. ``_projections._weighted_svd``.
   ``W₁ O_i W₂ = U S Vᵀ`` ([VODM] chapter 4, combined algorithm 1,
   Figure 4.6, p. 121): ``"n4sid"``: ``W₁ = I, W₂ = I``; ``"moesp"``: ``W₁ = I,
   W₂ = Π_{U_f⊥}`` (PI/PO-MOESP, [VV] §9.6; these are the singular values SLICOT IB01AD
   prints); ``"cva"``: ``W₁ = ((Y_f/U_f⊥)(Y_f/U_f⊥)ᵀ)^{-1/2}, W₂ = Π_{U_f⊥}``. The order
   ``n`` is the number of singular values kept; the extended observability matrix of the
   paper's eq. (5) is ``Γ_i = W₁⁻¹ U₁ S₁^{1/2}``.
4. ``_estimate._system_matrices``.
   ``estimator="states"`` (the paper's eq. (8)): state sequences
   ``X_i = Γ_i^† O_i`` and ``X_{i+1} = Γ_{i-1}^† O_{i-1}`` (the paper's eq. (7);
   deterministic version: [VODM] algorithm 1, p. 52), then the least squares
   ``[X_{i+1}; Y_{i|i}] = [A B; C D] [X_i; U_{i|i}] + [ρ_w; ρ_v]``.
   ``estimator="shift"``: ``A, C`` from the shift invariance of ``Γ_i``
   (``Γ_{i-1} A = Γ_i`` without its first block row, ``C`` = its first block row; [VV]
   §9.2, as SLICOT IB01BD with ``METH='M'`` or ``'C'``), then ``B, D`` from the regression
   on the orthogonal projections ``Z_i = Y_f / [W_p; U_f]``, ``Z_{i+1}`` and eq. (4.53),
   p. 119 of [VODM] (their combined algorithm 1, Figure 4.6, p. 121; see
   ``_estimate._bd_from_projections``).
   ``estimator="output-error"`` (default): ``A, C`` (and the residuals of step 5) exactly
   as with ``"shift"``, then ``B, D`` by output-error least squares on the whole record
   with ``A, C`` fixed (:func:`output_error_bd`): ``ŷ[k] = C A^k x₀ + Σ_{q<k} C A^(k-1-q)
   B u[q] + D u[k]`` is linear in ``(x₀, B, D)``, so ``Σ ‖y − ŷ‖²`` is minimised by one
   linear least-squares solve, and ``x₀`` is discarded. This is the step SLICOT IB01CD
   and MATLAB's ``n4sid`` offer; unlike the regressions above it needs only that the input
   excite every mode of ``A``, not that it be persistently exciting of order ``2 i``.
5. ``_estimate._noise_model``. Residual covariances ``[QN NN; NNᵀ RN] = ρ ρᵀ / j`` of the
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
import warnings
from typing import Any

import control
import numpy as np
import pandas as pd

from .._validate import check_choice, check_integer, check_positive, counted
from ._data import _as_columns, _one_blas_thread, _Options
from ._diagnostics import (
    _check_noise_floor,
    _check_not_constant,
    _leads_input,
    _likely_causes,
    _warn_dead_outputs,
    _warn_if_poor,
)
from ._estimate import (
    _noise_model,
    _output_error_factor,
    _output_error_solve,
    _system_matrices,
    output_error_bd,
)
from ._model import (
    FORMAT_VERSION,  # noqa: F401  (the .npz layout's version, re-exported)
    IdentifiedModel,
    load_model,
)
from ._order import (
    HORIZON_PERIODS,  # noqa: F401  (the defaults a user may read, re-exported)
    HORIZON_SAMPLES_PER_ROW,
    INPUT_BAND_DB,  # noqa: F401
    MAX_AUTO_ORDER,  # noqa: F401
    MAX_HORIZON,
    MIN_HORIZON,  # noqa: F401
    ORDER_FIT_TOLERANCE,  # noqa: F401
    RESONANCE_PROMINENCE_DB,  # noqa: F401
    VALIDATION_FRACTION,  # noqa: F401
    _default_horizon,
    _longest_horizon,
    _select_order,
    default_horizon,
    select_order,
    slowest_resonance,
    suggest_horizon,
)
from ._projections import _Subspace, _subspace

__all__ = [
    "IdentifiedModel",
    "default_horizon",
    "load_model",
    "n4sid",
    "output_error_bd",
    "select_order",
    "slowest_resonance",
    "suggest_horizon",
]

#: The weightings ``W₁, W₂`` of the oblique projection that :func:`n4sid` offers.
WEIGHTINGS = ("n4sid", "moesp", "cva")
#: The estimators of the system matrices that :func:`n4sid` offers.
ESTIMATORS = ("states", "shift", "output-error")
#: How :func:`n4sid` computes the factor of the Hankel rows.
METHODS = ("auto", "qr", "correlation")

#: Candidates tried on the whole record, best first, until one gives a stable model.
MAX_ORDER_ATTEMPTS = 3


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
        the slowest resonance in the data, between ``max(10, ⌈2 · order / n_outputs⌉)``
        and 100 (the same horizon with a given order as with ``order=None``, wherever the
        order fits it). A horizon too long for the record is shortened, with a warning.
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
        stabilising solution (``K`` set to zero); an output dead in a segment (one value
        held for ``DEAD_RUN``, 64, samples or more while the input moves), named.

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
        _warn_dead_outputs(u2, y2, stacklevel=2)
        fit = _n4sid(u2, y2, order, horizon, opts)
    for message in dict.fromkeys((w.category, str(w.message)) for w in caught):
        warnings.warn(message[1], message[0], stacklevel=3)  # at the caller of n4sid
    return fit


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
