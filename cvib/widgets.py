"""The book's explorers: live in Jupyter (ipywidgets), and the views they draw.

Two layers, so that the live explorers and the operable figures of the static book
(:mod:`cvib.static_explorers`) show the very same numbers:

- *views*, plain computations without widgets or figures: :func:`lqg_view` (the
  sensitivity ``|S|`` of one output-weighted LQG design, its suppression band, its maximum
  and what it does to the disturbances) and :func:`identification_view` (one run of the
  identification protocol: the identified magnitude against the exact sampled rig, poles,
  fit, RMSE and warnings). Each returns a small frozen dataclass whose ``summary`` is the
  text line shown beside the figure.
- *explorers*, :func:`lqg_explorer` and :func:`identification_explorer`, which return an
  ``ipywidgets.VBox``. ipywidgets is imported inside them, so importing this module needs
  neither ipywidgets nor a front-end.

The explorers draw into one figure made once (fixed axes, artists updated in place) and
show it as a PNG; each update computes the view, draws and writes the text inside one
guard, so a failure shows its message and never leaves the previous numbers standing.
Views are kept in a small LRU cache inside each explorer (not in the module), and the
identification explorer also keeps the rig records per (excitation, fs, seed, length,
noise), so changing only the order or the horizon re-identifies without re-simulating.

Examples
--------
>>> import cvib
>>> from cvib.widgets import lqg_view
>>> v = lqg_view(cvib.paper.published_model(0.005), q=1e-8, w=1e4)
>>> v.band_hz is None, v.summary.startswith("no suppression")
(True, True)
>>> ratio_phrase(2.364), ratio_phrase(0.05), ratio_phrase(1.004)
('amplified ×2.36', 'suppressed 95.0 %', 'unchanged')
"""

from __future__ import annotations

import functools
import html
import io
import re
import warnings
from collections import OrderedDict
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import lqg
from ._lti import check_system
from ._validate import check_choice, check_integer, check_positive

__all__ = [
    "IDENTIFICATION_RATES",
    "IDENTIFICATION_SIGNALS",
    "LQG_POINTS",
    "SUPPRESSION_TOL",
    "IdentificationView",
    "LQGView",
    "advise",
    "identification_explorer",
    "identification_view",
    "lqg_explorer",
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
        (:func:`cvib.lqg.suppression_band`), Hz; None when ``|S|`` never drops below
        ``1 - SUPPRESSION_TOL`` (no suppression).
    peak, peak_hz : float
        Largest ``|S|`` on ``f_hz`` and where it is, Hz (it may be 0 Hz).
    disturbances_hz, s_disturbances : tuple of float
        Disturbance frequencies (Hz) and ``|S|`` there.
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

    @property
    def band_edge_hz(self) -> float | None:
        """Upper edge of the suppression band, Hz (None: no suppression)."""
        return None if self.band_hz is None else self.band_hz[1]

    @property
    def summary(self) -> str:
        """The text line beside the figure: band, maximum ``|S|``, each disturbance."""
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
        s = np.abs(lqg.sensitivity(d, np.concatenate([self.f_hz, self.disturbances])))
        s_abs, s_dist = s[: self.f_hz.size], s[self.f_hz.size :]
        band = None
        if s_abs.min() < 1.0 - SUPPRESSION_TOL:
            lo, hi = lqg.suppression_band(d, n_points=self.f_hz.size)
            band = (float(lo), float(hi))
        i = int(np.argmax(s_abs))
        return LQGView(
            q=q,
            w=w,
            estimator=estimator,
            f_hz=self.f_hz,
            s_abs=s_abs,
            band_hz=band,
            peak=float(s_abs[i]),
            peak_hz=float(self.f_hz[i]),
            disturbances_hz=self.disturbances,
            s_disturbances=tuple(float(x) for x in s_dist),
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
        :func:`cvib.paper.claims`).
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
    >>> v = lqg_view(cvib.paper.published_model(0.005), 0.1, 1e8, "predictor")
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
#: :func:`cvib.protocol.excitation` (chirp bands in Hz).
IDENTIFICATION_SIGNALS = {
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
    signal : str
        Key of :data:`IDENTIFICATION_SIGNALS`.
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
        ``|G|`` of the exact sampled rig (:func:`cvib.rig.sampled_plant`, exciter command in
        V before the amplifier → sensor reading in µm), µm/V.
    model_magnitude : numpy.ndarray
        ``|G|`` of the identified model, µm/V.
    poles, rig_poles : numpy.ndarray
        z-plane poles of the identified model and of the beam's modes sampled at ``fs``.
    modes : tuple of (float, float)
        ``(frequency in Hz, damping ratio)`` of each identified complex pole pair.
    metrics : dict
        :meth:`cvib.protocol.TrialResult.metrics` (``fit_percent``, ``rmse_um``, …).
    warnings : tuple of str
        The run's warnings without their advice (see :func:`advise`).
    """

    signal: str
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


def _records(signal: str, fs: float, seed: int, duration: float, noise_std_um: float):
    """The two records of one protocol run (:func:`cvib.protocol.identification_records`:
    ``duration`` s to identify, half of it to validate) and the warnings they raised."""
    from . import protocol

    kind, f0, f1 = IDENTIFICATION_SIGNALS[signal]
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
    """:func:`cvib.protocol.identify_records` and the warnings it raised."""
    from . import protocol

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        trial = protocol.identify_records(rec_id, rec_val, order=order, horizon=horizon)
    return trial, _caught(caught)


def _rig_response(fs: float, f_hz: np.ndarray):
    """|G| of the exact sampled rig (exciter channel) and the beam's poles sampled at fs."""
    from . import rig
    from .analysis import frequency_response
    from .beam import CantileverBeam

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the aliasing warning comes with the records
        plant = rig.sampled_plant(fs)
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

    def __call__(self, signal, fs, *, order, horizon, duration, seed, noise_std_um):
        from . import analysis, rig

        if signal not in IDENTIFICATION_SIGNALS:
            raise ValueError(
                f"signal must be one of {tuple(IDENTIFICATION_SIGNALS)}, got {signal!r}"
            )
        fs = check_positive("fs", fs)
        order = check_integer("order", order, minimum=1)
        duration = check_positive("duration", duration)
        seed = check_integer("seed", seed, minimum=0)
        noise = rig.NOISE_STD_UM if noise_std_um is None else noise_std_um
        noise = check_positive("noise_std_um", noise, strict=False)
        if horizon is not None:  # None: the protocol's default (2.5 first-mode periods)
            horizon = check_integer("horizon", horizon, minimum=1)
        (rec_id, rec_val), notes = self.records(signal, fs, seed, duration, noise)
        trial, more = _identify(rec_id, rec_val, order, horizon)
        f, g_rig, z_rig = self.rig(fs)
        model = trial.identified.model
        poles = np.asarray(trial.identified.poles)
        pairs = poles[poles.imag > 0]
        fk, zk = analysis.pole_frequencies(pairs, 1.0 / fs) if pairs.size else ([], [])
        return IdentificationView(
            signal=signal,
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
    signal: str = "chirp 0–100 Hz",
    fs: float = 1000.0,
    *,
    order: int = 4,
    horizon: int | None = None,
    duration: float = 10.0,
    seed: int = 0,
    noise_std_um: float | None = None,
) -> IdentificationView:
    """One run of the identification protocol, as the explorers draw it.

    The run of :func:`cvib.protocol.identification_trial` (N4SID, ``estimator=
    "output-error"``) with ``duration`` s to identify and ``duration / 2`` s to validate,
    and the identified magnitude against the exact sampled rig
    (:func:`cvib.rig.sampled_plant`: amplifier, beam, the sensor's moving average).

    Parameters
    ----------
    signal : str, default "chirp 0–100 Hz"
        A key of :data:`IDENTIFICATION_SIGNALS`.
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
        Sensor noise per internal sample in µm (default :data:`cvib.rig.NOISE_STD_UM`).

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
        signal,
        fs,
        order=order,
        horizon=horizon,
        duration=duration,
        seed=seed,
        noise_std_um=noise_std_um,
    )


# --------------------------------------------------------------------- live explorers
def _log_slider(widgets, value, lo, hi, description, readout_format):
    """A base-10 log slider from 10**lo to 10**hi that updates only on release."""
    return widgets.FloatLogSlider(
        value=value,
        base=10,
        min=lo,
        max=hi,
        step=0.25,
        description=description,
        continuous_update=False,
        style={"description_width": "initial"},
        readout_format=readout_format,
    )


def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def _error_html(exc: BaseException) -> str:
    return (
        '<span style="color:#b00020"><b>No result for these settings:</b> '
        f"{html.escape(type(exc).__name__)}: {html.escape(str(exc))}</span>"
    )


def _guarded(compute: Callable[[], Any], draw: Callable[[Any], str], image, text, blank):
    """Compute, draw and write the text in one guard; on failure show the error and a blank."""
    try:
        view = compute()
        text_html = draw(view)
    except Exception as exc:  # shown to the reader, never raised into the log
        text.value = _error_html(exc)
        try:
            image.value = blank()
        except Exception:  # no figure at all rather than a stale one
            image.value = b""
        return
    text.value = text_html


class _Stage:
    """One figure made once: fixed axes, artists updated in place, rendered to PNG.

    The static part (axes, ticks, grid, legend) is rendered once per axis setting and
    kept; each update restores it and draws only the ``dynamic`` artists over it (blitting),
    which is several times faster than drawing the whole figure.
    """

    def __init__(self, figsize, axes_rects, dpi=80):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        self.fig = Figure(figsize=figsize, dpi=dpi)
        FigureCanvasAgg(self.fig)
        self.axes = [self.fig.add_axes(r) for r in axes_rects]
        self.message = self.fig.text(0.5, 0.5, "", ha="center", va="center", fontsize=11)
        self.dynamic: list = []  # set by the explorer: the artists that change per view
        self._backgrounds: OrderedDict = OrderedDict()

    def _background(self):
        key = tuple((a.get_xscale(), a.get_xlim(), a.get_ylim()) for a in self.axes)
        if key in self._backgrounds:
            self._backgrounds.move_to_end(key)
            return self._backgrounds[key]
        shown = [a for a in self.dynamic if a.get_visible()]
        for artist in shown:
            artist.set_visible(False)
        self.fig.canvas.draw()
        for artist in shown:
            artist.set_visible(True)
        self._backgrounds[key] = self.fig.canvas.copy_from_bbox(self.fig.bbox)
        if len(self._backgrounds) > 8:
            self._backgrounds.popitem(last=False)
        return self._backgrounds[key]

    def png(self) -> bytes:
        """The figure as PNG: the cached static part with the dynamic artists drawn over it."""
        from PIL import Image

        canvas = self.fig.canvas
        canvas.restore_region(self._background())
        for artist in self.dynamic:
            self.fig.draw_artist(artist)
        rgb = np.asarray(canvas.buffer_rgba())[..., :3]
        buf = io.BytesIO()
        Image.fromarray(np.ascontiguousarray(rgb)).save(buf, format="png", compress_level=1)
        return buf.getvalue()

    def blank(self) -> bytes:
        """The figure emptied of data and titles, saying that there is no result."""
        hidden = [
            a
            for ax in self.axes
            for a in (*ax.lines, *ax.patches, *ax.texts, ax.title, ax.get_legend())
            if a is not None and a.get_visible()
        ] + [t for t in self.fig.texts if t is not self.message and t.get_visible()]
        for artist in hidden:
            artist.set_visible(False)
        self.message.set_text("no result: see the message above")
        out = _png(self.fig)
        for artist in hidden:
            artist.set_visible(True)
        return out


def _lqg_stage(targets: Mapping[float, float] | None):
    stage = _Stage((7.4, 3.3), [(0.1, 0.15, 0.86, 0.75)])
    ax = stage.axes[0]
    (s_line,) = ax.plot([], [], color="C0", lw=1.4, label="|S|")
    ax.axhline(1.0, color="0.4", lw=0.8)
    band = ax.axvspan(0.0, 1.0, color="C2", alpha=0.15, lw=0, label="|S| < 1")
    (edge,) = ax.plot([], [], color="C3", ls="--", lw=1, label="band edge")
    (dist,) = ax.plot([], [], "o", color="C1", label="disturbances")
    (peak,) = ax.plot([], [], "v", color="C3", ms=8, label="max |S|")
    peak_text = ax.annotate("", (0, 0), xytext=(6, 4), textcoords="offset points", fontsize=8)
    if targets:
        ax.plot(list(targets), list(targets.values()), "k+", ms=10, label="paper")
    ax.set_yscale("log")
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("|S| = closed / open amplitude")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7.5, loc="lower right", ncol=3)
    parts = {"s": s_line, "band": band, "edge": edge, "dist": dist, "peak": peak}
    title = stage.fig.text(0.53, 0.92, "", ha="center", va="bottom", fontsize=9.5)
    parts["title"] = title
    stage.dynamic = [band, s_line, edge, dist, peak, peak_text, title]
    return stage, parts, peak_text


def _draw_lqg(stage, parts, peak_text, v: LQGView, log_axis: bool) -> None:
    ax = stage.axes[0]
    nyq = float(v.f_hz[-1])
    lo_x = nyq / 1000 if log_axis else 0.0
    ax.set_xscale("log" if log_axis else "linear")
    ax.set_xlim(lo_x, nyq)
    keep = v.f_hz >= lo_x if log_axis else slice(None)
    parts["s"].set_data(v.f_hz[keep], v.s_abs[keep])
    top = max(10.0, 10 ** np.ceil(np.log10(v.peak)))
    bottom = min(0.1, 10 ** np.floor(np.log10(max(v.s_abs.min(), 1e-6))))
    ax.set_ylim(bottom, top)
    if v.band_hz is None:
        parts["band"].set_visible(False)
        parts["edge"].set_data([], [])
    else:
        lo, hi = v.band_hz
        parts["band"].set_visible(True)
        parts["band"].set_x(max(lo, lo_x))
        parts["band"].set_width(hi - max(lo, lo_x))
        parts["edge"].set_data([hi, hi], [bottom, top])
    parts["dist"].set_data(v.disturbances_hz, v.s_disturbances)
    x_peak = max(v.peak_hz, lo_x)  # 0 Hz sits on the left edge of a log axis
    parts["peak"].set_data([x_peak], [v.peak])
    peak_text.xy = (x_peak, v.peak)
    peak_text.set_text(f"max {v.peak:.2f} at {v.peak_hz:.1f} Hz")
    parts["title"].set_text(f"q = {v.q:.3g}, w = {v.w:.3g}, {v.estimator} estimator")


def lqg_explorer(
    model=None,
    *,
    q: float = 1.0,
    w: float = 1e4,
    estimator: str = "current",
    disturbances: Sequence[float] | None = None,
    targets: Mapping[float, float] | None = None,
    log_frequency: bool = False,
):
    """Sliders for the LQG weights, showing ``|S|``, the suppression band and its maximum live.

    The design is :func:`cvib.lqg.design` with :func:`cvib.lqg.output_weighting`
    (``Q = q CᵀC, R = 1, W = w BBᵀ, V = 1``); ``q`` and ``w`` are on log sliders (released
    slider: one update). Each update is :func:`lqg_view`; the text line is its
    :attr:`LQGView.summary` ("no suppression", "suppressed 73.5 %", "amplified ×1.64").

    Parameters
    ----------
    model : control.StateSpace, optional
        Discrete SISO plant (default: the published model at dt = 5 ms,
        ``cvib.paper.published_model(0.005)``).
    q : float, default 1.0
        Initial output weight (1e-8 … 1e6).
    w : float, default 1e4
        Initial input-noise variance (1e-6 … 1e8).
    estimator : {"current", "predictor"}, default "current"
        Initial Kalman filter form.
    disturbances : sequence of float, optional
        Disturbance frequencies in Hz (default: the paper's 35 and 50 Hz).
    targets : mapping, optional
        ``frequency (Hz) -> |S|`` marked with crosses (the paper's claims, say).
    log_frequency : bool, default False
        Start with a logarithmic frequency axis.

    Returns
    -------
    ipywidgets.VBox
        Children: the two sliders (an HBox), the estimator and frequency-axis toggles (an
        HBox), the text line (HTML) and the figure (Image).

    Examples
    --------
    In a notebook (needs ipywidgets and a front-end, so not run here):

    >>> from cvib.widgets import lqg_explorer
    >>> lqg_explorer(q=0.1, w=1e8, estimator="predictor")  # doctest: +SKIP
    """
    import ipywidgets as widgets

    from . import paper

    if model is None:
        model = paper.published_model(0.005)
    dist = _paper_disturbances() if disturbances is None else tuple(disturbances)
    views = _LQGViews(model, dist, LQG_POINTS, cache_size=CACHE_SIZE)
    view = functools.lru_cache(maxsize=CACHE_SIZE)(views)
    q_slider = _log_slider(widgets, q, -8, 6, "q (output weight)", ".1e")
    w_slider = _log_slider(widgets, w, -6, 8, "w (input noise)", ".1e")
    est = widgets.ToggleButtons(
        options=list(lqg.ESTIMATORS), value=estimator, description="estimator"
    )
    axis = widgets.ToggleButtons(
        options=["linear", "log"],
        value="log" if log_frequency else "linear",
        description="frequency axis",
    )
    text = widgets.HTML()
    stage, parts, peak_text = _lqg_stage(targets)
    image = widgets.Image(format="png")

    def draw(v: LQGView) -> str:
        _draw_lqg(stage, parts, peak_text, v, axis.value == "log")
        image.value = stage.png()
        return html.escape(v.summary).replace(" · ", " &nbsp;|&nbsp; ")

    def update(_change=None):
        _guarded(
            lambda: view(float(q_slider.value), float(w_slider.value), est.value),
            draw,
            image,
            text,
            stage.blank,
        )

    for wdg in (q_slider, w_slider, est, axis):
        wdg.observe(update, names="value")
    box = widgets.VBox(
        [widgets.HBox([q_slider, w_slider]), widgets.HBox([est, axis]), text, image]
    )
    update()
    return box


def _identification_stage():
    from . import rig

    stage = _Stage((8.6, 3.3), [(0.08, 0.15, 0.58, 0.76), (0.73, 0.15, 0.25, 0.76)])
    ax, az = stage.axes
    (g_rig,) = ax.plot([], [], color="0.55", lw=2.2, label="rig (exact, sampled)")
    (g_id,) = ax.plot([], [], color="C0", lw=1.2, label="identified")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_ylim(1e-2, 3e3)
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel(f"|G| (µm per V before the ×{rig.AMPLIFIER_GAIN:g} amplifier)", fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="lower left")
    circle = np.exp(2j * np.pi * np.linspace(0, 1, 200))
    az.plot(circle.real, circle.imag, color="0.6", lw=0.8)
    (p_rig,) = az.plot([], [], "o", mfc="none", color="0.4", ms=7)
    (p_id,) = az.plot([], [], "x", color="C0", ms=8)
    az.set_xlim(-1.15, 1.15)
    az.set_ylim(-1.15, 1.15)
    az.set_aspect("equal")
    az.set_title("poles: × identified, ○ rig", fontsize=9)
    az.grid(True, alpha=0.3)
    title = stage.fig.text(0.37, 0.93, "", ha="center", va="bottom", fontsize=9.5)
    stage.dynamic = [g_rig, g_id, p_rig, p_id, title]
    return stage, {"rig": g_rig, "id": g_id, "p_rig": p_rig, "p_id": p_id, "title": title}


def _draw_identification(stage, parts, v: IdentificationView) -> None:
    ax = stage.axes[0]
    ax.set_xlim(IDENTIFICATION_F_MIN, v.fs / 2)
    parts["rig"].set_data(v.f_hz, v.rig_magnitude)
    parts["id"].set_data(v.f_hz, v.model_magnitude)
    parts["p_rig"].set_data(v.rig_poles.real, v.rig_poles.imag)
    parts["p_id"].set_data(v.poles.real, v.poles.imag)
    parts["title"].set_text(f"{v.signal} at {v.fs:.0f} Hz, order {v.order}, seed {v.seed}")


def identification_explorer(
    *,
    signal: str = "chirp 0–100 Hz",
    fs: float = 1000.0,
    noise_std_um: float | None = None,
    order: int = 4,
    horizon: int | None = None,
    duration: float = 10.0,
    seed: int = 0,
):
    """Controls for the identification protocol, showing the identified model live.

    Each change is :func:`identification_view`: the identified magnitude against the exact
    sampled rig, the poles in the z-plane, and a text line with the validation fit, RMSE,
    horizon, poles in Hz with damping and any warning (its advice naming these controls).
    Records are cached per (excitation, fs, seed, length, noise), so changing only the
    order or the horizon re-identifies on the same data.

    Parameters
    ----------
    signal : str, default "chirp 0–100 Hz"
        Initial excitation, a key of :data:`IDENTIFICATION_SIGNALS`.
    fs : float, default 1000.0
        Initial sample rate in Hz, one of :data:`IDENTIFICATION_RATES`.
    noise_std_um : float, optional
        Initial sensor noise per internal sample in µm (default
        :data:`cvib.rig.NOISE_STD_UM`; 0.01 … 1000).
    order : int, default 4
        Initial model order (1 … 8).
    horizon : int, optional
        Initial block rows (2 … 160); default automatic (2.5 periods of the first mode).
    duration : float, default 10.0
        Initial identification record length in s (1 … 40; validation: half of it).
    seed : int, default 0
        Initial seed (0 … 99 999).

    Returns
    -------
    ipywidgets.VBox
        Children: three HBoxes of controls, the text line (HTML) and the figure (Image).

    Examples
    --------
    In a notebook (needs ipywidgets and a front-end, so not run here):

    >>> from cvib.widgets import identification_explorer
    >>> identification_explorer(signal="PRBS", fs=200)  # doctest: +SKIP
    """
    import ipywidgets as widgets

    from . import protocol, rig
    from .subspace import suggest_horizon

    if fs not in IDENTIFICATION_RATES:
        raise ValueError(f"fs must be one of {IDENTIFICATION_RATES} Hz, got {fs!r}")
    style = {"description_width": "initial"}
    sig = widgets.Dropdown(
        options=list(IDENTIFICATION_SIGNALS),
        value=signal,
        description="excitation",
        style=style,
    )
    rate = widgets.Dropdown(
        options=[(f"{r:d}", float(r)) for r in IDENTIFICATION_RATES],
        value=float(fs),
        description="fs (Hz)",
        style=style,
    )
    noise = _log_slider(
        widgets,
        rig.NOISE_STD_UM if noise_std_um is None else noise_std_um,
        -2,
        3,
        "sensor noise (µm)",
        ".2g",
    )
    n = widgets.IntSlider(
        value=order, min=1, max=8, description="order", continuous_update=False, style=style
    )
    auto = widgets.Checkbox(value=horizon is None, description="auto horizon", indent=False)
    rows = widgets.IntSlider(
        value=horizon or suggest_horizon(protocol.first_mode_hz(), 1.0 / fs),
        min=2,
        max=160,
        description="horizon (block rows)",
        continuous_update=False,
        disabled=horizon is None,
        style=style,
    )
    length = widgets.FloatSlider(
        value=duration,
        min=1.0,
        max=40.0,
        step=1.0,
        description="record (s)",
        continuous_update=False,
        readout_format=".0f",
        style=style,
    )
    seed_box = widgets.BoundedIntText(
        value=seed,
        min=0,
        max=99_999,
        description="seed",
        style=style,
        layout=widgets.Layout(width="150px"),
    )
    text = widgets.HTML()
    stage, parts = _identification_stage()
    image = widgets.Image(format="png")
    views = _IdentificationViews(cache_size=CACHE_SIZE)
    view = functools.lru_cache(maxsize=CACHE_SIZE)(views.__call__)

    def compute() -> IdentificationView:
        return view(
            sig.value,
            float(rate.value),
            order=int(n.value),
            horizon=None if auto.value else int(rows.value),
            duration=float(length.value),
            seed=int(seed_box.value),
            noise_std_um=float(noise.value),
        )

    def draw(v: IdentificationView) -> str:
        _draw_identification(stage, parts, v)
        image.value = stage.png()
        if auto.value and rows.value != v.horizon:
            rows.value = v.horizon  # show the automatic horizon (observer ignores it)
        lines = [html.escape(v.summary).replace(" · ", " &nbsp;|&nbsp; ")]
        lines += [f"<i>warning: {html.escape(advise(msg))}</i>" for msg in v.warnings]
        return "<br>".join(lines)

    def update(_change=None):
        _guarded(compute, draw, image, text, stage.blank)

    def on_rows(_change):
        if not auto.value:
            update()

    def on_auto(_change):
        rows.disabled = auto.value
        update()

    for wdg in (sig, rate, noise, n, length, seed_box):
        wdg.observe(update, names="value")
    rows.observe(on_rows, names="value")
    auto.observe(on_auto, names="value")
    box = widgets.VBox(
        [
            widgets.HBox([sig, rate, seed_box]),
            widgets.HBox([noise, n, length]),
            widgets.HBox([auto, rows]),
            text,
            image,
        ]
    )
    update()
    return box
