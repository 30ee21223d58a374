"""Step 1 of :func:`cvib.subspace.n4sid`: the data matrices and their factor.

Block Hankel rows of inputs and outputs, the lower-triangular factor ``R`` of
``[U; Y]`` (by a sequential QR or from lagged products, the correlation method),
the least-squares solves on it, and the persistent-excitation check of the input rows.
"""

from __future__ import annotations

import functools
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TypeVar

import control
import numpy as np
import scipy.fft
import scipy.linalg
from threadpoolctl import threadpool_limits

from .._validate import check_array, counted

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


#: Reciprocal condition number of the input block Hankel matrix below which the input is
#: called not persistently exciting (warning).
PE_RCOND = 1e-8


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


def _auto_method(n_samples: int, m: int, l: int, i: int) -> str:  # noqa: E741
    """``method="auto"``: ``"qr"`` while ``n_samples · p² <= AUTO_QR_LIMIT``, else
    ``"correlation"`` (``p = 2 i (m + l)``)."""
    p = 2 * i * (m + l)
    return "qr" if n_samples * p * p <= AUTO_QR_LIMIT else "correlation"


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


def _sym(M: np.ndarray) -> np.ndarray:
    return (M + M.T) / 2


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
