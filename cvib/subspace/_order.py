"""Horizon and order: the horizon rule, the order candidates and their held-back scores.

:func:`suggest_horizon`, :func:`slowest_resonance` and :func:`default_horizon` choose the
block rows; :func:`select_order` reads an order off the singular values; with
``order=None`` the candidates are scored by their simulation fit on held-back data
(directly, or in modal coordinates for many outputs) and ranked.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
import pandas as pd
import scipy.signal

from .._spectra import INPUT_BAND_DB, RESONANCE_PROMINENCE_DB, resonance_peaks_hz
from .._validate import check_array, check_integer, check_positive
from ._data import _as_columns, _Options, _sym
from ._estimate import (
    _dual_forced_responses,
    _free_responses,
    _output_error_solve,
    _simulate,
    _system_matrices,
    _with_d_and_y,
)
from ._projections import _Subspace, _subspace

__all__ = ["default_horizon", "select_order", "slowest_resonance", "suggest_horizon"]

#: Default horizon: bounds and fallback. The horizon spans :data:`HORIZON_PERIODS` periods
#: of the slowest resonance found in the data (:func:`default_horizon`), at least
#: :data:`MIN_HORIZON` block rows, at most :data:`MAX_HORIZON` (cost grows as its square)
#: and at most ``n_samples / (HORIZON_SAMPLES_PER_ROW · (m + l))`` (enough Hankel columns
#: per row for the statistics). With no resonance found it is :data:`MIN_HORIZON`.
HORIZON_PERIODS = 2.5

MIN_HORIZON = 10

MAX_HORIZON = 100

HORIZON_SAMPLES_PER_ROW = 20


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

    The H1 estimate ``|S_uy / S_uu|`` (Welch, segments of the largest power of two at most
    ``n_samples / 8`` and at least 64 samples, 50 % overlap: 15 to 30 of them for
    ``n_samples >= 512``; squared and summed over all input-output pairs, constant inputs
    left out) is searched for peaks standing at least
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
    peaks = resonance_peaks_hz(  # [] for fewer than 64 samples
        u2, y2, dt=dt, prominence_db=RESONANCE_PROMINENCE_DB, input_band_db=INPUT_BAND_DB
    )
    return peaks[0] if peaks else None


def default_horizon(u: Any, y: Any, *, dt: float, order: int | None = None) -> int:
    """The horizon :func:`n4sid` uses when none is given, from the data.

    ``suggest_horizon(f, dt, periods=2.5)`` for the slowest resonance ``f`` of
    :func:`slowest_resonance` (so that the horizon spans 2.5 of its periods), bounded below
    by ``max(10, ⌈2 · order / l⌉)`` (``l`` outputs: the block rows ``i · l`` are at least
    twice the order, the rule the automatic order applies to its own grid) and above by 100
    and by ``n_samples / (20 · (m + l))``, and in any case by the record length
    (``n_samples − 2 i + 1 >= 2 i (m + l)`` Hankel columns); ``max(10, ⌈2 · order / l⌉)``
    when the data show no resonance. With an explicit order, :func:`n4sid` uses this same
    horizon as with ``order=None`` wherever the order fits it.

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
    # a given order needs i·l >= 2·order block rows in all (the rule the automatic order
    # applies to its own grid, orders up to horizon·l / 2): 2·order / l block rows each
    low = max(MIN_HORIZON, -(-2 * order // l) if order is not None else 0)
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
    n_values = (tail.stop - tail.start) * l

    def score(n: int) -> dict[str, Any]:
        return _candidate_row(sub, n, u2, y2, head, tail, d_options, opts)

    horizon_short = False
    if order is not None:
        rows = [score(order)]
        top = max(top, order)
    else:
        # with the default horizon, beyond MAX_AUTO_ORDER only up to horizon · l / 2 (the
        # caller then lengthens the horizon: see _longer_horizon)
        limit = min(cap, max(top, i_head * l // 2)) if grow else cap
        rows, top, at_limit = _grow_grid(score, sub.sv, top, limit, n_values, opts.feedthrough)
        horizon_short = at_limit and top < cap
    table = pd.DataFrame(rows)
    table.attrs["horizon_short"] = horizon_short
    table["largest gap"] = table["order"] == select_order(sub.sv, max_order=top)
    table.attrs["order_cap"] = cap
    return table, n_values


def _candidate_row(
    sub: _Subspace,
    n: int,
    u2: np.ndarray,
    y2: np.ndarray,
    head: slice,
    tail: slice,
    d_options: list[bool],
    opts: _Options,
) -> dict[str, Any]:
    """One row of the candidates' table: the order-``n`` model's radius and held-back fits."""
    estimator, stable = opts.estimator, opts.stable is True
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


def _grow_grid(
    score: Callable[[int], dict[str, Any]],
    sv: np.ndarray,
    top: int,
    limit: int,
    n_values: int,
    feedthrough: bool | str,
) -> tuple[list[dict[str, Any]], int, bool]:
    """Rows of orders ``1 … top``, the grid doubled while the held-back fit still improves
    at its top (up to `limit`); returns the rows, the grid's last order and whether the
    fit still improved when the grid reached `limit`."""
    rows = [score(n) for n in range(1, top + 1)]
    while True:
        table = pd.DataFrame(rows)
        table["largest gap"] = table["order"] == select_order(sv, max_order=top)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            first = _rank_candidates(table, n_values, given=None, feedthrough=feedthrough)[0][0]
        if top < MAX_AUTO_ORDER or (first < top and not _still_improving(table, n_values)):
            return rows, top, False
        if top >= limit:
            return rows, top, True
        new_top = min(limit, 2 * top)
        rows += [score(n) for n in range(top + 1, new_top + 1)]
        top = new_top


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
        x0 = _equilibrated_lstsq(G_f, rhs)
        res = res - np.einsum("or,kr,rc->koc", Ct, powers, x0, optimize=True).real
        return _fits_per_option(y_t, {d: res[:, :, k] for k, d in enumerate(resids)})


def _tail_fits(
    free_t: np.ndarray, resids: dict[bool, np.ndarray], y_t: np.ndarray
) -> dict[bool, float]:
    """Fits (%) of the tail residuals with the tail's initial state fitted.

    The initial state is the least squares of the residuals on the tail's free responses
    ``C A^k`` (``free_t``, shape ``(n_tail · l, n)``), from their column-equilibrated
    normal equations (``n × n``; the free responses of a stable model over the tail are
    well conditioned, and a fit moves by far less than its sampling scatter).
    """
    n_tail = y_t.shape[0]
    res = np.column_stack(list(resids.values()))
    res = res - free_t @ _equilibrated_lstsq(free_t.T @ free_t, free_t.T @ res)
    return _fits_per_option(y_t, {d: res[:, k].reshape(n_tail, -1) for k, d in enumerate(resids)})


def _equilibrated_lstsq(gram: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Least squares ``x`` of the normal equations ``gram x = rhs``, columns equilibrated."""
    scale = np.sqrt(np.abs(np.diag(gram)))
    scale[scale == 0] = 1.0
    x, *_ = np.linalg.lstsq(gram / np.outer(scale, scale), rhs / scale[:, None], rcond=None)
    return x / scale[:, None]


def _fits_per_option(y_t: np.ndarray, residuals: dict[bool, np.ndarray]) -> dict[bool, float]:
    """Mean fit (%) over the outputs of ``y_t − residual``, per ``D`` option (finite only)."""
    from ..metrics import nrmse_fit

    return {
        with_d: float(np.mean(nrmse_fit(y_t, y_t - res)))
        for with_d, res in residuals.items()
        if np.all(np.isfinite(res))
    }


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
    from ..metrics import nrmse_fit

    with np.errstate(all="ignore"):
        y_hat, _ = _simulate(A, B, C, D, u_tail, y_tail, None)
    if not np.all(np.isfinite(y_hat)):
        return np.nan
    return float(np.mean(nrmse_fit(y_tail, y_hat)))
