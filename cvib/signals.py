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
import textwrap
import warnings
from dataclasses import dataclass, field
from typing import Any

import control
import numpy as np
import pandas as pd
import scipy.signal

from ._validate import check_choice, check_integer, check_positive, check_real, check_rng

__all__ = [
    "BAND_MARGIN",
    "CHIRP_PREFERENCE_DB",
    "LINES_PER_BANDWIDTH",
    "MIN_AVERAGES",
    "NOISE_CREST",
    "PRBS_BAND",
    "ExperimentPlan",
    "chirp",
    "n_samples",
    "plan_experiment",
    "prbs",
    "sine",
    "time_vector",
    "white_noise",
]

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


# ---------------------------------------------------------------------------------------
# Planning the identification experiment from a first short record
# ---------------------------------------------------------------------------------------

#: Frequency lines an H1 estimate needs inside a mode's half-power band ``2 ζ f`` (Hz) to
#: resolve its peak and width: a Hann window's −3 dB lobe is 1.44 lines wide, and the
#: half-power band it measures is about the Voigt width of the mode's Lorentzian and that
#: lobe, 3 % too wide with 8 lines (8 % with 5), before the peak falls between two lines.
LINES_PER_BANDWIDTH = 8
#: Fewest independent Welch averages the plan allows: an incoherent line then reads a
#: coherence of about ``1 / n_d <= 0.125``, well below the 0.5 the resonance search needs.
MIN_AVERAGES = 8
#: How far beyond the highest mode of interest the excitation reaches, as a fraction of
#: that mode's frequency: the sweep covers the mode's skirts and the roll-off above it.
BAND_MARGIN = 0.25
#: Largest ratio ``f · T_chip`` at which a PRBS still has most of its power
#: (``sinc² = 0.57``, −2.4 dB): its useful band is ``0 … 0.4 / T_chip``.
PRBS_BAND = 0.4
#: Peak-to-RMS ratio of the planned Gaussian noise, which is clipped at ``±3 σ``.
NOISE_CREST = 3.0
#: Margin (dB) by which a PRBS or noise must beat a chirp's input density at the weakest
#: mode to be chosen: a chirp puts no power outside its band, so it leaves the modes
#: above the band (and what would alias) unexcited.
CHIRP_PREFERENCE_DB = 1.0


@dataclass(frozen=True)
class ExperimentPlan:
    """An identification experiment proposed by :func:`plan_experiment`, with its reasons.

    Attributes
    ----------
    kind : str
        ``"chirp"`` (a linear sweep over `band_hz`, repeated once per Welch segment),
        ``"prbs"`` (clocked every `prbs_chip` samples) or ``"noise"`` (white Gaussian,
        clipped at ±`amplitude`); ``""`` when no plan could be made (see `warnings`).
    band_hz : tuple of float
        The excitation's band ``(f_low, f_high)`` in Hz.
    amplitude : float
        Peak value of the excitation, in the first record's input unit (never above the
        `u_max` that was given).
    fs : float
        Sample rate in Hz.
    duration : float
        Record length in s (``n_samples / fs``).
    nperseg : int
        Welch segment length in samples for :func:`cvib.h1_estimate` (for the chirp, its
        period).
    window : str
        Window for those segments: ``"boxcar"`` for the periodic chirp (each segment is
        one whole period, so the rectangular window has no leakage), ``"hann"`` otherwise.
    overlap : float
        Overlap of the segments: 0 for the chirp, 0.5 otherwise.
    settle : int
        Samples to drop at the start before estimating (the chirp's first period, while
        the response settles into its periodic steady state); 0 otherwise.
    n_averages : float
        Independent averages the record gives with those segments (Hann with 50 % overlap:
        ``K / 1.06`` from ``K`` segments).
    horizon : int
        Block rows for :func:`cvib.n4sid` at `fs` (:func:`cvib.subspace.suggest_horizon`
        of the slowest mode of interest).
    prbs_chip : int
        Samples per PRBS chip (1 unless ``kind == "prbs"`` and the band is low).
    modes_hz, damping : tuple of float
        Frequencies (Hz) and damping ratios of the modes found in the first record.
    of_interest : tuple of bool
        Which of those modes the plan serves (inside the `band_hz` asked for).
    snr_db : tuple of float
        Expected response-to-noise density ratio (dB) at the half-power points of each mode
        of interest, at `amplitude`.
    error : float
        Expected relative standard deviation of ``|H1|`` at the worst of those points.
    reasons : dict of str to str
        For each choice (``"modes"``, ``"band"``, ``"kind"``, ``"amplitude"``, ``"fs"``,
        ``"duration"``), a sentence with the numbers it came from.
    warnings : tuple of str
        What the plan could not do, each naming its fix (also issued as warnings).
    """

    kind: str
    band_hz: tuple[float, float]
    amplitude: float
    fs: float
    duration: float
    nperseg: int
    window: str
    overlap: float
    settle: int
    n_averages: float
    horizon: int
    prbs_chip: int
    modes_hz: tuple[float, ...]
    damping: tuple[float, ...]
    of_interest: tuple[bool, ...]
    snr_db: tuple[float, ...]
    error: float
    reasons: dict[str, str] = field(compare=False)
    warnings: tuple[str, ...] = ()

    @property
    def n_samples(self) -> int:
        """Samples of the planned record, ``round(duration · fs)`` (0 without a plan)."""
        return round(self.duration * self.fs) if self.kind else 0

    def table(self) -> pd.DataFrame:
        """The plan as a table: one row per choice, its value and its reason."""
        values = {
            "modes": ", ".join(
                f"{f:.4g} Hz (ζ {100 * z:.2g} %)"
                for f, z in zip(self.modes_hz, self.damping, strict=True)
            )
            or "none",
            "band": f"{self.band_hz[0]:.4g}–{self.band_hz[1]:.4g} Hz",
            "kind": self.kind or "—",
            "amplitude": f"{self.amplitude:.3g} (peak)",
            "fs": f"{self.fs:.4g} Hz",
            "duration": f"{self.duration:.4g} s",
        }
        rows = [(k, values[k], self.reasons.get(k, "")) for k in values]
        return pd.DataFrame(rows, columns=["choice", "value", "reason"])

    def __str__(self) -> str:
        lines = []
        for choice, value, reason in self.table().itertuples(index=False):
            lines.append(f"{choice:<10} {value}")
            lines += textwrap.wrap(reason, 66, initial_indent=" " * 11, subsequent_indent=" " * 11)
        lines += [f"warning:   {w}" for w in self.warnings]
        return "\n".join(lines)

    def __repr__(self) -> str:
        if not self.kind:
            return f"ExperimentPlan(no plan: {len(self.warnings)} warning(s))"
        return (
            f"ExperimentPlan({self.kind} {self.band_hz[0]:.4g}–{self.band_hz[1]:.4g} Hz, "
            f"amplitude {self.amplitude:.3g}, fs {self.fs:.4g} Hz, {self.duration:.4g} s)"
        )

    def h1(self, record: Any) -> Any:
        """The H1 estimate of a record taken by this plan, with the plan's segments.

        Parameters
        ----------
        record : Record or object with ``to_record()``
            The record that followed the plan (one input, one output).

        Returns
        -------
        cvib.analysis.FRFEstimate
            :func:`cvib.h1_estimate` of the record after `settle` samples, with `nperseg`,
            `window` and `overlap`.
        """
        from .analysis import h1_estimate
        from .records import as_record

        rec = as_record(record, name="record")
        if not self.kind:
            raise ValueError("this plan has no experiment: " + " ".join(self.warnings))
        return h1_estimate(
            rec.u[self.settle :, 0],
            rec.y[self.settle :, 0],
            dt=rec.dt,
            nperseg=self.nperseg,
            window=self.window,
            overlap=self.overlap,
        )

    def excitation(self, rng: np.random.Generator | int | None = None) -> np.ndarray:
        """The planned input: ``n_samples`` values at `fs`, peak `amplitude`.

        Parameters
        ----------
        rng : numpy.random.Generator or int or None
            Seed of the PRBS's phase or of the noise (unused for the chirp).

        Returns
        -------
        numpy.ndarray
            Shape ``(n_samples,)``, in the first record's input unit.
        """
        if not self.kind:
            raise ValueError("this plan has no experiment: " + " ".join(self.warnings))
        n = self.n_samples
        if self.kind == "chirp":
            sweep = chirp(
                self.nperseg / self.fs,
                self.fs,
                f0_hz=self.band_hz[0],
                f1_hz=self.band_hz[1],
                amplitude=self.amplitude,
            )
            return np.resize(sweep, n)
        if self.kind == "prbs":
            return prbs(
                n / self.fs,
                self.fs,
                amplitude=self.amplitude,
                clock_period=self.prbs_chip / self.fs,
                rng=rng,
            )
        x = white_noise(n / self.fs, self.fs, std=self.amplitude / NOISE_CREST, rng=rng)
        return np.clip(x, -self.amplitude, self.amplitude)


def _round_up(x: float, digits: int = 2) -> float:
    """`x` rounded up to `digits` significant digits."""
    scale = 10.0 ** (math.floor(math.log10(x)) - digits + 1)
    return math.ceil(x / scale - 1e-9) * scale


def _no_plan(message: str, reasons: dict[str, str], modes=(), zetas=()) -> ExperimentPlan:
    warnings.warn(message, stacklevel=3)
    nan = float("nan")
    return ExperimentPlan(
        kind="",
        band_hz=(nan, nan),
        amplitude=nan,
        fs=nan,
        duration=nan,
        nperseg=0,
        window="hann",
        overlap=0.5,
        settle=0,
        n_averages=nan,
        horizon=0,
        prbs_chip=1,
        modes_hz=tuple(modes),
        damping=tuple(zetas),
        of_interest=(False,) * len(modes),
        snr_db=(),
        error=nan,
        reasons=reasons,
        warnings=(message,),
    )


def _unit_density(kind: str, f: np.ndarray, band: tuple[float, float], fs: float):
    """One-sided input power density (unit²/Hz) of the `kind` at unit peak, and the chip."""
    lo, hi = band
    if kind == "chirp":  # power 1/2 spread evenly over the sweep's band
        return np.full(f.shape, 0.5 / (hi - lo)), 1
    if kind == "prbs":  # power 1, density 2 T sinc²(f T) for a chip of T s
        chip = max(1, math.floor(PRBS_BAND * fs / hi))
        period = chip / fs
        return 2.0 * period * np.sinc(f * period) ** 2, chip
    return np.full(f.shape, 2.0 / fs / NOISE_CREST**2), 1  # white to fs / 2


def plan_experiment(
    first_record: Any,
    *,
    u_max: float | None = None,
    band_hz: tuple[float, float] | None = None,
    snr_db: float = 20.0,
    error: float = 0.05,
    samples_per_period: float | None = None,
    fs_max: float | None = None,
    kind: str | None = None,
) -> ExperimentPlan:
    r"""Propose an identification experiment from a first short record, and say why.

    The first record (any broadband input: a PRBS or a sweep of a second or two at a safe
    amplitude) shows the modes, their damping and the noise; each choice of the plan
    follows from them by a rule of modal testing:

    1. **Modes.** :func:`cvib.stabilization` (orders 2 … 20) on the first record: the
       physical modes are the poles that persist from one model order to the next; their
       damping ratios ``ζ`` come from the same poles, so a record too short for an FFT to
       resolve a peak still gives them. The modes *of interest* are those in `band_hz`.
    2. **Band.** From `band_hz`'s low end (0 by default) to ``1 + BAND_MARGIN`` times the
       highest mode of interest, so its skirts and the roll-off above it are excited.
    3. **Sample rate.** The smallest rate, rounded up to two significant digits, with
       `samples_per_period` samples per period of the highest mode of interest (default
       :data:`cvib.records.MIN_SAMPLES_PER_PERIOD`, 4, below which the loader warns), with
       the band below ``fs / 2``, and with every mode the first record shows below
       ``fs / 2`` (else it aliases). A rate above what this needs costs block rows:
       :func:`cvib.subspace.suggest_horizon` grows with ``fs``.
    4. **Kind.** Of a chirp (peak-to-RMS ratio √2, its power ``a²/2`` spread evenly over
       the band; repeated once per Welch segment so that every segment holds one sweep),
       a PRBS (ratio 1, density ``2 a² T sinc²(f T)`` for a chip of ``T`` s, useful to
       ``0.4 / T``) and clipped Gaussian noise (ratio 3, white to ``fs / 2``): the one
       whose input density at the weakest mode of interest is largest for a given peak
       ``a`` (the actuator's limit is on the peak); the chirp unless another beats it by
       :data:`CHIRP_PREFERENCE_DB`, since it puts no power above its band.
    5. **Amplitude.** The noise density ``S_ee`` is what a model of the first record does
       not explain, ``e = y − G u`` (:func:`cvib.n4sid` of twice as many states as modes
       found; model error counts as noise, which errs on the safe side). At a mode's
       half-power points the response density is ``|G|² S_uu``; the amplitude is the
       smallest (rounded up to two digits) giving ``|G|² S_uu / S_ee >= 10^(snr_db/10)``
       at every mode of interest, and never above `u_max`. The noise density measured at
       the first record's rate is taken to hold at the planned one: true of a sensor whose
       noise its own filter band-limits (an anti-alias filter, the rig's moving average).
    6. **Record length.** The frequency resolution must put
       :data:`LINES_PER_BANDWIDTH` lines in the narrowest half-power band ``2 ζ f`` of the
       modes of interest: ``Δf = 2 ζ f / 8`` and a Welch segment of ``1 / Δf`` s (rounded
       up to two significant digits of samples; it then lasts ``8 π ≈ 25`` decay times
       ``1 / (2π ζ f)``, so leakage does not bias the peak). The averages ``n_d`` follow
       from the random error of ``|H1|`` (Bendat & Piersol),
       ``ε = √(1 − γ²) / (|γ| √(2 n_d))`` with ``γ² = SNR / (1 + SNR)``, i.e.
       ``n_d = 1 / (2 ε² SNR)``, at least :data:`MIN_AVERAGES`; Hann segments with 50 %
       overlap give ``K / 1.06`` of them from ``K`` segments. The periodic chirp is estimated
       instead with a rectangular window over whole periods, no overlap, after one period
       to settle (:meth:`ExperimentPlan.h1` does it): ``n_d`` periods, plus that one.

    Parameters
    ----------
    first_record : Record or object with ``to_record()``
        The first short record, one input (e.g. V before the amplifier) and one output
        (e.g. µm), detrended (a :class:`cvib.sim.rig.RigRecord` converts itself).
    u_max : float, optional
        Largest peak input the rig allows, in the record's input unit (> 0). None: no
        limit (say so in the lab book).
    band_hz : (float, float), optional
        Frequencies of interest ``(low, high)`` in Hz, ``0 <= low < high``. Default: every
        mode found.
    snr_db : float, default 20
        Response-to-noise density ratio wanted at each mode's half-power points, dB (> 0).
    error : float, default 0.05
        Relative standard deviation of ``|H1|`` wanted there (0 < error < 1).
    samples_per_period : float, optional
        Samples per period of the highest mode of interest (>= 2.5). Default 4.
    fs_max : float, optional
        Highest sample rate the DAQ allows, Hz (> 0).
    kind : {"chirp", "prbs", "noise"}, optional
        Force the kind of signal; the others' densities are still given in the reason.

    Returns
    -------
    ExperimentPlan
        The plan; ``plan.excitation(rng)`` makes its input, ``print(plan)`` shows each
        choice with its reason.

    Raises
    ------
    ValueError
        For an argument out of range (named), or a record with more than one input or
        output.
    TypeError
        For a `first_record` that is no record.

    Warns
    -----
    UserWarning
        When the first record shows no mode, or none in `band_hz` (a plan with
        ``kind == ""``: record a longer or stronger first record, or widen the band);
        when `u_max` or `fs_max` binds (the plan says what it costs).

    Examples
    --------
    One 30 Hz mode (ζ = 1 %) behind a noisy sensor, a first record of 2 s of PRBS:

    >>> import numpy as np, control
    >>> from cvib import signals
    >>> from cvib.records import Record
    >>> wn = 2 * np.pi * 30.0
    >>> mode = control.ss(control.tf([wn**2], [1, 0.02 * wn, wn**2])).sample(0.002)
    >>> u = signals.prbs(2.0, 500.0, amplitude=0.1, rng=0)
    >>> y = control.forced_response(mode, U=u).outputs
    >>> y = y + 0.002 * np.random.default_rng(1).standard_normal(u.size)
    >>> plan = signals.plan_experiment(Record.from_arrays(u, y, dt=0.002), u_max=1.0)
    >>> [round(f, 1) for f in plan.modes_hz], plan.kind, plan.fs
    ([30.0], 'chirp', 120.0)
    >>> bool(plan.amplitude <= 1.0), plan.nperseg / plan.fs >= 8 / (2 * 0.01 * 30.0)
    (True, True)
    """
    from .analysis import _welch_averages
    from .records import MIN_SAMPLES_PER_PERIOD, as_record
    from .stabilization import stabilization
    from .subspace import n4sid, suggest_horizon

    rec = as_record(first_record, name="first_record")
    if rec.n_inputs != 1 or rec.n_outputs != 1:
        raise ValueError(
            f"first_record must have one input and one output, got {rec.n_inputs} and "
            f"{rec.n_outputs}: plan for one exciter and one sensor at a time"
        )
    if u_max is not None:
        u_max = check_positive("u_max", u_max)
    if fs_max is not None:
        fs_max = check_positive("fs_max", fs_max)
    snr_db = check_positive("snr_db", snr_db)
    error = check_positive("error", error)
    if error >= 1:
        raise ValueError(f"error must be below 1 (a relative std), got {error:g}")
    spp = MIN_SAMPLES_PER_PERIOD if samples_per_period is None else samples_per_period
    spp = check_positive("samples_per_period", spp)
    if spp < 2.5:
        raise ValueError(f"samples_per_period must be >= 2.5, got {spp:g}")
    if kind is not None:
        kind = check_choice("kind", kind, ("chirp", "prbs", "noise"))
    if band_hz is not None:
        if np.ndim(band_hz) != 1 or len(band_hz) != 2:
            raise ValueError(f"band_hz must be a pair (low, high) in Hz, got {band_hz!r}")
        lo = check_positive("band_hz[0]", band_hz[0], strict=False)
        hi = check_positive("band_hz[1]", band_hz[1])
        if lo >= hi:
            raise ValueError(f"band_hz must have low < high, got ({lo:g}, {hi:g}) Hz")
        band_hz = (lo, hi)

    u = rec.u[:, 0] - rec.u[:, 0].mean()
    y = rec.y[:, 0] - rec.y[:, 0].mean()
    dt, n = rec.dt, len(rec)
    reasons: dict[str, str] = {}
    fix = (
        "record a longer or stronger first record (this one lasts "
        f"{n * dt:.3g} s with a peak input of {np.abs(u).max():.3g}): a mode shows only "
        "when several of its periods stand above the noise"
    )
    if n < 64:
        return _no_plan(f"the first record has {n} samples (at least 64 needed): {fix}", reasons)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a short first record makes n4sid talk
        found = stabilization(u, y, dt=dt, orders=range(2, 21)).modes
    f_all = found["frequency_hz"].to_numpy(dtype=float)
    z_all = found["damping"].to_numpy(dtype=float)
    order = np.argsort(f_all)
    f_all, z_all = f_all[order], z_all[order]
    reasons["modes"] = (
        f"poles that persist over model orders 2 to 20 of the {n * dt:.3g} s first record "
        f"at {1 / dt:.4g} Hz (cvib.stabilization): "
        + (
            ", ".join(
                f"{f:.4g} Hz with ζ = {100 * z:.2g} %" for f, z in zip(f_all, z_all, strict=True)
            )
            or "none"
        )
    )
    if f_all.size == 0:
        return _no_plan(f"the first record shows no mode: {fix}", reasons)
    lo, hi = band_hz if band_hz is not None else (0.0, float(f_all.max()))
    interest = (f_all >= lo) & (f_all <= hi)
    if not interest.any():
        return _no_plan(
            f"none of the modes found ({', '.join(f'{f:.4g}' for f in f_all)} Hz) lies in "
            f"band_hz = ({lo:g}, {hi:g}) Hz: widen the band, or record a first record "
            "that excites it",
            reasons,
            f_all,
            z_all,
        )
    f_i, z_i = f_all[interest], z_all[interest]
    notes: list[str] = []

    # 2. band
    f_top = (1 + BAND_MARGIN) * float(f_i.max())
    f_low = lo if lo < f_i.min() else 0.0
    f_high = max(hi, f_top) if band_hz is not None else f_top
    reasons["band"] = (
        f"from {f_low:.4g} Hz to {f_high:.4g} Hz: the band of interest and "
        f"{100 * BAND_MARGIN:.0f} % beyond its highest mode ({f_i.max():.4g} Hz), to "
        "excite that mode's skirts and the roll-off above it"
    )

    # 3. sample rate
    need = {
        f"{spp:g} samples per period of {f_i.max():.4g} Hz": spp * float(f_i.max()),
        f"the band's top {f_high:.4g} Hz below fs / 2": 2.0 * f_high * 1.0001,
        f"the highest mode seen, {f_all.max():.4g} Hz, {100 * BAND_MARGIN:.0f} % below fs / 2": 2.0
        * (1 + BAND_MARGIN)
        * f_all.max(),
    }
    rule = max(need, key=need.get)
    fs = _round_up(need[rule])
    reasons["fs"] = (
        f"{fs:.4g} Hz, the smallest rate (two digits) with {rule} "
        f"({need[rule]:.4g} Hz); it gives n4sid a horizon of "
        f"{suggest_horizon(float(f_i.min()), 1 / fs)} block rows for 2.5 periods of "
        f"{f_i.min():.4g} Hz (a faster rate needs more)"
    )
    if fs_max is not None and fs > fs_max:
        fs = float(fs_max)
        notes.append(
            f"fs_max = {fs_max:g} Hz is below the {need[rule]:.4g} Hz that {rule} needs: "
            "the plan uses fs_max; add an anti-alias filter or leave the top modes out "
            "of band_hz"
        )
        f_high = min(f_high, 0.45 * fs)
        reasons["fs"] += f"; capped at fs_max = {fs_max:g} Hz"
    horizon = suggest_horizon(float(f_i.min()), 1 / fs)

    # 4. kind: input density per unit peak at the modes of interest
    half = np.concatenate([f_i * (1 - z_i), f_i * (1 + z_i)])
    dens = {k: _unit_density(k, half, (f_low, f_high), fs) for k in ("chirp", "prbs", "noise")}
    weakest = {k: float(d.min()) for k, (d, _) in dens.items()}
    best = max(weakest, key=weakest.get)
    beats = 10 * math.log10(weakest[best] / weakest["chirp"]) > CHIRP_PREFERENCE_DB
    chosen = kind or (best if beats else "chirp")
    unit_density, chip = dens[chosen]
    reasons["kind"] = (
        f"{chosen}: input density at the weakest mode of interest per unit² of peak, "
        + ", ".join(f"{k} {v:.3g}/Hz" for k, v in weakest.items())
        + (
            "; forced by kind"
            if kind
            else f"; the chirp unless another is {CHIRP_PREFERENCE_DB:g} dB denser (the "
            "actuator's limit is on the peak; a chirp leaves the modes above its band "
            "unexcited)"
        )
        + (
            f"; PRBS chip of {chip} samples (useful to {PRBS_BAND * fs / chip:.4g} Hz)"
            if chosen == "prbs"
            else ""
        )
    )

    # 5. amplitude: noise density from the residual of a model of the first record
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit = n4sid(
            u,
            y,
            order=2 * f_all.size,
            dt=dt,
            horizon=min(suggest_horizon(float(f_all.min()), dt), n // 8),
        )
    sys = fit.model
    y_sim = np.asarray(control.forced_response(sys, U=u).outputs).reshape(-1)
    resid = y - y_sim
    f_w, s_ee = scipy.signal.welch(resid, fs=1 / dt, nperseg=min(n, max(64, n // 8)))
    s_ee_half = np.interp(half, f_w, s_ee)
    g_half = np.abs(np.asarray(sys(np.exp(2j * np.pi * half * dt))).reshape(-1)) ** 2
    snr_unit = g_half * unit_density / s_ee_half  # per unit² of peak amplitude
    target = 10 ** (snr_db / 10)
    a_need = math.sqrt(target / float(snr_unit.min()))
    amplitude = _round_up(a_need)
    if u_max is not None and amplitude > u_max:
        amplitude = float(u_max)
        got = 10 * math.log10(snr_unit.min() * amplitude**2)
        notes.append(
            f"u_max = {u_max:.3g} caps the amplitude below the {a_need:.3g} that "
            f"{snr_db:g} dB needs: {got:.3g} dB at the weakest mode; the plan makes up "
            "with more averages (a longer record)"
        )
    reasons["amplitude"] = (
        f"{amplitude:.3g} peak: the smallest giving {snr_db:g} dB of response over the "
        f"noise density (what a {2 * f_all.size}-state model of the first record leaves, "
        f"{math.sqrt(float(np.median(s_ee))):.3g} output unit/√Hz typical) at the half-power "
        f"points of every mode of interest; {a_need:.3g} needed"
        + (f", u_max = {u_max:.3g}" if u_max is not None else ", no u_max given")
    )
    snr = snr_unit * amplitude**2
    snr_modes = 10 * np.log10(np.minimum(snr[: f_i.size], snr[f_i.size :]))

    # 6. record length
    bw = 2 * z_i * f_i
    k_narrow = int(np.argmin(bw))
    df = float(bw[k_narrow]) / LINES_PER_BANDWIDTH
    nperseg = int(_round_up(fs / df))
    worst = float(snr.min())
    n_d = max(MIN_AVERAGES, math.ceil(1 / (2 * error**2 * worst)))
    if chosen == "chirp":  # one period per segment, rectangular, no overlap
        window, overlap, settle = "boxcar", 0.0, nperseg
        n_seg = n_d
        n_avg = float(n_seg)
        n_total = settle + nperseg * n_seg
        how = f"{n_seg} periods of the chirp after one to settle, rectangular window, no overlap"
    else:
        window, overlap, settle = "hann", 0.5, 0
        n_seg = n_d
        while _welch_averages(n_seg, nperseg, nperseg // 2, "hann") < n_d:
            n_seg += 1
        n_avg = _welch_averages(n_seg, nperseg, nperseg // 2, "hann")
        n_total = nperseg * (n_seg + 1) // 2
        how = f"{n_seg} Hann segments with 50 % overlap"
    eps = math.sqrt(1 / (2 * worst * n_avg))
    reasons["duration"] = (
        f"{n_total / fs:.4g} s: {LINES_PER_BANDWIDTH} lines in the half-power band "
        f"2ζf = {bw[k_narrow]:.3g} Hz of {f_i[k_narrow]:.4g} Hz give Δf ≤ {df:.3g} Hz, "
        f"segments of {nperseg} samples ({nperseg / fs:.3g} s); {n_d} averages for "
        f"ε = {100 * error:.2g} % at {10 * math.log10(worst):.3g} dB (at least "
        f"{MIN_AVERAGES}): {how}"
    )
    for note in notes:
        warnings.warn(note, stacklevel=2)
    return ExperimentPlan(
        kind=chosen,
        band_hz=(float(f_low), float(f_high)),
        amplitude=float(amplitude),
        fs=float(fs),
        duration=n_total / fs,
        nperseg=int(nperseg),
        window=window,
        overlap=overlap,
        settle=int(settle),
        n_averages=float(n_avg),
        horizon=int(horizon),
        prbs_chip=int(chip) if chosen == "prbs" else 1,
        modes_hz=tuple(float(f) for f in f_all),
        damping=tuple(float(z) for z in z_all),
        of_interest=tuple(bool(b) for b in interest),
        snr_db=tuple(float(s) for s in snr_modes),
        error=float(eps),
        reasons=reasons,
        warnings=tuple(notes),
    )
