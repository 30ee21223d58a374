"""Three estimators of ``A`` and ``C`` side by side, for the chapter on subspace accuracy.

A second A/C pipeline with its own QR, kept apart from :func:`cvib.n4sid`: chapter
"Subspace accuracy" and ``benchmarks/bench_estimators.py`` compare the shift invariance of
``Γ`` (what n4sid uses), the two-window regression and the shifted states on the same
records.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg

from .._validate import check_array, check_choice, check_integer

__all__ = ["AC_ESTIMATORS", "ACEstimate", "estimate_ac"]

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
      fixed ``i`` ([VODM] chapter 4; [VV] §9.2); this is what :func:`cvib.n4sid` does with
      ``estimator="shift"`` or ``"output-error"``.
    - ``"two-windows"``: the state sequences of [VODM] chapter 4, the paper's eqs. (7)–(8),
      ``X_i = Γ_i^† O_i`` from ``i`` past block rows and ``X_{i+1} = Γ_{i-1}^† O_{i-1}``
      with ``O_{i-1} = Y_f⁻ /_{U_f⁻} W_p⁺`` from ``i + 1`` past block rows, then the least
      squares ``[X_{i+1}; Y_{i|i}] = [A B; C D] [X_i; U_{i|i}]``. [VODM] show that ``X_i``
      and ``X_{i+1}`` are outputs of one bank of non-steady Kalman filters, one step apart;
      for finite ``i`` the estimate is biased unless the input is white, the system
      deterministic or ``i → ∞``. This is :func:`cvib.n4sid` with ``estimator="states"``.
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
    cvib.n4sid : the full identification (B, D, noise model, order selection).

    Examples
    --------
    A noise-free second-order system: every estimator finds its poles.

    >>> import numpy as np, control
    >>> from cvib.book.ac_estimators import estimate_ac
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
