"""The views behind the book's explorers: plain computations, no widgets, no figures.

The live explorers (:mod:`cvib.book.widgets`) and the operable figures of the static book
(:mod:`cvib.book.static_explorers`) draw the same views, so both show the very same
numbers:

- :func:`lqg_view`: the sensitivity ``|S|`` of one output-weighted LQG design, its
  suppression band, its maximum and what it does to the disturbances;
- :func:`identification_view`: one run of the identification protocol: the identified
  magnitude against the exact sampled rig, poles, fit, RMSE and warnings.

Each returns a small frozen dataclass whose ``summary`` is the text line shown beside the
figure. The classes ``_LQGViews`` and ``_IdentificationViews`` keep a small LRU cache of
views per explorer (not per module), and the identification views also keep the rig
records per (excitation, fs, seed, length, noise), so changing only the order or the
horizon re-identifies without re-simulating.

Examples
--------
>>> from cvib.book import paper
>>> v = lqg_view(paper.published_model(0.005), q=1e-8, w=1e4)
>>> v.band_hz is None, v.summary.startswith("no suppression")
(True, True)
>>> ratio_phrase(2.364), ratio_phrase(0.05), ratio_phrase(1.004)
('amplified ×2.36', 'suppressed 95.0 %', 'unchanged')
"""

from __future__ import annotations

import functools
import math
import re
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from .. import loop, lqg
from .._lti import check_system
from .._validate import check_choice, check_integer, check_positive

__all__ = [
    "CACHE_SIZE",
    "IDENTIFICATION_EXCITATIONS",
    "IDENTIFICATION_F_MIN",
    "IDENTIFICATION_RATES",
    "LQG_POINTS",
    "SUPPRESSION_TOL",
    "IdentificationView",
    "LQGView",
    "advise",
    "identification_view",
    "lqg_view",
    "ratio_phrase",
]

#: ``|S|`` within this distance of 1 counts as "unchanged", and a design whose ``|S|`` never
#: drops below ``1 - SUPPRESSION_TOL`` as "no suppression" (no band edge is drawn). A choice
#: of presentation: a 1 % change of a vibration amplitude is below what the rig's sensor
#: noise lets one see, and it keeps rounding (``|S| = 1 - 1e-9`` at a tiny weight) from
#: being reported as a suppression band.
SUPPRESSION_TOL = 0.01

#: Frequencies per view (0 Hz to Nyquist) on which ``|S|`` and its maximum are evaluated.
LQG_POINTS = 801

#: Size of each explorer's LRU cache of views (and of identification records).
CACHE_SIZE = 64


def ratio_phrase(s: float) -> str:
    """What a closed/open amplitude ratio ``|S|`` does to a disturbance, in words.

    Parameters
    ----------
    s : float
        ``|S|`` at the disturbance's frequency (closed-loop / open-loop amplitude, ≥ 0).

    Returns
    -------
    str
        ``"suppressed 95.0 %"`` for ``s < 1 - SUPPRESSION_TOL``, ``"amplified ×2.36"`` for
        ``s > 1 + SUPPRESSION_TOL``, ``"unchanged"`` in between.

    Examples
    --------
    >>> ratio_phrase(0.265), ratio_phrase(1.64)
    ('suppressed 73.5 %', 'amplified ×1.64')
    """
    s = check_positive("s", s, strict=False)
    if s < 1.0 - SUPPRESSION_TOL:
        return f"suppressed {100.0 * (1.0 - s):.1f} %"
    if s > 1.0 + SUPPRESSION_TOL:
        return f"amplified ×{s:.2f}"
    return "unchanged"


# ----------------------------------------------------------------------------- LQG view
@dataclass(frozen=True)
class LQGView:
    """``|S|`` of one output-weighted LQG design and what it means (see :func:`lqg_view`).

    Attributes
    ----------
    q, w : float
        Output weight and input-noise variance of :func:`cvib.lqg.output_weighting`.
    estimator : str
        ``"current"`` or ``"predictor"``.
    f_hz : numpy.ndarray
        Frequencies, Hz, from 0 to the Nyquist frequency.
    s_abs : numpy.ndarray
        ``|S|`` at ``f_hz`` (closed-loop / open-loop amplitude at the sensor).
    band_hz : tuple of float or None
        ``(f_low, f_high)`` of the suppression band around the deepest notch
        (:func:`cvib.loop.suppression_band`), Hz; None when ``|S|`` never drops below
        ``1 - SUPPRESSION_TOL`` (no suppression).
    peak, peak_hz : float
        Largest ``|S|`` on ``f_hz`` and where it is, Hz (it may be 0 Hz).
    disturbances_hz, s_disturbances : tuple of float
        Disturbance frequencies (Hz) and ``|S|`` there.
    stable : bool
        Whether the closed loop on the model settles. If not, ``s_abs``, ``peak``,
        ``peak_hz`` and ``s_disturbances`` are NaN and ``band_hz`` is None
        (:mod:`cvib.loop`: no figure of a loop that does not settle).
    spectral_radius : float
        The closed loop's largest pole modulus.
    """

    q: float
    w: float
    estimator: str
    f_hz: np.ndarray = field(repr=False)
    s_abs: np.ndarray = field(repr=False)
    band_hz: tuple[float, float] | None
    peak: float
    peak_hz: float
    disturbances_hz: tuple[float, ...]
    s_disturbances: tuple[float, ...]
    stable: bool = True
    spectral_radius: float = math.nan

    @property
    def band_edge_hz(self) -> float | None:
        """Upper edge of the suppression band, Hz (None: no suppression)."""
        return None if self.band_hz is None else self.band_hz[1]

    @property
    def summary(self) -> str:
        """The text line beside the figure: band, maximum ``|S|``, each disturbance."""
        if not self.stable:
            return f"unstable loop (closed-loop radius {self.spectral_radius:.5g}): no |S|"
        if self.band_hz is None:
            parts = ["no suppression"]
        else:
            lo, hi = self.band_hz
            parts = [f"|S| < 1 from {lo:.1f} to {hi:.1f} Hz (band edge {hi:.1f} Hz)"]
        parts.append(f"max |S| {self.peak:.2f} at {self.peak_hz:.1f} Hz")
        parts += [
            f"{f:g} Hz: |S| {s:.3f}, {ratio_phrase(s)}"
            for f, s in zip(self.disturbances_hz, self.s_disturbances, strict=True)
        ]
        return " · ".join(parts)


def _paper_disturbances() -> tuple[float, ...]:
    from . import paper

    c = paper.claims()
    return (
        float(c["disturbance_35hz_frequency"]),
        float(c["disturbance_50hz_frequency"]),
    )


class _LQGViews:
    """Views of one plant: its frequency grid fixed, designs kept in a bounded LRU."""

    def __init__(self, model, disturbances, n_points: int, cache_size: int):
        self.model = check_system("model", model, discrete=True, siso=True)
        self.f_hz = np.linspace(0.0, 0.5 / float(self.model.dt), n_points)
        self.disturbances = tuple(float(check_positive("disturbances", f)) for f in disturbances)
        self.design = functools.lru_cache(maxsize=cache_size)(self._design)

    def _design(self, q: float, w: float, estimator: str) -> lqg.LQGDesign:
        if estimator == "predictor":  # the same gains as the current form: reuse them
            return self.design(q, w, "current").with_estimator("predictor")
        return lqg.design(self.model, *lqg.output_weighting(self.model, q, w))

    def __call__(self, q: float, w: float, estimator: str) -> LQGView:
        q = check_positive("q", q)
        w = check_positive("w", w)
        estimator = check_choice("estimator", estimator, lqg.ESTIMATORS)
        d = self.design(q, w, estimator)
        rho = float(np.max(np.abs(d.closed_loop_poles)))
        f_all = np.concatenate([self.f_hz, self.disturbances])
        s = np.abs(loop.sensitivity(d, f_all)) if rho < 1.0 else np.full(f_all.size, np.nan)
        s_abs, s_dist = s[: self.f_hz.size], s[self.f_hz.size :]
        band = None
        if rho < 1.0 and s_abs.min() < 1.0 - SUPPRESSION_TOL:
            lo, hi = loop.suppression_band(d, n_points=self.f_hz.size)
            band = (float(lo), float(hi))
        i = int(np.argmax(s_abs)) if rho < 1.0 else 0
        return LQGView(
            q=q,
            w=w,
            estimator=estimator,
            f_hz=self.f_hz,
            s_abs=s_abs,
            band_hz=band,
            peak=float(s_abs[i]),
            peak_hz=float(self.f_hz[i]) if rho < 1.0 else math.nan,
            disturbances_hz=self.disturbances,
            s_disturbances=tuple(float(x) for x in s_dist),
            stable=rho < 1.0,
            spectral_radius=rho,
        )


def lqg_view(
    model,
    q: float,
    w: float,
    estimator: str = "current",
    *,
    disturbances: Sequence[float] | None = None,
    n_points: int = LQG_POINTS,
) -> LQGView:
    """``|S|`` of one output-weighted LQG design, its suppression band and its maximum.

    The design is :func:`cvib.lqg.design` with :func:`cvib.lqg.output_weighting`
    (``Q = q CᵀC, R = 1, W = w BBᵀ, V = 1``).

    Parameters
    ----------
    model : control.StateSpace
        Discrete SISO plant (the published or an identified model), sample time in s.
    q : float
        Output weight (> 0).
    w : float
        Input-noise variance (> 0).
    estimator : {"current", "predictor"}, default "current"
        Kalman filter form.
    disturbances : sequence of float, optional
        Disturbance frequencies in Hz (default: the paper's 35 and 50 Hz, from
        :func:`cvib.book.paper.claims`).
    n_points : int, default :data:`LQG_POINTS`
        Frequencies from 0 Hz to Nyquist.

    Returns
    -------
    LQGView

    Raises
    ------
    ValueError
        For a non-positive ``q`` or ``w``, an unknown estimator, or a model that is not a
        discrete SISO system.

    Examples
    --------
    >>> import cvib
    >>> v = lqg_view(cvib.book.paper.published_model(0.005), 0.1, 1e8, "predictor")
    >>> [round(x, 1) for x in v.band_hz], round(v.peak, 2)
    ([22.3, 39.9], 2.38)
    >>> ratio_phrase(v.s_disturbances[1])
    'amplified ×1.64'
    """
    n_points = check_integer("n_points", n_points, minimum=16)
    dist = _paper_disturbances() if disturbances is None else tuple(disturbances)
    return _LQGViews(model, dist, n_points, cache_size=1)(q, w, estimator)


# ------------------------------------------------------------------ identification view
#: Excitations offered by the identification explorers: label -> (kind, f0, f1) of
#: :func:`cvib.book.protocol.excitation_signal` (chirp bands in Hz).
IDENTIFICATION_EXCITATIONS = {
    "white Gaussian noise": ("noise", None, None),
    "PRBS": ("prbs", None, None),
    "chirp 0–100 Hz": ("chirp", 0.0, 100.0),
    "chirp 0–200 Hz": ("chirp", 0.0, 200.0),
    "chirp 0–300 Hz": ("chirp", 0.0, 300.0),
}

#: Sample rates (Hz) offered by the identification explorers, the paper's three.
IDENTIFICATION_RATES = (1000, 500, 200)

#: Lowest frequency (Hz) of the identification views' logarithmic frequency grid.
IDENTIFICATION_F_MIN = 1.0

#: Frequencies per identification view (log-spaced from F_MIN to Nyquist).
IDENTIFICATION_POINTS = 300


@dataclass(frozen=True)
class IdentificationView:
    """One run of the identification protocol, ready to draw (see :func:`identification_view`).

    Attributes
    ----------
    excitation : str
        Key of :data:`IDENTIFICATION_EXCITATIONS`.
    fs : float
        Sample rate, Hz.
    order, horizon : int
        Model order and block rows used.
    duration : float
        Identification record length, s (validation: half of it).
    seed : int
        Seed of the run.
    noise_std_um : float
        Sensor noise per internal sample, µm.
    f_hz : numpy.ndarray
        Frequencies, Hz (log-spaced up to Nyquist).
    rig_magnitude : numpy.ndarray
        ``|G|`` of the exact sampled rig (:meth:`cvib.sim.rig.Rig.plant`, exciter command in
        V before the amplifier → sensor reading in µm), µm/V.
    model_magnitude : numpy.ndarray
        ``|G|`` of the identified model, µm/V.
    poles, rig_poles : numpy.ndarray
        z-plane poles of the identified model and of the beam's modes sampled at ``fs``.
    modes : tuple of (float, float)
        ``(frequency in Hz, damping ratio)`` of each identified complex pole pair.
    metrics : dict
        :meth:`cvib.book.protocol.TrialResult.metrics` (``fit_percent``, ``rmse_um``, …).
    warnings : tuple of str
        The run's warnings without their advice (see :func:`advise`).
    """

    excitation: str
    fs: float
    order: int
    horizon: int
    duration: float
    seed: int
    noise_std_um: float
    f_hz: np.ndarray = field(repr=False)
    rig_magnitude: np.ndarray = field(repr=False)
    model_magnitude: np.ndarray = field(repr=False)
    poles: np.ndarray = field(repr=False)
    rig_poles: np.ndarray = field(repr=False)
    modes: tuple[tuple[float, float], ...]
    metrics: Mapping[str, float] = field(repr=False)
    warnings: tuple[str, ...]

    @property
    def summary(self) -> str:
        """The text line beside the figure: fit, RMSE, horizon, poles (warnings apart)."""
        m = self.metrics
        modes = ", ".join(f"{f:.2f} Hz (ζ {z:.4f})" for f, z in self.modes) or "no pole pair"
        if np.isfinite(m["rmse_um"]):
            scores = f"fit {m['fit_percent']:.1f} % · RMSE {m['rmse_um']:.3g} µm"
        else:
            scores = "fit — · RMSE — (the model's simulation diverged)"
        return (
            f"{scores} "
            f"(validation {self.duration / 2:g} s) · fs {self.fs:.0f} Hz · order "
            f"{self.order} · horizon {self.horizon} · poles: {modes}"
        )


#: The advice clause of a cvib warning ("; check the order …", "— use a richer input …"):
#: the views drop it, and each explorer appends advice naming its own controls.
_ADVICE = re.compile(r"(;| —| -) (use|check|consider|pass|try)\b.*$")

#: (words in the warning, advice in the live explorer, advice in the static page).
_HINTS = (
    (
        "persistently exciting",
        "choose a richer excitation, or untick 'auto horizon' and lower the horizon",
        "choose a richer excitation (the horizon is a control of the live explorer)",
    ),
    ("unstable", "change the order, the excitation or the horizon", "change the order"),
    ("noise floor", "lower the order", "lower the order"),
    ("diverged", "change the order or the excitation", "change the order or the excitation"),
    ("alias", "choose a higher fs or a narrower chirp", "choose a higher fs or a narrower chirp"),
)


def advise(message: str, *, live: bool = True) -> str:
    """A view's warning with advice that names a control of the explorer showing it.

    Parameters
    ----------
    message : str
        One of :attr:`IdentificationView.warnings` (its original advice already removed).
    live : bool, default True
        Advice for the live explorer (True) or for the static page's controls (False).

    Returns
    -------
    str

    Examples
    --------
    >>> advise("the identified A is unstable (largest |eigenvalue| = 1.0004)")
    'the identified A is unstable (largest |eigenvalue| = 1.0004) — change the order, \
the excitation or the horizon'
    """
    for key, live_hint, static_hint in _HINTS:
        if key in message:
            return f"{message} — {live_hint if live else static_hint}"
    return message


def _caught(caught) -> tuple[str, ...]:
    return tuple(dict.fromkeys(_ADVICE.sub("", str(w.message)) for w in caught))


def _records(excitation: str, fs: float, seed: int, duration: float, noise_std_um: float):
    """The two records of one protocol run (:func:`cvib.book.protocol.identification_records`:
    ``duration`` s to identify, half of it to validate) and the warnings they raised."""
    from . import protocol

    kind, f0, f1 = IDENTIFICATION_EXCITATIONS[excitation]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        records = protocol.identification_records(
            kind,
            fs,
            rng=seed,
            f0=f0,
            f1=f1,
            duration=duration,
            validation_duration=duration / 2,
            rig_options={"noise_std_um": noise_std_um},
        )
    return records, _caught(caught)


def _identify(rec_id, rec_val, order: int, horizon: int):
    """:func:`cvib.book.protocol.identify_records` and the warnings it raised."""
    from . import protocol

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        trial = protocol.identify_records(rec_id, rec_val, order=order, horizon=horizon)
    return trial, _caught(caught)


def _rig_response(fs: float, f_hz: np.ndarray):
    """|G| of the exact sampled rig (exciter channel) and the beam's poles sampled at fs."""
    from ..analysis import frequency_response
    from ..sim import rig
    from ..sim.beam import CantileverBeam

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the aliasing warning comes with the records
        plant = rig.Rig(fs).plant()
    g = np.abs(frequency_response(plant[0, 0], f_hz))
    s = np.linalg.eigvals(CantileverBeam().state_space(3).A)
    return g, np.exp(s / fs)


class _IdentificationViews:
    """Views of the identification protocol; records and rig responses kept in small LRUs."""

    def __init__(self, cache_size: int):
        self.records = functools.lru_cache(maxsize=cache_size)(_records)
        self.rig = functools.lru_cache(maxsize=len(IDENTIFICATION_RATES) + 2)(self._rig)

    @staticmethod
    def _rig(fs: float):
        f = np.geomspace(IDENTIFICATION_F_MIN, fs / 2, IDENTIFICATION_POINTS)
        return (f, *_rig_response(fs, f))

    def __call__(self, excitation, fs, *, order, horizon, duration, seed, noise_std_um):
        from .. import analysis
        from ..sim import rig

        if excitation not in IDENTIFICATION_EXCITATIONS:
            raise ValueError(
                f"excitation must be one of {tuple(IDENTIFICATION_EXCITATIONS)}, "
                f"got {excitation!r}"
            )
        fs = check_positive("fs", fs)
        order = check_integer("order", order, minimum=1)
        duration = check_positive("duration", duration)
        seed = check_integer("seed", seed, minimum=0)
        noise = rig.NOISE_STD_UM if noise_std_um is None else noise_std_um
        noise = check_positive("noise_std_um", noise, strict=False)
        if horizon is not None:  # None: the protocol's default (2.5 first-mode periods)
            horizon = check_integer("horizon", horizon, minimum=1)
        (rec_id, rec_val), notes = self.records(excitation, fs, seed, duration, noise)
        trial, more = _identify(rec_id, rec_val, order, horizon)
        f, g_rig, z_rig = self.rig(fs)
        model = trial.identified.model
        poles = np.asarray(trial.identified.poles)
        pairs = poles[poles.imag > 0]
        fk, zk = analysis.pole_frequencies(pairs, 1.0 / fs) if pairs.size else ([], [])
        return IdentificationView(
            excitation=excitation,
            fs=fs,
            order=order,
            horizon=int(trial.identified.horizon),
            duration=duration,
            seed=seed,
            noise_std_um=noise,
            f_hz=f,
            rig_magnitude=g_rig,
            model_magnitude=np.abs(analysis.frequency_response(model, f)),
            poles=poles,
            rig_poles=z_rig,
            modes=tuple(sorted((float(a), float(b)) for a, b in zip(fk, zk, strict=True))),
            metrics=trial.metrics(),
            warnings=tuple(dict.fromkeys(notes + more)),
        )


def identification_view(
    excitation: str = "chirp 0–100 Hz",
    fs: float = 1000.0,
    *,
    order: int = 4,
    horizon: int | None = None,
    duration: float = 10.0,
    seed: int = 0,
    noise_std_um: float | None = None,
) -> IdentificationView:
    """One run of the identification protocol, as the explorers draw it.

    The run of :func:`cvib.book.protocol.identification_trial` (N4SID, ``estimator=
    "output-error"``) with ``duration`` s to identify and ``duration / 2`` s to validate,
    and the identified magnitude against the exact sampled rig
    (:meth:`cvib.sim.rig.Rig.plant`: amplifier, beam, the sensor's moving average).

    Parameters
    ----------
    excitation : str, default "chirp 0–100 Hz"
        A key of :data:`IDENTIFICATION_EXCITATIONS`.
    fs : float, default 1000.0
        Sample rate in Hz.
    order : int, default 4
        Model order.
    horizon : int, optional
        Block rows; default :func:`cvib.subspace.suggest_horizon` of the first mode (2.5
        periods: 77 at 1 kHz, 39 at 500 Hz, 16 at 200 Hz).
    duration : float, default 10.0
        Identification record length in s.
    seed : int, default 0
        Seed of the run (the same seed gives the same records at every order and horizon).
    noise_std_um : float, optional
        Sensor noise per internal sample in µm (default :data:`cvib.sim.rig.NOISE_STD_UM`).

    Returns
    -------
    IdentificationView

    Examples
    --------
    >>> v = identification_view("PRBS", 200.0, duration=4.0)
    >>> v.horizon, round(v.modes[0][0], 1), v.metrics["fit_percent"] > 90
    (16, 32.8, True)
    """
    return _IdentificationViews(cache_size=1)(
        excitation,
        fs,
        order=order,
        horizon=horizon,
        duration=duration,
        seed=seed,
        noise_std_um=noise_std_um,
    )
