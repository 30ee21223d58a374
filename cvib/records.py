r"""Measured records: load a file of measurements, check it, detrend, split and decimate it.

A :class:`Record` holds one experiment as it was measured: sample times ``t`` (s), the
inputs ``u`` as an ``(N, m)`` array and the outputs ``y`` as an ``(N, l)`` array, the
sample time ``dt`` (s), the channel names and units, the file it came from and what was
done to it since (``history``). :func:`load_record` reads one from a CSV file with a
header, a NumPy ``.npz`` file or a MATLAB ``.mat`` file, and checks it on the way in:

- errors (:class:`ValueError`, naming the file, the column and the row): a missing column or
  variable, a non-numeric value, NaN or Inf, duplicated, backward or non-uniform time
  stamps, a ``dt`` that disagrees with the time column, an unknown file type;
- warnings (:class:`UserWarning`, naming the column): a constant channel, a channel that
  sits at its own maximum or minimum for :data:`CLIP_RUN` samples or more in a row (clipped
  by the amplifier or the converter), an output that holds one value for
  64 samples or more in a row elsewhere (``DEAD_RUN``: a dead sensor in that
  segment), a resonance with fewer than
  :data:`MIN_SAMPLES_PER_PERIOD` samples per period (the sample rate is too low for it).

Nothing is written next to the input file. The record's helpers return new records:
:meth:`Record.detrend` (mean or straight line), :meth:`Record.split` (an identification
and a validation part) and :meth:`Record.decimate` (anti-alias filter, then every
``q``-th sample). This is the first step of the measured-data path::

    file ──load_record──► Record ──detrend, split──► u, y ──n4sid──► IdentifiedModel

A function that takes a whole record (such as :func:`cvib.book.own_data.analyse`) passes
it through :func:`as_record` first, which also accepts anything that converts itself with a
``to_record()`` method: the virtual rig's :class:`cvib.sim.rig.RigRecord` does
(``dt = 1 / fs``, ``u`` and ``y`` as columns), so the same path runs on a simulated
experiment (the core itself never imports the rig).

Examples
--------
>>> import numpy as np, cvib
>>> rec = cvib.Record.from_arrays(np.sin(0.1 * np.arange(100)), np.arange(100.0), dt=0.01)
>>> rec.u.shape, rec.y.shape, rec.fs
((100, 1), (100, 1), 100.0)
>>> ident, valid = rec.detrend("linear").split(0.75)
>>> len(ident), len(valid), round(float(np.abs(ident.y).max()), 9)
(75, 25, 0.0)
"""

from __future__ import annotations

import csv
import dataclasses
import re
import warnings
import zipfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import scipy.io
import scipy.signal

from ._spectra import (
    INPUT_BAND_DB,
    RESONANCE_COHERENCE,
    RESONANCE_PROMINENCE_DB,
    resonance_peaks_hz,
)
from ._validate import check_choice, check_integer, check_positive, check_real, counted, noun
from .subspace._diagnostics import _dead_stretches

__all__ = ["Record", "as_record", "load_record"]

#: File types :func:`load_record` reads, by suffix (case-insensitive).
SUFFIXES = (".csv", ".npz", ".mat")

#: Bytes at the start of a CSV file from which its separator is guessed
#: (:class:`csv.Sniffer`: comma, semicolon or tab; comma when undecided).
CSV_SNIFF_BYTES = 65536

#: Time stamps count as uniform when every step lies within this fraction of the median
#: and of the mean step (1 %: a time column printed with few digits still passes), and a
#: given ``dt`` agrees with the time column within the same fraction.
TIME_TOLERANCE = 0.01

#: A channel is called clipped when it stays at exactly its own maximum (or minimum) for
#: at least this many consecutive samples.
CLIP_RUN = 3

#: A channel with at most this many distinct values (a PRBS, a square wave, a stepped
#: input) sits at its extremes by design and is not called clipped.
DESIGNED_LEVELS = 8

#: Fewest samples per period of a resonance before the sample rate is called too low for
#: it (a warning): a resonance above ``fs / 4`` lies in the upper half of the Nyquist band,
#: where the anti-alias filter distorts it and modes above Nyquist fold onto the record.
MIN_SAMPLES_PER_PERIOD = 4.0

# The resonance search's thresholds, RESONANCE_PROMINENCE_DB (6 dB), INPUT_BAND_DB (30 dB)
# and RESONANCE_COHERENCE (0.5), are defined once in cvib._spectra and imported above.

#: Largest factor :func:`scipy.signal.decimate` is applied with in one stage (its
#: recommendation for the IIR filter); :meth:`Record.decimate` splits larger factors.
MAX_DECIMATION_STAGE = 13

#: A record's repr names at most this many channels of ``u`` or of ``y``; beyond, it counts
#: them and names the first two and the last.
_REPR_CHANNELS = 4
_INDEXED = re.compile(r"^(?P<name>.+)\[(?P<col>\d+)\]$")


# --------------------------------------------------------------------------------------
# The record
# --------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Record:
    """One measured experiment: times, inputs, outputs, sample time, names and units.

    Build one with :func:`load_record` (from a file) or :meth:`from_arrays`; the helpers
    :meth:`detrend`, :meth:`split` and :meth:`decimate` return new records and append to
    :attr:`history`.

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times in s, uniformly spaced by `dt` (they need not start at 0).
    u : array_like, shape (N,) or (N, m)
        Inputs, one column per channel (a 1-D array is one channel), in the units of
        :attr:`units` (e.g. V before the amplifier).
    y : array_like, shape (N,) or (N, l)
        Outputs, one column per channel (e.g. µm).
    dt : float
        Sample time in s (``> 0``).
    input_names, output_names : sequence of str, optional
        Channel names, one per column of `u` and `y`; default ``u0, u1, …`` and
        ``y0, y1, …``. All names must differ.
    units : mapping of str to str, optional
        Unit of each channel, by name (``""`` where unknown); the time unit is ``"s"``.
    source : str, optional
        The file the record was read from (None for arrays).
    history : sequence of str, optional
        What was done to the data since they were read, oldest first.
    metadata : mapping, optional
        Anything else worth keeping with the data (settings, seeds), JSON-serialisable.

    Attributes
    ----------
    fs : float
        Sample rate ``1 / dt`` in Hz.
    n_inputs, n_outputs : int
        ``m`` and ``l``.

    Raises
    ------
    ValueError
        Arrays of different lengths, fewer than 2 samples, NaN or Inf, a wrong number of
        names, duplicated names, ``dt <= 0``, time stamps not spaced by `dt`.

    Examples
    --------
    >>> import numpy as np
    >>> from cvib.records import Record
    >>> rec = Record(t=[0.0, 0.5, 1.0], u=[1.0, 2.0, 3.0], y=[[0.0, 1.0]] * 3, dt=0.5,
    ...              output_names=["a", "b"], units={"a": "µm"})
    >>> rec.y.shape, rec.output_names, rec.units["a"], rec.units["b"], rec.fs
    ((3, 2), ('a', 'b'), 'µm', '', 2.0)
    """

    t: np.ndarray
    u: np.ndarray
    y: np.ndarray
    dt: float
    input_names: tuple[str, ...] = ()
    output_names: tuple[str, ...] = ()
    units: Mapping[str, str] = field(default_factory=dict)
    source: str | None = None
    history: tuple[str, ...] = ()
    metadata: Mapping[str, Any] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        dt = check_positive("dt", self.dt)
        t = _finite_array("t", self.t, 1)
        u = _finite_array("u", self.u, 2)
        y = _finite_array("y", self.y, 2)
        n = t.shape[0]
        if n < 2:
            raise ValueError(f"t must have at least 2 samples, got {n}")
        for name, arr in (("u", u), ("y", y)):
            if arr.shape[0] != n:
                raise ValueError(
                    f"{name} must have {n} samples like t, got {arr.shape[0]} (t of shape "
                    f"{t.shape}, u of shape {u.shape}, y of shape {y.shape})"
                )
        bad = _first_bad_step(t, dt)
        if bad is not None:
            raise ValueError(
                f"t must be spaced by dt = {dt:g} s: the step to sample {bad} is "
                f"{t[bad] - t[bad - 1]:g} s"
            )
        inputs = _names("input_names", self.input_names, u.shape[1], "u")
        outputs = _names("output_names", self.output_names, y.shape[1], "y")
        dup = sorted({x for x in inputs + outputs if (inputs + outputs).count(x) > 1})
        if dup:
            raise ValueError(f"channel names must differ, got {dup} more than once")
        units = dict(self.units)
        unknown = sorted(set(units) - set(inputs + outputs) - {"t"})
        if unknown:
            raise ValueError(
                f"units names {noun(len(unknown), 'channel')} {unknown} that the record does not "
                f"have; its "
                f"channels are {list(inputs + outputs)}"
            )
        if any(not isinstance(v, str) for v in units.values()):
            raise TypeError("units must map channel names to unit strings")
        full = {"t": "s"} | {name: units.get(name, "") for name in inputs + outputs}
        for name, value in (
            ("dt", dt),
            ("t", t),
            ("u", u),
            ("y", y),
            ("input_names", inputs),
            ("output_names", outputs),
            ("units", full),
            ("history", tuple(str(h) for h in self.history)),
            ("metadata", dict(self.metadata)),
        ):
            object.__setattr__(self, name, value)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_arrays(
        cls,
        u: Any,
        y: Any,
        *,
        dt: float,
        t0: float = 0.0,
        input_names: Sequence[str] = (),
        output_names: Sequence[str] = (),
        units: Mapping[str, str] | None = None,
    ) -> Record:
        """A record from input and output arrays, with times ``t0 + k dt``.

        Parameters
        ----------
        u : array_like, shape (N,) or (N, m)
            Inputs.
        y : array_like, shape (N,) or (N, l)
            Outputs, same length.
        dt : float
            Sample time in s.
        t0 : float, default 0.0
            Time of the first sample, s.
        input_names, output_names : sequence of str, optional
            Channel names (default ``u0 …``, ``y0 …``).
        units : mapping of str to str, optional
            Units by channel name.

        Returns
        -------
        Record

        Examples
        --------
        >>> import numpy as np
        >>> from cvib.records import Record
        >>> rec = Record.from_arrays(np.ones((4, 2)), np.zeros(4), dt=0.1, t0=1.0)
        >>> rec.t.round(3).tolist(), rec.input_names
        ([1.0, 1.1, 1.2, 1.3], ('u0', 'u1'))
        """
        dt = check_positive("dt", dt)
        t0 = check_real("t0", t0)
        n = np.shape(u)[0] if np.ndim(u) else 0
        return cls(
            t=t0 + dt * np.arange(n),
            u=u,
            y=y,
            dt=dt,
            input_names=tuple(input_names),
            output_names=tuple(output_names),
            units=dict(units or {}),
        )

    # ------------------------------------------------------------------ views
    @property
    def fs(self) -> float:
        """Sample rate ``1 / dt`` in Hz."""
        return 1.0 / self.dt

    @property
    def n_inputs(self) -> int:
        """Number of input channels ``m``."""
        return int(self.u.shape[1])

    @property
    def n_outputs(self) -> int:
        """Number of output channels ``l``."""
        return int(self.y.shape[1])

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def __repr__(self) -> str:
        # one line whatever the record holds: no samples, and at most four channels named
        def channels(names: tuple[str, ...]) -> str:
            def one(n: str) -> str:
                return f"{n} ({self.units[n]})" if self.units[n] else n

            if len(names) <= _REPR_CHANNELS:
                return ", ".join(one(n) for n in names)
            shown = ", ".join(one(n) for n in names[: _REPR_CHANNELS - 2])
            return f"{len(names)} channels ({shown}, …, {one(names[-1])})"

        return (
            f"Record({len(self)} samples at dt = {self.dt:g} s (fs = {self.fs:g} Hz), "
            f"{len(self) * self.dt:g} s; u: {channels(self.input_names)}; "
            f"y: {channels(self.output_names)})"
        )

    def to_frame(self) -> pd.DataFrame:
        """The samples as a DataFrame: ``t`` then the inputs and outputs by name.

        Returns
        -------
        pandas.DataFrame
            One row per sample; column ``t`` in s, the channels in :attr:`units`.

        Examples
        --------
        >>> import numpy as np
        >>> from cvib.records import Record
        >>> Record.from_arrays([1.0, 2.0], [3.0, 4.0], dt=1.0).to_frame().columns.tolist()
        ['t', 'u0', 'y0']
        """
        data = {"t": self.t}
        data |= {name: self.u[:, k] for k, name in enumerate(self.input_names)}
        data |= {name: self.y[:, k] for k, name in enumerate(self.output_names)}
        return pd.DataFrame(data)

    # ------------------------------------------------------------------ helpers
    def _with(self, note: str, **changes: Any) -> Record:
        return dataclasses.replace(self, history=(*self.history, note), **changes)

    def detrend(self, kind: str = "mean") -> Record:
        """The record with each channel's mean (or least-squares straight line) removed.

        :func:`cvib.n4sid` identifies a linear model of deviations: an offset or a drift
        that the input does not cause would otherwise be fitted as dynamics. Inputs and
        outputs are both detrended (:func:`scipy.signal.detrend`).

        Parameters
        ----------
        kind : {"mean", "linear"}, default "mean"
            ``"mean"`` removes each channel's mean, ``"linear"`` its least-squares line.

        Returns
        -------
        Record
            Same times, detrended ``u`` and ``y``; :attr:`history` says what was removed.

        Examples
        --------
        >>> import numpy as np
        >>> from cvib.records import Record
        >>> rec = Record.from_arrays(np.arange(4.0), 2.0 + np.arange(4.0), dt=1.0)
        >>> rec.detrend().y[:, 0].tolist(), rec.detrend("linear").y[:, 0].round(12).tolist()
        ([-1.5, -0.5, 0.5, 1.5], [0.0, 0.0, 0.0, 0.0])
        """
        kind = check_choice("kind", kind, ("mean", "linear"))
        how = "constant" if kind == "mean" else "linear"
        u = scipy.signal.detrend(self.u, axis=0, type=how)
        y = scipy.signal.detrend(self.y, axis=0, type=how)
        what = "means" if kind == "mean" else "least-squares lines"
        return self._with(f"detrended: {what} removed from u and y", u=u, y=y)

    def split(self, fraction: float = 0.75) -> tuple[Record, Record]:
        """Split in time into an identification part and a validation part.

        Parameters
        ----------
        fraction : float, default 0.75
            Share of the samples in the first (identification) part, strictly between 0
            and 1; the first ``round(fraction · N)`` samples, the rest validates. Each part
            keeps its own times.

        Returns
        -------
        (identification, validation) : tuple of Record

        Raises
        ------
        ValueError
            A `fraction` outside ``(0, 1)`` or one that leaves a part with fewer than 2
            samples.

        Examples
        --------
        >>> import numpy as np
        >>> from cvib.records import Record
        >>> ident, valid = Record.from_arrays(np.arange(10.0), np.arange(10.0), dt=1.0).split(0.6)
        >>> len(ident), len(valid), float(valid.t[0])
        (6, 4, 6.0)
        """
        fraction = check_real("fraction", fraction)
        if not 0.0 < fraction < 1.0:
            raise ValueError(f"fraction must lie strictly between 0 and 1, got {fraction:g}")
        n = len(self)
        k = round(fraction * n)
        if k < 2 or n - k < 2:
            raise ValueError(
                f"fraction={fraction:g} of {n} samples leaves {k} and {n - k} samples: each "
                "part needs at least 2"
            )
        first = self._with(
            f"split: samples 0–{k - 1} of {n} (identification)",
            t=self.t[:k],
            u=self.u[:k],
            y=self.y[:k],
        )
        second = self._with(
            f"split: samples {k}–{n - 1} of {n} (validation)",
            t=self.t[k:],
            u=self.u[k:],
            y=self.y[k:],
        )
        return first, second

    def decimate(self, q: int) -> Record:
        """Every ``q``-th sample, after an anti-alias low-pass filter.

        :func:`scipy.signal.decimate` with its default filter (Chebyshev type I of order 8,
        cut-off at 0.8 × the new Nyquist frequency), run forwards and backwards
        (``zero_phase=True``) on every input and output channel alike, so the relation
        from ``u`` to ``y`` below the cut-off is kept. Factors above
        :data:`MAX_DECIMATION_STAGE` (13) are applied in stages. A resonance above the new
        Nyquist frequency is filtered out, with a warning.

        Parameters
        ----------
        q : int
            Decimation factor, ``>= 2``; every prime factor must be at most 13.

        Returns
        -------
        Record
            ``dt`` multiplied by ``q``; ``len`` about ``N / q``.

        Raises
        ------
        ValueError
            `q` below 2, with a prime factor above 13, or too large for the record (at least
            28 samples per stage are needed by the filter).

        Examples
        --------
        >>> import numpy as np
        >>> from cvib.records import Record
        >>> t = np.arange(2000) * 0.001  # 5 Hz at 1 kHz, then at 100 Hz
        >>> rec = Record.from_arrays(np.sin(2 * np.pi * 5 * t), np.cos(2 * np.pi * 5 * t),
        ...                          dt=0.001)
        >>> slow = rec.decimate(10)
        >>> middle = slice(20, 180)  # away from the filter's start and end transients
        >>> error = np.abs(slow.u[middle, 0] - rec.u[::10, 0][middle]).max()
        >>> len(slow), slow.dt, bool(error < 0.006)  # the filter's 0.05 dB passband ripple
        (200, 0.01, True)
        """
        q = check_integer("q", q, minimum=2)
        stages = _stages(q)
        new_nyquist = 0.5 / (self.dt * q)
        above = [f for f in self.resonances_hz() if f > new_nyquist]
        if above:
            warnings.warn(
                f"decimate({q}): the {noun(len(above), 'resonance')} at {_hz(above)} "
                f"{'lies' if len(above) == 1 else 'lie'} above the new Nyquist "
                f"frequency {new_nyquist:.4g} Hz and are filtered out of the record",
                UserWarning,
                stacklevel=2,
            )
        u, y, t = self.u, self.y, self.t
        for stage in stages:
            if len(t) <= 27:  # the zero-phase filter pads 27 samples at each end
                raise ValueError(
                    f"q={q} is too large for {len(self)} samples: each stage of the filter "
                    "needs more than 27 samples"
                )
            u = scipy.signal.decimate(u, stage, axis=0, zero_phase=True)
            y = scipy.signal.decimate(y, stage, axis=0, zero_phase=True)
            t = t[::stage]
        return self._with(
            f"decimated by {q} (anti-alias Chebyshev I, order 8, zero phase)",
            t=t,
            u=u,
            y=y,
            dt=self.dt * q,
        )

    def resonances_hz(self) -> list[float]:
        """Frequencies (Hz) of the resonances the record shows, lowest first.

        Peaks of the H1 estimate ``|S_uy / S_uu|`` (Welch, segments of the largest power
        of two at most ``N / 8`` and at least 64 samples, 50 % overlap: 15 to 30 of them
        for ``N >= 512``; squared and summed over all input–output pairs) that stand
        :data:`RESONANCE_PROMINENCE_DB` (6 dB) above their surroundings, at frequencies
        where the input has power within :data:`INPUT_BAND_DB` (30 dB) of its maximum and
        where the coherence of some input–output pair is at least
        :data:`RESONANCE_COHERENCE` (0.5) in the peak's bin or next to it.
        :func:`load_record` warns when one has fewer than :data:`MIN_SAMPLES_PER_PERIOD`
        samples per period.

        Returns
        -------
        list of float
            Hz (cycles per sample when ``dt = 1``); empty for records shorter than 64
            samples or without an excited peak.

        Examples
        --------
        >>> import numpy as np, control
        >>> from cvib.records import Record
        >>> wn, zeta = 2 * np.pi * 30.0, 0.02
        >>> mode = control.ss(control.tf([wn**2], [1, 2 * zeta * wn, wn**2])).sample(0.001)
        >>> u = np.random.default_rng(0).standard_normal(20000)
        >>> y = control.forced_response(mode, U=u).outputs
        >>> [round(f) for f in Record.from_arrays(u, y, dt=0.001).resonances_hz()]
        [30]
        """
        return _resonances(self.u, self.y, self.dt)


def as_record(record: Any, *, name: str = "record") -> Record:
    """`record` as a :class:`Record`: itself, or what its ``to_record()`` method returns.

    The measured-data path takes a :class:`Record`; this lets it take any object that can
    say what it measured, such as the virtual rig's :class:`cvib.sim.rig.RigRecord`,
    without the core knowing the rig.

    Parameters
    ----------
    record : Record or object with a ``to_record()`` method
        The record, or an object whose ``to_record()`` (no arguments) returns one.
    name : str, default "record"
        The argument's name, for the error message.

    Returns
    -------
    Record
        `record` itself if it is one, else ``record.to_record()``.

    Raises
    ------
    TypeError
        `record` neither a Record nor an object with a ``to_record()`` method, or a
        ``to_record()`` that does not return a Record.

    Examples
    --------
    >>> import numpy as np
    >>> from cvib.records import Record, as_record
    >>> rec = Record.from_arrays(np.ones(4), np.zeros(4), dt=0.5)
    >>> as_record(rec) is rec
    True
    >>> class Run:
    ...     def to_record(self):
    ...         return rec
    >>> as_record(Run()) is rec
    True
    >>> as_record(np.ones(4), name="data")
    Traceback (most recent call last):
    ...
    TypeError: data must be a cvib.Record or have a to_record() method
    (as cvib.sim.rig.RigRecord has), got ndarray
    """
    if isinstance(record, Record):
        return record
    convert = getattr(record, "to_record", None)
    if not callable(convert):
        raise TypeError(
            f"{name} must be a cvib.Record or have a to_record() method (as "
            f"cvib.sim.rig.RigRecord has), got {type(record).__name__}"
        )
    converted = convert()
    if not isinstance(converted, Record):
        raise TypeError(
            f"{name}.to_record() must return a cvib.Record, got {type(converted).__name__}"
        )
    return converted


# --------------------------------------------------------------------------------------
# Loading
# --------------------------------------------------------------------------------------
def load_record(
    path: str | Path,
    *,
    u: str | Sequence[str],
    y: str | Sequence[str],
    dt: float | None = None,
    time: str | None = None,
    units: Mapping[str, str] | None = None,
) -> Record:
    """Read a measured record from a CSV, NPZ or MATLAB file, and check it.

    **Files.** ``.csv``: a header line with the column names, then one sample per line
    (the separator, comma, semicolon or tab, is guessed from the start of the file); read
    by :func:`pandas.read_csv`.
    ``.npz``: arrays by name (:func:`numpy.load`, no pickles). ``.mat``: MATLAB variables
    (:func:`scipy.io.loadmat`; MATLAB v4 to v7.2; v7.3 files are HDF5: save with ``-v7``).
    In an NPZ or MAT file a variable of shape ``(N,)``, ``(N, 1)`` or ``(1, N)`` is one
    channel; ``name[j]`` selects column ``j`` (from 0) of a 2-D variable, whose samples
    run down the columns (a variable with more columns than rows is read transposed).

    **Time.** ``dt`` is given, or comes from the time column ``time``: the time stamps
    must increase uniformly (each step within :data:`TIME_TOLERANCE`, 1 %, of the median
    step and of the mean step); ``dt`` is then the mean step. With both, they must agree
    within 1 % and the given ``dt`` is used.

    **Checks.** Errors are :class:`ValueError` naming the file, the column and the row
    (rows count samples from 0; in a CSV file sample ``k`` is on line ``k + 2``). Warnings
    name the column: a constant channel, a clipped channel (at its own maximum or
    minimum for :data:`CLIP_RUN` = 3 samples or more in a row, unless it has at most
    :data:`DESIGNED_LEVELS` = 8 distinct values, like a PRBS), and a resonance
    (:meth:`Record.resonances_hz`) with fewer than :data:`MIN_SAMPLES_PER_PERIOD` = 4
    samples per period. Nothing is written anywhere.

    Parameters
    ----------
    path : str or pathlib.Path
        The file; its suffix (``.csv``, ``.npz``, ``.mat``, any case) says how to read it.
    u : str or sequence of str
        The input columns or variables (one or more), in order.
    y : str or sequence of str
        The output columns or variables (one or more), in order.
    dt : float, optional
        Sample time in s (``> 0``); required unless `time` is given.
    time : str, optional
        The column or variable holding the sample times, in s.
    units : mapping of str to str, optional
        Unit of each channel by its name in `u` and `y` (e.g. ``{"force": "N"}``); kept in
        :attr:`Record.units`, ``""`` where not given.

    Returns
    -------
    Record
        ``u`` of shape ``(N, m)``, ``y`` of shape ``(N, l)``, channel names as given,
        :attr:`Record.source` the path, :attr:`Record.history` ``("loaded from …",)``.

    Raises
    ------
    ValueError
        An unknown file type, a file that cannot be read, a missing column or variable, a
        non-numeric value, NaN or Inf, duplicated, backward or non-uniform time stamps, a
        `dt` that disagrees with the time column, neither `dt` nor `time`, fewer than 2
        samples, channels of different lengths.
    TypeError
        `u`, `y` or `time` not strings (or a sequence of strings for `u`, `y`).

    Warns
    -----
    UserWarning
        A constant channel, a clipped channel, a resonance too close to the Nyquist
        frequency.

    Examples
    --------
    The flexible robot arm of DaISy (one 1024 × 2 MATLAB variable, input in column 0; the
    sample time is not given, so ``dt = 1`` and frequencies are in cycles per sample):

    >>> import pathlib, cvib
    >>> from cvib import datasets
    >>> rec = cvib.load_record(datasets.path("robot-arm"),
    ...                        u="robot_arm_dat[0]", y="robot_arm_dat[1]", dt=1.0)
    >>> rec.u.shape, rec.output_names, [round(f, 3) for f in rec.resonances_hz()]
    ((1024, 1), ('robot_arm_dat[1]',), [0.133])

    A CSV file with a time column:

    >>> import tempfile
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> _ = (folder / "run.csv").write_text("t,volt,um\\n0.000,1,5\\n0.001,-1,4\\n0.002,1,6\\n")
    >>> rec = cvib.load_record(folder / "run.csv", u="volt", y="um", time="t",
    ...                        units={"volt": "V", "um": "µm"})
    >>> rec.dt, rec.y[:, 0].tolist(), rec.units["um"]
    (0.001, [5.0, 4.0, 6.0], 'µm')
    """
    path = Path(path)
    inputs = _channel_list("u", u)
    outputs = _channel_list("y", y)
    if time is not None and not isinstance(time, str):
        raise TypeError(f"time must be a column name (str), got {type(time).__name__}")
    if dt is not None:
        dt = check_positive("dt", dt)
    wanted = inputs + outputs + ([time] if time is not None else [])
    dup = sorted({x for x in wanted if wanted.count(x) > 1})
    if dup:
        raise ValueError(
            f"{path}: {noun(len(dup), 'column')} {dup} named more than once in u, y and time"
        )
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise ValueError(
            f"{path}: unknown file type {path.suffix or '(no suffix)'!r}; load_record reads "
            f"{', '.join(SUFFIXES)} files (CSV with a header, NumPy, MATLAB)"
        )
    if not path.is_file():
        raise ValueError(f"{path}: no such file")
    reader = {".csv": _read_csv, ".npz": _read_npz, ".mat": _read_mat}[suffix]
    columns, line_offset, available = reader(path, wanted)
    n = {len(v) for v in columns.values()}
    if len(n) > 1:
        lengths = {k: len(v) for k, v in columns.items()}
        raise ValueError(f"{path}: the channels have different lengths {lengths}")
    n_samples = n.pop()
    if n_samples < 2:
        raise ValueError(f"{path}: {counted(n_samples, 'sample')}; a record needs at least 2")
    for name in wanted:
        _check_finite(path, name, columns[name], line_offset)
    if time is not None:
        dt = _dt_from_time(path, time, columns[time], dt, line_offset)
        t = columns[time]
    elif dt is None:
        hint = _time_hint(available)
        raise ValueError(f"{path}: give dt= (the sample time in s) or time= (its column){hint}")
    else:
        t = dt * np.arange(n_samples)
    record = Record(
        t=t,
        u=np.column_stack([columns[name] for name in inputs]),
        y=np.column_stack([columns[name] for name in outputs]),
        dt=dt,
        input_names=tuple(inputs),
        output_names=tuple(outputs),
        units=_check_units(path, units, inputs + outputs),
        source=str(path),
        history=(f"loaded from {path}",),
    )
    for message in _quality_warnings(record):
        warnings.warn(f"{path}: {message}", UserWarning, stacklevel=2)
    return record


# --------------------------------------------------------------------------------------
# Readers: each returns {name: 1-D float array} for the wanted names, the file line of
# sample 0 (CSV) or None, and the names the file holds
# --------------------------------------------------------------------------------------
def _read_csv(path: Path, wanted: list[str]) -> tuple[dict[str, np.ndarray], int | None, list]:
    try:
        with open(path, newline="", encoding="utf-8-sig") as handle:
            sample = handle.read(CSV_SNIFF_BYTES)
        try:
            sep = csv.Sniffer().sniff(sample, delimiters=",;\t").delimiter
        except csv.Error:
            sep = ","
        frame = pd.read_csv(
            path,
            sep=sep,
            skip_blank_lines=False,
            skipinitialspace=True,
            encoding="utf-8-sig",
        )
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: not a readable CSV file with a header ({exc})") from None
    frame.columns = [str(c).strip() for c in frame.columns]
    missing = [name for name in wanted if name not in frame.columns]
    if missing:
        raise ValueError(f"{path}: no column {missing[0]!r}; the header has {list(frame.columns)}")
    out = {}
    for name in wanted:
        column = frame[name]
        if column.dtype.kind in "biuf":
            out[name] = column.to_numpy(dtype=float)
            continue
        # a column pandas could not read as numbers: find the first cell that is neither a
        # number nor empty (empty cells and NaN spellings are reported as NaN afterwards)
        text = column.astype(str).str.strip()
        values = pd.to_numeric(text, errors="coerce").to_numpy(dtype=float)
        bad = np.isnan(values) & column.notna().to_numpy() & (text != "").to_numpy()
        bad &= ~text.str.lower().isin(("nan", "na", "n/a", "null")).to_numpy()
        if np.any(bad):
            k = int(np.flatnonzero(bad)[0])
            raise ValueError(
                f"{path}: column {name!r}, row {k} (line {k + 2}): {text.iloc[k]!r} is not "
                "a number"
            )
        out[name] = values
    return out, 2, list(frame.columns)


def _read_npz(path: Path, wanted: list[str]) -> tuple[dict[str, np.ndarray], int | None, list]:
    try:
        with np.load(path, allow_pickle=False) as data:
            variables = {k: data[k] for k in data.files}
    except (ValueError, OSError, zipfile.BadZipFile) as exc:
        raise ValueError(f"{path}: not a readable NumPy .npz file ({exc})") from None
    return _pick(path, variables, wanted, "array"), None, sorted(variables)


def _read_mat(path: Path, wanted: list[str]) -> tuple[dict[str, np.ndarray], int | None, list]:
    try:
        variables = scipy.io.loadmat(path, squeeze_me=False)
    except NotImplementedError:
        raise ValueError(
            f"{path}: a MATLAB v7.3 (HDF5) file, which scipy.io cannot read: save it in "
            "MATLAB with save(..., '-v7'), or read it with h5py and use Record.from_arrays"
        ) from None
    except (ValueError, OSError, TypeError) as exc:
        raise ValueError(f"{path}: not a readable MATLAB .mat file ({exc})") from None
    variables = {k: v for k, v in variables.items() if not k.startswith("__")}
    return _pick(path, variables, wanted, "variable"), None, sorted(variables)


def _pick(
    path: Path, variables: Mapping[str, np.ndarray], wanted: list[str], kind: str
) -> dict[str, np.ndarray]:
    """The wanted channels (``name`` or ``name[j]``) of NPZ arrays or MATLAB variables."""
    out = {}
    for want in wanted:
        name, col = want, None
        match = _INDEXED.match(want)
        if want not in variables and match:
            name, col = match["name"], int(match["col"])
        if name not in variables:
            raise ValueError(f"{path}: no {kind} {name!r}; the file has {sorted(variables)}")
        arr = np.asarray(variables[name])
        if arr.dtype.kind not in "biuf":
            raise ValueError(
                f"{path}: {kind} {name!r} holds {arr.dtype} data, not real numbers (a "
                "struct, cell, string or complex array)"
            )
        arr = arr.astype(float)
        if arr.ndim == 2 and arr.shape[1] > arr.shape[0]:
            arr = arr.T  # one channel per row, as MATLAB's row vectors
        if arr.ndim == 2 and arr.shape[1] == 1:
            arr = arr[:, 0]
        if col is None:
            if arr.ndim != 1:
                raise ValueError(
                    f"{path}: {kind} {name!r} has shape {np.shape(variables[name])}, not one "
                    f"channel: select a column, e.g. {name + '[0]'!r}"
                )
            out[want] = arr
            continue
        if arr.ndim == 1 and col == 0:
            out[want] = arr
        elif arr.ndim == 2 and col < arr.shape[1]:
            out[want] = arr[:, col]
        else:
            width = 1 if arr.ndim == 1 else arr.shape[1]
            raise ValueError(
                f"{path}: {kind} {name!r} has {counted(width, 'column')}, "
                f"no column {col} ({want!r})"
            )
    return out


# --------------------------------------------------------------------------------------
# Checks
# --------------------------------------------------------------------------------------
def _where(k: int, line_offset: int | None) -> str:
    return f"row {k}" + ("" if line_offset is None else f" (line {k + line_offset})")


def _check_finite(path: Path, name: str, values: np.ndarray, line_offset: int | None) -> None:
    bad = ~np.isfinite(values)
    if np.any(bad):
        k = int(np.flatnonzero(bad)[0])
        what = "empty or NaN" if np.isnan(values[k]) else f"{values[k]:g}"
        raise ValueError(
            f"{path}: column {name!r}, {_where(k, line_offset)}: the value is {what} "
            f"({counted(int(bad.sum()), 'non-finite value')} in the column)"
        )


def _dt_from_time(
    path: Path, name: str, t: np.ndarray, dt: float | None, line_offset: int | None
) -> float:
    steps = np.diff(t)
    for k in np.flatnonzero(steps <= 0)[:1] + 1:
        what = "duplicated" if steps[k - 1] == 0 else "going backwards"
        raise ValueError(
            f"{path}: column {name!r}, {_where(int(k), line_offset)}: time stamp {what} "
            f"(t = {t[k]:g} s after {t[k - 1]:g} s)"
        )
    mean_step = float((t[-1] - t[0]) / (len(t) - 1))
    # the median step points at the row of a gap; the mean step (the dt used) must agree too
    for typical, label in ((float(np.median(steps)), "median"), (mean_step, "mean")):
        off = np.abs(steps - typical) > TIME_TOLERANCE * typical
        if np.any(off):
            k = int(np.flatnonzero(off)[0]) + 1
            raise ValueError(
                f"{path}: column {name!r}, {_where(k, line_offset)}: non-uniform time stamps "
                f"— the step to this row is {steps[k - 1]:g} s, the {label} step "
                f"{typical:g} s; resample the record onto a uniform grid first"
            )
    if dt is not None:
        if abs(dt - mean_step) > TIME_TOLERANCE * mean_step:
            raise ValueError(
                f"{path}: column {name!r}, {_where(1, line_offset)}: dt = {dt:g} s disagrees "
                f"with the time column's step {mean_step:g} s; give one of them"
            )
        return dt
    return mean_step


def _time_hint(available: Sequence[str]) -> str:
    """A hint naming the file's columns that look like times."""
    timely = [a for a in available if a.lower() in ("t", "time") or "time" in a.lower()]
    return f"; the file has {timely!r}, which may be it" if timely else ""


def _check_units(
    path: Path, units: Mapping[str, str] | None, channels: list[str]
) -> dict[str, str]:
    if units is None:
        return {}
    if not isinstance(units, Mapping):
        raise TypeError(f"units must be a mapping of channel name to unit, got {type(units)}")
    unknown = sorted(set(units) - set(channels))
    if unknown:
        raise ValueError(
            f"{path}: units names {noun(len(unknown), 'column')} {unknown} that are not loaded; "
            "the channels are "
            f"{channels}"
        )
    return dict(units)


def _runs(mask: np.ndarray) -> np.ndarray:
    """Lengths of the runs of True in a boolean array."""
    edges = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    return np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)


def _quality_warnings(record: Record) -> list[str]:
    """The warnings :func:`load_record` gives: constant, clipped, dead, under-sampled."""
    messages = []
    channels = [(n, record.u[:, k]) for k, n in enumerate(record.input_names)]
    channels += [(n, record.y[:, k]) for k, n in enumerate(record.output_names)]
    for name, x in channels:
        if np.ptp(x) == 0:
            messages.append(
                f"column {name!r} is constant ({x[0]:g}): it carries no information (a "
                "constant input excites nothing; check the channel)"
            )
            continue
        if len(np.unique(x)) <= DESIGNED_LEVELS:
            continue
        for label, level in (("maximum", x.max()), ("minimum", x.min())):
            at = x == level
            runs = _runs(at)
            if runs.size and runs.max() >= CLIP_RUN:
                first = int(np.flatnonzero(at)[0])
                messages.append(
                    f"column {name!r} looks clipped: it sits at its {label} {level:g} for "
                    f"{int(runs.max())} samples in a row ({int(at.sum())} samples in all, "
                    f"from row {first}); a saturated amplifier or converter makes the "
                    "record nonlinear (a coarsely quantised, slowly varying signal can "
                    "look like this too)"
                )
        dead = _dead_stretches(x[:, None], record.u) if name in record.output_names else []
        if dead and not np.isin(dead[0][3], (x.max(), x.min())):
            _, start, length, value = dead[0]
            messages.append(
                f"column {name!r} is dead in a segment: it holds {value:g} for {length} "
                f"samples in a row from row {start}; a disconnected or dropped-out sensor "
                "makes that stretch fit nothing (cut the record before or after it, or "
                "leave the channel out)"
            )
    slow = [f for f in record.resonances_hz() if f * MIN_SAMPLES_PER_PERIOD > record.fs]
    if slow:
        messages.append(
            f"the sample rate {record.fs:.4g} Hz is too low for the "
            f"{noun(len(slow), 'resonance')} at "
            f"{_hz(slow)}: fewer than {MIN_SAMPLES_PER_PERIOD:g} samples per period, in the "
            "upper half of the Nyquist band, where the anti-alias filter distorts them and "
            "modes above Nyquist fold onto the record; sample faster if you can"
        )
    return messages


def _resonances(u: np.ndarray, y: np.ndarray, dt: float) -> list[float]:
    """In-band, coherent peaks of the summed H1 gain (see :meth:`Record.resonances_hz`)."""
    return resonance_peaks_hz(
        u,
        y,
        dt=dt,
        prominence_db=RESONANCE_PROMINENCE_DB,
        input_band_db=INPUT_BAND_DB,
        min_coherence=RESONANCE_COHERENCE,
    )


# --------------------------------------------------------------------------------------
# Small helpers
# --------------------------------------------------------------------------------------
def _channel_list(name: str, value: str | Sequence[str]) -> list[str]:
    if isinstance(value, str):
        return [value]
    if not isinstance(value, Sequence) or not value:
        raise TypeError(f"{name} must be a column name or a non-empty list of them")
    if not all(isinstance(v, str) for v in value):
        raise TypeError(f"{name} must hold column names (str), got {list(value)!r}")
    return list(value)


def _names(arg: str, names: Sequence[str], count: int, prefix: str) -> tuple[str, ...]:
    if isinstance(names, str):
        names = (names,)
    names = tuple(names)
    if not names:
        return tuple(f"{prefix}{k}" for k in range(count))
    if len(names) != count or not all(isinstance(n, str) and n for n in names):
        raise ValueError(f"{arg} must hold {counted(count, 'non-empty name')}, got {list(names)}")
    return names


def _finite_array(name: str, value: Any, ndim: int) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be array-like of real numbers") from None
    if ndim == 2 and arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != ndim or (ndim == 2 and arr.shape[1] < 1):
        raise ValueError(f"{name} must have {counted(ndim, 'dimension')}, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        k = int(np.flatnonzero(~np.all(np.isfinite(arr.reshape(len(arr), -1)), axis=1))[0])
        raise ValueError(f"{name} must be finite: row {k} holds NaN or Inf")
    arr.setflags(write=False)
    return arr


def _first_bad_step(t: np.ndarray, dt: float) -> int | None:
    off = np.abs(np.diff(t) - dt) > TIME_TOLERANCE * dt
    return int(np.flatnonzero(off)[0]) + 1 if np.any(off) else None


def _stages(q: int) -> list[int]:
    """Factors of ``q``, each at most :data:`MAX_DECIMATION_STAGE`, largest first."""
    stages, rest = [], q
    while rest > 1:
        stage = next(
            (s for s in range(min(rest, MAX_DECIMATION_STAGE), 1, -1) if rest % s == 0), None
        )
        if stage is None:
            raise ValueError(
                f"q={q} has the prime factor {rest} > {MAX_DECIMATION_STAGE}: decimate by a "
                "nearby factor whose prime factors are at most 13"
            )
        stages.append(stage)
        rest //= stage
    return stages


def _hz(freqs: Sequence[float]) -> str:
    return ", ".join(f"{f:.4g}" for f in freqs) + " Hz"
