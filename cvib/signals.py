"""Excitation signals for the virtual rig: white noise, PRBS, linear chirp and sine.

Every generator returns a 1-D float array of ``n = round(duration * fs)`` samples taken at
``t = k / fs`` (``k = 0 … n − 1``), in the unit of its ``amplitude`` (the book uses V, the
command *before* the ×30 amplifier).

One vocabulary: ``amplitude`` is always the **peak** value (the chirp's and the sine's
crest, the PRBS's two levels ``±amplitude``); the white noise has a ``std`` instead.
Randomness enters only through ``rng``, with one meaning everywhere: a
:class:`numpy.random.Generator` or an integer seed is reproducible, and ``None`` (the
default) draws fresh entropy, as NumPy does, so it is not (for the PRBS too, whose ``rng``
chooses the phase of the sequence; it used the all-ones register state for ``None``
before, which the seed of the PRBS example below reproduces for ``order=3``).

Examples
--------
>>> from cvib import signals
>>> u = signals.chirp(2.0, 1000.0, f0_hz=0.0, f1_hz=100.0)
>>> u.shape
(2000,)
>>> p = signals.prbs(1.0, 1000.0, amplitude=0.5, rng=1)
>>> sorted(set(p.tolist()))
[-0.5, 0.5]
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import scipy.signal

from ._validate import check_integer, check_positive, check_real, check_rng

__all__ = ["chirp", "n_samples", "prbs", "sine", "time_vector", "white_noise"]

#: Largest register length of :func:`scipy.signal.max_len_seq` we use (period 2**32 − 1).
_MAX_PRBS_ORDER = 32


def n_samples(duration: float, fs: float) -> int:
    """Number of samples ``round(duration * fs)`` of a record, checked to be at least 1.

    Parameters
    ----------
    duration : float
        Record length in s (> 0).
    fs : float
        Sample rate in Hz (> 0).

    Returns
    -------
    int

    Examples
    --------
    >>> n_samples(20.0, 1000.0), n_samples(0.0125, 200.0)
    (20000, 2)
    >>> n_samples(0.001, 100.0)
    Traceback (most recent call last):
    ...
    ValueError: duration * fs must give at least one sample, got duration=0.001 s, fs=100 Hz
    """
    duration = check_positive("duration", duration)
    fs = check_positive("fs", fs)
    n = round(duration * fs)
    if n < 1:
        raise ValueError(
            f"duration * fs must give at least one sample, got duration={duration:g} s, "
            f"fs={fs:g} Hz"
        )
    return int(n)


def time_vector(n_samples: int, fs: float) -> np.ndarray:
    """Sample times ``t = k / fs`` in s, ``k = 0 … n_samples − 1``.

    Parameters
    ----------
    n_samples : int
        Number of samples (>= 1).
    fs : float
        Sample rate in Hz (> 0).

    Returns
    -------
    numpy.ndarray
        Shape ``(n_samples,)``, in s.

    Examples
    --------
    >>> time_vector(4, 2.0).tolist()
    [0.0, 0.5, 1.0, 1.5]
    """
    n_samples = check_integer("n_samples", n_samples, minimum=1)
    fs = check_positive("fs", fs)
    return np.arange(n_samples, dtype=float) / fs


def white_noise(
    duration: float,
    fs: float,
    *,
    std: float = 1.0,
    rng: np.random.Generator | int | None = None,
) -> np.ndarray:
    """Zero-mean Gaussian white noise, independent samples of standard deviation ``std``.

    Parameters
    ----------
    duration : float
        Length in s (> 0).
    fs : float
        Sample rate in Hz (> 0). The noise is white up to the Nyquist frequency ``fs / 2``.
    std : float, default 1.0
        Standard deviation, in the unit of the output (V in the book), >= 0.
    rng : numpy.random.Generator or int or None, default None
        Generator or seed; ``None`` draws fresh entropy (not reproducible).

    Returns
    -------
    numpy.ndarray
        Shape ``(round(duration * fs),)``.

    Examples
    --------
    >>> x = white_noise(10.0, 1000.0, std=2.0, rng=0)
    >>> round(float(x.std()), 1)
    2.0
    """
    n = n_samples(duration, fs)
    std = check_positive("std", std, strict=False)
    return std * check_rng("rng", rng, allow_none=True).standard_normal(n)


def _prbs_order(n_chips: int) -> int:
    """Smallest register length whose period ``2**order − 1`` covers ``n_chips`` chips."""
    order = max(2, math.ceil(math.log2(n_chips + 1)))
    return min(order, _MAX_PRBS_ORDER)


def prbs(
    duration: float,
    fs: float,
    *,
    amplitude: float = 1.0,
    clock_period: float | None = None,
    order: int | None = None,
    rng: np.random.Generator | int | None = None,
) -> np.ndarray:
    """Pseudo-random binary sequence: a maximum-length sequence (MLS) of peak ``amplitude``.

    The sequence comes from a linear feedback shift register of ``order`` bits
    (:func:`scipy.signal.max_len_seq`); it has period ``2**order − 1`` chips, and each chip is
    held for ``clock_period`` s. Over one period its spectrum is flat (every non-zero DFT bin
    of the chip sequence has the same magnitude); holding each chip for ``clock_period``
    multiplies that flat spectrum by ``|sinc(f · clock_period)|``, so the useful band is
    roughly ``0 … 0.4 / clock_period`` Hz.

    Parameters
    ----------
    duration : float
        Length in s (> 0).
    fs : float
        Sample rate in Hz (> 0).
    amplitude : float, default 1.0
        Peak value (unit of the output; > 0): the two levels are ``+amplitude`` and
        ``−amplitude``, so it is also the RMS.
    clock_period : float, optional
        Chip duration in s, at least ``1 / fs`` (the default). Chip ``i`` covers the samples
        with ``i · clock_period <= t < (i + 1) · clock_period``.
    order : int, optional
        Register length in bits (2 … 32). By default the smallest order whose period covers
        the record, so that the sequence does not repeat within it.
    rng : numpy.random.Generator or int or None, default None
        Chooses the register's non-zero initial state, i.e. the phase of the sequence.
        ``None`` draws fresh entropy (not reproducible), as everywhere in cvib.

    Returns
    -------
    numpy.ndarray
        Shape ``(round(duration * fs),)``, values ``±amplitude``.

    Examples
    --------
    >>> p = prbs(0.007, 1000.0, order=3, rng=3)  # seed 3: the all-ones initial state
    >>> p.tolist()
    [1.0, 1.0, 1.0, -1.0, 1.0, -1.0, -1.0]
    """
    n = n_samples(duration, fs)
    fs = float(fs)
    amplitude = check_positive("amplitude", amplitude)
    if clock_period is None:
        clock_period = 1.0 / fs
    clock_period = check_positive("clock_period", clock_period)
    if clock_period * fs < 1.0 - 1e-9:
        raise ValueError(
            f"clock_period must be at least one sample (1 / fs = {1.0 / fs:g} s), "
            f"got {clock_period:g} s"
        )
    # chip index of every sample; the tiny tolerance keeps k / fs = i · clock_period exact
    chip = np.floor(np.arange(n) / (fs * clock_period) + 1e-9).astype(np.int64)
    n_chips = int(chip[-1]) + 1
    if order is None:
        order = _prbs_order(n_chips)
    order = check_integer("order", order, minimum=2)
    if order > _MAX_PRBS_ORDER:
        raise ValueError(f"order must be <= {_MAX_PRBS_ORDER}, got {order}")
    period = 2**order - 1
    gen = check_rng("rng", rng, allow_none=True)
    state = gen.integers(0, 2, size=order, dtype=np.int8)
    if not state.any():
        state[gen.integers(order)] = 1
    length = min(n_chips, period)
    bits, _ = scipy.signal.max_len_seq(order, state=state, length=length)
    if n_chips > period:
        warnings.warn(
            f"the PRBS of order {order} has period {period} chips but the record needs "
            f"{n_chips}: the sequence repeats",
            stacklevel=2,
        )
    levels = amplitude * (2.0 * bits.astype(float) - 1.0)
    return levels[chip % period]


def chirp(
    duration: float,
    fs: float,
    *,
    f0_hz: float,
    f1_hz: float,
    amplitude: float = 1.0,
) -> np.ndarray:
    """Linear sine sweep from ``f0_hz`` to ``f1_hz`` over ``duration`` s, starting at zero.

    ``x(t) = amplitude · sin(2π (f0 t + (f1 − f0) t² / (2 · duration)))`` with ``f0 = f0_hz``
    and ``f1 = f1_hz``, whose instantaneous frequency ``f0 + (f1 − f0) t / duration`` runs
    linearly from ``f0`` at ``t = 0`` to ``f1`` at ``t = duration`` (the paper's 0–100,
    0–200 and 0–300 Hz sweeps).

    Parameters
    ----------
    duration : float
        Sweep length in s (> 0).
    fs : float
        Sample rate in Hz (> 0). A warning is issued if ``max(f0_hz, f1_hz) >= fs / 2``.
    f0_hz, f1_hz : float
        Start and end frequencies in Hz (>= 0).
    amplitude : float, default 1.0
        Peak value (unit of the output; > 0).

    Returns
    -------
    numpy.ndarray
        Shape ``(round(duration * fs),)``.

    Examples
    --------
    >>> x = chirp(1.0, 1000.0, f0_hz=0.0, f1_hz=100.0, amplitude=2.0)
    >>> float(x[0]), round(float(abs(x).max()), 3)
    (0.0, 2.0)
    """
    n = n_samples(duration, fs)
    f0 = check_positive("f0_hz", f0_hz, strict=False)
    f1 = check_positive("f1_hz", f1_hz, strict=False)
    amplitude = check_positive("amplitude", amplitude)
    if max(f0, f1) >= fs / 2:
        warnings.warn(
            f"the chirp reaches {max(f0, f1):g} Hz, at or above the Nyquist frequency "
            f"fs / 2 = {fs / 2:g} Hz: it aliases",
            stacklevel=2,
        )
    t = np.arange(n) / fs
    phase = 2.0 * np.pi * (f0 * t + 0.5 * (f1 - f0) / duration * t**2)
    return amplitude * np.sin(phase)


def sine(
    duration: float,
    fs: float,
    *,
    frequency_hz: float,
    amplitude: float = 1.0,
    phase: float = 0.0,
) -> np.ndarray:
    """Sinusoid ``amplitude · sin(2π · frequency_hz · t + phase)``.

    Parameters
    ----------
    duration : float
        Length in s (> 0).
    fs : float
        Sample rate in Hz (> 0). A warning is issued if ``frequency_hz >= fs / 2``.
    frequency_hz : float
        Frequency in Hz (>= 0).
    amplitude : float, default 1.0
        Peak value (unit of the output; > 0).
    phase : float, default 0.0
        Phase at ``t = 0`` in rad.

    Returns
    -------
    numpy.ndarray
        Shape ``(round(duration * fs),)``.

    Examples
    --------
    >>> sine(0.004, 1000.0, frequency_hz=250.0).round(12).tolist()
    [0.0, 1.0, 0.0, -1.0]
    """
    n = n_samples(duration, fs)
    frequency = check_positive("frequency_hz", frequency_hz, strict=False)
    amplitude = check_positive("amplitude", amplitude)
    phase = check_real("phase", phase)
    if frequency >= fs / 2:
        warnings.warn(
            f"frequency_hz {frequency:g} Hz is at or above the Nyquist frequency "
            f"fs / 2 = {fs / 2:g} Hz: it aliases",
            stacklevel=2,
        )
    t = np.arange(n) / fs
    return amplitude * np.sin(2.0 * np.pi * frequency * t + phase)
