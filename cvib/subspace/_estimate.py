"""Step 4 and 5 of :func:`cvib.subspace.n4sid`: the system matrices and the noise model.

``A, C`` from the observability matrix (shift invariance) or the states (eq. (8));
``B, D`` from the projections or by output-error least squares (:func:`output_error_bd`);
the residual covariances and the Kalman gain of the innovation form.
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import control
import numpy as np
import scipy.linalg

from .._lti import _powers, check_system, observability_rows, state_trajectory
from ._data import (
    _as_columns,
    _HankelRows,
    _lstsq_cols,
    _lstsq_rows,
    _matrices,
    _one_blas_thread,
    _sym,
)
from ._projections import _Subspace

__all__ = ["output_error_bd"]

#: What the output-error step's error for an unstable ``A`` (whose responses grow as
#: ``|λ|^N`` over the record) advises.
_OE_FIX = 'pass stable=True, a lower order, or estimator="shift"'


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
