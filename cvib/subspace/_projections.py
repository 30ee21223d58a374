"""Steps 2 and 3 of :func:`cvib.subspace.n4sid`: oblique projections and the weighted SVD.

From the factor of the Hankel rows: the oblique projections ``O_i`` and ``O_{i-1}``,
the orthogonal projections ``Z_i``, ``Z_{i+1}``, and the SVD of ``W_1 O_i W_2`` for the
N4SID, MOESP and CVA weightings; :class:`_Subspace` holds what these steps give for any
order.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from ._data import _check_excitation, _hankel_factor, _HankelRows, _lstsq_rows, _sym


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


def _project(Y: np.ndarray, Z: np.ndarray) -> np.ndarray:
    """Orthogonal projection Y / Z of the row space of Y on that of Z."""
    return _lstsq_rows(Y, Z) @ Z
