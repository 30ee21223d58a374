"""The book's live explorers in Jupyter (ipywidgets).

:func:`lqg_explorer` and :func:`identification_explorer` return an ``ipywidgets.VBox``.
ipywidgets is imported inside them, so importing this module needs neither ipywidgets nor
a front-end. What they show is computed by :mod:`cvib.book.views`, the same views the
static book's operable figures (:mod:`cvib.book.static_explorers`) draw.

The explorers draw into one figure made once (fixed axes, artists updated in place) and
show it as a PNG; each update computes the view, draws and writes the text inside one
guard, so a failure shows its message and never leaves the previous numbers standing.
Drawing reads the view only and sets no control: the controls decide the view, never the
other way round. Views are kept in a small LRU cache inside each explorer (not in the
module).

Examples
--------
>>> from cvib.book import paper
>>> from cvib.book.widgets import lqg_explorer
>>> callable(lqg_explorer)
True
"""

from __future__ import annotations

import functools
import html
import io
from collections import OrderedDict
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from .. import lqg
from .views import (
    CACHE_SIZE,
    IDENTIFICATION_EXCITATIONS,
    IDENTIFICATION_F_MIN,
    IDENTIFICATION_RATES,
    LQG_POINTS,
    IdentificationView,
    LQGView,
    _IdentificationViews,
    _LQGViews,
    _paper_disturbances,
    advise,
)

__all__ = ["identification_explorer", "lqg_explorer"]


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
    top = max(10.0, 10 ** np.ceil(np.log10(v.peak))) if v.stable else 10.0
    bottom = min(0.1, 10 ** np.floor(np.log10(max(np.nanmin(v.s_abs), 1e-6)))) if v.stable else 0.1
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
    if not v.stable:  # no |S| of a loop that does not settle: say so, draw no peak
        parts["peak"].set_data([], [])
        peak_text.xy = (lo_x + 0.02 * (nyq - lo_x), 1.0)
        peak_text.set_text(v.summary)
    else:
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
    slider: one update). Each update is :func:`~cvib.book.views.lqg_view`; the text line is its
    :attr:`LQGView.summary` ("no suppression", "suppressed 73.5 %", "amplified ×1.64").

    Parameters
    ----------
    model : control.StateSpace, optional
        Discrete SISO plant (default: the published model at dt = 5 ms,
        ``cvib.book.paper.published_model(0.005)``).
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

    >>> from cvib.book.widgets import lqg_explorer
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
    from ..sim import rig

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
    parts["title"].set_text(f"{v.excitation} at {v.fs:.0f} Hz, order {v.order}, seed {v.seed}")


def identification_explorer(
    *,
    excitation: str = "chirp 0–100 Hz",
    fs: float = 1000.0,
    noise_std_um: float | None = None,
    order: int = 4,
    horizon: int | None = None,
    duration: float = 10.0,
    seed: int = 0,
):
    """Controls for the identification protocol, showing the identified model live.

    Each change is :func:`~cvib.book.views.identification_view`: the identified magnitude
    against the exact sampled rig, the poles in the z-plane, and a text line with the
    validation fit, RMSE, horizon, poles in Hz with damping and any warning (its advice
    naming these controls).
    Records are cached per (excitation, fs, seed, length, noise), so changing only the
    order or the horizon re-identifies on the same data. While "auto horizon" is ticked the
    horizon slider is disabled, in the browser itself (``ipywidgets.jsdlink``: keys pressed
    right after unticking reach the slider), and shows the automatic horizon of the
    chosen fs.

    Parameters
    ----------
    excitation : str, default "chirp 0–100 Hz"
        Initial excitation, a key of :data:`IDENTIFICATION_EXCITATIONS`.
    fs : float, default 1000.0
        Initial sample rate in Hz, one of :data:`IDENTIFICATION_RATES`.
    noise_std_um : float, optional
        Initial sensor noise per internal sample in µm (default
        :data:`cvib.sim.rig.NOISE_STD_UM`; 0.01 … 1000).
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

    >>> from cvib.book.widgets import identification_explorer
    >>> identification_explorer(excitation="PRBS", fs=200)  # doctest: +SKIP
    """
    import ipywidgets as widgets

    from ..sim import rig
    from ..subspace import suggest_horizon
    from . import protocol

    if fs not in IDENTIFICATION_RATES:
        raise ValueError(f"fs must be one of {IDENTIFICATION_RATES} Hz, got {fs!r}")
    style = {"description_width": "initial"}
    exc = widgets.Dropdown(
        options=list(IDENTIFICATION_EXCITATIONS),
        value=excitation,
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

    def auto_horizon() -> int:
        """The protocol's default horizon at the chosen fs (2.5 first-mode periods)."""
        return suggest_horizon(protocol.first_mode_hz(), 1.0 / float(rate.value))

    auto = widgets.Checkbox(value=horizon is None, description="auto horizon", indent=False)
    rows = widgets.IntSlider(
        value=horizon or auto_horizon(),
        min=2,
        max=160,
        description="horizon (block rows)",
        continuous_update=False,
        disabled=horizon is None,
        style=style,
    )
    widgets.jsdlink((auto, "value"), (rows, "disabled"))  # in the browser: no round trip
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
            exc.value,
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
        lines = [html.escape(v.summary).replace(" · ", " &nbsp;|&nbsp; ")]
        lines += [f"<i>warning: {html.escape(advise(msg))}</i>" for msg in v.warnings]
        return "<br>".join(lines)

    def update(_change=None):
        _guarded(compute, draw, image, text, stage.blank)

    def on_rows(_change):
        if not auto.value:
            update()

    def on_rate_or_auto(_change):
        if auto.value:  # the slider shows the automatic horizon (on_rows ignores it)
            rows.value = auto_horizon()
        update()

    for wdg in (exc, noise, n, length, seed_box):
        wdg.observe(update, names="value")
    rows.observe(on_rows, names="value")
    rate.observe(on_rate_or_auto, names="value")
    auto.observe(on_rate_or_auto, names="value")
    box = widgets.VBox(
        [
            widgets.HBox([exc, rate, seed_box]),
            widgets.HBox([noise, n, length]),
            widgets.HBox([auto, rows]),
            text,
            image,
        ]
    )
    update()
    return box
