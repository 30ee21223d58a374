"""Operable figures for the static book: precomputed frames swapped by HTML form controls.

In the rendered pages there is no kernel, so the explorers of :mod:`cvib.book.widgets` cannot
run. Instead every combination of a few settings is computed when the book is built (the
same :func:`cvib.book.views.lqg_view` and :func:`cvib.book.views.identification_view` the live
explorers use), and one self-contained piece of HTML carries them: an inline SVG figure,
standard form controls (``<select>``, ``<input type="range">``: keyboard operable), the
numbers of each frame as text, the frames as JSON and a small script that swaps them.

Why this mechanism: curves drawn from arrays weigh a few kB per frame where a PNG frame
weighs 30–60 kB, so hundreds of frames fit in well under a megabyte; SVG is sharp at any
zoom, prints, and follows the page's text colour (dark mode); nothing is fetched, so the
page works offline; and a plotting library with its own widgets would add a large
JavaScript bundle and controls that are not plain form controls. The figure of the
initial frame is written into the HTML itself, so without JavaScript (or on paper) the
reader still sees a complete figure; the controls are hidden until the script runs
(never a dead control) and hidden in print (``@media print``).

Examples
--------
>>> import numpy as np, cvib
>>> from cvib.book.static_explorers import lqg_static_explorer
>>> x = lqg_static_explorer(cvib.book.paper.published_model(0.005),
...                         q_values=np.logspace(-2, 0, 3), w_values=[1e4],
...                         estimators=("current",))
>>> x.n_frames, '<input type="range"' in x.html, "@media print" in x.html
(3, True, True)
"""

from __future__ import annotations

import functools
import hashlib
import html
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._validate import check_integer
from . import views

__all__ = [
    "StaticExplorer",
    "identification_static_explorer",
    "lqg_static_explorer",
]

#: Size of the SVG drawing (viewBox units; it scales to the page width).
WIDTH, HEIGHT = 960, 400

#: Points per drawn |S| curve (the views are computed on more; see cvib.book.views).
CURVE_POINTS = 401

_SCRIPT = """
(function () {
  var root = document.getElementById(%(id)s);
  if (!root) { return; }
  var data = JSON.parse(root.querySelector("script.cvib-data").textContent);
  var controls = Array.prototype.slice.call(root.querySelectorAll("[data-axis]"));
  function el(name) { return root.querySelector('[data-k="' + name + '"]'); }
  function show() {
    var key = controls.map(function (c) { return c.value; }).join("|");
    var frame = data.frames[key];
    if (!frame) { return; }
    Object.keys(frame.c).forEach(function (name) {
      var xs = data.x[frame.c[name][0]], ys = frame.c[name][1], d = "";
      for (var i = 0; i < ys.length; i++) { d += (i ? "L" : "M") + xs[i] + "," + ys[i]; }
      el(name).setAttribute("d", d);
    });
    Object.keys(frame.a).forEach(function (name) {
      var node = el(name), attrs = frame.a[name];
      Object.keys(attrs).forEach(function (a) {
        if (a === "text") { node.textContent = attrs[a]; } else { node.setAttribute(a, attrs[a]); }
      });
    });
    var lines = root.querySelector(".cvib-summary");
    lines.textContent = "";
    frame.t.forEach(function (line) {
      var div = document.createElement("div");
      div.textContent = line;
      lines.appendChild(div);
    });
    controls.forEach(function (c) {
      if (c.type !== "range") { return; }
      var label = data.labels[c.dataset.axis][+c.value];
      root.querySelector('output[for="' + c.id + '"]').textContent = label;
      c.setAttribute("aria-valuetext", label);
    });
  }
  controls.forEach(function (c) {
    c.addEventListener("input", show);
    c.addEventListener("change", show);
  });
  root.querySelector("form").hidden = false;
  show();
})();
"""

_STYLE = """
#%(id)s { width: 100%%; max-width: 100%%; margin: 0.5em 0 1em; text-align: left; }
#%(id)s form { display: flex; flex-wrap: wrap; gap: 0.4em 1.4em; margin-bottom: 0.3em; }
#%(id)s form[hidden] { display: none; }
#%(id)s label { display: inline-flex; align-items: center; gap: 0.4em; }
#%(id)s output { min-width: 4.5em; font-variant-numeric: tabular-nums; }
#%(id)s svg { width: 100%%; height: auto; display: block; }
#%(id)s svg text { font: 19px sans-serif; fill: currentColor; }
#%(id)s .cvib-summary { font-size: 0.9em; min-height: 2.6em; }
@media print { #%(id)s form { display: none !important; } }
"""


@dataclass(frozen=True)
class StaticExplorer:
    """A self-contained operable figure (HTML with inline SVG, controls, frames, script).

    In Jupyter (and in a page built by Jupyter Book) it displays as its HTML.

    Parameters
    ----------
    kind : str
        What it explores (``"lqg"`` or ``"identification"``).
    html : str
        The HTML fragment: one ``<div>`` holding style, form, SVG, summary, data and script.
    n_frames : int
        Number of precomputed frames.
    """

    kind: str
    html: str
    n_frames: int

    @property
    def size_bytes(self) -> int:
        """Size of the HTML fragment in bytes (UTF-8): what it adds to a page."""
        return len(self.html.encode("utf-8"))

    def _repr_html_(self) -> str:
        return self.html

    def __repr__(self) -> str:
        return (
            f"<StaticExplorer {self.kind}: {self.n_frames} frames, {self.size_bytes / 1e3:.0f} kB>"
        )

    def save(self, path: str | Path) -> Path:
        """Write a standalone HTML page holding the explorer (for tests, or to share).

        Parameters
        ----------
        path : str or pathlib.Path
            File to write.

        Returns
        -------
        pathlib.Path
            The file written.
        """
        path = Path(path)
        title = html.escape(f"cvib {self.kind} explorer")
        path.write_text(
            f'<!DOCTYPE html>\n<html lang="en">\n<head><meta charset="utf-8">'
            f"<title>{title}</title></head>\n<body>\n{self.html}\n</body>\n</html>\n",
            encoding="utf-8",
        )
        return path


# ------------------------------------------------------------------------ SVG helpers
class _Plot:
    """A rectangle of the SVG with a linear or log x axis and a log y axis."""

    def __init__(self, box, xlim, ylim, *, xlog: bool):
        self.x0, self.y0, self.x1, self.y1 = box  # left, top, right, bottom (px)
        self.xlim, self.ylim, self.xlog = xlim, ylim, xlog

    def _t(self, v, lim, log):
        v = np.asarray(v, dtype=float)
        if log:
            with np.errstate(divide="ignore", invalid="ignore"):
                return (np.log10(v) - math.log10(lim[0])) / math.log10(lim[1] / lim[0])
        return (v - lim[0]) / (lim[1] - lim[0])

    def px(self, x) -> np.ndarray:
        """x pixels (rounded), clipped to the plot."""
        t = np.nan_to_num(self._t(x, self.xlim, self.xlog), nan=0.0, neginf=0.0, posinf=1.0)
        return np.rint(self.x0 + np.clip(t, 0, 1) * (self.x1 - self.x0)).astype(int)

    def py(self, y) -> np.ndarray:
        """y pixels (rounded) of a log axis, clipped to the plot."""
        t = np.nan_to_num(self._t(y, self.ylim, True), nan=0.0, neginf=0.0, posinf=1.0)
        return np.rint(self.y1 - np.clip(t, 0, 1) * (self.y1 - self.y0)).astype(int)

    def ys(self, y) -> list[int]:
        """:meth:`py` as a list of Python ints (a curve of a frame, for the JSON)."""
        return [int(v) for v in self.py(y)]

    def axes(self, xticks, xlabel: str, ylabel: str) -> list[str]:
        """Frame, grid lines and tick labels (static SVG elements)."""
        out = [
            f'<rect x="{self.x0}" y="{self.y0}" width="{self.x1 - self.x0}" '
            f'height="{self.y1 - self.y0}" fill="none" stroke="currentColor" '
            'stroke-opacity="0.6"/>'
        ]
        lo, hi = (round(math.log10(v)) for v in self.ylim)
        for k in range(lo, hi + 1):
            y = int(self.py(10.0**k))
            out.append(_hline(self.x0, self.x1, y))
            out.append(f'<text x="{self.x0 - 6}" y="{y + 5}" text-anchor="end">{_power(k)}</text>')
        for v in xticks:
            x = int(self.px(v))
            out.append(_line(x, x, self.y0, self.y1))
            out.append(f'<text x="{x}" y="{self.y1 + 24}" text-anchor="middle">{v:g}</text>')
        xm, ym = (self.x0 + self.x1) // 2, (self.y0 + self.y1) // 2
        out.append(
            f'<text x="{xm}" y="{self.y1 + 50}" text-anchor="middle">{html.escape(xlabel)}</text>'
        )
        out.append(
            f'<text transform="translate({self.x0 - 78},{ym}) rotate(-90)" '
            f'text-anchor="middle" style="font-size: 16px">{html.escape(ylabel)}</text>'
        )
        return out


def _line(x1, x2, y1, y2, opacity=0.15, dash=""):
    """A static line in the text colour (grid lines, axes)."""
    extra = f' stroke-dasharray="{dash}"' if dash else ""
    return (
        f'<line x1="{x1}" x2="{x2}" y1="{y1}" y2="{y2}" stroke="currentColor" '
        f'stroke-opacity="{opacity}"{extra}/>'
    )


def _hline(x0, x1, y, opacity=0.15, dash=""):
    return _line(x0, x1, y, y, opacity, dash)


def _power(k: int) -> str:
    return {0: "1", 1: "10"}.get(k, f"1e{k}")


def _path(xs, ys) -> str:
    return "".join(
        f"{'L' if i else 'M'}{x},{y}" for i, (x, y) in enumerate(zip(xs, ys, strict=True))
    )


def _plus(x, y, h: int) -> str:
    """Path data of a ``+`` of half-size ``h`` px at each point."""
    return "".join(
        f"M{a - h},{b}L{a + h},{b}M{a},{b - h}L{a},{b + h}" for a, b in zip(x, y, strict=True)
    )


def _crosses(x, y, h: int = 7) -> str:
    """Path data of a ``×`` of half-size ``h`` px at each point."""
    return "".join(
        f"M{a - h},{b - h}L{a + h},{b + h}M{a - h},{b + h}L{a + h},{b - h}"
        for a, b in zip(x, y, strict=True)
    )


def _circles(x, y, r: int = 7) -> str:
    """Path data of a circle of radius ``r`` px at each point (two arcs)."""
    return "".join(
        f"M{a - r},{b}a{r},{r} 0 1,0 {2 * r},0a{r},{r} 0 1,0 {-2 * r},0"
        for a, b in zip(x, y, strict=True)
    )


def _dynamic(tag: str, key: str, static: Mapping[str, str], frame: Mapping) -> str:
    """One element that the script updates, written with the first frame's values."""
    attrs = dict(static)
    text = ""
    if key in frame["c"]:
        grid, ys = frame["c"][key]
        attrs["d"] = _path(frame["_x"][grid], ys)
    for name, value in frame["a"].get(key, {}).items():
        if name == "text":
            text = html.escape(str(value))
        else:
            attrs[name] = str(value)
    body = " ".join(f'{n}="{html.escape(v, quote=True)}"' for n, v in attrs.items())
    return f'<{tag} data-k="{key}" {body}>{text}</{tag}>'


def _live(tag: str, key: str, static: Mapping[str, str] | None = None):
    """A part of the SVG that the script updates (:func:`_dynamic`, drawn from the first frame)."""
    return functools.partial(_dynamic, tag, key, dict(static or {}))


def _curve(key: str, color: str, width: str):
    """A stroked, unfilled path that the script updates."""
    return _live("path", key, {"fill": "none", "stroke": color, "stroke-width": width})


def _shade(key: str, plot: _Plot, fill: str, opacity: str, **extra: str):
    """A filled rectangle over the plot's height whose ``x`` and ``width`` the script updates."""
    return _live(
        "rect",
        key,
        {
            "y": str(plot.y0),
            "height": str(plot.y1 - plot.y0),
            "fill": fill,
            "fill-opacity": opacity,
            **extra,
        },
    )


def _marker_line(key: str, plot: _Plot, stroke: str, **extra: str):
    """A dashed vertical line over the plot's height whose ``x1``, ``x2`` the script updates."""
    attrs = {"y1": str(plot.y0), "y2": str(plot.y1), "stroke": stroke, "stroke-dasharray": "6 4"}
    return _live("line", key, {**attrs, **extra})


def _figure(title: str, plot: _Plot, xticks, xlabel: str, ylabel: str) -> list[str]:
    """The static start of an explorer's SVG: its ``<title>``, then the plot's axes."""
    return [f"<title>{title}</title>", *plot.axes(xticks, xlabel, ylabel)]


def _title(plot: _Plot):
    """The figure's title line above ``plot``, updated by the script."""
    return _live(
        "text", "title", {"x": str((plot.x0 + plot.x1) // 2), "y": "22", "text-anchor": "middle"}
    )


def _control(root: str, axis: str, label: str, options: Sequence[str], index: int, kind: str):
    cid = f"{root}-{axis}"
    if kind == "range":
        return (
            f'<label for="{cid}">{html.escape(label)} <input type="range" id="{cid}" '
            f'data-axis="{axis}" min="0" max="{len(options) - 1}" step="1" value="{index}" '
            f'aria-valuetext="{html.escape(options[index])}"> '
            f'<output for="{cid}">{html.escape(options[index])}</output></label>'
        )
    opts = "".join(
        f'<option value="{i}"{" selected" if i == index else ""}>{html.escape(o)}</option>'
        for i, o in enumerate(options)
    )
    return (
        f'<label for="{cid}">{html.escape(label)} <select id="{cid}" data-axis="{axis}">'
        f"{opts}</select></label>"
    )


def _assemble(kind, axes, frames, x_grids, labels, initial, svg_parts, title) -> StaticExplorer:
    """The HTML fragment: style, form, SVG (initial frame), summary, data, script."""
    data = {
        "x": {k: [int(v) for v in xs] for k, xs in x_grids.items()},
        "labels": labels,
        "frames": frames,
    }
    payload = json.dumps(data, separators=(",", ":"), sort_keys=True, ensure_ascii=False)
    root = "cvib-" + hashlib.sha256(payload.encode("utf-8")).hexdigest()[:10]
    first = dict(frames[initial], _x=data["x"])
    controls = "".join(
        _control(root, axis, label, labels[axis], int(initial.split("|")[i]), ctl)
        for i, (axis, label, ctl) in enumerate(axes)
    )
    svg = "\n".join(p(first) if callable(p) else p for p in svg_parts)
    summary = "".join(f"<div>{html.escape(line)}</div>" for line in first["t"])
    text = (
        f'<div class="cvib-explorer" id="{root}">\n'
        f"<style>{_STYLE % {'id': root}}</style>\n"
        f'<form hidden onsubmit="return false">{controls}</form>\n'
        f'<svg viewBox="0 0 {WIDTH} {HEIGHT}" role="img" aria-label="{html.escape(title)}" '
        f'xmlns="http://www.w3.org/2000/svg">\n{svg}\n</svg>\n'
        f'<div class="cvib-summary" aria-live="polite">{summary}</div>\n'
        f'<script type="application/json" class="cvib-data">'
        f"{payload.replace('</', '<' + chr(92) + '/')}</script>\n"
        f"<script>{_SCRIPT % {'id': json.dumps(root)}}</script>\n"
        "</div>"
    )
    return StaticExplorer(kind=kind, html=text, n_frames=len(frames))


def _nearest(values: np.ndarray, value: float, log: bool) -> int:
    v = np.log10(values) if log else values
    return int(np.argmin(np.abs(v - (math.log10(value) if log else value))))


def _decades(lo: float, hi: float) -> tuple[float, float]:
    return 10.0 ** math.floor(math.log10(lo)), 10.0 ** math.ceil(math.log10(hi))


# ------------------------------------------------------------------------ LQG explorer
def lqg_static_explorer(
    model=None,
    *,
    q_values: Sequence[float] | None = None,
    w_values: Sequence[float] | None = None,
    estimators: Sequence[str] = ("current", "predictor"),
    q: float = 1.0,
    w: float = 1e4,
    estimator: str = "current",
    disturbances: Sequence[float] | None = None,
    targets: Mapping[float, float] | None = None,
) -> StaticExplorer:
    """The LQG explorer for the static book: ``|S|`` for every ``(q, w, estimator)`` of a grid.

    Each frame is :func:`cvib.book.views.lqg_view` (the design of
    :func:`cvib.lqg.output_weighting`), drawn as ``|S|`` on a fixed log axis from 0 Hz to
    Nyquist with the suppression band, its edge, the maximum ``|S|`` and the disturbances;
    the text beside it is the view's summary. Two range sliders (``q``, ``w``) and a select
    (estimator) pick the frame.

    Parameters
    ----------
    model : control.StateSpace, optional
        Discrete SISO plant (default: the published model at dt = 5 ms).
    q_values : sequence of float, optional
        Output weights of the grid (default ``10**-8 … 10**6``, one per decade: 15).
    w_values : sequence of float, optional
        Input-noise variances (default ``10**-6 … 10**8``, one per decade: 15).
    estimators : sequence of str, default ("current", "predictor")
        Kalman filter forms.
    q, w : float, default 1.0, 1e4
        Initial frame (the nearest grid values).
    estimator : str, default "current"
        Initial estimator (one of ``estimators``).
    disturbances : sequence of float, optional
        Disturbance frequencies in Hz (default: the paper's 35 and 50 Hz).
    targets : mapping, optional
        ``frequency (Hz) -> |S|`` drawn as crosses (the paper's claims, say).

    Returns
    -------
    StaticExplorer
        ``len(q_values) · len(w_values) · len(estimators)`` frames.

    Examples
    --------
    >>> x = lqg_static_explorer(q_values=[1e-8, 1.0], w_values=[1e4])
    >>> x.n_frames, x.html.count("<select"), "no suppression" in x.html
    (4, 1, True)
    """
    from . import paper

    if model is None:
        model = paper.published_model(0.005)
    qs = np.asarray(np.logspace(-8, 6, 15) if q_values is None else q_values, dtype=float)
    ws = np.asarray(np.logspace(-6, 8, 15) if w_values is None else w_values, dtype=float)
    ests = tuple(estimators)
    if estimator not in ests:
        raise ValueError(f"estimator must be one of {ests}, got {estimator!r}")
    dist = views._paper_disturbances() if disturbances is None else tuple(disturbances)
    lqg_views = views._LQGViews(model, dist, views.LQG_POINTS, cache_size=len(qs) * len(ws))
    grid = {
        (i, j, k): lqg_views(float(qv), float(wv), e)
        for i, qv in enumerate(qs)
        for j, wv in enumerate(ws)
        for k, e in enumerate(ests)
    }
    first = next(iter(grid.values()))
    nyq = float(first.f_hz[-1])
    every = max(1, (first.f_hz.size - 1) // (CURVE_POINTS - 1))
    f_draw = first.f_hz[::every]
    settled = [v for v in grid.values() if v.stable] or [None]  # |S| only of these
    lo = min(float(np.min(v.s_abs)) if v else 1.0 for v in settled)
    hi = max(float(np.max(v.s_abs)) if v else 1.0 for v in settled)
    targets = dict(targets or {})
    ylim = _decades(max(min(lo, *targets.values(), 0.1), 1e-4), max(hi, 10.0))
    plot = _Plot((110, 34, WIDTH - 20, HEIGHT - 62), (0.0, nyq), ylim, xlog=False)
    one = int(plot.py(1.0))

    frames = {}
    for (i, j, k), v in grid.items():
        a = {"title": {"text": f"q = {v.q:.0e}, w = {v.w:.0e}, {v.estimator} estimator"}}
        if v.band_hz is None:
            a["band"] = {"visibility": "hidden"}
            a["edge"] = {"visibility": "hidden"}
        else:
            x_lo, x_hi = (int(x) for x in plot.px(v.band_hz))
            a["band"] = {"visibility": "visible", "x": x_lo, "width": max(x_hi - x_lo, 1)}
            a["edge"] = {"visibility": "visible", "x1": x_hi, "x2": x_hi}
        if v.stable:
            xp, yp = int(plot.px(v.peak_hz)), int(plot.py(v.peak))
            a["peak"] = {"transform": f"translate({xp},{yp})"}
            text = f"max |S| {v.peak:.2f} at {v.peak_hz:.1f} Hz"
        else:  # a loop that does not settle has no |S|: no peak, the verdict instead
            xp, yp = int(plot.px(0.0)), one
            a["peak"] = {"transform": "translate(-100,-100)"}  # off the figure
            text = v.summary
        a["peaklabel"] = {"x": min(xp + 12, WIDTH - 250), "y": max(yp - 10, plot.y0 + 16)}
        a["peaklabel"]["text"] = text
        for n, (fd, sd) in enumerate(zip(v.disturbances_hz, v.s_disturbances, strict=True)):
            a[f"d{n}"] = {"cx": int(plot.px(fd)), "cy": int(plot.py(sd))}
        frames[f"{i}|{j}|{k}"] = {
            "c": {"s": ["f", plot.ys(v.s_abs[::every])]},
            "a": a,
            "t": v.summary.split(" · "),
        }

    svg = _figure(
        f"|S| of an LQG design on the plant; {len(frames)} frames",
        plot,
        np.arange(0.0, nyq + 1e-9, 10.0 if nyq <= 120 else 50.0),
        "frequency (Hz)",
        "|S| = closed / open amplitude",
    )
    svg.append(_shade("band", plot, "#2ca02c", "0.15", x="0", width="0"))
    svg.append(_hline(plot.x0, plot.x1, one, opacity=0.7))
    svg.append(_marker_line("edge", plot, "#d62728", **{"stroke-width": "1.5"}))
    svg.append(_curve("s", "#1f77b4", "2"))
    for fd, sd in targets.items():
        svg.append(
            f'<path d="{_plus(plot.px([fd]), plot.py([sd]), 8)}" '
            'stroke="currentColor" stroke-width="2"><title>paper</title></path>'
        )
    for n in range(len(dist)):
        svg.append(_live("circle", f"d{n}", {"r": "6", "fill": "#ff7f0e"}))
    svg.append(_live("path", "peak", {"d": "M-7,-12L7,-12L0,0Z", "fill": "#d62728"}))
    svg.append(_live("text", "peaklabel"))
    svg.append(_title(plot))
    labels = {
        "q": [f"{v:.0e}" for v in qs],
        "w": [f"{v:.0e}" for v in ws],
        "est": list(ests),
    }
    initial = f"{_nearest(qs, q, True)}|{_nearest(ws, w, True)}|{ests.index(estimator)}"
    return _assemble(
        "lqg",
        [
            ("q", "q (output weight)", "range"),
            ("w", "w (input noise)", "range"),
            ("est", "estimator", "select"),
        ],
        frames,
        {"f": plot.px(f_draw)},
        labels,
        initial,
        svg,
        "|S| of the LQG design selected by the controls",
    )


# -------------------------------------------------------------- identification explorer
def identification_static_explorer(
    *,
    excitations: Sequence[str] | None = None,
    rates: Sequence[int] = views.IDENTIFICATION_RATES,
    orders: Sequence[int] = (2, 4, 6),
    excitation: str = "chirp 0–100 Hz",
    fs: int = 1000,
    order: int = 4,
    duration: float = 10.0,
    seed: int = 0,
) -> StaticExplorer:
    """The identification explorer for the static book: one run per excitation × fs × order.

    Each frame is :func:`cvib.book.views.identification_view` (records of ``duration`` s to
    identify and ``duration / 2`` s to validate, automatic horizon, seed ``seed``): the
    identified magnitude against the exact sampled rig on a log frequency axis up to the
    Nyquist frequency, the poles in the z-plane, and fit, RMSE, horizon, poles and warnings
    as text. Two selects (excitation, fs) and a range slider (order) pick the frame.

    Parameters
    ----------
    excitations : sequence of str, optional
        Keys of :data:`cvib.book.views.IDENTIFICATION_EXCITATIONS` (default: all five).
    rates : sequence of int, default (1000, 500, 200)
        Sample rates in Hz.
    orders : sequence of int, default (2, 4, 6)
        Model orders.
    excitation, fs, order
        Initial frame.
    duration : float, default 10.0
        Identification record length in s (the runs take about 0.1 s each at 1 kHz).
    seed : int, default 0
        Seed of every run.

    Returns
    -------
    StaticExplorer
        ``len(excitations) · len(rates) · len(orders)`` frames.

    Examples
    --------
    >>> x = identification_static_explorer(excitations=["PRBS"], rates=[500, 200],
    ...                                    orders=[4], excitation="PRBS", fs=200, duration=2.0)
    >>> x.n_frames, "fs 200 Hz" in x.html
    (2, True)
    """
    from ..sim import rig

    excs = tuple(views.IDENTIFICATION_EXCITATIONS) if excitations is None else tuple(excitations)
    rates = tuple(check_integer("rates", r, minimum=1) for r in rates)
    orders = tuple(check_integer("orders", n, minimum=1) for n in orders)
    id_views = views._IdentificationViews(cache_size=len(excs) * len(rates))
    grid = {
        (i, j, k): id_views(
            s, float(r), order=n, horizon=None, duration=duration, seed=seed, noise_std_um=None
        )
        for i, s in enumerate(excs)
        for j, r in enumerate(rates)
        for k, n in enumerate(orders)
    }
    f_max = max(rates) / 2
    ylim = (1e-2, 1e4)
    bode = _Plot((110, 34, 640, HEIGHT - 62), (views.IDENTIFICATION_F_MIN, f_max), ylim, xlog=True)
    zc, zr = (805, 185), 130  # centre and radius of the unit circle (px)

    def zpx(z):
        z = np.asarray(z)
        return np.rint(zc[0] + zr * z.real).astype(int), np.rint(zc[1] - zr * z.imag).astype(int)

    x_grids, frames = {}, {}
    for (i, j, k), v in grid.items():
        g = f"fs{rates[j]}"
        x_grids[g] = bode.px(v.f_hz)
        xn = int(bode.px(v.fs / 2))
        m = v.metrics
        frames[f"{i}|{j}|{k}"] = {
            "c": {
                "rig": [g, bode.ys(v.rig_magnitude)],
                "id": [g, bode.ys(v.model_magnitude)],
            },
            "a": {
                "nyq": {"x1": xn, "x2": xn},
                "above": {"x": xn, "width": max(bode.x1 - xn, 0)},
                "pid": {"d": _crosses(*zpx(v.poles))},
                "prig": {"d": _circles(*zpx(v.rig_poles))},
                "title": {
                    "text": f"{v.excitation} at {v.fs:.0f} Hz, order {v.order}: fit "
                    f"{m['fit_percent']:.1f} %"
                },
            },
            "t": [v.summary, *(f"warning: {views.advise(w, live=False)}" for w in v.warnings)],
        }

    svg = _figure(
        "Identified magnitude against the rig, and poles",
        bode,
        [1, 10, 100, 1000 if f_max >= 1000 else f_max],
        "frequency (Hz)",
        f"|G| (µm/V before the ×{rig.AMPLIFIER_GAIN:g} amplifier)",
    )
    svg.append(_shade("above", bode, "currentColor", "0.08"))
    svg.append(_marker_line("nyq", bode, "currentColor"))
    svg.append(_curve("rig", "#888888", "4"))
    svg.append(_curve("id", "#1f77b4", "2"))
    svg.append(
        f'<text x="{bode.x0 + 10}" y="{bode.y1 - 30}" fill="#888888">── rig (exact, sampled)'
        f'</text><text x="{bode.x0 + 10}" y="{bode.y1 - 10}">'
        '<tspan fill="#1f77b4">── identified</tspan>; shaded: above Nyquist</text>'
    )
    svg.append(
        f'<circle cx="{zc[0]}" cy="{zc[1]}" r="{zr}" fill="none" stroke="currentColor" '
        'stroke-opacity="0.5"/>'
        + _hline(zc[0] - zr - 10, zc[0] + zr + 10, zc[1])
        + _line(zc[0], zc[0], zc[1] - zr - 10, zc[1] + zr + 10)
        + f'<text x="{zc[0]}" y="{zc[1] + zr + 40}" text-anchor="middle">poles: × identified, '
        "○ rig</text>"
    )
    svg.append(_curve("prig", "#888888", "2"))
    svg.append(_curve("pid", "#1f77b4", "2.5"))
    svg.append(_title(bode))
    labels = {
        "sig": list(excs),
        "fs": [f"{r} Hz" for r in rates],
        "order": [str(n) for n in orders],
    }
    initial = f"{excs.index(excitation)}|{rates.index(int(fs))}|{orders.index(int(order))}"
    return _assemble(
        "identification",
        [("sig", "excitation", "select"), ("fs", "fs", "select"), ("order", "order", "range")],
        frames,
        x_grids,
        labels,
        initial,
        svg,
        "Identified model against the rig, selected by the controls",
    )
