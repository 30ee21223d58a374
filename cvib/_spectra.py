r"""Welch cross-spectra of a record, the H1 estimate built on them, and the resonance search.

One estimator underneath :func:`cvib.analysis.h1_estimate`,
:meth:`cvib.records.Record.resonances_hz` and :func:`cvib.subspace.slowest_resonance`:

- :func:`default_nperseg`, the one segment-length rule: the largest power of two at most
  ``N / 8``, so that Welch's 50 %-overlapping segments number 15 to 30;
- :func:`cross_spectra`, every cross-spectrum of an ``(N, m)`` input and an ``(N, p)``
  output from one FFT of each channel's segments: the full input matrix
  ``S_uu`` (``m × m``), ``S_yu`` (``p × m``) and the output auto-spectra;
- :func:`h1_matrix`, the multi-input H1 estimate ``H = S_yu S_uu⁻¹`` with each output's
  multiple coherence;
- :func:`resonance_peaks_hz`, the peaks of the summed H1 magnitude that count as
  resonances (:data:`RESONANCE_PROMINENCE_DB`, :data:`INPUT_BAND_DB`).

Conventions are SciPy's (:func:`scipy.signal.csd`): one-sided densities in units² / Hz,
``S_yu[f, o, s]`` is ``csd(u_s, y_o)`` (the mean of ``Y_o conj(U_s)`` over the segments), so
that ``S_yu / S_uu`` is the frequency response from ``u_s`` to ``y_o``.

Examples
--------
>>> import numpy as np
>>> from cvib._spectra import cross_spectra, default_nperseg
>>> u = np.random.default_rng(0).standard_normal((4096, 2))
>>> spec = cross_spectra(u, u @ [[1.0], [2.0]], dt=0.001)
>>> spec.nperseg == default_nperseg(4096), spec.n_segments, spec.s_yu.shape
(True, 15, (257, 1, 2))
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.fft
import scipy.signal

from ._validate import (
    check_array,
    check_choice,
    check_integer,
    check_positive,
    check_real,
    counted,
)

__all__ = [
    "CrossSpectra",
    "MultiH1",
    "cross_spectra",
    "default_nperseg",
    "h1_matrix",
    "resonance_peaks_hz",
]

#: A spectral peak of the H1 estimate ``|S_uy / S_uu|`` counts as a resonance when it stands
#: this many dB above its surroundings (:func:`scipy.signal.find_peaks` prominence) ...
RESONANCE_PROMINENCE_DB = 6.0
#: ... at a frequency where the input has power within this many dB of its maximum.
INPUT_BAND_DB = 30.0
#: ... and, where asked for (:meth:`cvib.records.Record.resonances_hz`), where the output is
#: explained by the input: magnitude-squared coherence at least this much for some
#: input–output pair, in the peak's bin or next to it (a noise peak in an unrelated output
#: is no mode; a sharp peak's own bin loses coherence to leakage).
RESONANCE_COHERENCE = 0.5

#: Shortest segment (and shortest record) the resonance search uses: 64 samples resolve
#: ``fs / 64``, and a shorter record is not searched.
RESONANCE_MIN_NPERSEG = 64

#: Shortest segment :func:`default_nperseg` gives by default (and :func:`cross_spectra`
#: accepts): eight samples.
MIN_NPERSEG = 8

#: Largest condition number of ``S_uu`` at which :func:`h1_matrix` solves without a warning:
#: beyond it the inputs are nearly linearly dependent at that frequency and ``H`` is noise.
H1_CONDITION_WARN = 1e8

DETRENDS = ("constant", "linear", "none")


@dataclass(frozen=True)
class CrossSpectra:
    """Welch cross-spectral densities of a record (see :func:`cross_spectra`).

    Attributes
    ----------
    f_hz : numpy.ndarray, shape (n_f,)
        Frequencies in Hz, 0 to the Nyquist frequency, ``n_f = nperseg // 2 + 1``.
    s_uu : numpy.ndarray of complex, shape (n_f, m, m)
        Input cross-spectral matrix ``S_uu[f, a, b] = mean(U_a conj(U_b))`` (Hermitian;
        ``csd(u_b, u_a)``), input units² / Hz.
    s_yu : numpy.ndarray of complex, shape (n_f, p, m)
        ``S_yu[f, o, s] = mean(Y_o conj(U_s)) = csd(u_s, y_o)``.
    s_yy : numpy.ndarray, shape (n_f, p)
        Output auto-spectra (real, the diagonal of ``S_yy``), output units² / Hz.
    nperseg : int
        Samples per segment; the frequency resolution is ``1 / (nperseg · dt)`` Hz.
    noverlap : int
        Samples shared by consecutive segments.
    n_segments : int
        Number of segments averaged: ``1 + (N - nperseg) // (nperseg - noverlap)``.
    """

    f_hz: np.ndarray
    s_uu: np.ndarray
    s_yu: np.ndarray
    s_yy: np.ndarray
    nperseg: int
    noverlap: int
    n_segments: int


@dataclass(frozen=True)
class MultiH1:
    """A multi-input H1 estimate (see :func:`h1_matrix`).

    Attributes
    ----------
    f_hz : numpy.ndarray, shape (n_f,)
        Frequencies in Hz (the DC bin dropped when the segments were detrended).
    response : numpy.ndarray of complex, shape (n_f, p, m)
        ``H = S_yu S_uu⁻¹``: output units per input unit, output ``o`` from input ``s``.
    coherence : numpy.ndarray, shape (n_f, p)
        Multiple coherence of each output with all inputs, ``(H S_uy)_oo / S_yy,oo`` in
        [0, 1]: the share of the output's power the inputs explain linearly.
    nperseg : int
        Samples per segment.
    n_segments : int
        Number of segments averaged.
    """

    f_hz: np.ndarray
    response: np.ndarray
    coherence: np.ndarray
    nperseg: int
    n_segments: int


def default_nperseg(n_samples: int, *, minimum: int = MIN_NPERSEG) -> int:
    """The segment length of a Welch estimate over ``n_samples`` samples.

    ``min(n_samples, max(minimum, 2 ** floor(log2(n_samples / 8))))``: the largest power of
    two at most ``n_samples / 8``. With 50 % overlap that averages 15 to 30 segments
    (``floor(2 n_samples / nperseg) - 1``) once ``n_samples >= 8 · minimum``; shorter
    records get ``minimum`` samples a segment (fewer segments), and a record shorter than
    ``minimum`` one segment of its whole length. The resonance search passes
    ``minimum=64`` (:data:`RESONANCE_MIN_NPERSEG`); :func:`cvib.analysis.h1_estimate` uses
    the default 8.

    Parameters
    ----------
    n_samples : int
        Record length in samples (``>= 1``).
    minimum : int, default 8
        Shortest segment, in samples (``>= 1``).

    Returns
    -------
    int
        Samples per segment.

    Examples
    --------
    >>> from cvib._spectra import default_nperseg
    >>> default_nperseg(20000), default_nperseg(500), default_nperseg(500, minimum=64)
    (2048, 32, 64)
    """
    n = check_integer("n_samples", n_samples, minimum=1)
    minimum = check_integer("minimum", minimum, minimum=1)
    power = 1 << ((n // 8).bit_length() - 1) if n >= 8 else 1  # 2 ** floor(log2(n / 8))
    return min(n, max(minimum, power))


def _columns(name: str, value: Any, length: int | None = None) -> np.ndarray:
    """``value`` as a finite ``(N, k)`` float array (a 1-D signal becomes one column)."""
    arr = check_array(name, value, ndim=(1, 2), min_length=MIN_NPERSEG)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.shape[1] < 1:
        raise ValueError(f"{name} must have at least one channel (column), got shape {arr.shape}")
    if length is not None and arr.shape[0] != length:
        raise ValueError(f"u and y must have the same length, got {length} and {arr.shape[0]}")
    return arr


def _segment_ffts(
    x: np.ndarray, nperseg: int, step: int, window: np.ndarray, detrend: str | bool
) -> np.ndarray:
    """FFTs of the windowed, detrended segments of the columns of ``x``: (n_seg, n_f, k)."""
    frames = np.lib.stride_tricks.sliding_window_view(x, nperseg, axis=0)[::step]
    if detrend:
        frames = scipy.signal.detrend(frames, axis=-1, type=detrend)
    spectra = scipy.fft.rfft(frames * window, n=nperseg, axis=-1)  # (n_seg, k, n_f)
    return np.moveaxis(spectra, -1, 1)


def _window(window: Any, nperseg: int) -> np.ndarray:
    """The window's ``nperseg`` samples: a :func:`scipy.signal.get_window` name or tuple
    (periodic), or the samples themselves."""
    if isinstance(window, (str, tuple)):
        try:
            return scipy.signal.get_window(window, nperseg)
        except (ValueError, TypeError) as err:
            raise ValueError(f"window {window!r} is not a scipy.signal window: {err}") from None
    if not isinstance(window, (np.ndarray, list)):
        raise TypeError(
            "window must be a window name, a (name, parameter) tuple or an array of "
            f"samples, got {type(window).__name__}"
        )
    win = check_array("window", window, ndim=1)
    if win.size != nperseg:
        raise ValueError(f"window must hold nperseg = {nperseg} samples, got {win.size}")
    if not np.sum(win**2) > 0:
        raise ValueError("window must not be all zeros")
    return win


def cross_spectra(
    u: Any,
    y: Any,
    *,
    dt: float,
    nperseg: int | None = None,
    window: str | tuple | np.ndarray = "hann",
    overlap: float = 0.5,
    detrend: str = "constant",
) -> CrossSpectra:
    """Welch estimates of every cross-spectrum of inputs ``u`` and outputs ``y``.

    Each channel's segments are detrended, windowed and transformed once; the spectra are
    the segment means of the products, scaled as :func:`scipy.signal.csd` scales a
    one-sided density (the same numbers to rounding).

    Parameters
    ----------
    u : array_like, shape (N,) or (N, m)
        Input record (``N >= 8``).
    y : array_like, shape (N,) or (N, p)
        Output record, same length.
    dt : float
        Sample time in s (``> 0``).
    nperseg : int, optional
        Samples per segment, 8 to ``N``; default :func:`default_nperseg` ``(N)``.
    window : str, tuple or array_like, default "hann"
        Window understood by :func:`scipy.signal.get_window` (periodic), or its
        ``nperseg`` samples.
    overlap : float, default 0.5
        Fraction of a segment shared with the next, in [0, 1);
        ``noverlap = round(overlap · nperseg)``.
    detrend : {"constant", "linear", "none"}, default "constant"
        Detrending of each segment.

    Returns
    -------
    CrossSpectra

    Examples
    --------
    >>> import numpy as np
    >>> from cvib._spectra import cross_spectra
    >>> u = np.random.default_rng(1).standard_normal(2048)
    >>> spec = cross_spectra(u, 3.0 * u, dt=0.01)
    >>> bool(np.allclose(spec.s_yu[1:, 0, 0] / spec.s_uu[1:, 0, 0], 3.0))
    True
    """
    u2 = _columns("u", u)
    y2 = _columns("y", y, length=len(u2))
    fs = 1.0 / check_positive("dt", dt)  # Hz
    n = len(u2)
    if nperseg is None:
        nperseg = default_nperseg(n)
    nperseg = check_integer("nperseg", nperseg, minimum=MIN_NPERSEG)
    if nperseg > n:
        raise ValueError(f"nperseg must be <= the record length {n}, got {nperseg}")
    overlap = check_real("overlap", overlap)
    if not 0 <= overlap < 1:
        raise ValueError(f"overlap must lie in [0, 1), got {overlap}")
    noverlap = round(overlap * nperseg)
    if noverlap >= nperseg:
        raise ValueError(
            f"overlap {overlap} shares all {nperseg} samples of a segment with the next "
            f"(noverlap = round(overlap · nperseg) = {noverlap}): use a smaller overlap"
        )
    detrend = check_choice("detrend", detrend, DETRENDS)
    win = _window(window, nperseg)
    step = nperseg - noverlap
    det: str | bool = False if detrend == "none" else detrend
    fu = _segment_ffts(u2, nperseg, step, win, det)  # (n_seg, n_f, m)
    fy = _segment_ffts(y2, nperseg, step, win, det)  # (n_seg, n_f, p)
    n_segments = fu.shape[0]
    scale = np.full(fu.shape[1], 1.0 / (fs * np.sum(win**2) * n_segments))
    scale[1 : None if nperseg % 2 else -1] *= 2.0  # one-sided: fold the negative frequencies
    s_uu = np.einsum("kfa,kfb->fab", fu, fu.conj()) * scale[:, None, None]
    s_yu = np.einsum("kfo,kfs->fos", fy, fu.conj()) * scale[:, None, None]
    s_yy = np.einsum("kfo,kfo->fo", fy.real, fy.real) + np.einsum("kfo,kfo->fo", fy.imag, fy.imag)
    return CrossSpectra(
        f_hz=scipy.fft.rfftfreq(nperseg, 1.0 / fs),
        s_uu=s_uu,
        s_yu=s_yu,
        s_yy=s_yy * scale[:, None],
        nperseg=nperseg,
        noverlap=noverlap,
        n_segments=int(n_segments),
    )


def h1_matrix(
    u: Any,
    y: Any,
    *,
    dt: float,
    nperseg: int | None = None,
    window: str | tuple | np.ndarray = "hann",
    overlap: float = 0.5,
    detrend: str = "constant",
) -> MultiH1:
    r"""Multi-input H1 frequency-response estimate and the outputs' multiple coherence.

    .. math::

        \hat H(f) = \hat S_{yu}(f)\,\hat S_{uu}(f)^{-1}, \qquad
        \gamma^2_o(f) = \frac{(\hat H \hat S_{uy})_{oo}}{\hat S_{y_o y_o}}

    from :func:`cross_spectra` (same arguments). Unbiased when the noise is on the outputs
    only and the inputs are not linearly dependent at any frequency; with one input it is
    :func:`cvib.analysis.h1_estimate`'s estimate, column by column.

    Parameters
    ----------
    u, y, dt, nperseg, window, overlap, detrend
        As :func:`cross_spectra`.

    Returns
    -------
    MultiH1

    Raises
    ------
    ValueError
        Fewer segments than inputs (``S_uu`` is then singular at every frequency), or an
        input matrix ``S_uu`` that is singular at some frequency.

    Warns
    -----
    UserWarning
        When ``S_uu`` is ill-conditioned (condition number above
        :data:`H1_CONDITION_WARN`) at some frequency.

    Examples
    --------
    >>> import numpy as np
    >>> from cvib._spectra import h1_matrix
    >>> u = np.random.default_rng(2).standard_normal((4096, 2))
    >>> est = h1_matrix(u, u @ [[1.0, 0.5], [-2.0, 0.0]], dt=1.0)
    >>> est.response.shape, bool(np.allclose(est.response, [[1.0, -2.0], [0.5, 0.0]]))
    ((256, 2, 2), True)
    """
    spec = cross_spectra(
        u, y, dt=dt, nperseg=nperseg, window=window, overlap=overlap, detrend=detrend
    )
    m = spec.s_uu.shape[1]
    if spec.n_segments < m:
        raise ValueError(
            f"u has {counted(m, 'input')} but only {counted(spec.n_segments, 'segment')} are "
            "averaged: S_uu is singular; use a shorter nperseg or a longer record"
        )
    keep = slice(1, None) if detrend != "none" else slice(None)  # detrending empties DC
    f, s_uu, s_yu, s_yy = spec.f_hz[keep], spec.s_uu[keep], spec.s_yu[keep], spec.s_yy[keep]
    h, coherence = _solve_h1(f, s_uu, s_yu, s_yy, stacklevel=3)
    return MultiH1(
        f_hz=f,
        response=h,
        coherence=coherence,
        nperseg=spec.nperseg,
        n_segments=spec.n_segments,
    )


def _dependent_inputs(vector: np.ndarray) -> str:
    """The inputs that make up a null direction of ``S_uu``: ``u[:, 0] and u[:, 1]``."""
    weight = np.abs(vector)
    names = [f"u[:, {k}]" for k in np.flatnonzero(weight >= 0.1 * weight.max())]
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]


def _solve_h1(
    f: np.ndarray,
    s_uu: np.ndarray,
    s_yu: np.ndarray,
    s_yy: np.ndarray,
    *,
    stacklevel: int = 3,
) -> tuple[np.ndarray, np.ndarray]:
    """``H = S_yu S_uu⁻¹`` by a solve at each frequency, and the multiple coherences.

    Raises a ValueError where ``S_uu`` is singular and warns where it is ill-conditioned
    (:data:`H1_CONDITION_WARN`), naming the inputs of the offending direction (the right
    singular vector of the smallest singular value at the worst frequency).
    """
    _, sv, vh = np.linalg.svd(s_uu)  # sv (n_f, m), descending
    cond = np.divide(sv[:, 0], sv[:, -1], out=np.full(len(f), np.inf), where=sv[:, -1] > 0)
    worst = int(np.argmax(cond))
    if not np.all(sv[:, 0] > 0) or cond[worst] * np.finfo(float).eps >= 1:
        worst = int(np.argmin(sv[:, 0])) if not np.all(sv[:, 0] > 0) else worst
        which = "u" if not sv[worst, 0] > 0 else _dependent_inputs(vh[worst, -1])
        raise ValueError(
            f"u has no power in some direction at {float(f[worst]):.4g} Hz (S_uu is "
            f"singular there): the inputs {which} are linearly dependent or silent; the H1 "
            "estimate is undefined"
        )
    if cond[worst] > H1_CONDITION_WARN:
        warnings.warn(
            f"the input spectral matrix S_uu is ill-conditioned (condition number "
            f"{cond[worst]:.2g} at {float(f[worst]):.4g} Hz): the inputs "
            f"{_dependent_inputs(vh[worst, -1])} are nearly linearly dependent there and H "
            "is dominated by noise",
            stacklevel=stacklevel,
        )
    # H S_uu = S_yu  <=>  S_uu H^H = S_yu^H (S_uu is Hermitian)
    h = np.linalg.solve(s_uu, np.conj(np.swapaxes(s_yu, 1, 2))).conj().swapaxes(1, 2)
    explained = np.einsum("fos,fos->fo", h, s_yu.conj()).real  # (H S_uy)_oo
    with np.errstate(divide="ignore", invalid="ignore"):
        coherence = np.where(s_yy > 0, explained / s_yy, 0.0)
    return h, np.clip(coherence, 0.0, 1.0)


def resonance_peaks_hz(
    u: np.ndarray,
    y: np.ndarray,
    *,
    dt: float,
    prominence_db: float = RESONANCE_PROMINENCE_DB,
    input_band_db: float = INPUT_BAND_DB,
    min_coherence: float | None = None,
) -> list[float]:
    """Frequencies (Hz) of the resonances a record shows, lowest first.

    Peaks of the H1 gain summed over all input–output pairs, ``Σ |S_yu / S_uu|²`` (one
    :func:`cross_spectra` call, segments of :func:`default_nperseg` ``(N, minimum=64)``
    samples, 15 to 30 of them for ``N >= 512``), that stand ``prominence_db`` above their
    surroundings (:func:`scipy.signal.find_peaks` prominence), above 0 Hz, at frequencies
    where the input power (summed over the inputs) lies within ``input_band_db`` of its
    maximum, and, if ``min_coherence`` is given, where the coherence of some input–output
    pair reaches it in the peak's bin or next to it. Constant input channels are left out
    of the sum (they excite nothing; their detrended residue is rounding).

    Parameters
    ----------
    u : numpy.ndarray, shape (N,) or (N, m)
        Input record.
    y : numpy.ndarray, shape (N,) or (N, p)
        Output record, same length.
    dt : float
        Sample time in s.
    prominence_db, input_band_db : float
        Thresholds in dB; defaults :data:`RESONANCE_PROMINENCE_DB`, :data:`INPUT_BAND_DB`.
    min_coherence : float, optional
        Coherence a peak needs (:data:`RESONANCE_COHERENCE` in
        :meth:`cvib.records.Record.resonances_hz`); None: no coherence test.

    Returns
    -------
    list of float
        Hz; empty for a record shorter than :data:`RESONANCE_MIN_NPERSEG` samples or
        without a qualifying peak.

    Examples
    --------
    >>> import numpy as np, scipy.signal
    >>> from cvib._spectra import resonance_peaks_hz
    >>> u = np.random.default_rng(0).standard_normal((20000, 1))
    >>> b, a = scipy.signal.iirpeak(30.0, 10.0, fs=1000.0)
    >>> y = scipy.signal.lfilter(b, a, u, axis=0)
    >>> [round(f) for f in resonance_peaks_hz(u, y, dt=0.001)]
    [30]
    """
    u = np.asarray(u, dtype=float).reshape(len(u), -1)  # a 1-D signal is one channel
    y = np.asarray(y, dtype=float).reshape(len(y), -1)
    n = u.shape[0]
    if n < RESONANCE_MIN_NPERSEG:
        return []
    spec = cross_spectra(u, y, dt=dt, nperseg=default_nperseg(n, minimum=RESONANCE_MIN_NPERSEG))
    f = spec.f_hz
    s_in = np.real(np.einsum("faa->fa", spec.s_uu))  # (n_f, m) input auto-spectra
    live = np.ptp(u, axis=0) > 0  # constant inputs excite nothing
    s_live = s_in[:, None, live]  # (n_f, 1, m')
    s_yu = spec.s_yu[:, :, live]  # (n_f, p, m')
    with np.errstate(divide="ignore", invalid="ignore"):
        gain = np.where(s_live > 0, np.abs(s_yu / s_live) ** 2, 0.0).sum(axis=(1, 2))
    power = s_in.sum(axis=1)
    if not power.max() > 0 or not gain.max() > 0:
        return []
    band = (power >= power.max() * 10 ** (-input_band_db / 10)) & (f > 0) & (gain > 0)
    db = 10 * np.log10(np.maximum(gain, gain.max() * 1e-30))
    db[0] = db[1]  # the DC bin is no neighbour: a low-pass response has no peak at f[1]
    peaks, _ = scipy.signal.find_peaks(db, prominence=prominence_db)
    peaks = peaks[band[peaks]]
    if min_coherence is not None:
        with np.errstate(divide="ignore", invalid="ignore"):
            pair = np.abs(s_yu) ** 2 / (s_live * spec.s_yy[:, :, None])
        coherence = np.nan_to_num(pair).max(axis=(1, 2), initial=0.0)
        # the coherence of a sharp peak dips in its own bin (leakage): look one bin either side
        near = np.maximum(coherence, np.maximum(np.roll(coherence, 1), np.roll(coherence, -1)))
        peaks = peaks[near[peaks] >= min_coherence]
    return [float(f[p]) for p in peaks]
