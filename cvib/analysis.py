"""Similarity-invariant comparison of identified models, and non-parametric FRF estimates.

A state-space model identified by N4SID is defined only up to a change of state basis
``(A, B, C, D) -> (T⁻¹AT, T⁻¹B, CT, D)``: two realisations of the same system can have
completely different matrices. This module compares models through what does not depend on
``T`` — poles (as frequency in Hz and damping ratio), transmission zeros, DC gain,
H∞ norm and the frequency response — and estimates the frequency response of a measured
record without any model (the H1 estimator with Welch averaging, and its coherence).

It also infers the sample time of a published discrete ``A`` matrix: a discrete pole
``z`` means the continuous frequency ``|ln z| / (2π dt)`` only together with ``dt``.

Examples
--------
>>> from cvib.analysis import infer_sample_time
>>> # the paper's published A (its sample time is not stated)
>>> A = [[0.4933, -0.8513, 0.0474, -0.0366], [0.8514, 0.5098, 0.0324, -0.0139],
...      [-0.1372, 0.0714, 0.3828, 0.3508], [0.0797, -0.0527, 0.0799, 0.8603]]
>>> infer_sample_time(A, 32.8, [0.001, 0.002, 0.005]).dt
0.005
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import control
import numpy as np
import pandas as pd
import scipy.optimize
import scipy.signal

from ._lti import _is_discrete, check_system, frequency_response
from ._spectra import _dependent_inputs, _solve_h1, _window, cross_spectra
from ._validate import (
    check_array,
    check_positive,
    counted,
)

__all__ = [
    "FRFEstimate",
    "HinfNorm",
    "ModelComparison",
    "SampleTimeInference",
    "compare_models",
    "frequency_response",
    "h1_estimate",
    "hinf_norm",
    "infer_sample_time",
    "modal_table",
    "mode_mac",
    "pole_frequencies",
]


def pole_frequencies(poles: Sequence[complex] | np.ndarray, dt: float | None = None):
    """Natural frequency (Hz) and damping ratio of poles, continuous or discrete.

    Parameters
    ----------
    poles : array_like of complex
        Poles in the s-plane (``dt`` None, rad/s) or in the z-plane (``dt`` given).
    dt : float, optional
        Sample time in s of discrete poles; each ``z`` is mapped to ``s = ln(z) / dt``
        (principal branch, so frequencies up to the Nyquist frequency ``1 / (2 dt)``).

    Returns
    -------
    frequency_hz, damping : numpy.ndarray
        ``|s| / 2π`` in Hz and ``-Re(s) / |s|`` (dimensionless; 1 for a real stable pole,
        negative when unstable). A pole at ``z = 0`` has infinite frequency and damping 1;
        a pole at the origin of the s-plane has frequency 0 and damping 1.

    Examples
    --------
    >>> import numpy as np
    >>> from cvib.analysis import pole_frequencies
    >>> wn, zeta = 2 * np.pi * 32.8, 0.01
    >>> s = -zeta * wn + 1j * wn * np.sqrt(1 - zeta**2)
    >>> f, z = pole_frequencies([s])
    >>> round(float(f[0]), 6), round(float(z[0]), 6)
    (32.8, 0.01)
    >>> f, z = pole_frequencies(np.exp([s * 0.005]), dt=0.005)  # the same pole, sampled
    >>> round(float(f[0]), 6), round(float(z[0]), 6)
    (32.8, 0.01)
    """
    p = np.atleast_1d(np.asarray(poles, dtype=complex))
    if dt is None:
        s = p
    else:
        dt = check_positive("dt", dt)
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.log(p) / dt
    mag = np.abs(s)
    freq = mag / (2 * np.pi)
    with np.errstate(invalid="ignore", divide="ignore"):
        damping = np.where(mag > 0, -s.real / np.where(mag > 0, mag, 1.0), 1.0)
    damping = np.where(np.isinf(mag), 1.0, damping)
    return freq, damping


def modal_table(sys: control.StateSpace, *, include_real: bool = False) -> pd.DataFrame:
    """One row per mode (one per complex pole pair, upper half plane): Hz, damping, shape, share.

    A real pole (on the real axis of the s-plane, or of the z-plane for a discrete system:
    ``0 < z < 1`` a drift or a decay without oscillation, ``z < 0`` a sign alternation at
    the Nyquist frequency) is no vibration mode: it is left out unless ``include_real``.

    Parameters
    ----------
    sys : control.StateSpace
        Continuous or discrete system, any number of inputs and outputs.
    include_real : bool, default False
        Keep the real poles too, as rows flagged by an added boolean column ``real``.

    Returns
    -------
    pandas.DataFrame
        Sorted by frequency, with the columns

        - ``pole`` (complex, z- or s-plane), ``magnitude``, ``angle_deg`` (of ``z``, NaN
          for continuous systems), ``frequency_hz`` (Hz), ``damping`` (ratio);
        - ``contribution``: the modal contribution, the mode's (pair's) share of the summed
          impulse-response energies of all stable modes over all input/output pairs, with
          residues ``R_k = (C v_k)(w_k B)`` (``v_k`` the eigenvector, ``w_k`` the row of
          ``V⁻¹``); NaN for an unstable mode, 0 for one that ``B`` or ``C`` do not reach;
        - ``shape_0 … shape_{l-1}``: the mode shape ``C v_k`` at each output (complex,
          scaled so that its largest entry is 1);
        - with ``include_real=True`` only: ``real``, True for a real pole.

        The contributions are shares of all stable poles' energy, real ones included,
        whether or not their rows are shown (so a row's share does not depend on
        ``include_real``, and the shown shares sum to less than 1 when real poles carry
        energy). Compare two models' modes with :func:`mode_mac`.

    Examples
    --------
    >>> import control
    >>> from cvib.analysis import modal_table
    >>> # the published A of the paper (Appendix), sampled at 200 Hz
    >>> A = [[0.4933, -0.8513, 0.0474, -0.0366], [0.8514, 0.5098, 0.0324, -0.0139],
    ...      [-0.1372, 0.0714, 0.3828, 0.3508], [0.0797, -0.0527, 0.0799, 0.8603]]
    >>> B = [[-0.0061], [-0.0034], [-0.0288], [0.0157]]
    >>> m = control.ss(A, B, [[313.457, -221.691, -53.6114, -4.8011]], 0.0, 0.005)  # 200 Hz
    >>> table = modal_table(m)
    >>> i = table["damping"].idxmin()  # the lightly damped first mode
    >>> round(float(table.loc[i, "frequency_hz"]), 1), round(float(table.loc[i, "damping"]), 4)
    (33.3, 0.0128)
    >>> bool(table.loc[i, "contribution"] > 0.5)  # it carries most of the response
    True

    The model's two real poles are no modes; asked for, they are listed and flagged (the
    mode's share is the same either way):

    >>> full = modal_table(m, include_real=True)
    >>> len(table), len(full), full.loc[full["real"], "pole"].to_numpy().real.round(3).tolist()
    (1, 3, [0.913, 0.344])
    >>> bool(full.loc[~full["real"], "contribution"].item() == table["contribution"].item())
    True
    """
    sys = check_system("sys", sys)
    if not isinstance(include_real, (bool, np.bool_)):
        raise TypeError(f"include_real must be True or False, got {include_real!r}")
    poles = np.asarray(sys.poles(), dtype=complex)
    tol = 1e-12 * np.maximum(1.0, np.abs(poles))
    real = np.abs(poles.imag) <= tol
    keep = (poles.imag > tol) | (real & include_real)
    poles, real = poles[keep], real[keep]
    dt = sys.dt if _is_discrete(sys) else None
    freq, damping = pole_frequencies(poles, dt)
    frame = pd.DataFrame(
        {
            "pole": poles,
            "magnitude": np.abs(poles),
            "angle_deg": np.degrees(np.angle(poles)) if dt is not None else np.nan,
            "frequency_hz": freq,
            "damping": damping,
        }
    )
    frame = _with_modes(frame, sys, dt)
    if include_real:
        frame["real"] = real
    return frame.sort_values("frequency_hz", kind="stable").reset_index(drop=True)


def _with_modes(frame: pd.DataFrame, sys: control.StateSpace, dt: float | None) -> pd.DataFrame:
    """Add the contribution and shape columns of :func:`_modes`, matched pole by pole."""
    A, B, C = (np.asarray(x, dtype=float) for x in (sys.A, sys.B, sys.C))
    l = C.shape[0]  # noqa: E741
    modes = _modes(A, B, C, dt)
    contribution = np.full(len(frame), np.nan)
    shapes = np.full((len(frame), l), np.nan + 0j)
    if len(modes["pole"]) and len(frame):
        # nearest eigenvalue of eig() to each pole of sys.poles(): the same up to rounding
        near = np.argmin(np.abs(frame["pole"].to_numpy()[:, None] - modes["pole"]), axis=1)
        contribution = modes["contribution"][near]
        shapes = modes["shape"][:, near].T
    frame["contribution"] = contribution
    for o in range(l):
        frame[f"shape_{o}"] = shapes[:, o]
    return frame


def mode_mac(a: Any, b: Any) -> pd.DataFrame:
    """MAC matrix between the modes of two models (or two tables of :func:`modal_table`).

    ``MAC(φ, ψ) = |φᴴψ|² / ((φᴴφ)(ψᴴψ))`` of the mode shapes at the outputs: 1 for the
    same shape, 0 for orthogonal ones. Two identifications of one structure (two records,
    two orders, two methods) are compared mode by mode: a mode of `a` is found again in
    `b` where its row has an entry near 1 at a column of about the same frequency.

    Parameters
    ----------
    a, b : control.StateSpace or pandas.DataFrame
        Models with the same outputs (in the same order), or their :func:`modal_table`.

    Returns
    -------
    pandas.DataFrame
        Rows: the modes of `a`, columns: the modes of `b`, each labelled by its frequency
        in Hz (rounded to 0.01 Hz), in the order of :func:`modal_table`.

    Raises
    ------
    ValueError
        `a` and `b` with different numbers of outputs.

    Examples
    --------
    >>> import numpy as np, control
    >>> from cvib.analysis import mode_mac
    >>> def two_modes(shape2):
    ...     wn = 2 * np.pi * np.array([5.0, 12.0])
    ...     A = np.zeros((4, 4))
    ...     for k, w in enumerate(wn):
    ...         A[2 * k : 2 * k + 2, 2 * k : 2 * k + 2] = [[0, 1], [-w * w, -0.04 * w]]
    ...     C = np.array([[1.0, 0, 1.0, 0], [0.5, 0, shape2, 0]])
    ...     return control.ss(A, np.ones((4, 1)), C, 0)
    >>> mode_mac(two_modes(-2.0), two_modes(-2.1)).round(3).to_numpy().tolist()
    [[1.0, 0.0], [0.0, 1.0]]
    """
    ta = a if isinstance(a, pd.DataFrame) else modal_table(a)
    tb = b if isinstance(b, pd.DataFrame) else modal_table(b)
    sa = ta[[c for c in ta.columns if str(c).startswith("shape_")]].to_numpy(dtype=complex)
    sb = tb[[c for c in tb.columns if str(c).startswith("shape_")]].to_numpy(dtype=complex)
    if sa.shape[1] != sb.shape[1]:
        raise ValueError(
            f"a and b must have the same outputs, got {sa.shape[1]} and {sb.shape[1]}"
        )
    num = np.abs(sa.conj() @ sb.T) ** 2
    den = np.outer(np.sum(np.abs(sa) ** 2, axis=1), np.sum(np.abs(sb) ** 2, axis=1))
    with np.errstate(invalid="ignore", divide="ignore"):
        mac = np.where(den > 0, num / np.where(den > 0, den, 1.0), 0.0)
    index = pd.Index(np.round(ta["frequency_hz"].to_numpy(), 2), name="a (Hz)")
    columns = pd.Index(np.round(tb["frequency_hz"].to_numpy(), 2), name="b (Hz)")
    return pd.DataFrame(mac, index=index, columns=columns)


def _modes(A: np.ndarray, B: np.ndarray, C: np.ndarray, dt: float | None) -> dict:
    """Poles (upper half plane), frequencies, damping, shapes and modal contributions.

    Mode ``k`` of ``A = V Λ V⁻¹`` has the shape ``C v_k`` (one complex entry per output)
    and the residue ``R_k = (C v_k)(w_k B)``, ``w_k`` the row ``k`` of ``V⁻¹``. Its
    contribution is the energy of its impulse response (a complex pair counted together,
    summed over the input/output pairs) over the sum of the modes' energies: for a
    discrete pole ``λ``, ``Σ_j |R λ^j + R̄ λ̄^j|² = 2 Re(R²/(1 − λ²)) + 2|R|²/(1 − |λ|²)``
    elementwise; for a continuous pole ``s`` the same with ``−1/(2 Re s)`` and
    ``−1/(2 s)``. Unstable modes (infinite energy) get NaN and are left out of the sum.
    """
    A = np.asarray(A, dtype=float)
    lam, V_all = np.linalg.eig(A)
    V = V_all
    keep = lam.imag >= -1e-12 * np.maximum(1.0, np.abs(lam))
    lam, V = lam[keep], V[:, keep]
    with np.errstate(divide="ignore", invalid="ignore"):  # a pole at z = 0 sorts last
        speed = np.abs(np.log(lam) / dt) if dt else np.abs(lam)
    order = np.argsort(np.where(np.isnan(speed), np.inf, speed), kind="stable")
    lam, V = lam[order], V[:, order]
    shapes = np.asarray(C, dtype=float) @ V
    # normalise each shape to its largest entry (real and positive there)
    big = shapes[np.argmax(np.abs(shapes), axis=0), np.arange(shapes.shape[1])]
    big = np.where(np.abs(big) > 0, big, 1.0)
    freq, damping = pole_frequencies(lam, dt)
    contribution = np.full(len(lam), np.nan)
    if B is not None and len(lam):
        try:
            W = np.linalg.solve(V_all, np.asarray(B, dtype=float))[keep][order]
        except np.linalg.LinAlgError:  # a defective A: no modal decomposition
            W = None
        if W is not None:
            R = shapes[:, :, None] * W[None, :, :]  # (l, k, m)
            real = np.abs(lam.imag) <= 1e-12 * np.maximum(1.0, np.abs(lam))
            with np.errstate(all="ignore"):
                if dt:
                    cross = R**2 / (1 - lam[None, :, None] ** 2)
                    own = np.abs(R) ** 2 / (1 - np.abs(lam[None, :, None]) ** 2)
                    stable = np.abs(lam) < 1.0
                else:
                    cross = R**2 / (-2 * lam[None, :, None])
                    own = np.abs(R) ** 2 / (-2 * lam.real[None, :, None])
                    stable = lam.real < 0.0
                pair = 2 * cross.real + 2 * own
                energy = np.where(real[None, :, None], cross.real, pair).sum(axis=(0, 2))
            total = np.sum(energy[stable])
            if total > 0:
                contribution = np.where(stable, energy / total, np.nan)
    return {
        "pole": lam,
        "f_hz": freq,
        "zeta": damping,
        "magnitude": np.abs(lam),
        "shape": shapes / big,
        "contribution": contribution,
    }


@dataclass(frozen=True)
class SampleTimeInference:
    """Result of :func:`infer_sample_time`.

    Attributes
    ----------
    dt : float
        The candidate sample time (s) that puts the chosen pole pair nearest the target.
    target_hz : float
        The frequency (Hz) the pole pair should have.
    table : pandas.DataFrame
        One row per candidate: ``dt_s``, ``fs_hz``, ``frequency_hz`` and ``damping`` of the
        pole pair, ``error_hz`` and ``relative_error`` against the target.
    pole : complex
        The discrete pole (upper half plane) that was matched.
    """

    dt: float
    target_hz: float
    table: pd.DataFrame
    pole: complex


def infer_sample_time(
    A: np.ndarray, target_hz: float, candidates: Sequence[float]
) -> SampleTimeInference:
    """Find which candidate sample time makes a discrete ``A``'s lightest mode hit a frequency.

    The lightly damped complex pole pair of ``A`` (the one of largest modulus among the
    complex poles) is mapped to continuous time, ``s = ln(z) / dt``, for each candidate
    ``dt``, and its natural frequency ``|s| / 2π`` is compared with ``target_hz``. The angle
    of ``z`` fixes ``f · dt``; so the frequency scales as ``1 / dt`` and the damping ratio
    does not depend on ``dt`` at all.

    Parameters
    ----------
    A : array_like, shape (n, n)
        Discrete state matrix (any state basis: only its eigenvalues are used).
    target_hz : float
        The frequency in Hz that the pole pair is known to have (e.g. a measured resonance).
    candidates : sequence of float
        Candidate sample times in s (> 0).

    Returns
    -------
    SampleTimeInference

    Raises
    ------
    ValueError
        If ``A`` has no complex pole pair, or ``candidates`` is empty.

    Notes
    -----
    Only the principal branch of the logarithm is used: a mode above the Nyquist frequency
    ``1 / (2 dt)`` would appear aliased and is not considered.

    Examples
    --------
    >>> # the paper's published A (its sample time is not stated)
    >>> A = [[0.4933, -0.8513, 0.0474, -0.0366], [0.8514, 0.5098, 0.0324, -0.0139],
    ...      [-0.1372, 0.0714, 0.3828, 0.3508], [0.0797, -0.0527, 0.0799, 0.8603]]
    >>> inference = infer_sample_time(A, 32.8, [0.001, 0.002, 0.005])
    >>> inference.dt, round(float(inference.table["frequency_hz"].iloc[-1]), 1)
    (0.005, 33.3)
    """
    A = check_array("A", A, ndim=2)
    if A.shape[0] != A.shape[1]:
        raise ValueError(f"A must be a square matrix, got shape {A.shape}")
    target_hz = check_positive("target_hz", target_hz)
    cands = [check_positive("candidates", c) for c in candidates]
    if not cands:
        raise ValueError("candidates must hold at least one sample time, got none")
    eig = np.linalg.eigvals(A)
    pairs = eig[eig.imag > 1e-12]
    if pairs.size == 0:
        raise ValueError("A has no complex pole pair: there is no resonance to match")
    z = complex(pairs[np.argmax(np.abs(pairs))])
    rows = []
    for dt in cands:
        f, zeta = pole_frequencies([z], dt)
        rows.append(
            {
                "dt_s": dt,
                "fs_hz": 1.0 / dt,
                "frequency_hz": float(f[0]),
                "damping": float(zeta[0]),
                "error_hz": float(f[0] - target_hz),
                "relative_error": float((f[0] - target_hz) / target_hz),
            }
        )
    table = pd.DataFrame(rows)
    best = float(table.loc[table["error_hz"].abs().idxmin(), "dt_s"])
    return SampleTimeInference(dt=best, target_hz=target_hz, table=table, pole=z)


@dataclass(frozen=True)
class HinfNorm:
    """Result of :func:`hinf_norm`.

    Attributes
    ----------
    value : float
        ``max_f |G(f)|`` (output units per input unit).
    peak_hz : float
        Frequency of the maximum in Hz (0 for a low-pass peak at DC).
    """

    value: float
    peak_hz: float


def hinf_norm(sys: control.StateSpace) -> HinfNorm:
    """H∞ norm of a stable SISO system and the frequency (Hz) where it is reached.

    The gain is evaluated on a dense grid (4000 points up to the Nyquist frequency, or
    log-spaced for a continuous system) that includes every pole's natural frequency, and
    the maximum is refined by a bounded scalar search between its grid neighbours. Placing
    the pole frequencies on the grid is what makes this reliable for lightly damped modes,
    whose peaks are narrower than any affordable uniform grid step. (python-control's
    ``control.norm(sys, "inf", method="scipy")`` was found to depend on the state basis for
    such systems, which is why it is not used here.)

    Parameters
    ----------
    sys : control.StateSpace
        Stable SISO system, continuous or discrete.

    Returns
    -------
    HinfNorm
        ``value``, the norm ``max_f |G(f)|`` (output units per input unit), and
        ``peak_hz``, the frequency of the maximum in Hz (0 for a low-pass peak at DC).

    Raises
    ------
    ValueError
        If the system is unstable (the H∞ norm is then infinite).

    Examples
    --------
    >>> import numpy as np, control
    >>> from cvib.analysis import hinf_norm
    >>> wn, zeta = 2 * np.pi * 30.0, 0.01  # resonance peak 1 / (2 ζ √(1 - ζ²)) near 30 Hz
    >>> norm = hinf_norm(control.tf([wn**2], [1.0, 2 * zeta * wn, wn**2]))
    >>> round(norm.value, 3), round(norm.peak_hz, 2)
    (50.003, 30.0)
    """
    sys = check_system("sys", sys, siso=True)
    poles = sys.poles()
    discrete = _is_discrete(sys)
    unstable = np.any(np.abs(poles) >= 1) if discrete else np.any(np.real(poles) >= 0)
    if unstable:
        raise ValueError("sys must be stable: the H∞ norm of an unstable system is infinite")
    f_max = 1.0 / (2 * sys.dt) if discrete else None
    f_poles, _ = pole_frequencies(poles, sys.dt if discrete else None)
    f_poles = f_poles[np.isfinite(f_poles)]
    if f_max is None:
        top = 10 * max(1.0, float(np.max(f_poles, initial=1.0)))
        grid = np.concatenate([[0.0], np.logspace(-3, np.log10(top), 4000), f_poles])
    else:
        grid = np.concatenate([np.linspace(0, f_max, 4000), f_poles[f_poles <= f_max]])
    grid = np.unique(grid)
    mag = np.abs(frequency_response(sys, grid))
    k = int(np.argmax(mag))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]
    peak, norm = float(grid[k]), float(mag[k])
    if hi > lo:
        res = scipy.optimize.minimize_scalar(
            lambda f: -abs(frequency_response(sys, f)),
            bounds=(lo, hi),
            method="bounded",
            options={"xatol": 1e-9 * max(1.0, hi)},
        )
        if -res.fun > norm:
            peak, norm = float(res.x), float(-res.fun)
    return HinfNorm(value=norm, peak_hz=peak)


@dataclass(frozen=True)
class ModelComparison:
    """Similarity-invariant comparison of two SISO models (see :func:`compare_models`).

    Attributes
    ----------
    modes : pandas.DataFrame
        Poles of both models side by side, matched by frequency: ``frequency_hz_a``,
        ``damping_a``, ``frequency_hz_b``, ``damping_b`` (NaN where one model has fewer).
    zeros_a, zeros_b : numpy.ndarray
        Transmission zeros (z- or s-plane).
    dc_gain_a, dc_gain_b : float
        Static gains (output units per input unit).
    hinf_a, hinf_b : float
        H∞ norms (output units per input unit).
    peak_hz_a, peak_hz_b : float
        Frequencies (Hz) where the H∞ norms are reached.
    f_hz : numpy.ndarray
        Frequency grid (Hz) of the responses.
    response_a, response_b : numpy.ndarray of complex
        Frequency responses on ``f_hz``.
    relative_error : float
        ``max_f |G_a − G_b| / max_f |G_b|`` over ``f_hz`` (``b`` is the reference).
    """

    modes: pd.DataFrame
    zeros_a: np.ndarray
    zeros_b: np.ndarray
    dc_gain_a: float
    dc_gain_b: float
    hinf_a: float
    hinf_b: float
    peak_hz_a: float
    peak_hz_b: float
    f_hz: np.ndarray
    response_a: np.ndarray
    response_b: np.ndarray
    relative_error: float

    def summary(self) -> pd.DataFrame:
        """The scalar invariants in a two-column table (``a``, ``b``) indexed by quantity.

        Returns
        -------
        pandas.DataFrame
            Rows: DC gain, H∞ norm and its frequency (Hz), then each mode's frequency (Hz)
            and damping ratio.

        Examples
        --------
        >>> import control
        >>> from cvib.analysis import compare_models
        >>> # the published A of the paper (Appendix), sampled at 200 Hz
        >>> A = [[0.4933, -0.8513, 0.0474, -0.0366], [0.8514, 0.5098, 0.0324, -0.0139],
        ...      [-0.1372, 0.0714, 0.3828, 0.3508], [0.0797, -0.0527, 0.0799, 0.8603]]
        >>> B = [[-0.0061], [-0.0034], [-0.0288], [0.0157]]
        >>> m = control.ss(A, B, [[313.457, -221.691, -53.6114, -4.8011]], 0.0, 0.005)  # 200 Hz
        >>> compare_models(m, m).summary().loc["DC gain"].round(4).tolist()
        [-0.0299, -0.0299]
        """
        rows = {
            "DC gain": (self.dc_gain_a, self.dc_gain_b),
            "H∞ norm": (self.hinf_a, self.hinf_b),
            "H∞ peak (Hz)": (self.peak_hz_a, self.peak_hz_b),
        }
        for i, row in self.modes.iterrows():
            rows[f"mode {i + 1} frequency (Hz)"] = (row["frequency_hz_a"], row["frequency_hz_b"])
            rows[f"mode {i + 1} damping"] = (row["damping_a"], row["damping_b"])
        return pd.DataFrame.from_dict(rows, orient="index", columns=["a", "b"])


def compare_models(
    a: control.StateSpace,
    b: control.StateSpace,
    f_hz: np.ndarray | None = None,
) -> ModelComparison:
    """Compare two SISO models through quantities that no change of state basis alters.

    Parameters
    ----------
    a, b : control.StateSpace
        The models; ``b`` is the reference for ``relative_error``. Each may be continuous or
        discrete (with its own sample time), so an identified discrete model can be set
        against the continuous simulator.
    f_hz : array_like, optional
        Frequencies in Hz for the responses; by default 500 points from 0.1 Hz to the lower
        of the two Nyquist frequencies (or 500 Hz if both are continuous).

    Returns
    -------
    ModelComparison

    Examples
    --------
    >>> import numpy as np, control
    >>> from cvib.analysis import compare_models
    >>> # the published A of the paper (Appendix), sampled at 200 Hz
    >>> A = [[0.4933, -0.8513, 0.0474, -0.0366], [0.8514, 0.5098, 0.0324, -0.0139],
    ...      [-0.1372, 0.0714, 0.3828, 0.3508], [0.0797, -0.0527, 0.0799, 0.8603]]
    >>> B = [[-0.0061], [-0.0034], [-0.0288], [0.0157]]
    >>> m = control.ss(A, B, [[313.457, -221.691, -53.6114, -4.8011]], 0.0, 0.005)  # 200 Hz
    >>> a = m
    >>> T = np.array([[1.0, 2.0, 0, 0], [0, 1.0, 0, 0], [0, 0, 3.0, 0], [0, 0, 1.0, 1.0]])
    >>> b = control.similarity_transform(a, T)  # another basis, the same system
    >>> cmp = compare_models(a, b)
    >>> bool(cmp.relative_error < 1e-9), bool(np.allclose(cmp.dc_gain_a, cmp.dc_gain_b))
    (True, True)
    """
    a = check_system("a", a, siso=True)
    b = check_system("b", b, siso=True)
    if f_hz is None:
        nyq = [1.0 / (2 * s.dt) for s in (a, b) if _is_discrete(s)]
        top = min(nyq) if nyq else 500.0
        f_hz = np.linspace(0.1, top, 500)
    f_hz = check_array("f_hz", f_hz, ndim=1, min_length=1)
    ga = frequency_response(a, f_hz)
    gb = frequency_response(b, f_hz)

    def modes(sys):
        t = modal_table(sys, include_real=True).drop(columns="real")
        return t[np.isfinite(t["frequency_hz"])].reset_index(drop=True)

    ma, mb = modes(a), modes(b)
    n = max(len(ma), len(mb))
    ma = ma.reindex(range(n))
    mb = mb.reindex(range(n))
    table = pd.DataFrame(
        {
            "frequency_hz_a": ma["frequency_hz"].to_numpy(dtype=float),
            "damping_a": ma["damping"].to_numpy(dtype=float),
            "frequency_hz_b": mb["frequency_hz"].to_numpy(dtype=float),
            "damping_b": mb["damping"].to_numpy(dtype=float),
        }
    )
    norm_a, norm_b = hinf_norm(a), hinf_norm(b)
    return ModelComparison(
        modes=table,
        zeros_a=np.asarray(control.zeros(a), dtype=complex),
        zeros_b=np.asarray(control.zeros(b), dtype=complex),
        dc_gain_a=float(np.real(control.dcgain(a))),
        dc_gain_b=float(np.real(control.dcgain(b))),
        hinf_a=norm_a.value,
        hinf_b=norm_b.value,
        peak_hz_a=norm_a.peak_hz,
        peak_hz_b=norm_b.peak_hz,
        f_hz=f_hz,
        response_a=ga,
        response_b=gb,
        relative_error=float(np.max(np.abs(ga - gb)) / np.max(np.abs(gb))),
    )


#: An input whose spectrum the other inputs explain to more than ``1 − 1 / INPUT_VIF_WARN``
#: (multiple coherence of that input with the others above 0.99) at some frequency makes
#: :func:`h1_estimate` warn: its FRF column's variance is inflated by that factor.
INPUT_VIF_WARN = 100.0


@dataclass(frozen=True)
class FRFEstimate:
    """A non-parametric frequency-response estimate (see :func:`h1_estimate`).

    Shapes: with 1-D ``u`` and ``y`` (one input, one output) the arrays are 1-D,
    ``(n_f,)``; otherwise ``response``, ``coherence`` and ``response_std`` are
    ``(n_f, p, m)`` (output ``o``, input ``s``) and ``multiple_coherence`` ``(n_f, p)``.

    Attributes
    ----------
    f_hz : numpy.ndarray, shape (n_f,)
        Frequencies in Hz, ``1 / (nperseg · dt)`` to the Nyquist frequency ``1 / (2 dt)``
        (0 included only when ``detrend="none"``: detrending empties the DC bin).
    response : numpy.ndarray of complex
        H1 estimate ``S_yu S_uu⁻¹`` (``S_uy / S_uu`` for one input): output units per
        input unit.
    coherence : numpy.ndarray
        Ordinary magnitude-squared coherence of each input–output pair,
        ``|S_yu|² / (S_uu S_yy)`` in [0, 1]. With several (even independent) inputs each
        pair's coherence is below 1 because the other inputs also drive the output: read
        ``multiple_coherence`` instead.
    nperseg : int
        Samples per Welch segment; the frequency resolution is ``1 / (nperseg · dt)`` Hz.
    n_segments : int
        Number of (overlapping) segments averaged.
    multiple_coherence : numpy.ndarray
        Multiple coherence of each output with all inputs together,
        ``(H S_uy)_oo / S_yy,oo`` in [0, 1]: the share of the output's power the inputs
        explain linearly (equal to ``coherence`` for one input).
    response_std : numpy.ndarray
        Standard deviation of ``response`` from noise on the outputs (same units),
        ``sqrt((1 − γ²_o) S_yy,o [S_uu⁻¹]_ss / (K − m))`` with ``γ²_o`` the multiple
        coherence and ``K`` the number of independent averages equivalent to the
        overlapping segments (Welch's correction; ``K = n_segments`` without overlap);
        ``inf`` where ``K <= m``. Leakage bias is not included.
    """

    f_hz: np.ndarray
    response: np.ndarray
    coherence: np.ndarray
    nperseg: int
    n_segments: int
    multiple_coherence: np.ndarray | None = field(default=None, repr=False)
    response_std: np.ndarray | None = field(default=None, repr=False)


def _welch_averages(n_segments: int, nperseg: int, step: int, window: Any) -> float:
    """Independent averages equivalent to ``n_segments`` overlapping windowed segments.

    ``K / (1 + 2 Σ_j (1 − j / K) c_j²)`` with ``c_j`` the window's overlap correlation at a
    shift of ``j`` steps (Welch 1967): 0.167 for Hann at 50 %, so ``K / 1.06``.
    """
    win = _window(window, nperseg)
    energy = float(np.sum(win**2))
    total = 1.0
    for j in range(1, min(n_segments, -(-nperseg // step))):
        c = float(np.dot(win[: nperseg - j * step], win[j * step :])) / energy
        total += 2 * (1 - j / n_segments) * c * c
    return n_segments / total


def _warn_dead_outputs(y: np.ndarray, nperseg: int, step: int, one: bool) -> None:
    """Warn for each output column constant over the record or over a Welch segment."""
    spread = np.ptp(y, axis=0)
    frames = np.lib.stride_tricks.sliding_window_view(y, nperseg, axis=0)[::step]
    seg = frames.max(axis=-1) - frames.min(axis=-1)  # (n_seg, p)
    for o in range(y.shape[1]):
        name = "y" if one else f"y[:, {o}]"
        if not spread[o] > 0:
            warnings.warn(
                f"{name} is constant over the whole record (a dead sensor?): its response "
                "and coherence are 0",
                stacklevel=3,
            )
            continue
        dead = np.flatnonzero(seg[:, o] <= 1e-12 * spread[o])
        if dead.size:
            first, last = int(dead[0]) * step, int(dead[-1]) * step + nperseg - 1
            warnings.warn(
                f"{name} is constant in {counted(dead.size, 'Welch segment')} of "
                f"{len(seg)} (samples {first} to {last}): a dead or saturated sensor there "
                "biases its response towards 0 and lowers its coherence",
                stacklevel=3,
            )


def _inverse_diagonal(s_uu: np.ndarray) -> np.ndarray:
    """The real diagonal of ``S_uu⁻¹`` at each frequency, by a solve: ``(n_f, m)``."""
    eye = np.broadcast_to(np.eye(s_uu.shape[1]), s_uu.shape)
    return np.real(np.einsum("faa->fa", np.linalg.solve(s_uu, eye)))


def _warn_correlated_inputs(f: np.ndarray, s_uu: np.ndarray) -> None:
    """Warn when an input is nearly a linear combination of the others at some frequency."""
    auto = np.real(np.einsum("faa->fa", s_uu))
    inv_diag = _inverse_diagonal(s_uu)
    vif = auto * inv_diag  # 1 / (1 − multiple coherence of input s with the others)
    k, s = np.unravel_index(int(np.argmax(vif)), vif.shape)
    if vif[k, s] > INPUT_VIF_WARN:
        scale = 1.0 / np.sqrt(auto[k])
        _, vec = np.linalg.eigh(s_uu[k] * np.outer(scale, scale))
        warnings.warn(
            f"the inputs {_dependent_inputs(vec[:, 0])} are correlated: "
            f"at {float(f[k]):.4g} Hz the others explain {100 * (1 - 1 / vif[k, s]):.2f} % "
            f"of u[:, {s}]'s power, which inflates the variance of its response column "
            f"{vif[k, s]:.3g}-fold; drive the shakers with independent signals",
            stacklevel=3,
        )


def h1_estimate(
    u: np.ndarray,
    y: np.ndarray,
    *,
    dt: float,
    nperseg: int | None = None,
    window: str | tuple = "hann",
    overlap: float = 0.5,
    detrend: str = "constant",
) -> FRFEstimate:
    r"""H1 frequency-response estimate with Welch averaging, and its coherences.

    .. math::

        \hat H(f) = \hat S_{yu}(f)\,\hat S_{uu}(f)^{-1}, \qquad
        \gamma^2_o(f) = \frac{(\hat H \hat S_{uy})_{oo}}{\hat S_{y_o y_o}(f)}

    with the cross- and auto-spectra averaged over windowed, overlapping segments
    (:func:`scipy.signal.csd`'s numbers, to rounding; the matrix ``S_uu`` is solved for,
    never inverted). For one input this is ``Ŝ_uy / Ŝ_uu`` and ``γ²`` the ordinary
    coherence ``|Ŝ_uy|² / (Ŝ_uu Ŝ_yy)``. H1 is unbiased when the noise is on the outputs
    only; a multiple coherence well below 1 flags frequencies where noise, nonlinearity,
    leakage or an unmeasured input dominate.

    Parameters
    ----------
    u : array_like, shape (N,) or (N, m)
        Input record, one column per input (e.g. V before the ×30 amplifier, one column per
        shaker).
    y : array_like, shape (N,) or (N, p)
        Output record, one column per sensor (e.g. µm), same length as ``u``.
    dt : float
        Sample time in s (``> 0``), as in :func:`cvib.n4sid`.
    nperseg : int, optional
        Samples per segment (8 to ``N``); default ``min(N, max(8, 2 ** floor(log2(N / 8))))``,
        the largest power of two at most ``N / 8``: with 50 % overlap, 15 to 30 averaged
        segments once ``N >= 64``, fewer below. (The exponent used to be rounded rather than
        floored: where ``log2(N / 8)`` has a fractional part of 0.5 or more that gave
        segments twice as long, half as many, and twice the frequency resolution.)
    window : str or tuple, default "hann"
        Window understood by :func:`scipy.signal.get_window`.
    overlap : float, default 0.5
        Fraction of a segment shared with the next, in [0, 1).
    detrend : {"constant", "linear", "none"}, default "constant"
        Detrending applied to each segment.

    Returns
    -------
    FRFEstimate
        1-D arrays when ``u`` and ``y`` are both 1-D; otherwise ``response``
        ``(n_f, p, m)``, ``multiple_coherence`` ``(n_f, p)`` and the ordinary
        ``coherence`` ``(n_f, p, m)``.

    Raises
    ------
    ValueError
        ``u`` and ``y`` of different lengths (the message gives both shapes); fewer
        segments than inputs; inputs that are linearly dependent or silent at some
        frequency (``S_uu`` singular; the message names them).

    Warns
    -----
    UserWarning
        An input that the others nearly explain at some frequency (correlated shaker
        signals, :data:`INPUT_VIF_WARN`) or an ill-conditioned ``S_uu``, naming the
        inputs; an output column that is constant over the record or over a segment (a
        dead sensor), naming the column.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> u = rng.standard_normal(8192)
    >>> est = h1_estimate(u, 3.0 * u, dt=0.001)
    >>> bool(np.allclose(est.response, 3.0))
    True

    Two shakers driven by independent noise, three sensors (``y = u Gᵀ``, a static
    3 × 2 system): every column of the FRF matrix comes back, and the multiple coherence
    is 1 while each single input explains only part of an output.

    >>> G = np.array([[1.0, 0.5], [-2.0, 0.0], [0.3, 0.3]])
    >>> u2 = rng.standard_normal((8192, 2))
    >>> est = h1_estimate(u2, u2 @ G.T, dt=0.001)
    >>> est.response.shape, est.multiple_coherence.shape, est.coherence.shape
    ((512, 3, 2), (512, 3), (512, 3, 2))
    >>> bool(np.allclose(est.response, G)), bool(np.allclose(est.multiple_coherence, 1.0))
    (True, True)
    >>> round(float(np.median(est.coherence[:, 0, 0])), 1)  # u0's share of y0's power
    0.8
    """
    u_arr = check_array("u", u, ndim=(1, 2), min_length=8)
    y_arr = check_array("y", y, ndim=(1, 2), min_length=8)
    if u_arr.shape[0] != y_arr.shape[0]:
        raise ValueError(
            f"u and y must have the same length (samples along axis 0), got u of shape "
            f"{u_arr.shape} and y of shape {y_arr.shape}"
        )
    one = u_arr.ndim == 1 and y_arr.ndim == 1
    spec = cross_spectra(
        u_arr, y_arr, dt=dt, nperseg=nperseg, window=window, overlap=overlap, detrend=detrend
    )
    step = spec.nperseg - spec.noverlap
    _warn_dead_outputs(y_arr.reshape(len(y_arr), -1), spec.nperseg, step, y_arr.ndim == 1)
    keep = slice(1, None) if detrend.lower() != "none" else slice(None)  # DC emptied
    f, s_uu, s_yu, s_yy = spec.f_hz[keep], spec.s_uu[keep], spec.s_yu[keep], spec.s_yy[keep]
    m = s_uu.shape[1]
    averages = _welch_averages(spec.n_segments, spec.nperseg, step, window)
    if one:
        s_uy, s_u, s_y = s_yu[:, 0, 0], s_uu[:, 0, 0].real, s_yy[:, 0]
        if np.any(s_u <= 0):
            raise ValueError("u has no power at some frequencies: the H1 estimate is undefined")
        with np.errstate(divide="ignore", invalid="ignore"):
            coh = np.where(s_y > 0, np.abs(s_uy) ** 2 / (s_u * s_y), 0.0)
        var = (1 - np.minimum(coh, 1.0)) * s_y / s_u
        std = np.sqrt(var / (averages - 1)) if averages > 1 else np.full(len(f), np.inf)
        return FRFEstimate(
            f_hz=f,
            response=s_uy / s_u,
            coherence=coh,
            nperseg=spec.nperseg,
            n_segments=spec.n_segments,
            multiple_coherence=coh,
            response_std=std,
        )
    if spec.n_segments < m:
        raise ValueError(
            f"u has {counted(m, 'input')} but only {counted(spec.n_segments, 'segment')} are "
            "averaged: S_uu is singular; use a shorter nperseg or a longer record"
        )
    h, multiple = _solve_h1(f, s_uu, s_yu, s_yy, stacklevel=3)
    if m > 1:
        _warn_correlated_inputs(f, s_uu)
    s_u = np.real(np.einsum("faa->fa", s_uu))  # (n_f, m)
    with np.errstate(divide="ignore", invalid="ignore"):
        coh = np.where(
            s_yy[:, :, None] > 0, np.abs(s_yu) ** 2 / (s_u[:, None, :] * s_yy[:, :, None]), 0.0
        )
    inv_diag = _inverse_diagonal(s_uu)
    var = (1 - multiple)[:, :, None] * s_yy[:, :, None] * inv_diag[:, None, :]
    std = np.sqrt(var / (averages - m)) if averages > m else np.full(h.shape, np.inf)
    return FRFEstimate(
        f_hz=f,
        response=h,
        coherence=np.clip(coh, 0.0, 1.0),
        nperseg=spec.nperseg,
        n_segments=spec.n_segments,
        multiple_coherence=multiple,
        response_std=std,
    )
