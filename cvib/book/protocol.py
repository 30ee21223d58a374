"""The paper's identification protocol (§3.2): excite the virtual rig, identify, validate.

One run of :func:`identification_trial` draws an excitation signal (:func:`excitation_signal`:
white noise, a PRBS or a chirp, as in the paper's Table 2), drives the virtual rig with it
(:meth:`cvib.sim.rig.Rig.run`), identifies a subspace model (:func:`cvib.n4sid`) and scores
the model's *simulation* of a fresh validation record (:class:`TrialResult`).
:func:`identification_metrics` is the same run reduced to a dict of scalars, the shape that
:func:`cvib.sweeps.sweep` collects into a DataFrame; :func:`identification_records` and
:func:`identify_records` are its two halves (make the records once, identify them often).

The first natural frequency the paper measured (:func:`first_mode_hz`, read from
:func:`cvib.book.paper.claims`) sets the default horizon and picks the mode that is scored
(:func:`nearest_mode`).

Examples
--------
>>> from cvib.book import protocol
>>> protocol.first_mode_hz()
32.8
>>> m = protocol.identification_metrics(
...     excitation="prbs", fs=500.0, duration=4.0, validation_duration=2.0, rng=1
... )
>>> round(m["f1_hz"], 1), m["fit_percent"] > 90
(32.8, True)
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import metrics, signals
from .._docstrings import fill_doc
from .._validate import check_choice, check_integer, check_positive, check_real, check_rng
from ..analysis import pole_frequencies
from ..sim import rig
from ..subspace import n4sid, suggest_horizon
from . import paper

__all__ = [
    "ESTIMATORS",
    "EXCITATIONS",
    "TrialResult",
    "excitation_signal",
    "first_mode_hz",
    "identification_metrics",
    "identification_records",
    "identification_trial",
    "identify_records",
    "nearest_mode",
]

#: Excitation kinds understood by :func:`excitation_signal`.
EXCITATIONS = ("noise", "prbs", "chirp")

#: How :func:`identification_trial` obtains the model (the ``estimator`` of :func:`cvib.n4sid`).
ESTIMATORS = ("output-error", "shift", "states")


def first_mode_hz() -> float:
    """The first natural frequency the paper measured, in Hz (§2, Fig. 5).

    Read from :func:`cvib.book.paper.claims` (``first_natural_frequency``). It sets the default
    horizon of :func:`identification_trial` and picks the pole pair that
    :meth:`TrialResult.metrics` scores.

    Returns
    -------
    float
        Frequency in Hz.

    Examples
    --------
    >>> first_mode_hz()
    32.8
    """
    return float(paper.claims()["first_natural_frequency"])


def nearest_mode(poles: Any, dt: float, f_hz: float) -> tuple[float, float]:
    """Frequency (Hz) and damping ratio of the complex pole pair nearest ``f_hz``.

    Parameters
    ----------
    poles : array_like of complex
        z-plane poles of a discrete model; of each complex pair only the pole in the upper
        half-plane is read, real poles are passed over.
    dt : float
        Sample time of the model, s (> 0).
    f_hz : float
        The frequency that picks the pair, Hz.

    Returns
    -------
    (float, float)
        The pair's natural frequency in Hz and its damping ratio
        (:func:`cvib.analysis.pole_frequencies`); NaN and NaN when there is no complex pair.

    Raises
    ------
    ValueError
        For a non-positive `dt` or a non-finite `f_hz`.

    Examples
    --------
    >>> import numpy as np
    >>> s = [2 * np.pi * f * (-0.01 + 1j * np.sqrt(1 - 0.01**2)) for f in (32.8, 195.0)]
    >>> z = np.exp(np.array(s + list(np.conj(s))) * 1e-3)
    >>> [round(x, 6) for x in nearest_mode(z, 1e-3, 30.0)]
    [32.8, 0.01]
    >>> nearest_mode([0.5, 0.9], 1e-3, 30.0)
    (nan, nan)
    """
    dt = check_positive("dt", dt)
    f_hz = check_real("f_hz", f_hz)
    poles = np.asarray(poles, dtype=complex)
    pairs = poles[poles.imag > 0]
    if not pairs.size:
        return math.nan, math.nan
    f, z = pole_frequencies(pairs, dt)
    k = int(np.argmin(np.abs(f - f_hz)))
    return float(f[k]), float(z[k])


def excitation_signal(
    kind: str,
    duration: float,
    fs: float,
    *,
    rms: float = 1.0,
    f0: float | None = None,
    f1: float | None = None,
    rng: np.random.Generator | int | None = None,
) -> np.ndarray:
    """One excitation signal of the paper's Table 2, scaled to a common RMS.

    Parameters
    ----------
    kind : {"noise", "prbs", "chirp"}
        White Gaussian noise (std ``rms``), a maximum-length PRBS clocked every sample
        (±``rms``) or a linear chirp ``f0 → f1`` Hz (amplitude ``√2 · rms``).
    duration : float
        Length in s.
    fs : float
        Sample rate in Hz.
    rms : float, default 1.0
        RMS of the command in V, before the ×30 amplifier. Equal RMS gives every signal the
        same power, so that only its spectrum differs.
    f0, f1 : float, optional
        Chirp band in Hz (required for ``"chirp"``, ignored otherwise).
    rng : numpy.random.Generator or int, optional
        Randomness of noise and PRBS (the chirp is deterministic).

    Returns
    -------
    numpy.ndarray
        ``round(duration · fs)`` samples in V (before the amplifier).

    Raises
    ------
    ValueError
        For an unknown `kind`, a chirp without `f0` and `f1`, or a non-positive `duration`,
        `fs` or `rms`.

    Examples
    --------
    >>> import numpy as np
    >>> u = excitation_signal("chirp", 2.0, 500.0, rms=0.5, f0=0.0, f1=100.0)
    >>> u.shape, round(float(np.sqrt(np.mean(u**2))), 2)
    ((1000,), 0.5)
    >>> excitation_signal("prbs", 0.01, 1000.0, rng=0).tolist()
    [-1.0, 1.0, 1.0, 1.0, 1.0, -1.0, 1.0, -1.0, 1.0, 1.0]
    """
    kind = check_choice("kind", kind, EXCITATIONS)
    rms = check_positive("rms", rms)
    if kind == "noise":
        return signals.white_noise(duration, fs, std=rms, rng=rng)
    if kind == "prbs":
        return signals.prbs(duration, fs, amplitude=rms, rng=rng)
    if f0 is None or f1 is None:
        raise ValueError("a chirp needs its band: pass f0 and f1 in Hz")
    return signals.chirp(duration, fs, f0_hz=f0, f1_hz=f1, amplitude=np.sqrt(2.0) * rms)


@dataclass(frozen=True)
class TrialResult:
    """One identification run of the protocol (see :func:`identification_trial`).

    Parameters
    ----------
    identified : cvib.subspace.IdentifiedModel
        The subspace model identified on the first record.
    identification : cvib.sim.rig.RigRecord
        The identification record (u in V before the amplifier, y in µm).
    validation : cvib.sim.rig.RigRecord
        The fresh validation record (the same excitation kind, new noise and a new random
        excitation signal).
    y_sim : numpy.ndarray
        The model's *simulated* output on the validation record (µm), its initial state
        estimated by least squares from the measured output.
    """

    identified: Any
    identification: Any
    validation: Any
    y_sim: np.ndarray

    @property
    def error(self) -> np.ndarray:
        """Measured minus simulated validation output, µm."""
        return self.validation.y - self.y_sim

    def metrics(self) -> dict[str, float]:
        """Scalar scores: RMSE and max |error| (µm), fit (%), first-mode Hz and damping.

        Returns
        -------
        dict
            ``rmse_um``, ``max_abs_error_um``, ``fit_percent`` (simulation,
            :func:`cvib.metrics.nrmse_fit`; inf, inf and −inf when the simulation of an
            unstable model diverged, which :func:`identification_trial` warns about),
            ``y_rms_um`` (RMS of the measured validation output), ``f1_hz`` and ``zeta1``
            of the identified complex pole pair nearest :func:`first_mode_hz`
            (:func:`nearest_mode`; NaN if the model has no complex pair), ``horizon`` (the
            horizon the identification used, block rows).

        Examples
        --------
        >>> trial = identification_trial("prbs", 500.0, duration=4.0,
        ...                              validation_duration=2.0, rng=0)
        >>> sorted(trial.metrics())  # doctest: +NORMALIZE_WHITESPACE
        ['f1_hz', 'fit_percent', 'horizon', 'max_abs_error_um', 'rmse_um', 'y_rms_um',
         'zeta1']
        """
        y = self.validation.y
        f1, zeta1 = nearest_mode(self.identified.poles, self.identified.dt, first_mode_hz())
        if np.all(np.isfinite(self.y_sim)):
            scores = {
                "rmse_um": float(metrics.rmse(y, self.y_sim)),
                "max_abs_error_um": float(np.max(np.abs(self.error))),
                "fit_percent": float(metrics.nrmse_fit(y, self.y_sim)),
            }
        else:  # diverged simulation (see identification_trial's warning)
            scores = {"rmse_um": np.inf, "max_abs_error_um": np.inf, "fit_percent": -np.inf}
        return {
            **scores,
            "y_rms_um": float(np.sqrt(np.mean(y**2))),
            "f1_hz": f1,
            "zeta1": zeta1,
            "horizon": int(self.identified.horizon),
        }


#: The experiment's arguments, shared by :func:`identification_trial` and
#: :func:`identification_records` (see :func:`cvib._docstrings.fill_doc`).
_EXPERIMENT_DOC = """\
excitation : {"noise", "prbs", "chirp"}
    Excitation kind (:func:`excitation_signal`).
fs : float
    Sample rate in Hz of excitation and measurement (> 0).
rng : numpy.random.Generator or int
    Source of every random number of the two records, split into four independent
    streams: the two excitation signals and the two rig runs."""


@fill_doc(experiment=_EXPERIMENT_DOC)
def identification_trial(
    excitation: str,
    fs: float,
    *,
    rng: np.random.Generator | int | None,
    order: int = 4,
    horizon: int | None = None,
    weighting: str = "moesp",
    estimator: str = "output-error",
    **experiment: Any,
) -> TrialResult:
    """The paper's §3.2 protocol once: excite, preprocess, identify, validate.

    1. An excitation signal (:func:`excitation_signal`) of ``duration`` s drives the virtual
       rig (:meth:`cvib.sim.rig.Rig.run`), which applies the ×30 amplifier, the sensor's
       moving average, the sampling at ``fs`` and the mean and trend removal.
    2. :func:`cvib.n4sid` identifies an ``order``-state model, ``D = 0``, with ``horizon``
       block rows (default :func:`cvib.subspace.suggest_horizon` for :func:`first_mode_hz`:
       2.5 periods of the first mode), by the chosen ``estimator``.
    3. A fresh record of ``validation_duration`` s (the same kind of excitation, a new random
       excitation signal and new sensor noise) is *simulated* by the model from its input
       alone, the initial state estimated by least squares; the RMSE is taken on that
       simulation.

    It is :func:`identify_records` (step 2) applied to :func:`identification_records`
    (steps 1 and 3): call those two to identify the same records in several ways.

    Parameters
    ----------
    %(experiment)s
    order : int, default 4
        Model order (the paper's 4).
    horizon : int, optional
        Block rows; default from the first mode (see above).
    weighting : {"moesp", "n4sid", "cva"}, default "moesp"
        SVD weighting of :func:`cvib.n4sid`.
    estimator : {"output-error", "shift", "states"}, default "output-error"
        How the system matrices are obtained (the ``estimator`` of :func:`cvib.n4sid`):
        ``"output-error"``, ``A, C`` from the shift invariance of the observability
        matrix and ``B`` by output-error least squares on the whole record (needs only that
        every mode be excited); ``"shift"``, the same ``A, C`` with ``B`` from the
        projected data; ``"states"``, the state-sequence regression of the paper's eq. (8)
        for all of ``A, B, C``. The last two break down when the input is not persistently
        exciting of order ``2 · horizon`` (a 0–100 Hz chirp sampled at 1 kHz).
    **experiment
        The rest of the experiment, keywords of :func:`identification_records`: the chirp
        band ``f0``, ``f1`` (Hz), the record lengths ``duration`` and
        ``validation_duration`` (default 20 s and 10 s), the command ``rms`` (default 1 V
        before the amplifier) and ``rig_options`` (settings of :class:`cvib.sim.rig.Rig`
        besides ``fs``, e.g. ``noise_std_um``).

    Returns
    -------
    TrialResult
        Both records, the identified model and its simulation of the validation record.

    Raises
    ------
    TypeError
        For a non-number `fs`, a non-integer `order`, a non-mapping `rig_options`, a keyword
        that is not an experiment's.
    ValueError
        For an unknown `excitation` or `estimator`, a non-positive `fs`, `order` < 1.

    Warns
    -----
    UserWarning
        From :func:`identify_records`, when the model's simulation diverges (its scores are
        then inf).

    Examples
    --------
    >>> trial = identification_trial("noise", 500.0, duration=4.0, validation_duration=2.0,
    ...                              rng=0)
    >>> trial.identified.model.nstates, trial.identified.horizon, len(trial.y_sim)
    (4, 39, 1000)
    >>> round(trial.metrics()["f1_hz"], 1)
    32.8
    """
    check_integer("order", order, minimum=1)  # fail before the records are made
    check_choice("estimator", estimator, ESTIMATORS)
    records = identification_records(excitation, fs, rng=rng, **experiment)
    return identify_records(
        *records, order=order, horizon=horizon, weighting=weighting, estimator=estimator
    )


@fill_doc(experiment=_EXPERIMENT_DOC)
def identification_records(
    excitation: str,
    fs: float,
    *,
    rng: np.random.Generator | int | None,
    f0: float | None = None,
    f1: float | None = None,
    duration: float = 20.0,
    validation_duration: float = 10.0,
    rms: float = 1.0,
    rig_options: Mapping[str, Any] | None = None,
) -> tuple[rig.RigRecord, rig.RigRecord]:
    """Steps 1 and 3 of :func:`identification_trial`: the identification and validation records.

    The random streams are those of :func:`identification_trial`, so that
    ``identify_records(*identification_records(..., rng=s), ...)`` is
    ``identification_trial(..., rng=s, ...)``. Keep the records to identify them again with
    other options (order, horizon, weighting, estimator) on the very same data.

    Parameters
    ----------
    %(experiment)s
    f0, f1 : float, optional
        Chirp band in Hz.
    duration, validation_duration : float, default 20.0, 10.0
        Record lengths in s.
    rms : float, default 1.0
        Command RMS in V before the amplifier (see :func:`excitation_signal`).
    rig_options : mapping, optional
        Settings of the :class:`cvib.sim.rig.Rig` besides ``fs`` (e.g. ``noise_std_um``).

    Returns
    -------
    identification, validation : cvib.sim.rig.RigRecord
        u in V before the amplifier, y in µm.

    Raises
    ------
    TypeError
        For a non-number `fs`, an `rng` that is neither a Generator nor an int, or a
        non-mapping `rig_options`.
    ValueError
        For an unknown `excitation` or a non-positive `fs`.

    Examples
    --------
    >>> ident, valid = identification_records("prbs", 500.0, duration=4.0,
    ...                                       validation_duration=2.0, rng=0)
    >>> len(ident), len(valid), ident.fs
    (2000, 1000, 500.0)
    """
    excitation = check_choice("excitation", excitation, EXCITATIONS)
    fs = check_positive("fs", fs)
    if rig_options is not None and not isinstance(rig_options, Mapping):
        raise TypeError(
            f"rig_options must be a mapping of cvib.sim.rig.Rig settings, "
            f"got {type(rig_options).__name__}"
        )
    gen = check_rng("rng", rng, allow_none=True)
    r_u, r_rig, r_uv, r_rigv = gen.spawn(4)
    options = dict(rig_options or {})
    u_id = excitation_signal(excitation, duration, fs, rms=rms, f0=f0, f1=f1, rng=r_u)
    note = {"kind": excitation, "f0": f0, "f1": f1, "rms": rms}
    bench = rig.Rig(fs, **options)
    rec_id = bench.run(u_id, rng=r_rig, excitation=note)
    u_val = excitation_signal(excitation, validation_duration, fs, rms=rms, f0=f0, f1=f1, rng=r_uv)
    rec_val = bench.run(u_val, rng=r_rigv, excitation=note)
    return rec_id, rec_val


def identify_records(
    identification: rig.RigRecord,
    validation: rig.RigRecord,
    *,
    order: int = 4,
    horizon: int | None = None,
    weighting: str = "moesp",
    estimator: str = "output-error",
) -> TrialResult:
    """Step 2 of :func:`identification_trial`: identify on one record, simulate the other.

    Parameters
    ----------
    identification, validation : cvib.sim.rig.RigRecord
        Records at the same sample rate (e.g. from :func:`identification_records`).
    order : int, default 4
        Model order (the paper's 4).
    horizon : int, optional
        Block rows; default :func:`cvib.subspace.suggest_horizon` for :func:`first_mode_hz`
        at the records' sample rate.
    weighting : {"moesp", "n4sid", "cva"}, default "moesp"
        SVD weighting of :func:`cvib.n4sid`.
    estimator : {"output-error", "shift", "states"}, default "output-error"
        See :func:`identification_trial`.

    Returns
    -------
    TrialResult

    Raises
    ------
    TypeError
        For records that are not :class:`cvib.sim.rig.RigRecord`, a non-integer `order`.
    ValueError
        For records at different sample rates, `order` < 1, an unknown `estimator`.

    Warns
    -----
    UserWarning
        When the simulation of the identified model diverges (its scores are then inf).

    Examples
    --------
    >>> records = identification_records("noise", 500.0, duration=4.0,
    ...                                  validation_duration=2.0, rng=0)
    >>> fits = {n: identify_records(*records, order=n).metrics()["fit_percent"] > 90
    ...         for n in (2, 4)}
    >>> fits
    {2: True, 4: True}
    """
    for name, rec in (("identification", identification), ("validation", validation)):
        if not isinstance(rec, rig.RigRecord):
            raise TypeError(f"{name} must be a cvib.sim.rig.RigRecord, got {type(rec).__name__}")
    if identification.fs != validation.fs:
        raise ValueError(
            f"identification and validation must share a sample rate, got "
            f"{identification.fs:g} Hz and {validation.fs:g} Hz"
        )
    order = check_integer("order", order, minimum=1)
    estimator = check_choice("estimator", estimator, ESTIMATORS)
    fs = identification.fs
    if horizon is None:
        horizon = suggest_horizon(first_mode_hz(), 1.0 / fs)
    identified = n4sid(
        identification.u,
        identification.y,
        order,
        dt=1.0 / fs,
        horizon=horizon,
        weighting=weighting,
        estimator=estimator,
        feedthrough=False,
    )
    try:
        with np.errstate(all="ignore"):
            y_sim = np.asarray(identified.simulate(validation.u, validation.y), dtype=float)
    except np.linalg.LinAlgError:
        y_sim = np.full(validation.y.shape, np.inf)
    if not np.all(np.isfinite(y_sim)):
        rho = float(np.max(np.abs(identified.poles)))
        warnings.warn(
            f"the simulation of the identified model diverged (spectral radius {rho:.4g}): "
            "its RMSE is reported as inf",
            stacklevel=2,
        )
        y_sim = np.full(validation.y.shape, np.inf)
    return TrialResult(identified, identification, validation, y_sim)


def identification_metrics(**kwargs: Any) -> dict[str, float]:
    """:func:`identification_trial` reduced to :meth:`TrialResult.metrics` (for a sweep).

    Parameters
    ----------
    **kwargs
        Passed to :func:`identification_trial`.

    Returns
    -------
    dict
        See :meth:`TrialResult.metrics`; ``horizon`` only when the call leaves the horizon
        to the default. A given horizon is the caller's own setting, so that a sweep has
        one ``horizon`` column either way.

    Examples
    --------
    >>> from cvib.sweeps import grid, sweep
    >>> frame = sweep(identification_metrics,
    ...               grid(excitation=["prbs"], fs=[500.0], duration=[4.0],
    ...                    validation_duration=[2.0]),
    ...               seeds=[0, 1], progress=False)
    >>> frame[["seed", "horizon"]].to_dict("list")
    {'seed': [0, 1], 'horizon': [39, 39]}
    """
    scores = identification_trial(**kwargs).metrics()
    if kwargs.get("horizon") is not None:
        del scores["horizon"]
    return scores
