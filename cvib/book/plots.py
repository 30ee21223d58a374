"""Figures of the book, as plain functions that return a :class:`matplotlib.figure.Figure`.

Each chapter's helpers live in their own section below (contributors append, never remove);
frequencies are in Hz, displacement at the sensor in µm. Importing this module does not pick
a matplotlib backend.
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import FancyArrowPatch, FancyBboxPatch

from .._validate import check_integer, check_positive

__all__ = [
    "beam_geometry",
    "bode_hz",
    "disturbance_response",
    "experiment_schematic",
    "frf_comparison",
    "lqg_block_diagram",
    "mode_shapes",
    "residual_traces",
    "singular_value_plot",
    "weight_search_maps",
]


def _diagram(figsize, ylim, *, box_fontsize, arrow_fontsize, arrow_offset):
    """A blank block diagram (x from 0 to 10, no axes) and the two pens that draw on it.

    Returns ``fig, ax, box, arrow``: ``box(x, y, w, h, text, color)`` draws a rounded block
    with centred text, ``arrow(p0, p1, text=None, offset=arrow_offset, **kw)`` a signal
    arrow from ``p0`` to ``p1`` labelled at its midpoint shifted by ``offset`` (axes units;
    ``kw`` goes to :class:`matplotlib.patches.FancyArrowPatch`).
    """
    fig, ax = plt.subplots(figsize=figsize)
    ax.set_xlim(0, 10)
    ax.set_ylim(*ylim)
    ax.axis("off")

    def box(x, y, w, h, text, color):
        ax.add_patch(
            FancyBboxPatch((x, y), w, h, boxstyle="round,pad=0.05", fc=color, ec="0.2", lw=1.2)
        )
        ax.text(x + w / 2, y + h / 2, text, ha="center", va="center", fontsize=box_fontsize)

    def arrow(p0, p1, text=None, offset=arrow_offset, **kw):
        style = {"arrowstyle": "-|>", "mutation_scale": 12, "lw": 1.2, "color": "0.15"}
        ax.add_patch(FancyArrowPatch(p0, p1, **style, **kw))
        if text:
            mx, my = (p0[0] + p1[0]) / 2 + offset[0], (p0[1] + p1[1]) / 2 + offset[1]
            ax.text(mx, my, text, ha="center", va="bottom", fontsize=arrow_fontsize)

    return fig, ax, box, arrow


# --------------------------------------------------------------------------- LQG (issue #6)
def lqg_block_diagram(*, estimator: str = "current", integral: bool = False):
    """Block diagram of the LQG loop (the paper's Fig. 10), drawn with matplotlib.

    Parameters
    ----------
    estimator : {"current", "predictor"}, optional
        Label the Kalman filter block with the current (``x̂[k|k]``) or predictor
        (``x̂[k|k-1]``, eq. (9)) estimate.
    integral : bool, optional
        Draw the discrete integrator ``x_int[k+1] = x_int[k] + dt (r - y)`` of LQI.

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> fig = lqg_block_diagram(estimator="predictor")
    >>> any("k|k-1" in t.get_text() for t in fig.axes[0].texts)
    True
    >>> plt.close(fig)
    """
    fig, ax, box, arrow = _diagram(
        (9.0, 3.8), (0, 4.6), box_fontsize=9.5, arrow_fontsize=9, arrow_offset=(0, 0.15)
    )
    est = r"$\hat x[k|k]$" if estimator == "current" else r"$\hat x[k|k-1]$"
    # plant
    box(5.2, 3.0, 2.2, 1.0, "plant (beam)\n$x^+ = Ax + Bu$\n$y = Cx + Du$", "#dbe9f6")
    # disturbance and noise
    arrow((4.6, 4.5), (5.3, 4.0))
    ax.text(4.5, 4.5, "disturbance, process noise $w$", fontsize=9, ha="right", va="center")
    ax.text(8.55, 3.95, "noise $v$", fontsize=9, ha="center")
    arrow((8.55, 3.9), (8.55, 3.62))
    ax.add_patch(plt.Circle((8.55, 3.5), 0.12, fc="white", ec="0.2"))
    ax.text(8.55, 3.5, "+", ha="center", va="center", fontsize=8)
    arrow((7.4, 3.5), (8.43, 3.5))
    arrow((8.67, 3.5), (9.7, 3.5), "$y$ (µm)")
    # Kalman filter
    box(5.2, 0.5, 2.2, 1.1, f"Kalman filter\n(gain $L$ or $M$)\nestimate {est}", "#e3f1df")
    ax.plot([9.3, 9.3], [3.5, 1.05], color="0.15", lw=1.2)
    arrow((9.3, 1.05), (7.4, 1.05), "$y$")
    # regulator
    box(2.0, 0.5, 1.6, 1.1, "regulator\n$u = -K\\,\\hat z$", "#fbe3d6")
    arrow((5.2, 0.85), (3.6, 0.85), est)
    ax.plot([1.4, 1.4], [1.05, 3.5], color="0.15", lw=1.2)
    ax.plot([2.0, 1.4], [1.05, 1.05], color="0.15", lw=1.2)
    arrow((1.4, 3.5), (5.2, 3.5), "$u$ (V)")
    # u also feeds the filter
    ax.plot([4.85, 4.85], [3.5, 1.4], color="0.15", lw=1.0, ls="--")
    arrow((4.85, 1.4), (5.2, 1.4), None, ls="--")
    if integral:
        integrator = "integrator\n$x_\\mathrm{int}^+ = x_\\mathrm{int} + \\Delta t\\,(r - y)$"
        box(2.0, 2.05, 1.6, 0.75, integrator, "#f6f0c8")
        arrow((9.3, 2.42), (3.6, 2.42), "$y$", offset=(2.0, 0.02))
        arrow((2.8, 2.05), (2.8, 1.6), None)
        ax.text(0.2, 2.42, "$r$", fontsize=10)
        arrow((0.4, 2.42), (2.0, 2.42))
        ax.text(3.0, 0.1, r"$\hat z = [\hat x;\ x_\mathrm{int}]$", fontsize=9, ha="center")
    else:
        ax.text(2.8, 0.1, r"$\hat z = \hat x$", fontsize=9, ha="center")
    ax.text(
        5.0,
        0.05,
        "controller  $F(z)$:  $u = -F(z)\\,y$",
        fontsize=9.5,
        ha="left",
        color="0.3",
    )
    fig.tight_layout()
    return fig


def bode_hz(
    f_hz,
    responses: dict,
    *,
    title: str | None = None,
    db: bool = True,
    phase: bool = True,
    marks: dict | None = None,
):
    """Bode plot (magnitude, optionally phase) of complex frequency responses against Hz.

    Parameters
    ----------
    f_hz : array_like
        Frequencies in Hz.
    responses : dict
        ``label -> complex array`` of the same length as ``f_hz`` (for instance from
        :func:`cvib.analysis.frequency_response` or :func:`cvib.loop.sensitivity`).
    title : str, optional
        Figure title.
    db : bool, optional
        Magnitude in dB (default) or as a plain ratio on a log scale.
    phase : bool, optional
        Add a phase panel (degrees, unwrapped).
    marks : dict, optional
        ``label -> frequency (Hz)``: vertical dotted lines with labels.

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> f = np.linspace(1.0, 100.0, 50)
    >>> fig = bode_hz(f, {"1 / (1 + j f / 10)": 1 / (1 + 1j * f / 10)}, marks={"corner": 10})
    >>> len(fig.axes), fig.axes[0].get_ylabel(), fig.axes[1].get_ylabel()
    (2, 'magnitude (dB)', 'phase (°)')
    >>> round(float(fig.axes[0].lines[0].get_ydata()[-1]), 1)  # 20 log10 |H(100 Hz)|, dB
    -20.0
    >>> plt.close(fig)
    """
    f = np.asarray(f_hz, dtype=float)
    nrows = 2 if phase else 1
    fig, axes = plt.subplots(nrows, 1, figsize=(7.5, 5.2 if phase else 3.4), sharex=True)
    axes = np.atleast_1d(axes)
    for label, h in responses.items():
        h = np.asarray(h)
        mag = np.abs(h)
        if db:
            axes[0].plot(f, 20 * np.log10(mag), label=label)
        else:
            axes[0].semilogy(f, mag, label=label)
        if phase:
            axes[1].plot(f, np.degrees(np.unwrap(np.angle(h))), label=label)
    axes[0].set_ylabel("magnitude (dB)" if db else "magnitude")
    if phase:
        axes[1].set_ylabel("phase (°)")
    axes[-1].set_xlabel("frequency (Hz)")
    for i, (name, fm) in enumerate((marks or {}).items()):
        for a in axes:
            a.axvline(fm, color="0.4", ls=":", lw=1)
        axes[0].annotate(
            name,
            (fm, 1.0),
            xycoords=("data", "axes fraction"),
            xytext=(2, -12 - 11 * (i % 2)),  # staggered, so that close marks stay legible
            textcoords="offset points",
            fontsize=8,
            color="0.3",
        )
    for a in axes:
        a.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8, loc="best")
    if title:
        axes[0].set_title(title)
    axes[-1].set_xlim(f[0], f[-1])
    fig.tight_layout()
    return fig


def disturbance_response(result, *, title: str | None = None, t_max: float | None = None):
    """Sensor output without and with control for a sinusoidal disturbance.

    Parameters
    ----------
    result : cvib.loop.SuppressionResult
        From :func:`cvib.loop.suppression`. A loop that does not settle
        (``result.stable`` false) is drawn diverging, labelled with its closed-loop
        radius, and without a steady amplitude.
    title : str, optional
        Figure title.
    t_max : float, optional
        Show the first ``t_max`` s (default: everything up to 1 s).

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    Any object with the fields of a ``SuppressionResult`` will do:

    >>> from types import SimpleNamespace
    >>> t = np.arange(0.0, 2.0, 0.005)
    >>> run = SimpleNamespace(t=t, y_open=20 * np.sin(2 * np.pi * 35 * t),
    ...                       y_closed=np.sin(2 * np.pi * 35 * t),
    ...                       open_amplitude=20.0, closed_amplitude=1.0)
    >>> fig = disturbance_response(run, t_max=0.5)
    >>> [line.get_label() for line in fig.axes[0].lines[:2]]
    ['open loop', 'closed loop (LQG)']
    >>> plt.close(fig)
    """
    t_max = 1.0 if t_max is None else float(t_max)
    k = result.t <= t_max
    fig, ax = plt.subplots(figsize=(7.5, 3.2))
    ax.plot(result.t[k], result.y_open[k], color="0.6", lw=1.0, label="open loop")
    stable = bool(getattr(result, "stable", True))
    label = "closed loop (LQG)"
    if not stable:
        label = f"closed loop (LQG), unstable: radius {result.spectral_radius:.5g}"
    ax.plot(result.t[k], result.y_closed[k], color="C3", lw=1.2, label=label)
    levels = [(result.open_amplitude, "--")] + [(result.closed_amplitude, ":")] * stable
    for a, style in levels:
        for s in (-1, 1):
            ax.axhline(s * a, color="0.3", ls=style, lw=0.8)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("sensor displacement (µm)")
    ax.set_xlim(0, result.t[k][-1])
    ax.legend(fontsize=8, loc="upper right")
    ax.grid(True, alpha=0.3)
    if title:
        ax.set_title(title)
    fig.tight_layout()
    return fig


# ------------------------------------------------------- identification experiment (issue #5)
def residual_traces(traces: dict, *, paper_max: dict | None = None, unit: str = "µm"):
    """Measured minus model output against time, one panel per excitation (the paper's Fig. 9).

    Parameters
    ----------
    traces : dict
        ``label -> (t, e)``: time in s and error in ``unit``.
    paper_max : dict, optional
        ``label -> value``: the paper's printed maximum for that panel, quoted in the panel's
        corner (as printed, without a unit conversion).
    unit : str, default "µm"
        Unit of the errors, for the axis label.

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> t = np.linspace(0.0, 1.0, 101)
    >>> fig = residual_traces({"noise": (t, 0.5 * np.sin(6 * t)), "PRBS": (t, -t)},
    ...                       paper_max={"PRBS": 4.92})
    >>> len(fig.axes), fig.axes[1].texts[0].get_text()
    (2, 'PRBS:  max |e| = 1 µm   (paper: 4.92)')
    >>> plt.close(fig)
    """
    n = len(traces)
    fig, axes = plt.subplots(n, 1, figsize=(7.5, 1.9 * n + 0.6), sharex=True, squeeze=False)
    for ax, (label, (t, e)) in zip(axes[:, 0], traces.items(), strict=True):
        e = np.asarray(e, dtype=float)
        k = int(np.argmax(np.abs(e)))
        ax.plot(t, e, lw=0.6, color="C0")
        ax.plot(t[k], e[k], "o", ms=4, color="C3")
        text = f"max |e| = {abs(e[k]):.3g} {unit}"
        if paper_max and label in paper_max:
            text += f"   (paper: {paper_max[label]:g})"
        ax.text(
            0.01,
            0.95,
            f"{label}:  {text}",
            transform=ax.transAxes,
            va="top",
            fontsize=8.5,
            bbox={"fc": "white", "ec": "none", "alpha": 0.8},
        )
        ax.set_ylabel(f"e ({unit})")
        ax.grid(True, alpha=0.3)
    axes[-1, 0].set_xlabel("time (s)")
    fig.tight_layout()
    return fig


def frf_comparison(
    f_hz,
    responses: dict,
    *,
    estimate=None,
    band: float | None = None,
    coherence_threshold: float = 0.9,
    f_max: float | None = None,
):
    """Magnitude, phase and coherence of models against a non-parametric FRF (Fig. 11).

    Parameters
    ----------
    f_hz : array_like
        Default frequencies in Hz of the model responses.
    responses : dict
        ``label -> h`` with ``h`` a complex array on ``f_hz``, or ``label -> (f, h)`` on a
        grid of its own (e.g. a model whose Nyquist frequency is lower), from
        :func:`cvib.analysis.frequency_response`.
    estimate : cvib.analysis.FRFEstimate, optional
        H1 estimate, drawn as dots with its coherence in a third panel; points whose
        coherence is below ``coherence_threshold`` are drawn faded and left out of the
        phase panel and of the magnitude axis limits.
    band : float, optional
        Upper edge (Hz) of the excited band, marked by a vertical line.
    coherence_threshold : float, default 0.9
        See ``estimate``.
    f_max : float, optional
        Upper limit of the frequency axis (default: the last of ``f_hz``).

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> f = np.linspace(1.0, 100.0, 200)
    >>> h = 1 / (1 - (f / 32.8) ** 2 + 0.026j * f / 32.8)
    >>> fig = frf_comparison(f, {"one mode": h, "half": (f[:100], h[:100] / 2)}, band=100.0)
    >>> len(fig.axes), fig.axes[0].get_ylabel()
    (2, 'magnitude (dB re 1 µm/V)')
    >>> plt.close(fig)
    """
    f = np.asarray(f_hz, dtype=float)
    nrows = 3 if estimate is not None else 2
    ratios = [3, 2, 1.2][:nrows]
    fig, axes = plt.subplots(
        nrows, 1, figsize=(7.5, 6.6), sharex=True, gridspec_kw={"height_ratios": ratios}
    )
    styles = ["-", "--", "-.", ":"]
    mags = []
    for i, (label, h) in enumerate(responses.items()):
        fi, h = (f, h) if not isinstance(h, tuple) else h
        fi, h = np.asarray(fi, dtype=float), np.asarray(h)
        mag = 20 * np.log10(np.abs(h))
        mags.append(mag)
        axes[0].plot(fi, mag, styles[i % 4], lw=1.3, label=label)
        axes[1].plot(fi, np.degrees(np.unwrap(np.angle(h))), styles[i % 4], lw=1.3)
    if estimate is not None:
        good = estimate.coherence >= coherence_threshold
        fe, he = estimate.f_hz, estimate.response
        mag_e = 20 * np.log10(np.abs(he))
        axes[0].plot(fe[good], mag_e[good], ".", ms=3, color="k", label="H1 estimate")
        axes[0].plot(fe[~good], mag_e[~good], ".", ms=2, color="k", alpha=0.15)
        ph = np.degrees(np.unwrap(np.angle(he[good])))
        axes[1].plot(fe[good], ph, ".", ms=3, color="k")
        mags.append(mag_e[good])
        axes[2].plot(fe, estimate.coherence, color="k", lw=1)
        axes[2].axhline(coherence_threshold, color="0.5", ls=":", lw=1)
        axes[2].set_ylim(0, 1.05)
        axes[2].set_ylabel("coherence")
    allmag = np.concatenate([m[np.isfinite(m)] for m in mags])
    axes[0].set_ylim(max(allmag.min(), allmag.max() - 100) - 5, allmag.max() + 10)
    axes[0].set_ylabel("magnitude (dB re 1 µm/V)")
    axes[1].set_ylabel("phase (°)")
    axes[-1].set_xlabel("frequency (Hz)")
    if band is not None:
        for a in axes:
            a.axvline(band, color="C3", ls=":", lw=1)
    for a in axes:
        a.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8, loc="upper right")
    axes[-1].set_xlim(0, f[-1] if f_max is None else f_max)
    fig.tight_layout()
    return fig


def singular_value_plot(singular_values: dict, *, order: int | None = None, n_show: int = 12):
    """Normalised singular values of N4SID's weighted projection, for choosing the order.

    Parameters
    ----------
    singular_values : dict
        ``label -> array`` of singular values (each divided by its first for display).
    order : int, optional
        The chosen order, marked by a vertical line between ``order`` and ``order + 1``.
    n_show : int, default 12
        How many singular values to show.

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> fig = singular_value_plot({"record": [8.0, 4.0, 2.0, 1.0, 0.01, 0.005]}, order=4,
    ...                           n_show=6)
    >>> fig.axes[0].lines[0].get_ydata().tolist()  # σ_k / σ_1
    [1.0, 0.5, 0.25, 0.125, 0.00125, 0.000625]
    >>> plt.close(fig)
    """
    fig, ax = plt.subplots(figsize=(6.5, 3.4))
    for label, s in singular_values.items():
        s = np.asarray(s, dtype=float)[:n_show]
        ax.semilogy(np.arange(1, s.size + 1), s / s[0], "o-", ms=4, label=label)
    if order is not None:
        ax.axvline(order + 0.5, color="0.4", ls=":", lw=1)
        ax.annotate(
            f"order {order}",
            (order + 0.55, 0.5),
            xycoords=("data", "axes fraction"),
            fontsize=8,
            color="0.3",
        )
    ax.set_xlabel("index")
    ax.set_ylabel("σ_k / σ_1")
    ax.set_xticks(np.arange(1, n_show + 1))
    ax.grid(True, alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


# ------------------------------------------------------------------ beam and rig (issue #3)
def beam_geometry(beam=None):
    """Side and top views of the cantilever, clamp, patches and sensor, with dimensions (mm).

    Drawn from the :class:`cvib.sim.beam.CantileverBeam`'s own numbers (the paper's Fig. 4 as a
    scale drawing; the side view's thickness is exaggerated ×5).

    Parameters
    ----------
    beam : cvib.sim.beam.CantileverBeam, optional
        Default ``CantileverBeam()``.

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> fig = beam_geometry()
    >>> len(fig.axes)  # side view and top view
    2
    >>> plt.close(fig)
    """
    from matplotlib.patches import Rectangle

    from ..sim.beam import CantileverBeam

    beam = CantileverBeam() if beam is None else beam
    mm = 1e3
    c, L_tot = beam.clamped_length * mm, beam.length_total * mm
    h, b = beam.thickness * mm, beam.width * mm
    exag = 5.0
    fig, (ax_s, ax_t) = plt.subplots(2, 1, figsize=(9.0, 5.6), height_ratios=[1.0, 1.25])
    x0 = -c  # x = 0 at the clamp edge, the clamped part at negative x

    def dim(ax, xa, xb, y, text, above=True):
        ax.add_patch(
            FancyArrowPatch((xa, y), (xb, y), arrowstyle="<|-|>", mutation_scale=8, lw=0.8)
        )
        ax.text(
            (xa + xb) / 2,
            y + (0.6 if above else -0.6),
            text,
            ha="center",
            va="bottom" if above else "top",
            fontsize=8.5,
        )

    # side view
    ax = ax_s
    hh = h * exag
    ax.add_patch(Rectangle((x0 - 8, -hh / 2 - 6), c + 8, 6, fc="0.6", ec="0.2", hatch="///"))
    ax.add_patch(Rectangle((x0 - 8, hh / 2), c + 8, 6, fc="0.6", ec="0.2", hatch="///"))
    ax.add_patch(Rectangle((x0, -hh / 2), L_tot, hh, fc="#b9c7d6", ec="0.2", lw=1))
    colors = {"exciter": "#e8a33d", "control": "#5aa469"}
    for name in ("exciter", "control"):
        p = getattr(beam, name)
        tp = p.thickness * mm * exag
        ax.add_patch(
            Rectangle(
                (p.position * mm, hh / 2),
                p.length * mm,
                tp,
                fc=colors[name],
                ec="0.2",
                lw=0.8,
                label=f"{name} patch",
            )
        )
    xs = beam.sensor_position * mm
    ax.add_patch(
        FancyArrowPatch(
            (xs, -hh / 2 - 14),
            (xs, -hh / 2),
            arrowstyle="-|>",
            mutation_scale=10,
            color="red",
            lw=1.5,
        )
    )
    ax.text(xs, -hh / 2 - 15, "laser sensor", ha="center", va="top", fontsize=8.5, color="red")
    dim(ax, x0, x0 + L_tot, 13, f"{L_tot:.0f} mm")
    dim(ax, x0, 0, -18, f"clamped {c:.0f} mm", above=False)
    dim(ax, xs, x0 + L_tot, 7, f"{beam.sensor_from_tip * mm:.0f} mm")
    ax.text(x0 + L_tot + 3, 0, f"{h:.0f} mm\n(×{exag:.0f})", va="center", fontsize=8.5)
    ax.set_xlim(x0 - 12, x0 + L_tot + 30)
    ax.set_ylim(-26, 20)
    ax.set_aspect("equal")
    ax.set_yticks([])
    ax.set_title("side view (thickness ×5)", fontsize=9.5)
    ax.legend(loc="lower center", fontsize=8, ncol=2, bbox_to_anchor=(0.45, 0.0))

    # top view
    ax = ax_t
    ax.add_patch(
        Rectangle((x0 - 8, -b / 2 - 4), c + 8, b + 8, fc="0.6", ec="0.2", hatch="///", alpha=0.8)
    )
    ax.add_patch(Rectangle((x0, -b / 2), L_tot, b, fc="#b9c7d6", ec="0.2", lw=1))
    for name in ("exciter", "control"):
        p = getattr(beam, name)
        ax.add_patch(
            Rectangle(
                (p.position * mm, -p.width * mm / 2),
                p.length * mm,
                p.width * mm,
                fc=colors[name],
                ec="0.2",
                lw=0.8,
            )
        )
        ax.text(
            p.position * mm + p.length * mm / 2,
            0,
            f"{p.length * mm:.0f}×{p.width * mm:.0f}",
            ha="center",
            va="center",
            fontsize=8,
        )
        dim(
            ax,
            0,
            p.position * mm,
            -b / 2 - 6 - (6 if name == "control" else 0),
            f"{p.position * mm:.0f}",
            above=False,
        )
    ax.plot(xs, 0, "o", color="red", ms=5)
    dim(ax, x0, 0, b / 2 + 5, f"{c:.0f}")
    dim(ax, 0, x0 + L_tot, b / 2 + 5, f"free length L = {beam.free_length * mm:.0f} mm")
    ax.add_patch(
        FancyArrowPatch(
            (x0 + L_tot + 6, -b / 2),
            (x0 + L_tot + 6, b / 2),
            arrowstyle="<|-|>",
            mutation_scale=8,
            lw=0.8,
        )
    )
    ax.text(x0 + L_tot + 8, 0, f"{b:.0f} mm", va="center", fontsize=8.5)
    ax.set_xlim(x0 - 12, x0 + L_tot + 30)
    ax.set_ylim(-b / 2 - 20, b / 2 + 12)
    ax.set_aspect("equal")
    ax.set_yticks([])
    ax.set_xlabel("x from the clamp edge (mm)")
    ax.set_title(
        "top view (patch sizes and positions are assumptions: the paper gives none)", fontsize=9.5
    )
    fig.tight_layout()
    return fig


def mode_shapes(beam=None, n_modes: int = 3):
    """The first ``n_modes`` mode shapes ``φ_k(x)``, scaled to 1 at the tip, with the patches
    and the sensor marked.

    Parameters
    ----------
    beam : cvib.sim.beam.CantileverBeam, optional
        Default ``CantileverBeam()``.
    n_modes : int, default 3
        Number of modes drawn.

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> fig = mode_shapes(n_modes=2)
    >>> [line.get_label() for line in fig.axes[0].lines[:2]]
    ['mode 1: 32.8 Hz', 'mode 2: 205.5 Hz']
    >>> plt.close(fig)
    """
    from ..sim.beam import CantileverBeam

    beam = CantileverBeam() if beam is None else beam
    x = np.linspace(0.0, beam.free_length, 400)
    f = beam.natural_frequencies(n_modes)
    fig, ax = plt.subplots(figsize=(7.5, 3.6))
    for k in range(1, n_modes + 1):
        phi = beam.mode_shape(k, x)
        ax.plot(x * 1e3, phi / phi[-1], lw=1.8, label=f"mode {k}: {f[k - 1]:.1f} Hz")
    for name, color in (("exciter", "#e8a33d"), ("control", "#5aa469")):
        p = getattr(beam, name)
        ax.axvspan(p.position * 1e3, p.end * 1e3, color=color, alpha=0.3, label=f"{name} patch")
    ax.axvline(beam.sensor_position * 1e3, color="red", ls="--", lw=1, label="sensor")
    ax.axhline(0, color="0.5", lw=0.6)
    ax.set_xlabel("x from the clamp edge (mm)")
    ax.set_ylabel("φ_k(x) / φ_k(L)")
    ax.set_xlim(0, beam.free_length * 1e3)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, ncol=2, loc="lower left")
    fig.tight_layout()
    return fig


def experiment_schematic(
    *,
    sensor_rate_hz: float | None = None,
    moving_average: int | None = None,
    amplifier_gain: float | None = None,
):
    """The experiment's signal chain (the paper's Fig. 6) as a block diagram.

    Every number in the drawing is one of the arguments.

    Parameters
    ----------
    sensor_rate_hz : float, optional
        Internal rate of the laser sensor shown in its block, Hz (default
        :data:`cvib.sim.rig.SENSOR_RATE_HZ`).
    moving_average : int, optional
        Length of the sensor's moving average, internal samples (default
        :data:`cvib.sim.rig.MOVING_AVERAGE`, the paper's 265).
    amplifier_gain : float, optional
        Power amplifier gain, V/V (default :data:`cvib.sim.rig.AMPLIFIER_GAIN`, the paper's 30).

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> fig = experiment_schematic(moving_average=100, amplifier_gain=20)
    >>> texts = [t.get_text() for t in fig.axes[0].texts]
    >>> "20 u (V)" in texts, any("100 samples (µm)" in t for t in texts)
    (True, True)
    >>> plt.close(fig)
    """
    from ..sim import rig

    sensor_rate_hz = check_positive(
        "sensor_rate_hz", rig.SENSOR_RATE_HZ if sensor_rate_hz is None else sensor_rate_hz
    )
    moving_average = check_integer(
        "moving_average",
        rig.MOVING_AVERAGE if moving_average is None else moving_average,
        minimum=1,
    )
    amplifier_gain = check_positive(
        "amplifier_gain", rig.AMPLIFIER_GAIN if amplifier_gain is None else amplifier_gain
    )
    fig, ax, box, arrow = _diagram(
        (9.5, 3.9), (0, 4.2), box_fontsize=9, arrow_fontsize=8.5, arrow_offset=(0, 0.12)
    )
    box(0.1, 2.6, 1.5, 1.1, "PC + DAQ\nsignal out at fs\n(ZOH)", "#eeeeee")
    box(2.45, 2.6, 1.35, 1.1, f"power\namplifier\n×{amplifier_gain:g}", "#fbe3d6")
    box(4.65, 2.6, 1.6, 1.1, "cantilever:\nexciter patch\n→ beam modes", "#dbe9f6")
    box(
        7.25,
        2.6,
        2.6,
        1.1,
        f"laser sensor\nsamples at {sensor_rate_hz / 1e3:g} kHz,\n"
        f"moving average of {moving_average}",
        "#e3f1df",
    )
    box(
        7.25,
        0.4,
        2.6,
        1.1,
        "DAQ reads at fs\n(absolute reading:\noffset, drift, noise)",
        "#eeeeee",
    )
    box(4.65, 0.4, 1.6, 1.1, "PC: detrend\n→ record (t, u, y)\n→ N4SID", "#f6f0c8")
    box(2.45, 0.4, 1.35, 1.1, "controller\n(chapter 4)", "#f3e0f0")
    arrow((1.65, 3.15), (2.4, 3.15), "u (V)")
    arrow((3.85, 3.15), (4.6, 3.15), f"{amplifier_gain:g} u (V)")
    arrow((6.3, 3.15), (7.2, 3.15), "w(x_s, t)")
    arrow((8.55, 2.55), (8.55, 1.55), None)
    ax.text(
        8.65, 2.05, f"mean of the last\n{moving_average} samples (µm)", fontsize=8, va="center"
    )
    arrow((7.2, 0.95), (6.3, 0.95), "y_k (µm)")
    arrow((4.6, 0.95), (3.85, 0.95), None, ls="--")
    arrow((3.1, 1.55), (5.0, 2.55), None, ls="--")
    ax.text(
        2.3,
        2.05,
        "control patch\nvoltage (closed\nloop only)",
        fontsize=8,
        ha="center",
        va="center",
        color="0.35",
    )
    fig.tight_layout()
    return fig


# --------------------------------------------------------------------------------------
# The LQG chapter: the weight search
# --------------------------------------------------------------------------------------
def weight_search_maps(
    grid,
    panels,
    *,
    peak_column: str = "peak_S",
    peak_max: float | None = None,
    best: tuple[float, float] | None = None,
):
    """Maps of a weight search over ``(q, w)``, one panel per quantity, read at a target.

    Each panel colours ``value / target`` on a diverging logarithmic scale centred at the
    target (white): blue below it, red above, equal ratios in equal colours, so the eye finds
    where a design meets the target before it reads a number. A labelled black contour marks
    the target itself where the grid reaches it (a note says so where it does not), and a
    dashed contour the largest usable peak ``|S|``. Both axes are logarithmic.

    Parameters
    ----------
    grid : pandas.DataFrame
        One row per ``(q, w)``: columns ``"q"`` (output weight, (V/µm)²), ``"w"`` (noise
        ratio, (V/µm)²), the panels' columns and, with `peak_max`, `peak_column`.
    panels : sequence of (str, str, float)
        ``(column, title, target)`` of each panel; the target is in the column's unit and
        must be positive, as every value is (``|S|`` at a frequency, a band edge in Hz).
    peak_column : str, default "peak_S"
        The column of the peak ``|S|`` of each design.
    peak_max : float, optional
        The largest usable peak ``|S|``: a dashed contour on every panel.
    best : (float, float), optional
        ``(q, w)`` of the chosen design: a star on every panel.

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> import numpy as np, pandas as pd
    >>> q, w = np.meshgrid(np.logspace(-2, 2, 5), np.logspace(-1, 3, 5))
    >>> grid = pd.DataFrame({"q": q.ravel(), "w": w.ravel()})
    >>> grid["S35"] = 1 / (1 + grid.q * np.sqrt(grid.w))
    >>> grid["peak_S"] = 1 + 0.1 * grid.q
    >>> fig = weight_search_maps(grid, [("S35", "|S(35 Hz)|", 0.05)], peak_max=1.5,
    ...                          best=(1.0, 10.0))
    >>> len(fig.axes)  # the panel and its colour bar
    2
    >>> plt.close(fig)
    """
    from matplotlib.colors import Normalize
    from matplotlib.lines import Line2D

    panels = list(panels)
    if not panels:
        raise ValueError("panels must name at least one (column, title, target)")
    qs, ws = np.unique(grid["q"]), np.unique(grid["w"])

    def table(column):
        z = grid.pivot_table(index="w", columns="q", values=column, aggfunc="first")
        return z.reindex(index=ws, columns=qs).to_numpy(dtype=float)

    fig, axes = plt.subplots(
        1, len(panels), figsize=(3.8 * len(panels), 3.9), sharey=True, squeeze=False
    )
    axes = axes[0]
    for ax, (column, title, target) in zip(axes, panels, strict=True):
        target = check_positive("target", target)
        r = np.log10(table(column) / target)  # 0 at the target
        lo, hi = float(np.nanmin(r)), float(np.nanmax(r))
        span = max(abs(lo), abs(hi), 1e-3)  # symmetric: equal colours, equal ratios
        norm = Normalize(vmin=-span, vmax=span)
        im = ax.pcolormesh(qs, ws, r, shading="nearest", cmap="RdBu_r", norm=norm)
        ax.set_xscale("log")
        ax.set_yscale("log")
        bar = fig.colorbar(im, ax=ax, pad=0.02)
        # ticks: round values of the quantity inside the bar, none crowding the target's
        rounded = {float(f"{target * 10**v:.2g}") for v in np.linspace(-span, span, 7)}
        ticks = [target] + [v for v in rounded if 0.15 * span < abs(np.log10(v / target)) <= span]
        ticks.sort()
        bar.set_ticks([np.log10(v / target) for v in ticks])
        bar.set_ticklabels([f"{v:g}" for v in ticks])
        bar.ax.tick_params(labelsize=7.5)
        if lo < 0 < hi:
            cs = ax.contour(qs, ws, r, levels=[0.0], colors="k", linewidths=1.5)
            ax.clabel(cs, fmt={0.0: f"paper {target:g}"}, fontsize=8)
        else:
            where = "above" if lo >= 0 else "below"
            ax.text(
                0.03,
                0.03,
                f"never reaches the paper's {target:g}:\nevery design lies {where} it",
                transform=ax.transAxes,
                fontsize=7.5,
                va="bottom",
                bbox={"fc": "white", "ec": "0.6", "alpha": 0.9},
            )
        if peak_max is not None:
            ax.contour(
                qs,
                ws,
                table(peak_column),
                levels=[peak_max],
                colors="0.15",
                linewidths=1.0,
                linestyles="--",
            )
        if best is not None:
            ax.plot(*best, marker="*", color="gold", mec="k", ms=13, ls="none")
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("output weight q (V/µm)²")
    axes[0].set_ylabel("noise ratio w (V/µm)²")
    keys = [Line2D([], [], color="k", lw=1.5, label="the paper's value (blue: below, red: above)")]
    if peak_max is not None:
        dashed = {"color": "0.15", "lw": 1.0, "ls": "--"}
        keys.append(Line2D([], [], label=f"peak |S| = {peak_max:g}", **dashed))
    if best is not None:
        keys.append(
            Line2D([], [], marker="*", color="gold", mec="k", ms=11, ls="none", label="chosen")
        )
    fig.legend(handles=keys, loc="lower center", ncol=len(keys), fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    return fig
