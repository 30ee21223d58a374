"""The virtual test rig: one identification experiment on the simulated cantilever.

The chain is the paper's (§3.2, Fig. 6)::

    command u (V) ─► amplifier ×30 ─► exciter patch ─► beam ─► laser sensor ─► DAQ at fs
                                                                  │
        absolute reading = offset + drift + displacement + noise, moving average of 265
        internal samples, read at fs ─► detrending ─► y (µm)

One frozen :class:`Rig` holds every setting of that chain (the DAQ rate, the beam, the
amplifier, the sensor, the noise, the offset and drift, the detrending) and checks them
once, when it is made. It does three things:

* :meth:`Rig.run` runs one experiment and returns the :class:`RigRecord` the DAQ writes
  (its :meth:`RigRecord.to_record` is the :class:`cvib.records.Record` of the measured-data
  path);
* :meth:`Rig.simulate` is the same chain without noise, offset, drift or detrending: the
  averaged sensor reading (µm) of the commands;
* :meth:`Rig.plant` is that noise-free chain, commands → averaged reading, as an exact
  discrete :class:`control.StateSpace` (for the controller chapter's true loop);
* :meth:`Rig.run_closed_loop` closes a discrete controller around the control patch, sample
  by sample, with the amplifier's voltage limit (``voltage_limit_v``) and an optional
  computation delay: a :class:`ClosedLoopRecord`.

How the chain is simulated:

* The DAQ writes ``u[k]`` at ``t_k = k / fs`` and holds it (zero-order hold) until
  ``t_{k+1}``; the amplifier is an ideal gain (:data:`AMPLIFIER_GAIN`), unless a voltage
  limit is set (``voltage_limit_v``: the control patch's voltage is clipped to it).
* The beam is :class:`cvib.sim.beam.CantileverBeam`'s modal model with ``n_modes`` modes,
  simulated *exactly* for the held input (each mode is an exact ZOH second-order section,
  run by :func:`scipy.signal.lfilter`), at rest at ``t = 0``.
* The laser sensor samples internally at about ``sensor_rate_hz`` (assumption
  :data:`SENSOR_RATE_HZ`, made an integer multiple of ``fs``: :attr:`Rig.internal_rate_hz`)
  and outputs the mean of its last ``moving_average`` samples; the DAQ reads that mean at
  ``t_k``. The moving average is applied *analytically*: the sensor's reading at ``t_k`` is
  ``(1/N) Σ_j y(t_k − j / f_r)``, and every ``y(t_k − τ)`` of a held-input linear system is
  a fixed linear combination of the state and input at the preceding DAQ instant, so the
  whole chain input → averaged reading is, mode by mode, one exact rational filter in
  ``z⁻¹`` (see :meth:`Rig.simulate`). Its sensor noise (white, std ``noise_std_um`` per
  internal sample) is averaged exactly too (see :func:`sensor_noise`).
* The reading is absolute (a stand-off ``offset_um`` plus a slow ``drift_um_per_s``), so the
  record is detrended before it is returned.

Examples
--------
>>> import numpy as np
>>> from cvib import signals
>>> from cvib.sim import rig
>>> u = signals.chirp(2.0, 1000.0, f0_hz=0.0, f1_hz=100.0, amplitude=0.1)
>>> rec = rig.Rig(1000.0).run(u, rng=1)
>>> rec.y.shape, rec.fs, rec.settings["moving_average"]
((2000,), 1000.0, 265)
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import control
import numpy as np
import pandas as pd
import scipy.linalg
import scipy.signal

from .. import records
from .._lti import check_delay, simulate
from .._validate import (
    check_choice,
    check_integer,
    check_positive,
    check_real,
    check_rng,
    check_signal,
)
from .beam import CantileverBeam

__all__ = [
    "ALIASING_GAIN",
    "AMPLIFIER_GAIN",
    "DAC_RANGE_V",
    "DRIFT_UM_PER_S",
    "MOVING_AVERAGE",
    "NOISE_STD_UM",
    "OFFSET_UM",
    "SENSOR_RATE_HZ",
    "SENSOR_SPAN_UM",
    "VOLTAGE_LIMIT_V",
    "ClosedLoopRecord",
    "Rig",
    "RigRecord",
    "moving_average_response",
    "sensor_noise",
]
#: Power amplifier gain, V at the patch per V of command (the paper's §3.2: 30; checked
#: against :func:`cvib.book.paper.geometry` by ``tests/test_paper.py``).
AMPLIFIER_GAIN = 30.0
#: Length of the laser sensor's moving average, in internal samples (the paper's §3.2: 265;
#: checked against :func:`cvib.book.paper.geometry` by ``tests/test_paper.py``).
MOVING_AVERAGE = 265
#: Internal sample rate of the laser sensor in Hz. ASSUMPTION: the paper does not give it.
#: 265 samples at the 1 kHz DAQ rate would average over 0.265 s and null every frequency
#: above 3.8 Hz, which the measured 32.8 Hz mode rules out; laser triangulation sensors
#: sample internally at tens of kHz, and at 50 kHz the 265-sample window lasts 5.3 ms
#: (first null at 189 Hz, gain 0.95 at 32.8 Hz).
SENSOR_RATE_HZ = 50_000.0
#: Standard deviation of the sensor's measurement noise per internal sample, µm.
#: ASSUMPTION (typical of a laser triangulation sensor with a range of some mm); the
#: moving average reduces it by √265 ≈ 16 before the DAQ reads it.
NOISE_STD_UM = 1.0
#: Absolute reading of the sensor at rest (its stand-off), µm. ASSUMPTION.
OFFSET_UM = 25_000.0
#: Slow drift of the reading (thermal), µm/s. ASSUMPTION; removed by the detrending.
DRIFT_UM_PER_S = 0.2

#: Largest voltage the amplifier can put on the control patch, V (after the ×30 amplifier,
#: either sign). ASSUMPTION: the paper gives none. A 0.5 mm PZT patch
#: (:data:`cvib.sim.beam.PATCH_THICKNESS`) is driven against its poling up to about
#: 0.4 kV/mm, that is ±200 V; it also keeps a ±10 V DAQ output (±300 V after ×30) inside
#: the amplifier's range. :class:`Rig` applies it only when asked (``voltage_limit_v``).
VOLTAGE_LIMIT_V = 200.0

#: Span of the laser sensor's measuring range, µm, centred on the stand-off
#: :data:`OFFSET_UM`: the DAQ's ADC maps it onto its full scale. ASSUMPTION (a triangulation
#: sensor with a 10 mm range); with ``adc_bits=16`` one step of the reading is 0.15 µm.
SENSOR_SPAN_UM = 10_000.0
#: Full scale of the DAQ's output (DAC), ±V before the amplifier. ASSUMPTION (the common
#: ±10 V); with ``adc_bits=16`` one step of the command is 0.31 mV (9.2 mV at the patch).
DAC_RANGE_V = 10.0

#: Gain of the sensor filter at a simulated mode above which :meth:`Rig.run` and
#: :meth:`Rig.plant` warn that this mode aliases (fs below twice its frequency).
ALIASING_GAIN = 0.05


# ---------------------------------------------------------------------------------------
# Sensor filter
# ---------------------------------------------------------------------------------------


def moving_average_response(
    frequencies_hz: float | np.ndarray,
    *,
    length: int = MOVING_AVERAGE,
    sensor_rate_hz: float = SENSOR_RATE_HZ,
) -> np.ndarray:
    """Complex frequency response of a moving average of ``length`` samples at ``sensor_rate_hz``.

    ``H(f) = (1/N) Σ_{j=0}^{N−1} exp(−i 2π f j / f_r) =
    exp(−iπ f (N−1)/f_r) · sin(π f N / f_r) / (N sin(π f / f_r))``: a gain that falls to zero
    at ``f_r / N`` and a pure delay of ``(N − 1) / (2 f_r)`` s.

    Parameters
    ----------
    frequencies_hz : float or array_like
        Frequencies in Hz.
    length : int, default 265
        Number of averaged samples (>= 1).
    sensor_rate_hz : float, default :data:`SENSOR_RATE_HZ`
        Rate ``f_r`` in Hz at which the average runs.

    Returns
    -------
    numpy.ndarray
        Complex gain, same shape as ``frequencies_hz``.

    Examples
    --------
    >>> h = moving_average_response([32.8, 195.0])
    >>> np.round(np.abs(h), 3).tolist()
    [0.951, 0.032]
    >>> round(float(abs(moving_average_response(1000.0 / 265, sensor_rate_hz=1000.0))), 12)
    0.0
    """
    n = check_integer("length", length, minimum=1)
    fsr = check_positive("sensor_rate_hz", sensor_rate_hz)
    f = np.asarray(frequencies_hz, dtype=float)
    j = np.arange(n)
    phase = np.exp(-2j * np.pi * np.multiply.outer(f, j) / fsr)
    return phase.mean(axis=-1)


# ---------------------------------------------------------------------------------------
# Exact simulation
# ---------------------------------------------------------------------------------------


def _mode_filters(
    omega: float, zeta: float, dt: float, taus: np.ndarray
) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Numerator pieces of one mode, for input gain 1 and output gain 1.

    For the oscillator ``q̈ + 2ζω q̇ + ω² q = v`` with ``v`` held over each step ``dt``,
    return ``(num, den)`` with ``den = [1, −tr Ad, det Ad]`` and ``num`` such that
    ``(1/N) Σ_j q(t_k − τ_j) = (num / den)(z⁻¹) v``.
    """
    wd = omega * np.sqrt(1.0 - zeta**2)
    a = zeta * omega

    def row_and_gamma(s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        e = np.exp(-a * s)
        c, sn = np.cos(wd * s), np.sin(wd * s)
        phi11 = e * (c + a / wd * sn)  # first row of e^{A s}
        phi12 = e * sn / wd
        gamma1 = (1.0 - phi11) / omega**2  # first entry of ∫₀ˢ e^{A r} dr [0, 1]ᵀ
        return phi11, phi12, gamma1

    # Ad, Bd for one full step
    e = np.exp(-a * dt)
    c, sn = np.cos(wd * dt), np.sin(wd * dt)
    a11 = e * (c + a / wd * sn)
    a12 = e * sn / wd
    a21 = -(omega**2) * e * sn / wd
    a22 = e * (c - a / wd * sn)
    b1 = (1.0 - a11) / omega**2
    b2 = a12
    tr, det = a11 + a22, a11 * a22 - a12 * a21

    # τ = p·dt − σ with p = ceil(τ/dt), σ in [0, dt): q(t_k − τ) = row(σ)·x_{k−p} + γ(σ)·v_{k−p}
    p = np.ceil(taus / dt - 1e-12).astype(np.int64)
    sigma = np.clip(p * dt - taus, 0.0, None)
    phi11, phi12, gamma1 = row_and_gamma(sigma)
    n_avg = taus.size
    pmax = int(p.max())
    F1 = np.bincount(p, weights=phi11, minlength=pmax + 1) / n_avg
    F2 = np.bincount(p, weights=phi12, minlength=pmax + 1) / n_avg
    G = np.bincount(p, weights=gamma1, minlength=pmax + 1) / n_avg
    # F (zI − Ad)⁻¹ Bd = (α z + β) / (z² − tr z + det)
    alpha = F1 * b1 + F2 * b2
    beta = F1 * (a12 * b2 - a22 * b1) + F2 * (a21 * b1 - a11 * b2)
    num = np.zeros(pmax + 3)
    idx = np.arange(pmax + 1)
    np.add.at(num, idx, G)
    np.add.at(num, idx + 1, alpha - G * tr)
    np.add.at(num, idx + 2, beta + G * det)
    return num, np.array([1.0, -tr, det]), tr, det


def sensor_noise(
    n: int,
    *,
    std: float,
    moving_average: int,
    oversampling: int,
    rng: np.random.Generator | int,
) -> np.ndarray:
    """Moving average of white sensor noise, read every ``oversampling`` internal samples.

    Exact without generating every internal sample: with ``N = q·M + r``
    (``M = oversampling``), each DAQ interval contributes two independent Gaussian partial
    sums (of its ``r`` latest and its ``M − r`` earlier internal samples), and the average
    seen at ``t_k`` is ``(1/N)`` times the sum of the last ``q`` whole intervals plus the
    ``r``-sample part of the one before. Successive readings are therefore correlated when
    ``N > M``, exactly as in the sensor.

    Parameters
    ----------
    n : int
        Number of DAQ samples (>= 0).
    std : float
        Noise standard deviation per internal sample (µm, >= 0).
    moving_average : int
        ``N``, the number of internal samples averaged (>= 1).
    oversampling : int
        ``M``, internal samples per DAQ sample (>= 1).
    rng : numpy.random.Generator or int
        Source of the noise (a Generator, or a non-negative int seed).

    Returns
    -------
    numpy.ndarray
        Shape ``(n,)``, µm; each value has standard deviation ``std / √N``.

    Raises
    ------
    TypeError
        For non-integer `n`, `moving_average` or `oversampling`, a non-number `std`, or an
        `rng` that is neither a Generator nor an int.
    ValueError
        For a negative `n`, `std` or seed, or `moving_average` or `oversampling` below 1.

    Examples
    --------
    >>> e = sensor_noise(100_000, std=1.0, moving_average=265, oversampling=50, rng=0)
    >>> round(float(e.std() * 265**0.5), 2)  # std / √N per reading
    1.0
    >>> sensor_noise(4, std=1.0, moving_average=265, oversampling=0, rng=0)
    Traceback (most recent call last):
    ...
    ValueError: oversampling must be >= 1, got 0
    """
    n = check_integer("n", n, minimum=0)
    std = check_positive("std", std, strict=False)
    moving_average = check_integer("moving_average", moving_average, minimum=1)
    oversampling = check_integer("oversampling", oversampling, minimum=1)
    rng = check_rng("rng", rng)
    q, r = divmod(moving_average, oversampling)
    m_rest = oversampling - r
    n_int = n + q  # intervals k − q … k, back to before the record starts
    part_r = np.sqrt(r) * std * rng.standard_normal(n_int) if r else np.zeros(n_int)
    part_rest = np.sqrt(m_rest) * std * rng.standard_normal(n_int)
    whole = part_r + part_rest
    # sum of the q whole intervals k−q+1 … k, and the r-part of interval k−q
    csum = np.concatenate(([0.0], np.cumsum(whole)))
    idx = np.arange(n) + q  # index of interval k in the extended arrays
    total = csum[idx + 1] - csum[idx + 1 - q] + part_r[idx - q]
    return total / moving_average


# ---------------------------------------------------------------------------------------
# The record of one run
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RigRecord:
    """One experiment on the virtual rig: command, measured response, rate, every setting.

    What :meth:`Rig.run` returns. Its signals are 1-D (one exciter command, one sensor) and
    it keeps what a real experiment cannot give: the noise-free response ``y_true`` and the
    absolute reading ``y_raw``. :meth:`to_record` turns it into the
    :class:`cvib.records.Record` (2-D ``u`` and ``y``, sample time ``dt``) that the
    measured-data path takes, as if the run had been measured and loaded with
    :func:`cvib.load_record`.

    Attributes
    ----------
    t : numpy.ndarray
        Sample times in s, ``t_k = k / fs``.
    u : numpy.ndarray
        Command in V, *before* the ×30 amplifier (the exciter channel).
    y : numpy.ndarray
        Sensor displacement in µm after the moving average, sampling at ``fs`` and
        detrending.
    fs : float
        Sample rate in Hz.
    settings : dict
        Every setting and seed that made the record (JSON-serialisable).
    y_true : numpy.ndarray or None
        The same output without sensor noise (and without disturbance), detrended the same
        way, µm: the truth the identification is scored against.
    y_raw : numpy.ndarray or None
        The absolute sensor reading before detrending (offset, drift, noise included), µm.
    u_control : numpy.ndarray or None
        Command of the control patch in V before the amplifier, if one was applied.

    Examples
    --------
    >>> import numpy as np
    >>> from cvib.sim.rig import Rig
    >>> rec = Rig(1000.0).run(np.sin(2 * np.pi * 10.0 * np.arange(500) / 1000.0), rng=0)
    >>> rec
    RigRecord(500 samples at fs = 1000 Hz, 0.5 s; u (V), y (µm), y_true, y_raw)
    >>> rec.to_record().u.shape
    (500, 1)
    """

    t: np.ndarray
    u: np.ndarray
    y: np.ndarray
    fs: float
    settings: dict[str, Any] = field(default_factory=dict)
    y_true: np.ndarray | None = None
    y_raw: np.ndarray | None = None
    u_control: np.ndarray | None = None

    def __post_init__(self) -> None:
        fs = check_positive("fs", self.fs)
        object.__setattr__(self, "fs", fs)
        n = None
        for name in ("t", "u", "y", "y_true", "y_raw", "u_control"):
            value = getattr(self, name)
            if value is None:
                continue
            arr = check_signal(name, value)
            if n is None:
                n = arr.size
            elif arr.size != n:
                raise ValueError(f"{name} must have {n} samples like t, got {arr.size}")
            object.__setattr__(self, name, arr)

    @property
    def dt(self) -> float:
        """Sample time ``1 / fs`` in s."""
        return 1.0 / self.fs

    def __len__(self) -> int:
        return int(self.t.size)

    def __repr__(self) -> str:
        names = ("u_control", "y_true", "y_raw")
        extra = [name for name in names if getattr(self, name) is not None]
        signals = ", ".join(["u (V)", "y (µm)", *extra])
        return (
            f"{type(self).__name__}({len(self)} samples at fs = {self.fs:g} Hz, "
            f"{len(self) / self.fs:g} s; {signals})"
        )

    def to_record(self) -> records.Record:
        """The run as a measured record: the :class:`cvib.records.Record` of the core.

        The measured-data path (:func:`cvib.book.own_data.analyse`, :func:`cvib.n4sid` on
        ``record.u`` and ``record.y``, :meth:`cvib.records.Record.split`, …) takes its
        inputs and outputs as columns and its time base as the sample time ``dt``; this
        gives them, and keeps only what a real experiment would have measured.

        Returns
        -------
        cvib.records.Record
            ``t`` the same sample times (s); ``dt = 1 / fs`` (s); ``u`` of shape ``(N, 1)``,
            the exciter command in V *before* the ×30 amplifier (channel ``"u"``), or of
            shape ``(N, 2)`` with the control-patch command (channel ``"u_control"``, V
            before the amplifier) as the second column when the run drove that patch (the
            response depends on both); ``y`` of shape ``(N, 1)``, the detrended sensor
            reading in µm (channel ``"y"``); :attr:`~cvib.records.Record.units` saying so;
            :attr:`~cvib.records.Record.metadata` ``{"settings": …}``, a copy of
            :attr:`settings`; one line of :attr:`~cvib.records.Record.history`. The rig's
            truths ``y_true`` and ``y_raw`` are not carried over (no measurement has them):
            score an identification against them on the rig's record itself.

        Raises
        ------
        ValueError
            A record the core refuses: fewer than 2 samples, or times not spaced by
            ``1 / fs`` (a hand-made record; :meth:`Rig.run` gives ``t_k = k / fs``).

        Examples
        --------
        >>> import numpy as np
        >>> from cvib.sim.rig import Rig
        >>> rig_rec = Rig(1000.0).run(np.ones(200), rng=0)
        >>> rec = rig_rec.to_record()
        >>> rec.u.shape, rec.y.shape, rec.dt == 1 / rig_rec.fs, rec.units["y"]
        ((200, 1), (200, 1), True, 'µm')
        >>> bool(np.array_equal(rec.y[:, 0], rig_rec.y)), rec.metadata["settings"]["seed"]
        (True, 0)
        """
        columns = [self.u] if self.u_control is None else [self.u, self.u_control]
        inputs = ("u", "u_control")[: len(columns)]
        return records.Record(
            t=self.t,
            u=np.column_stack(columns),
            y=self.y[:, None],
            dt=self.dt,
            input_names=inputs,
            output_names=("y",),
            units={name: "V" for name in inputs} | {"y": "µm"},
            history=(f"from the virtual rig at fs = {self.fs:g} Hz (RigRecord.to_record)",),
            metadata={"settings": copy.deepcopy(self.settings)},
        )

    def to_frame(self) -> pd.DataFrame:
        """The samples as a DataFrame: ``t_s, u_V, y_um`` (+ ``y_true_um, y_raw_um, …``)."""
        data = {"t_s": self.t, "u_V": self.u, "y_um": self.y}
        if self.u_control is not None:
            data["u_control_V"] = self.u_control
        if self.y_true is not None:
            data["y_true_um"] = self.y_true
        if self.y_raw is not None:
            data["y_raw_um"] = self.y_raw
        return pd.DataFrame(data)

    def save(self, path: str | Path) -> Path:
        """Save as ``<path>.npz`` (the arrays) and ``<path>.json`` (fs and the settings).

        Parameters
        ----------
        path : str or pathlib.Path
            File name with or without the ``.npz`` suffix, relative to the current
            directory unless absolute (as :func:`numpy.save`); its folder is created if
            needed. cvib never chooses a folder for you.

        Returns
        -------
        pathlib.Path
            The ``.npz`` file written.
        """
        path = _resolve(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays = {
            name: getattr(self, name)
            for name in ("t", "u", "y", "y_true", "y_raw", "u_control")
            if getattr(self, name) is not None
        }
        np.savez_compressed(path, **arrays)
        meta = {"fs": self.fs, "n_samples": len(self), "settings": self.settings}
        path.with_suffix(".json").write_text(
            json.dumps(meta, indent=2, sort_keys=True) + "\n", encoding="utf-8"
        )
        return path

    @classmethod
    def load(cls, path: str | Path) -> RigRecord:
        """Read a record written by :meth:`save` (``.npz`` plus its ``.json`` sidecar).

        Parameters
        ----------
        path : str or pathlib.Path
            The ``.npz`` file (the suffix may be left out), relative to the current
            directory unless absolute.

        Returns
        -------
        RigRecord
            The record as saved.

        Examples
        --------
        >>> import tempfile
        >>> from pathlib import Path
        >>> rec = RigRecord(t=[0.0, 0.5], u=[1.0, -1.0], y=[0.1, 0.2], fs=2.0, settings={"k": 1})
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     path = rec.save(Path(tmp) / "demo")
        ...     back = RigRecord.load(path)
        >>> path.name, back.y.tolist(), back.settings
        ('demo.npz', [0.1, 0.2], {'k': 1})
        """
        path = _resolve(path)
        meta = json.loads(path.with_suffix(".json").read_text(encoding="utf-8"))
        with np.load(path) as data:
            arrays = {name: data[name] for name in data.files}
        return cls(fs=meta["fs"], settings=meta["settings"], **arrays)


def _resolve(path: str | Path) -> Path:
    path = Path(path)
    if path.suffix != ".npz":
        path = path.with_name(path.name + ".npz")
    return path


# ---------------------------------------------------------------------------------------
# The rig
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Rig:
    """The virtual test rig: DAQ, amplifier, beam and laser sensor, with all their settings.

    Made once, checked once; then :meth:`run` is one experiment (a :class:`RigRecord`),
    :meth:`simulate` the noise-free averaged reading of the same chain and :meth:`plant` its
    exact sampled model. Every default is the paper's value or a named assumption of this
    module.

    Parameters
    ----------
    fs : float
        DAQ sample rate in Hz (> 0): commands are written and readings taken at ``fs``.
    beam : CantileverBeam, default ``CantileverBeam()``
        The rig's beam.
    n_modes : int, default 3
        Modes simulated (>= 1).
    amplifier_gain : float, default :data:`AMPLIFIER_GAIN`
        Power amplifier gain (V/V, > 0) for both patches.
    moving_average : int, default :data:`MOVING_AVERAGE`
        Length of the sensor's moving average in internal samples (>= 1; 1 switches it off:
        the reading is then the instantaneous displacement at ``t_k``).
    sensor_rate_hz : float, default :data:`SENSOR_RATE_HZ`
        Requested internal rate of the sensor in Hz (> 0); it runs at the nearest integer
        multiple of ``fs``, :attr:`internal_rate_hz`, so that every DAQ sample sees the
        same window.
    noise_std_um : float, default :data:`NOISE_STD_UM`
        Sensor noise per *internal* sample, µm (white, >= 0). After the moving average the
        noise in ``y`` has std ``noise_std_um / √moving_average`` (stored in the record's
        settings as ``noise_std_delivered_um``).
    offset_um : float, default :data:`OFFSET_UM`
        Absolute reading at rest, µm.
    drift_um_per_s : float, default :data:`DRIFT_UM_PER_S`
        Linear drift of the reading, µm/s.
    detrend : {"linear", "constant", "none"}, default "linear"
        What is removed from the absolute reading (:func:`scipy.signal.detrend`): a fitted
        line, the mean, or nothing.
    disturbance_std_v : float, default 0
        Standard deviation (V, at the exciter patch, *after* the amplifier, >= 0) of an
        unmeasured white voltage added to the exciter's drive in :meth:`run`: a process
        disturbance that the record's ``u`` does not show.
    anti_alias_hz : float or None, default None
        Cutoff (−3 dB, Hz, > 0) of an analog Butterworth anti-alias filter between the
        sensor's analog output and the DAQ (None: no filter). Modelled exactly in
        :meth:`plant` and :meth:`run_closed_loop` (its states join the beam's); :meth:`run`
        and :meth:`simulate` do not model it and raise.
    anti_alias_order : int, default 2
        Order of that filter (>= 1).
    adc_bits : int or None, default None
        Resolution of the DAQ's converters (>= 2 bits): the absolute reading is rounded to
        the ADC's steps over the sensor's range (:data:`SENSOR_SPAN_UM` around
        ``offset_um``, clipped at its ends) and the commands to the DAC's over
        ``±DAC_RANGE_V``, in :meth:`run` and :meth:`run_closed_loop`. None: ideal
        converters (the book's identification records); 16 is a common DAQ's.
    voltage_limit_v : float or None, default None
        Saturation of the control patch's amplifier: the voltage at the control patch
        (V, *after* the amplifier, > 0) is clipped to ``±voltage_limit_v`` in :meth:`run`,
        :meth:`simulate` and :meth:`run_closed_loop` (None: an ideal, unlimited amplifier;
        :data:`VOLTAGE_LIMIT_V` is the book's assumption). The exciter's drive, which stands
        for the disturbance, is not limited. :meth:`plant` is the linear chain and ignores
        the limit.

    Raises
    ------
    TypeError
        For a `beam` that is not a :class:`~cvib.sim.beam.CantileverBeam`, a non-integer
        `n_modes` or `moving_average`, or a non-number among the other settings.
    ValueError
        For a setting out of its range (named in the message), or more modes than the
        beam resolves.

    Examples
    --------
    >>> import numpy as np
    >>> bench = Rig(1000.0)
    >>> bench.internal_rate_hz, bench.oversampling, Rig(300.0).internal_rate_hz
    (50000.0, 50, 50100.0)
    >>> u = np.sin(2 * np.pi * 10.0 * np.arange(1000) / 1000.0)  # 10 Hz, 1 V before ×30
    >>> rec = bench.run(u, rng=0)
    >>> noise = rec.y - rec.y_true  # the sensor noise after the moving average, µm
    >>> bool(0.03 < noise.std() < 0.09)  # about NOISE_STD_UM / √265 = 0.061 µm
    True
    >>> Rig(1000.0, noise_std_um=-1.0)
    Traceback (most recent call last):
    ...
    ValueError: noise_std_um must be >= 0, got -1
    """

    fs: float
    beam: CantileverBeam = field(default_factory=CantileverBeam)
    n_modes: int = 3
    amplifier_gain: float = AMPLIFIER_GAIN
    moving_average: int = MOVING_AVERAGE
    sensor_rate_hz: float = SENSOR_RATE_HZ
    noise_std_um: float = NOISE_STD_UM
    offset_um: float = OFFSET_UM
    drift_um_per_s: float = DRIFT_UM_PER_S
    detrend: str = "linear"
    disturbance_std_v: float = 0.0
    voltage_limit_v: float | None = None
    anti_alias_hz: float | None = None
    anti_alias_order: int = 2
    adc_bits: int | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.beam, CantileverBeam):
            raise TypeError(f"beam must be a CantileverBeam, got {type(self.beam).__name__}")
        checked = {
            "fs": check_positive("fs", self.fs),
            "n_modes": check_integer("n_modes", self.n_modes, minimum=1),
            "amplifier_gain": check_positive("amplifier_gain", self.amplifier_gain),
            "moving_average": check_integer("moving_average", self.moving_average, minimum=1),
            "sensor_rate_hz": check_positive("sensor_rate_hz", self.sensor_rate_hz),
            "noise_std_um": check_positive("noise_std_um", self.noise_std_um, strict=False),
            "offset_um": check_real("offset_um", self.offset_um),
            "drift_um_per_s": check_real("drift_um_per_s", self.drift_um_per_s),
            "detrend": check_choice("detrend", self.detrend, ("linear", "constant", "none")),
            "disturbance_std_v": check_positive(
                "disturbance_std_v", self.disturbance_std_v, strict=False
            ),
        }
        checked["anti_alias_order"] = check_integer(
            "anti_alias_order", self.anti_alias_order, minimum=1
        )
        if self.anti_alias_hz is not None:
            checked["anti_alias_hz"] = check_positive("anti_alias_hz", self.anti_alias_hz)
        if self.voltage_limit_v is not None:
            checked["voltage_limit_v"] = check_positive("voltage_limit_v", self.voltage_limit_v)
        if self.adc_bits is not None:
            checked["adc_bits"] = check_integer("adc_bits", self.adc_bits, minimum=2)
        for name, value in checked.items():
            object.__setattr__(self, name, value)
        self.beam.natural_frequencies(self.n_modes)  # the beam's own check of n_modes

    @property
    def oversampling(self) -> int:
        """Internal sensor samples per DAQ sample, ``M = round(sensor_rate_hz / fs)`` (>= 1)."""
        return max(1, round(self.sensor_rate_hz / self.fs))

    @property
    def internal_rate_hz(self) -> float:
        """Internal sensor rate actually used, ``M · fs`` in Hz (:attr:`oversampling`)."""
        return self.oversampling * self.fs

    # --- the noise-free chain -----------------------------------------------------------

    def _commands(
        self, u: Any, u_control: Any
    ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
        """Checked commands and the patch voltages they drive, shape ``(n, 2)``, V."""
        u = check_signal("u", u)
        drive = np.zeros((u.size, 2))
        drive[:, 0] = self.amplifier_gain * self._dac(u)
        if u_control is not None:
            u_control = check_signal("u_control", u_control)
            if u_control.size != u.size:
                raise ValueError(
                    f"u_control must have {u.size} samples like u, got {u_control.size}"
                )
            drive[:, 1] = self._limit(self.amplifier_gain * self._dac(u_control))
        return u, u_control, drive

    def _adc(self, reading: np.ndarray) -> np.ndarray:
        """The absolute reading (µm) as the ADC returns it (``adc_bits``; unchanged if None)."""
        if self.adc_bits is None:
            return reading
        lo = self.offset_um - 0.5 * SENSOR_SPAN_UM
        return lo + _quantise(reading - lo, SENSOR_SPAN_UM, self.adc_bits)

    def _dac(self, command: np.ndarray) -> np.ndarray:
        """The command (V before the amplifier) as the DAC writes it (``adc_bits``)."""
        if self.adc_bits is None:
            return command
        span = 2.0 * DAC_RANGE_V
        return _quantise(command + DAC_RANGE_V, span, self.adc_bits) - DAC_RANGE_V

    def _limit(self, v: np.ndarray) -> np.ndarray:
        """Control-patch voltage ``v`` (V after the amplifier) clipped to the voltage limit."""
        if self.voltage_limit_v is None:
            return v
        return np.clip(v, -self.voltage_limit_v, self.voltage_limit_v)

    def _reading(self, v: np.ndarray) -> np.ndarray:
        """Averaged sensor reading (µm) of held patch voltages ``v`` (V), shape ``(n, m)``."""
        if self.anti_alias_hz is not None:  # the exact chain with the filter's states
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)  # warned by the caller
                plant = self.plant()
            cmd = np.zeros((v.shape[0], 2))
            cmd[:, : v.shape[1]] = v / self.amplifier_gain
            return simulate(plant, cmd)[:, 0]
        mm = self.beam.modal_model(self.n_modes)
        taus = np.arange(self.moving_average) / self.internal_rate_hz
        # modal forces, one column per mode, scaled by the output gain (a single BLAS call)
        drive = v @ (mm.input_gains[:, : v.shape[1]] * mm.output_gains[:, None]).T
        drive = np.asfortranarray(drive)
        y = np.zeros(v.shape[0])
        for k in range(self.n_modes):
            num, den, _, _ = _mode_filters(
                float(mm.omegas[k]), float(mm.damping_ratios[k]), 1.0 / self.fs, taus
            )
            y += scipy.signal.lfilter(num, den, drive[:, k])
        return y

    def simulate(self, u: np.ndarray, u_control: np.ndarray | None = None) -> np.ndarray:
        """Noise-free averaged sensor reading (µm) of the held commands ``u`` (and ``u_control``).

        The chain of :meth:`run` without noise, offset, drift, disturbance or detrending.
        Exact for commands held over each sample interval (ZOH) and a beam at rest at
        ``t = 0``: each mode is an exact ZOH second-order section run by
        :func:`scipy.signal.lfilter`. With ``moving_average = N > 1`` the output at ``t_k``
        is the sensor's mean ``(1/N) Σ_{j<N} y(t_k − j / f_r)`` of the continuous
        displacement (``f_r`` = :attr:`internal_rate_hz`), which for a held input is again,
        mode by mode, one exact rational filter in ``z⁻¹``.

        Parameters
        ----------
        u : array_like
            Exciter command in V *before* the amplifier, one value per DAQ sample.
        u_control : array_like, optional
            Control-patch command in V before the amplifier (same length as ``u``).

        Returns
        -------
        numpy.ndarray
            Shape ``(n,)``, the averaged displacement at the sensor in µm.

        Examples
        --------
        A held step of 1 V settles at the static deflection of the modal model ×30:

        >>> import numpy as np
        >>> bench = Rig(1000.0, moving_average=1)
        >>> y = bench.simulate(np.ones(20_000))
        >>> static = float(bench.beam.state_space(3).dcgain()[0, 0]) * 30.0
        >>> bool(abs(y[-2000:].mean() / static - 1) < 1e-3)
        True
        """
        _, _, drive = self._commands(u, u_control)
        return self._reading(drive)

    def _warn_aliasing(self, f_modes: np.ndarray, *, stacklevel: int) -> None:
        """Warn for each mode above ``fs / 2`` that the sensor's average passes (gain > 5 %)."""
        fs = self.fs
        gains = np.abs(
            moving_average_response(
                f_modes, length=self.moving_average, sensor_rate_hz=self.internal_rate_hz
            )
        )
        for f_k, g_k in zip(f_modes, gains, strict=True):
            if fs < 2 * f_k and g_k > ALIASING_GAIN:
                warnings.warn(
                    f"fs = {fs:g} Hz is below twice the {f_k:.1f} Hz mode, which the sensor's "
                    f"moving average passes with gain {g_k:.2g}: it aliases to "
                    f"{abs(f_k - fs * round(f_k / fs)):.1f} Hz in the record",
                    stacklevel=stacklevel + 1,
                )

    def _continuous_chain(self) -> control.StateSpace:
        """The beam's modal model, followed by the analog anti-alias filter if there is one."""
        cont = self.beam.state_space(self.n_modes)
        if self.anti_alias_hz is None:
            return cont
        z, p, k = scipy.signal.butter(
            self.anti_alias_order, 2 * np.pi * self.anti_alias_hz, analog=True, output="zpk"
        )
        Af, Bf, Cf, Df = scipy.signal.zpk2ss(z, p, k)
        A, B, C = (np.asarray(x) for x in (cont.A, cont.B, cont.C))
        n, nf = A.shape[0], Af.shape[0]
        Aa = np.block([[A, np.zeros((n, nf))], [Bf @ C, Af]])
        Ba = np.vstack([B, np.zeros((nf, B.shape[1]))])
        Ca = np.hstack([Df @ C, Cf])
        return control.ss(
            Aa,
            Ba,
            Ca,
            np.zeros((1, B.shape[1])),
            inputs=list(cont.input_labels),
            outputs=list(cont.output_labels),
            states=[*cont.state_labels, *(f"aaf{i}" for i in range(nf))],
        )

    def plant(self) -> control.StateSpace:
        """Exact discrete model of the rig: both commands (V) → averaged sensor reading (µm).

        The chain of :meth:`run` without noise, offset, drift or detrending: command
        ``u[k]`` held over ``[t_k, t_{k+1})`` (ZOH), ×``amplifier_gain``, the beam's
        continuous modal model :meth:`CantileverBeam.state_space` with ``n_modes`` modes,
        and the sensor's reading at ``t_k``, the mean ``(1/N) Σ_{j<N} y(t_k − τ_j)`` with
        ``τ_j = j / f_r`` (``f_r`` = :attr:`internal_rate_hz`). Write ``τ_j = p_j·dt − σ_j``
        with the lag ``p_j = ⌈τ_j / dt⌉`` and ``0 <= σ_j < dt``; then
        ``y(t_k − τ_j) = C e^{Aσ_j} x[k − p_j] + C Γ(σ_j) v[k − p_j]`` with
        ``Γ(σ) = ∫₀^σ e^{As} ds B``, so the reading is a fixed linear map of the last
        ``h + 1`` states and inputs, ``h = max p_j``. Keeping those in the state makes the
        model exact.

        State (length ``n·(h + 1) + m·h``, ``n = 2·n_modes``, ``m = 2``)::

            [x[k], x[k−1], …, x[k−h], v[k−1], …, v[k−h]]

        ``x`` the modal state of :meth:`CantileverBeam.state_space` (``q_i`` in m·√kg,
        ``q̇_i`` in m·√kg/s), ``v = amplifier_gain · u`` the two patch voltages in V *after*
        the amplifier. With the defaults at 200 Hz, ``h = 2`` (the 5.3 ms window reaches
        back two samples) and the model has 22 states; the state grows with the window's
        length in DAQ samples (54 states at 1 kHz). With ``moving_average=1`` it is
        ``amplifier_gain`` × the ZOH discretisation of :meth:`CantileverBeam.state_space`.
        With an analog anti-alias filter (``anti_alias_hz``) the filter's states follow
        the beam's in ``x``: the filter acts on the sensor's analog output, and as both are
        linear the mean of the filtered displacement is the filtered mean, so the model
        stays exact.

        Returns
        -------
        control.StateSpace
            Discrete, ``dt = 1 / fs``. Inputs ``["exciter_cmd", "control_cmd"]``: the
            commands of the exciter and the control patch in V *before* the ×30 amplifier.
            Output ``["y_um"]``: the averaged sensor reading in µm. ``D = 0``: the window
            ends at ``t_k``, before the command ``u[k]`` has moved the beam.

        Warns
        -----
        UserWarning
            As :meth:`run`: for each mode above ``fs / 2`` that the sensor's moving average
            passes with gain above :data:`ALIASING_GAIN`.

        Notes
        -----
        The model is exact for zero-order-held inputs, which is what the rig's DAQ writes:
        on the same commands it reproduces :meth:`simulate` to rounding. It is *not* an
        anti-aliased model: modes above ``fs / 2`` stay in it, folded to
        ``|f_k − fs·round(f_k / fs)|`` and attenuated only by the moving average (at 200 Hz
        the 205 Hz mode appears at 5.5 Hz, its gain scaled by 0.08). That is the true loop
        a controller sampled at ``fs`` sees, spill-over included.

        Examples
        --------
        >>> import warnings
        >>> with warnings.catch_warnings():
        ...     warnings.simplefilter("ignore", UserWarning)  # the 205 Hz mode aliases
        ...     plant = Rig(200.0).plant()
        >>> plant.nstates, plant.input_labels, plant.output_labels, plant.dt
        (22, ['exciter_cmd', 'control_cmd'], ['y_um'], 0.005)
        """
        beam, n_avg = self.beam, self.moving_average
        cont = self._continuous_chain()
        self._warn_aliasing(beam.natural_frequencies(self.n_modes), stacklevel=2)

        A, B, C = (np.asarray(x) for x in (cont.A, cont.B, cont.C))
        n, m = B.shape
        dt = 1.0 / self.fs
        taus = np.arange(n_avg) / self.internal_rate_hz
        lag = np.ceil(taus / dt - 1e-12).astype(int)  # y(t_k − τ) uses x[k − lag], v[k − lag]
        sigma = np.clip(lag * dt - taus, 0.0, None)
        big = np.zeros((n + m, n + m))
        big[:n, :n], big[:n, n:] = A, B
        h = int(lag.max())
        F = np.zeros((h + 1, 1, n))  # output map of x[k − p]
        G = np.zeros((h + 1, 1, m))  # output map of v[k − p]
        for p_, s_ in zip(lag, sigma, strict=True):
            E = scipy.linalg.expm(big * s_)
            F[p_] += C @ E[:n, :n] / n_avg
            G[p_] += C @ E[:n, n:] / n_avg
        E = scipy.linalg.expm(big * dt)  # [[Ad, Bd], [0, I]]
        size = n * (h + 1) + m * h
        Aa, Ba, Ca = np.zeros((size, size)), np.zeros((size, m)), np.zeros((1, size))
        Aa[:n, :n], Ba[:n] = E[:n, :n], E[:n, n:]
        o = n * (h + 1)  # first past-input state
        for i in range(1, h + 1):
            Aa[i * n : (i + 1) * n, (i - 1) * n : i * n] = np.eye(n)
            Ca[:, i * n : (i + 1) * n] = F[i]
            Ca[:, o + (i - 1) * m : o + i * m] = G[i]
        Ca[:, :n] = F[0]
        if h > 0:
            Ba[o : o + m] = np.eye(m)
            for i in range(1, h):
                Aa[o + i * m : o + (i + 1) * m, o + (i - 1) * m : o + i * m] = np.eye(m)
        x_names = list(cont.state_labels)
        v_names = list(cont.input_labels)
        states = [*x_names]
        states += [f"{s}[k-{i}]" for i in range(1, h + 1) for s in x_names]
        states += [f"{s}[k-{i}]" for i in range(1, h + 1) for s in v_names]
        gain = self.amplifier_gain
        return control.ss(
            Aa,
            gain * Ba,
            Ca,
            gain * G[0],
            dt,
            inputs=["exciter_cmd", "control_cmd"],
            outputs=["y_um"],
            states=states,
            name="sampled_plant",
        )

    # --- the experiment -----------------------------------------------------------------

    def run(
        self,
        u: np.ndarray,
        *,
        u_control: np.ndarray | None = None,
        excitation: dict[str, Any] | None = None,
        rng: np.random.Generator | int | None = None,
    ) -> RigRecord:
        """Run one experiment on the rig and return what the DAQ records.

        Parameters
        ----------
        u : array_like
            Exciter command in V *before* the amplifier, one value per DAQ sample (held).
        u_control : array_like, optional
            Control-patch command in V before the amplifier (same length as ``u``).
        excitation : dict, optional
            Description of how ``u`` was made (e.g. ``{"kind": "chirp", "f0": 0,
            "f1": 100}``), copied into the settings as ``"excitation"``.
        rng : numpy.random.Generator or int or None
            Source of the sensor noise and the disturbance. An int seed, or a Generator (its
            state is recorded), or ``None`` (fresh entropy, recorded as a seed).

        Returns
        -------
        RigRecord
            ``t, u, y, fs, settings`` plus ``y_true`` (noise- and disturbance-free),
            ``y_raw`` (absolute reading) and ``u_control``.

        Warns
        -----
        UserWarning
            For each simulated mode above ``fs / 2`` that the sensor's moving average does
            not attenuate below :data:`ALIASING_GAIN` (it aliases into the record). With the
            defaults this is silent at 1 kHz (the 575 Hz third mode is passed with gain
            0.016) and warns at 200 Hz (the 205 Hz mode, gain 0.08).

        Examples
        --------
        >>> import numpy as np
        >>> u = np.sin(2 * np.pi * 10.0 * np.arange(1000) / 1000.0)  # 10 Hz, 1 V before ×30
        >>> rec = Rig(1000.0).run(u, excitation={"kind": "sine", "f_hz": 10.0}, rng=0)
        >>> len(rec), rec.settings["amplifier_gain"], rec.settings["seed"]
        (1000, 30.0, 0)
        >>> rec.settings["excitation"]
        {'kind': 'sine', 'f_hz': 10.0}
        """
        u, u_control, drive = self._commands(u, u_control)
        gen, rng_note = _rng_and_note(rng)
        fs, n_avg = self.fs, self.moving_average
        f_modes = self.beam.natural_frequencies(self.n_modes)
        self._warn_aliasing(f_modes, stacklevel=2)

        n = u.size
        t = np.arange(n) / fs
        y_clean = self._reading(drive)
        y_dist = np.zeros(n)
        if self.disturbance_std_v > 0:
            w = self.disturbance_std_v * gen.standard_normal(n)
            y_dist = self._reading(w[:, None])
        noise = np.zeros(n)
        if self.noise_std_um > 0:
            noise = sensor_noise(
                n,
                std=self.noise_std_um,
                moving_average=n_avg,
                oversampling=self.oversampling,
                rng=gen,
            )
        trend = self.offset_um + self.drift_um_per_s * t
        y_raw = self._adc(trend + y_clean + y_dist + noise)

        def _detrend(x: np.ndarray) -> np.ndarray:
            if self.detrend == "none" or n < 2:
                return x.copy()
            return scipy.signal.detrend(x, type=self.detrend)

        settings = {
            "fs_hz": fs,
            "n_samples": int(n),
            "duration_s": n / fs,
            "amplifier_gain": self.amplifier_gain,
            "n_modes": self.n_modes,
            "moving_average": n_avg,
            "sensor_rate_hz": self.internal_rate_hz,
            "noise_std_um": self.noise_std_um,
            "noise_std_delivered_um": float(self.noise_std_um / np.sqrt(n_avg)),
            "offset_um": self.offset_um,
            "drift_um_per_s": self.drift_um_per_s,
            "detrend": self.detrend,
            "disturbance_std_v": self.disturbance_std_v,
            **({"adc_bits": self.adc_bits} if self.adc_bits is not None else {}),
            **(
                {"anti_alias_hz": self.anti_alias_hz, "anti_alias_order": self.anti_alias_order}
                if self.anti_alias_hz is not None
                else {}
            ),
            **(
                {"voltage_limit_v": self.voltage_limit_v}
                if self.voltage_limit_v is not None
                else {}
            ),
            "control_input": u_control is not None,
            "excitation": (
                json.loads(json.dumps(dict(excitation), default=_to_json)) if excitation else None
            ),
            "beam": _beam_settings(self.beam),
            "natural_frequencies_hz": [round(float(f), 6) for f in f_modes],
            **rng_note,
        }
        return RigRecord(
            t=t,
            u=u,
            y=_detrend(y_raw),
            fs=fs,
            settings=settings,
            y_true=_detrend(trend + y_clean),
            y_raw=y_raw,
            u_control=u_control,
        )

    # --- the closed loop ----------------------------------------------------------------

    def run_closed_loop(
        self,
        controller: Any,
        u: np.ndarray,
        *,
        delay_samples: int | None = None,
        reading: str = "raw",
        rng: np.random.Generator | int | None = None,
    ) -> ClosedLoopRecord:
        """Close a discrete controller around the control patch and run it, sample by sample.

        The loop of a real-time controller on the rig: at ``t_k`` the DAQ reads the
        sensor (µm: the averaged displacement with the sensor noise, through the
        anti-alias filter if there is one; by default the **raw** reading, the stand-off
        ``offset_um`` and the drift included, through the ADC with ``adc_bits``), the
        controller computes the command ``c_k`` (V before the amplifier), and the command
        computed ``delay_samples`` samples earlier is written (through the DAC) and held;
        the amplifier puts ``v = clip(amplifier_gain · c, ±voltage_limit_v)`` on the
        control patch, while the exciter is driven by ``u`` (unlimited: it stands for the
        disturbance). The beam and the sensor are the exact sampled chain of
        :meth:`plant`, so without a limit, quantisation or offset this is the linear loop
        ``control.feedback(plant()[0, 1], controller)``.

        **A design runs as exported.** An :class:`~cvib.lqg.LQGDesign` is run as
        :class:`cvib.export.ExportedController` runs its export: clipped to the
        amplifier's limit (``voltage_limit_v / amplifier_gain``) with the clipped command
        fed to its Kalman filter (anti-windup), started at rest on the first reading, and
        with its washout (:attr:`~cvib.lqg.LQGDesign.washout_hz`) ignoring the raw
        reading's stand-off and drift. A bare ``control.StateSpace`` is run as given: its
        state sees its own command, not the voltage applied (a controller with undamped
        poles can then wind up, :attr:`ClosedLoopRecord.controller_state_norm`), and on
        the raw reading it acts on the stand-off unless it blocks 0 Hz: pass
        ``reading="zeroed"`` for it. Any object with ``reset()`` and ``step(y) -> u``
        (e.g. a compiled controller loaded with ``ctypes``) is run as it is.

        Parameters
        ----------
        controller : cvib.lqg.LQGDesign, control.StateSpace or controller object
            SISO discrete controller with the rig's sample time ``1 / fs``: a design, a
            ``StateSpace`` in the negative-feedback convention of :mod:`cvib.lqg`
            (``c = -C(z) y``), or an object with ``reset()`` and ``step(y)`` returning
            ``c`` (the exported sign: the command to apply). Input µm, output V before
            the amplifier.
        u : array_like
            Exciter command in V before the amplifier, one value per DAQ sample.
        delay_samples : int, optional
            Computation delay in samples (>= 0): ``c_k`` is written at ``t_{k + delay}``.
            Default: the delay a design (or a controller object's ``delay_samples``) was
            made for, 0 for a bare ``StateSpace``.
        reading : {"raw", "zeroed"}, default "raw"
            What the controller reads: the absolute reading (stand-off, drift, noise,
            ADC) or the displacement alone with its noise (a reading zeroed by magic, as
            a detrended record is).
        rng : numpy.random.Generator or int or None
            Source of the sensor noise and the exciter's ``disturbance_std_v`` (as
            :meth:`run`).

        Returns
        -------
        ClosedLoopRecord

        Warns
        -----
        UserWarning
            As :meth:`run`, for each mode that aliases.

        Examples
        --------
        Without a limit the run on a zeroed reading is the linear loop; a limit clips the
        patch voltage:

        >>> import numpy as np, control
        >>> bench = Rig(1000.0, noise_std_um=0.0)
        >>> c = control.ss([[0.5]], [[1.0]], [[0.002]], [[0.001]], 0.001)  # V per µm
        >>> u = np.sin(2 * np.pi * 35.0 * np.arange(2000) / 1000.0)
        >>> run = bench.run_closed_loop(c, u, reading="zeroed", rng=0)
        >>> p = bench.plant()
        >>> s = control.feedback(1, control.series(c, p[0, 1]))  # S = 1 / (1 + P C)
        >>> y = control.forced_response(control.series(p[0, 0], s), U=u).outputs
        >>> bool(np.allclose(run.y_true, y, atol=1e-9 * np.abs(y).max()))
        True
        >>> limited = Rig(1000.0, noise_std_um=0.0, voltage_limit_v=1.0)
        >>> run2 = limited.run_closed_loop(c, 100 * u, reading="zeroed", rng=0)
        >>> float(np.max(np.abs(run2.v_control))), bool(run2.saturated.any())
        (1.0, True)
        """
        from ..export import ExportedController  # the core, imported where it is needed
        from ..lqg import LQGDesign

        step = _stepper(controller, self, ExportedController, LQGDesign)
        if delay_samples is None:
            delay_samples = int(getattr(step, "delay_samples", 0))
        u = check_signal("u", u)
        delay = check_delay("delay_samples", delay_samples)
        if isinstance(delay, float):
            raise ValueError(
                f"delay_samples = {delay:g}: the rig runs whole samples of computation delay; "
                "analyse a fractional one with cvib.loop.implemented_plant (exact for a "
                "held command), or round it up here"
            )
        reading = check_choice("reading", reading, ("raw", "zeroed"))
        gen, rng_note = _rng_and_note(rng)
        self._warn_aliasing(self.beam.natural_frequencies(self.n_modes), stacklevel=2)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # warned once, above
            plant = self.plant()
        A, B, C, D = (np.asarray(m, dtype=float) for m in control.ssdata(plant))
        n = u.size
        gain = self.amplifier_gain
        u_exc = self._dac(u)
        if self.disturbance_std_v > 0:
            u_exc = u_exc + self.disturbance_std_v * gen.standard_normal(n) / gain
        noise = np.zeros(n)
        if self.noise_std_um > 0:
            noise = sensor_noise(
                n,
                std=self.noise_std_um,
                moving_average=self.moving_average,
                oversampling=self.oversampling,
                rng=gen,
            )
        t = np.arange(n) / self.fs
        trend = self.offset_um + self.drift_um_per_s * t if reading == "raw" else np.zeros(n)
        b_exc, b_ctl = B[:, 0], B[:, 1]
        c_row, d_exc = C[0], D[0, 0]  # D[0, 1] = 0: the window ends at t_k (plant())
        x = np.zeros(A.shape[0])
        y_true, y_read, cmd, xc_norm = (np.empty(n) for _ in range(4))
        step.reset()
        for k in range(n):
            y_true[k] = c_row @ x + d_exc * u_exc[k]
            y_read[k] = y_true[k] + noise[k] + trend[k]
            if reading == "raw":
                y_read[k] = float(self._adc(np.array(y_read[k])))
            cmd[k] = step.step(y_read[k])
            state = getattr(step, "state", None)
            xc_norm[k] = math.nan if state is None else float(np.linalg.norm(state))
            applied = cmd[k - delay] if k >= delay else 0.0
            v = float(self._limit(np.array(gain * float(self._dac(np.array(applied))))))
            x = A @ x + b_exc * u_exc[k] + b_ctl * (v / gain)
        written = self._dac(np.concatenate([np.zeros(min(delay, n)), cmd[: n - delay]]))
        settings = {
            "fs_hz": self.fs,
            "n_samples": int(n),
            "amplifier_gain": gain,
            "voltage_limit_v": self.voltage_limit_v,
            "delay_samples": delay,
            "reading": reading,
            "offset_um": self.offset_um if reading == "raw" else 0.0,
            "adc_bits": self.adc_bits,
            "anti_alias_hz": self.anti_alias_hz,
            "noise_std_um": self.noise_std_um,
            "disturbance_std_v": self.disturbance_std_v,
            "controller": repr(step),
            **rng_note,
        }
        return ClosedLoopRecord(
            t=t,
            u=u,
            y=y_read,
            y_true=y_true,
            u_control=cmd,
            v_control=self._limit(gain * written),
            controller_state_norm=xc_norm,
            fs=self.fs,
            settings=settings,
        )


class _LinearStep:
    """A bare ``StateSpace`` controller ``c = -C(z) y`` run one sample at a time."""

    def __init__(self, controller: control.StateSpace):
        self.A, self.B, self.C, self.D = (
            np.asarray(m, dtype=float) for m in control.ssdata(controller)
        )
        self.state = np.zeros(self.A.shape[0])

    def __repr__(self) -> str:
        return f"StateSpace controller ({self.A.shape[0]} states, no anti-windup)"

    def reset(self) -> None:
        self.state = np.zeros(self.A.shape[0])

    def step(self, y: float) -> float:
        c = -(float(self.C[0] @ self.state) + float(self.D[0, 0]) * y)
        self.state = self.A @ self.state + self.B[:, 0] * y
        return c


def _stepper(controller: Any, bench: Rig, exported: type, design_type: type) -> Any:
    """The object :meth:`Rig.run_closed_loop` steps: checked, with the rig's sample time."""
    dt = 1.0 / bench.fs
    if isinstance(controller, design_type):
        limit = bench.voltage_limit_v
        step = exported(controller, u_max=None if limit is None else limit / bench.amplifier_gain)
    elif isinstance(controller, control.TransferFunction | control.StateSpace):
        controller = control.ss(controller)
        if controller.ninputs != 1 or controller.noutputs != 1:
            raise ValueError(
                f"controller must be single-input single-output, got {controller.ninputs} "
                f"input(s) and {controller.noutputs} output(s)"
            )
        c_dt = controller.dt
        if c_dt in (None, True) or not np.isclose(float(c_dt), dt, rtol=1e-9):
            raise ValueError(f"controller must have the rig's sample time {dt:g} s, got {c_dt}")
        return _LinearStep(controller)
    elif callable(getattr(controller, "step", None)) and callable(
        getattr(controller, "reset", None)
    ):
        step = controller
    else:
        raise TypeError(
            "controller must be an LQGDesign, a control.StateSpace or an object with reset() "
            f"and step(y), got {type(controller).__name__}"
        )
    c_dt = getattr(step, "dt", None)
    if c_dt is not None and not np.isclose(float(c_dt), dt, rtol=1e-9):
        raise ValueError(f"controller must have the rig's sample time {dt:g} s, got {c_dt}")
    return step


@dataclass(frozen=True)
class ClosedLoopRecord:
    """One closed-loop run on the rig (:meth:`Rig.run_closed_loop`).

    Attributes
    ----------
    t : numpy.ndarray
        Sample times in s, ``t_k = k / fs``.
    u : numpy.ndarray
        Exciter command (the disturbance's drive) in V before the amplifier.
    y : numpy.ndarray
        The sensor reading the controller saw, µm: with ``reading="raw"`` the absolute
        reading (stand-off, drift, noise, through the ADC), else the averaged
        displacement plus sensor noise.
    y_true : numpy.ndarray
        The same without sensor noise, µm.
    u_control : numpy.ndarray
        The command the controller computed at each sample, V before the amplifier.
    v_control : numpy.ndarray
        The voltage on the control patch, V after the amplifier: the command written (after
        the computation delay) ×``amplifier_gain``, clipped to the voltage limit.
    controller_state_norm : numpy.ndarray
        Euclidean norm of the controller's state after each sample (its own units; NaN
        for a controller object without a ``state``): it grows without bound when the
        controller winds up.
    fs : float
        Sample rate in Hz.
    settings : dict
        The rig's loop settings and the seed.
    """

    t: np.ndarray = field(repr=False)
    u: np.ndarray = field(repr=False)
    y: np.ndarray = field(repr=False)
    y_true: np.ndarray = field(repr=False)
    u_control: np.ndarray = field(repr=False)
    v_control: np.ndarray = field(repr=False)
    controller_state_norm: np.ndarray = field(repr=False)
    fs: float
    settings: dict[str, Any] = field(default_factory=dict)

    @property
    def saturated(self) -> np.ndarray:
        """Boolean, per sample: the amplifier clipped the control patch's voltage."""
        limit = self.settings.get("voltage_limit_v")
        if limit is None:
            return np.zeros(self.t.size, dtype=bool)
        gain = self.settings["amplifier_gain"]
        delay = self.settings["delay_samples"]
        n = self.t.size
        written = np.concatenate([np.zeros(min(delay, n)), self.u_control[: n - delay]])
        # at the limit counts: a controller that clips its own command (the export's
        # CVIB_U_MAX) writes exactly the limit
        return np.abs(gain * written) >= limit * (1.0 - 1e-9)


def _quantise(x: np.ndarray, span: float, bits: int) -> np.ndarray:
    """``x`` in ``[0, span)`` rounded to ``2**bits`` steps, clipped to the range's ends."""
    step = span / 2.0**bits
    return np.clip(np.round(np.asarray(x, dtype=float) / step), 0, 2.0**bits - 1) * step


def _rng_and_note(rng: Any) -> tuple[np.random.Generator, dict[str, Any]]:
    """A Generator (through :func:`cvib._validate.check_rng`) and a JSON-able note of it.

    The note lets the same stream be rebuilt: the seed, or the Generator's state before use;
    ``None`` draws fresh entropy and records it as the seed.
    """
    if rng is None:
        rng = int(np.random.SeedSequence().entropy)
    gen = check_rng("rng", rng)
    if gen is rng:
        state = gen.bit_generator.state
        return gen, {"rng": "Generator", "bit_generator_state": json.loads(json.dumps(state))}
    return gen, {"rng": "seed", "seed": int(rng)}


def _to_json(value: Any) -> Any:
    """JSON fallback for NumPy scalars and arrays in user-supplied settings."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"excitation holds a value that cannot be saved as JSON: {value!r}")


def _beam_settings(beam: CantileverBeam) -> dict[str, Any]:
    """The beam's dataclass fields as a JSON-able dict."""
    out = dataclasses.asdict(beam)
    out["damping_ratios"] = list(out["damping_ratios"])
    return json.loads(json.dumps(out))


def __getattr__(name: str) -> Any:
    """``Record``, the deprecated name of :class:`RigRecord` (a :class:`DeprecationWarning`)."""
    if name == "Record":
        warnings.warn(
            "cvib.sim.rig.Record is now cvib.sim.rig.RigRecord (cvib.Record is the measured "
            "record of the core; RigRecord.to_record() gives one)",
            DeprecationWarning,
            stacklevel=2,
        )
        return RigRecord
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
