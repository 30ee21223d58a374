"""A mystery rig for lab work: a beam, its patches, its noise and a disturbance, drawn from a seed.

Every student (or group) of a course gets a seed, and with it a rig of their own: the book's
steel cantilever (:class:`~cvib.sim.beam.CantileverBeam`, 250 × 2 × 25 mm, 220 mm free) with
its length, thickness, width, patch positions, modal damping, sensor noise and an unknown
sinusoidal disturbance drawn from the ranges of :data:`RANGES`. Two functions read the seed:

* :func:`mystery_rig`, for the student: a :class:`MysteryRig` holding the
  :class:`~cvib.sim.rig.Rig` to experiment on and the disturbance's exciter command
  (:meth:`MysteryRig.disturbance`), but not the answers;
* :func:`mystery_truth`, for the instructor: a :class:`MysteryTruth` with every drawn value,
  the natural frequencies and damping ratios of the drawn beam, the disturbance's frequency
  and its open-loop amplitude at the sensor, so that a lab sheet checks a student's results
  against the seed's answers.

The same seed gives the same rig and the same truth on every machine (the values are drawn
by :func:`numpy.random.default_rng` from the seed, one after the other in the order of
:data:`RANGES`); another seed gives another rig. The answers are not secret: a student can
read them out of ``rig.beam``, as a simulator must hold them. The labs ask for them to be
measured.

The ranges (uniform between the two values; ASSUMPTIONS, chosen to stay physically sensible
around the book's beam):

* overall length 240–265 mm with 30 mm clamped (free length 210–235 mm), thickness
  1.8–2.1 mm (a strip's rolling tolerance and a choice of stock), width 22–28 mm: first
  natural frequency about 26–38 Hz, second about 162–237 Hz;
* exciter patch 3–10 mm from the clamp edge, control patch 3–15 mm after it (patch size,
  material, sensor position as in :mod:`cvib.sim.beam`);
* modal damping ζ₁, ζ₂ 0.5–2 % (the range reported for clamped steel strips with bonded
  patches; the book's beam has 1.3 % and 1 %);
* sensor noise 0.5–3 µm per internal sample of the laser (the book's default is 1 µm);
* the disturbance: a sinusoid at 1.05–1.6 times the first natural frequency (the paper's
  35 and 50 Hz are 1.07 and 1.52 times its 32.8 Hz), with an open-loop amplitude of
  10–30 µm at the sensor (the paper's is 20 µm) and a random phase, driven through the
  exciter patch.

The rig itself is the book's (:class:`~cvib.sim.rig.Rig`): the paper's ×30 amplifier and
265-sample moving average (at the internal rate :data:`SENSOR_RATE_HZ`), a DAQ at ``fs``
(default 500 Hz, where both simulated modes lie below Nyquist for every draw), the ±200 V
limit of the control patch's amplifier (:data:`~cvib.sim.rig.VOLTAGE_LIMIT_V`), and
``n_modes = 2`` simulated modes: the third (455–670 Hz) is left out (at 500 Hz it would
alias, and :meth:`~cvib.sim.rig.Rig.run` models no anti-alias filter).

Examples
--------
>>> from cvib.sim import mystery_rig, mystery_truth
>>> bench = mystery_rig(7)
>>> bench.rig.fs, bench.rig.n_modes, bench.rig.voltage_limit_v
(500.0, 2, 200.0)
>>> truth = mystery_truth(7)
>>> f1 = truth.natural_frequencies_hz[0]
>>> bool(25.0 < f1 < 39.0), bool(1.05 <= truth.disturbance_hz / f1 <= 1.6)
(True, True)
>>> mystery_truth(7) == truth, mystery_truth(8) == truth  # the seed decides
(True, False)
"""

from __future__ import annotations

import math
import types
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from .._validate import check_integer, check_positive, check_real
from ..analysis import frequency_response
from .beam import CantileverBeam, PiezoPatch
from .rig import VOLTAGE_LIMIT_V, Rig

__all__ = [
    "CLAMPED_LENGTH",
    "RANGES",
    "SENSOR_RATE_HZ",
    "MysteryRig",
    "MysteryTruth",
    "Range",
    "mystery_rig",
    "mystery_truth",
]

#: Length held in the clamp, m: the book's 30 mm, not drawn.
CLAMPED_LENGTH = 0.030
#: Internal rate of the mystery rig's laser sensor, Hz. ASSUMPTION: twice the book's
#: :data:`~cvib.sim.rig.SENSOR_RATE_HZ`, so that the 265-sample average lasts 2.65 ms and
#: first nulls at 377 Hz, above every drawn second mode (with the book's 50 kHz it nulls
#: at 189 Hz, inside their range, and hides the second mode of some seeds from the sensor).
SENSOR_RATE_HZ = 100_000.0


@dataclass(frozen=True)
class Range:
    """One drawn quantity: uniform between ``low`` and ``high`` (both included).

    Attributes
    ----------
    low, high : float
        The range, in ``unit``.
    unit : str
        Its unit (``"m"``, ``"µm"``, ``"rad"``, or ``"1"`` for a ratio).
    meaning : str
        What the value is, in a few words.
    """

    low: float
    high: float
    unit: str
    meaning: str

    def __contains__(self, value: object) -> bool:
        return isinstance(value, int | float) and self.low <= value <= self.high


#: The quantities a seed draws, in the order they are drawn, each uniform on its
#: :class:`Range`. ASSUMPTIONS (see the module's docstring for why these ranges).
RANGES: Mapping[str, Range] = types.MappingProxyType(
    {
        "length_total": Range(0.240, 0.265, "m", "overall beam length, 30 mm clamped"),
        "thickness": Range(0.0018, 0.0021, "m", "beam thickness"),
        "width": Range(0.022, 0.028, "m", "beam width (the patches are 20 mm wide)"),
        "exciter_position": Range(0.003, 0.010, "m", "exciter patch, from the clamp edge"),
        "control_gap": Range(0.003, 0.015, "m", "gap from the exciter to the control patch"),
        "damping_1": Range(0.005, 0.020, "1", "damping ratio of mode 1"),
        "damping_2": Range(0.005, 0.020, "1", "damping ratio of mode 2"),
        "noise_std_um": Range(0.5, 3.0, "µm", "sensor noise per internal sample"),
        "disturbance_ratio": Range(1.05, 1.60, "1", "disturbance frequency / mode 1"),
        "disturbance_amplitude_um": Range(10.0, 30.0, "µm", "open-loop amplitude at sensor"),
        "disturbance_phase": Range(0.0, 2 * math.pi, "rad", "phase of the disturbance"),
    }
)


def _draw(seed: int) -> dict[str, float]:
    """The drawn values of ``seed``, in the order of :data:`RANGES`."""
    seed = check_integer("seed", seed, minimum=0)
    rng = np.random.default_rng(seed)
    return {name: float(rng.uniform(r.low, r.high)) for name, r in RANGES.items()}


def _build(seed: int, fs: float, n_modes: int) -> tuple[Rig, dict[str, float], float, float]:
    """The rig of ``seed``, its draws, the disturbance frequency (Hz) and command amplitude (V)."""
    fs = check_positive("fs", fs)
    n_modes = check_integer("n_modes", n_modes, minimum=1)
    d = _draw(seed)
    exciter = PiezoPatch(position=d["exciter_position"])
    control = PiezoPatch(position=exciter.end + d["control_gap"])
    beam = CantileverBeam(  # the book's beam, with the drawn values replacing its own
        length_total=d["length_total"],
        clamped_length=CLAMPED_LENGTH,
        width=d["width"],
        thickness=d["thickness"],
        exciter=exciter,
        control=control,
        damping_ratios=(d["damping_1"], d["damping_2"]),
    )
    rig = Rig(
        fs,
        beam=beam,
        n_modes=n_modes,
        noise_std_um=d["noise_std_um"],
        sensor_rate_hz=SENSOR_RATE_HZ,
        voltage_limit_v=VOLTAGE_LIMIT_V,
    )
    f_d = d["disturbance_ratio"] * float(beam.natural_frequencies(1)[0])
    if not 0 < f_d < fs / 2:
        raise ValueError(
            f"fs must be above twice the disturbance's {f_d:.1f} Hz, got fs = {fs:g} Hz"
        )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # the user's fs: run() warns them
        exciter_gain = abs(complex(frequency_response(rig.plant()[0, 0], [f_d])[0]))
    return rig, d, f_d, d["disturbance_amplitude_um"] / exciter_gain


@dataclass(frozen=True)
class MysteryRig:
    """A student's rig: the :class:`~cvib.sim.rig.Rig` of a seed and its unknown disturbance.

    Made by :func:`mystery_rig`. The rig is the book's virtual experiment
    (:meth:`~cvib.sim.rig.Rig.run`, :meth:`~cvib.sim.rig.Rig.run_closed_loop`); the exciter
    patch stands for the disturbance, whose command :meth:`disturbance` gives without
    saying its frequency.

    Attributes
    ----------
    seed : int
        The seed that drew the rig.
    rig : cvib.sim.rig.Rig
        The rig to experiment on: DAQ at ``rig.fs``, commands in V before the ×30
        amplifier, the sensor's reading in µm, the control patch limited to ±200 V.
    """

    seed: int
    rig: Rig
    _disturbance: tuple[float, float, float] = field(repr=False)  # Hz, V, rad

    def disturbance(self, n_samples: int) -> np.ndarray:
        """The exciter command that makes the rig's unknown disturbance, V before the ×30.

        A sinusoid ``a sin(2π f_d t_k + φ)`` at the DAQ's instants ``t_k = k / fs``: pass it
        as ``u`` to :meth:`~cvib.sim.rig.Rig.run` (the open-loop vibration) or to
        :meth:`~cvib.sim.rig.Rig.run_closed_loop` (the vibration the controller fights).
        Its steady-state amplitude at the sensor, loop open, is the seed's
        ``disturbance_amplitude_um`` (10–30 µm).

        Parameters
        ----------
        n_samples : int
            Number of DAQ samples (>= 1).

        Returns
        -------
        numpy.ndarray
            Shape ``(n_samples,)``, V before the amplifier.

        Examples
        --------
        >>> bench = mystery_rig(3)
        >>> d = bench.disturbance(2000)
        >>> d.shape, bool(abs(d).max() < 5.0)
        ((2000,), True)
        >>> run = bench.rig.run(d, rng=0)  # the open-loop vibration, µm
        >>> bool(10.0 < abs(run.y_true[1000:]).max() < 35.0)
        True
        """
        n = check_integer("n_samples", n_samples, minimum=1)
        f_d, amp, phase = self._disturbance
        t = np.arange(n) / self.rig.fs
        return amp * np.sin(2 * np.pi * f_d * t + phase)


@dataclass(frozen=True)
class MysteryTruth:
    """The answers of a seed's rig, for the instructor (:func:`mystery_truth`).

    Attributes
    ----------
    seed : int
        The seed.
    fs : float
        The DAQ rate (Hz) the amplitudes below are computed at.
    drawn : Mapping[str, float]
        Every drawn value, by the names of :data:`RANGES` (in its units).
    natural_frequencies_hz : tuple of float
        Undamped natural frequencies of the simulated modes, Hz.
    damping_ratios : tuple of float
        Their damping ratios ζ (ratio, not %).
    disturbance_hz : float
        The disturbance's frequency, Hz.
    disturbance_amplitude_um : float
        Its steady-state amplitude at the sensor with the loop open, µm.
    disturbance_command_v : float
        The amplitude of the exciter command that makes it, V before the ×30 amplifier.
    noise_std_um : float
        Sensor noise per internal sample, µm.
    noise_std_delivered_um : float
        The same after the sensor's moving average: the standard deviation of the noise in
        a record, µm.
    voltage_limit_v : float
        The control patch's voltage limit, V after the amplifier.
    """

    seed: int
    fs: float
    drawn: Mapping[str, float] = field(repr=False)
    natural_frequencies_hz: tuple[float, ...]
    damping_ratios: tuple[float, ...]
    disturbance_hz: float
    disturbance_amplitude_um: float
    disturbance_command_v: float
    noise_std_um: float
    noise_std_delivered_um: float
    voltage_limit_v: float

    def table(self) -> pd.DataFrame:
        """Every drawn value beside its range: the instructor's sheet of the seed.

        Returns
        -------
        pandas.DataFrame
            Columns ``quantity``, ``value``, ``low``, ``high``, ``unit``, one row per entry
            of :data:`RANGES`.

        Examples
        --------
        >>> tab = mystery_truth(1).table()
        >>> list(tab.columns), len(tab) == len(RANGES)
        (['quantity', 'value', 'low', 'high', 'unit'], True)
        >>> bool(((tab.low <= tab.value) & (tab.value <= tab.high)).all())
        True
        """
        return pd.DataFrame(
            [(name, self.drawn[name], r.low, r.high, r.unit) for name, r in RANGES.items()],
            columns=["quantity", "value", "low", "high", "unit"],
        )

    def within(self, name: str, value: float, *, rtol: float) -> bool:
        """Whether a measured ``value`` lies within ``rtol`` (relative) of the truth ``name``.

        Parameters
        ----------
        name : str
            ``"f1"`` or ``"f2"`` (natural frequencies, Hz), ``"zeta1"`` or ``"zeta2"``
            (damping ratios), ``"disturbance_hz"`` or ``"disturbance_amplitude_um"``.
        value : float
            The student's value, in the same unit.
        rtol : float
            Relative tolerance (> 0), e.g. 0.02 for 2 %.

        Returns
        -------
        bool

        Examples
        --------
        >>> truth = mystery_truth(2)
        >>> truth.within("f1", 1.01 * truth.natural_frequencies_hz[0], rtol=0.02)
        True
        >>> truth.within("zeta1", 2 * truth.damping_ratios[0], rtol=0.5)
        False
        """
        values = {
            "disturbance_hz": self.disturbance_hz,
            "disturbance_amplitude_um": self.disturbance_amplitude_um,
        }
        for k, (f, z) in enumerate(
            zip(self.natural_frequencies_hz, self.damping_ratios, strict=True), start=1
        ):
            values[f"f{k}"], values[f"zeta{k}"] = f, z
        if name not in values:
            raise ValueError(f"name must be one of {sorted(values)}, got {name!r}")
        value = check_real("value", value)
        rtol = check_positive("rtol", rtol)
        return abs(value - values[name]) <= rtol * abs(values[name])


def mystery_rig(seed: int, *, fs: float = 500.0, n_modes: int = 2) -> MysteryRig:
    """The mystery rig of ``seed``: a beam, patches, noise and a disturbance of its own.

    Draws the values of :data:`RANGES` from ``seed`` (module docstring) and builds the
    :class:`~cvib.sim.rig.Rig` of them. The answers are in :func:`mystery_truth` of the same
    seed (and options).

    Parameters
    ----------
    seed : int
        The student's or group's seed (>= 0).
    fs : float, default 500
        DAQ sample rate in Hz (> 0, above twice the disturbance's frequency). At the default
        both simulated modes lie below Nyquist for every seed.
    n_modes : int, default 2
        Modes simulated (>= 1).

    Returns
    -------
    MysteryRig
        ``.rig`` the :class:`~cvib.sim.rig.Rig`, ``.disturbance(n)`` the exciter command of
        the unknown disturbance.

    Raises
    ------
    TypeError
        For a non-integer `seed` or `n_modes`, or a non-number `fs`.
    ValueError
        For a negative `seed`, `n_modes` below 1, or `fs` not above twice the disturbance's
        frequency.

    Examples
    --------
    >>> import numpy as np
    >>> from cvib import signals
    >>> bench = mystery_rig(12)
    >>> u = signals.prbs(2.0, bench.rig.fs, amplitude=0.2, rng=0)
    >>> rec = bench.rig.run(np.zeros_like(u), u_control=u, rng=1)  # drive the control patch
    >>> rec.y.shape, rec.settings["noise_std_um"] == mystery_truth(12).noise_std_um
    ((1000,), True)
    >>> mystery_rig(12).rig == bench.rig, mystery_rig(13).rig == bench.rig
    (True, False)
    >>> mystery_rig(-1)
    Traceback (most recent call last):
    ...
    ValueError: seed must be >= 0, got -1
    """
    seed = check_integer("seed", seed, minimum=0)
    rig, d, f_d, amp = _build(seed, fs, n_modes)
    return MysteryRig(seed=seed, rig=rig, _disturbance=(f_d, amp, d["disturbance_phase"]))


def mystery_truth(seed: int, *, fs: float = 500.0, n_modes: int = 2) -> MysteryTruth:
    """The answers of the mystery rig of ``seed``, for checking a student's results.

    Parameters
    ----------
    seed : int
        The seed (>= 0), as given to :func:`mystery_rig`.
    fs : float, default 500
        The DAQ rate in Hz, as given to :func:`mystery_rig`.
    n_modes : int, default 2
        Modes simulated, as given to :func:`mystery_rig`.

    Returns
    -------
    MysteryTruth

    Raises
    ------
    TypeError, ValueError
        As :func:`mystery_rig`.

    Examples
    --------
    >>> truth = mystery_truth(5)
    >>> [round(f, 1) for f in truth.natural_frequencies_hz]
    [30.6, 191.8]
    >>> round(truth.disturbance_hz, 1), round(truth.disturbance_amplitude_um, 1)
    (33.0, 30.0)
    >>> bool(truth.drawn["thickness"] in RANGES["thickness"])
    True
    """
    seed = check_integer("seed", seed, minimum=0)
    rig, d, f_d, amp = _build(seed, fs, n_modes)
    mm = rig.beam.modal_model(rig.n_modes)
    return MysteryTruth(
        seed=seed,
        fs=rig.fs,
        drawn=types.MappingProxyType(d),
        natural_frequencies_hz=tuple(float(f) for f in mm.frequencies_hz),
        damping_ratios=tuple(float(z) for z in mm.damping_ratios),
        disturbance_hz=f_d,
        disturbance_amplitude_um=d["disturbance_amplitude_um"],
        disturbance_command_v=amp,
        noise_std_um=rig.noise_std_um,
        noise_std_delivered_um=rig.noise_std_um / math.sqrt(rig.moving_average),
        voltage_limit_v=float(rig.voltage_limit_v),
    )
