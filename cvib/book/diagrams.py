"""Drawings of the paper's two conceptual figures, and of the loop as implemented, from code.

:func:`end_effector_model` draws the paper's Fig. 3 (the end-effector of a substrate-handling
robot reduced to a cantilever) and :func:`identification_procedure` its Fig. 7 (the off-line
identification procedure), with the book's names for each step; :func:`implemented_loop`
the sampled loop with what a real rig puts into it (filter, converters, delay, limit). All
return a :class:`matplotlib.figure.Figure`; nothing here computes anything. The numbers
they write come from the rig (:data:`cvib.sim.rig.AMPLIFIER_GAIN`) and the paper
(:func:`cvib.book.paper.claims`).
"""

from __future__ import annotations

import matplotlib.pyplot as plt
from matplotlib.patches import FancyArrowPatch, Polygon, Rectangle

from .._validate import check_integer, check_positive
from ..sim import rig
from . import paper
from .plots import _diagram

__all__ = ["end_effector_model", "identification_procedure", "implemented_loop"]


def end_effector_model(*, free_length_mm: float = 220.0, clamped_length_mm: float = 30.0):
    """The paper's Fig. 3: the end-effector and the cantilever it is reduced to.

    Left, the end-effector as the paper describes it: a long thin steel (or carbon fibre)
    plate fixed to the robot arm by rivets or screws, carrying the glass substrate on rubber
    absorbers. Right, the model: the absorbers' mass is neglected, the fixing becomes a clamp
    and the plate a uniform Euler–Bernoulli cantilever with tip deflection ``w(x, t)``.

    Parameters
    ----------
    free_length_mm, clamped_length_mm : float
        Lengths written on the model (mm); the defaults are the paper's 220 mm free and
        30 mm clamped.

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> fig = end_effector_model()
    >>> any("220 mm" in t.get_text() for t in fig.axes[1].texts)
    True
    >>> plt.close(fig)
    """
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(9.5, 3.0), width_ratios=[1.0, 1.0])
    for ax in (ax0, ax1):
        ax.set_xlim(0, 10)
        ax.set_ylim(0, 5)
        ax.set_aspect("equal")
        ax.axis("off")

    # (a) the end-effector on the arm
    ax0.add_patch(Rectangle((0.3, 0.8), 1.6, 3.4, fc="#d9d9d9", ec="0.2"))
    ax0.text(1.1, 0.45, "robot arm", ha="center", fontsize=8.5)
    ax0.add_patch(Rectangle((1.9, 2.3), 7.6, 0.25, fc="#9bb7d4", ec="0.2"))
    for x in (1.45, 1.75):  # rivets / screws
        ax0.plot([x], [2.42], "o", color="0.15", ms=3.5)
    for x in (3.0, 5.0, 7.0, 8.8):  # absorbers
        ax0.add_patch(Rectangle((x - 0.2, 2.55), 0.4, 0.3, fc="#555555", ec="0.2"))
    ax0.add_patch(Rectangle((2.4, 2.85), 7.3, 0.18, fc="#cfe8f3", ec="0.3", alpha=0.9))
    ax0.text(6.0, 3.3, "glass substrate", ha="center", fontsize=8.5)
    ax0.text(5.7, 1.8, "end-effector plate (steel)", ha="center", fontsize=8.5)
    ax0.text(5.0, 4.5, "(a) end-effector", ha="center", fontsize=9.5)
    ax0.annotate(
        "rubber absorbers",
        xy=(7.0, 2.7),
        xytext=(6.6, 0.8),
        fontsize=8,
        ha="center",
        arrowprops={"arrowstyle": "-", "color": "0.3", "lw": 0.8},
    )

    # (b) the cantilever model
    ax1.add_patch(Rectangle((0.6, 1.2), 1.0, 2.6, fc="#d9d9d9", ec="0.2", hatch="///"))
    ax1.text(1.1, 0.8, f"clamp ({clamped_length_mm:g} mm)", ha="center", fontsize=8)
    ax1.add_patch(Rectangle((1.6, 2.4), 7.6, 0.2, fc="#9bb7d4", ec="0.2"))
    deflected = Polygon(
        [[1.6, 2.4], [5.0, 2.2], [9.2, 1.45], [9.2, 1.65], [5.0, 2.4], [1.6, 2.6]],
        closed=True,
        fc="none",
        ec="C3",
        ls="--",
        lw=1.0,
    )
    ax1.add_patch(deflected)
    ax1.add_patch(
        FancyArrowPatch((9.5, 2.5), (9.5, 1.55), arrowstyle="<|-|>", mutation_scale=9, lw=0.9)
    )
    ax1.text(9.65, 1.95, "w(L, t)", fontsize=8, va="center")
    ax1.add_patch(
        FancyArrowPatch((1.6, 3.1), (9.2, 3.1), arrowstyle="<|-|>", mutation_scale=9, lw=0.9)
    )
    ax1.text(5.4, 3.25, f"L = {free_length_mm:g} mm, uniform EI, ρA", ha="center", fontsize=8)
    ax1.text(5.4, 1.0, "x: distance from the clamp", ha="center", fontsize=8)
    ax1.text(5.0, 4.5, "(b) cantilever model", ha="center", fontsize=9.5)
    fig.tight_layout()
    return fig


def identification_procedure():
    """The paper's Fig. 7: the off-line identification procedure, step by step.

    The upper row is the experiment (run once, recorded); the lower row is done off-line on
    the record: pre-processing, N4SID with a fixed order, validation on a fresh record, and
    the model handed to the controller design. Each block names the ``cvib`` function that
    does the step in this book.

    Returns
    -------
    matplotlib.figure.Figure

    Examples
    --------
    >>> fig = identification_procedure()
    >>> any("n4sid" in t.get_text() for t in fig.axes[0].texts)
    True
    >>> plt.close(fig)
    """
    amplifier = f"amplifier ×{rig.AMPLIFIER_GAIN:g},\nbeam, laser sensor\nRig.run"
    identify = f"N4SID, order {int(paper.claims()['identified_order'])}\nsubspace.n4sid"
    fig, ax, box, arrow = _diagram(
        (9.5, 3.9), (-0.5, 4.4), box_fontsize=8.5, arrow_fontsize=8, arrow_offset=(0, 0.1)
    )
    ax.text(0.1, 4.15, "experiment (on the rig, once)", fontsize=9, style="italic")
    box(0.2, 2.6, 1.9, 1.1, "excitation u\nnoise, PRBS, chirp\nsignals / protocol", "#eeeeee")
    box(2.9, 2.6, 2.0, 1.1, amplifier, "#dbe9f6")
    box(5.7, 2.6, 1.9, 1.1, "record\n(t, u, y) at fs\nrig.RigRecord", "#e3f1df")
    ax.text(0.1, 1.75, "off-line (on the record)", fontsize=9, style="italic")
    box(7.9, 0.35, 1.9, 1.1, "model A, B, C, D\nto the LQG design\n(chapter 4)", "#f3e0f0")
    box(5.7, 0.35, 1.9, 1.1, "validation:\nfresh record,\nRMSE and fit", "#fbe3d6")
    box(2.9, 0.35, 2.0, 1.1, identify, "#f6f0c8")
    box(0.2, 0.35, 1.9, 1.1, "pre-processing:\nremove mean\nand trend", "#eeeeee")
    arrow((2.15, 3.15), (2.85, 3.15), "u")
    arrow((4.95, 3.15), (5.65, 3.15), "y")
    ax.add_patch(
        FancyArrowPatch(
            (6.65, 2.55),
            (1.15, 1.5),
            arrowstyle="-|>",
            mutation_scale=12,
            lw=1.2,
            color="0.15",
            connectionstyle="arc3,rad=-0.15",
        )
    )
    arrow((2.15, 0.9), (2.85, 0.9))
    arrow((4.95, 0.9), (5.65, 0.9))
    arrow((7.65, 0.9), (7.85, 0.9))
    # not good enough: back to the settings of the identification (or of the experiment)
    ax.plot([6.65, 6.65, 3.9, 3.9], [0.3, -0.05, -0.05, 0.25], color="0.35", lw=1.0, ls="--")
    ax.add_patch(
        FancyArrowPatch((3.9, 0.1), (3.9, 0.32), arrowstyle="-|>", mutation_scale=10, color="0.35")
    )
    ax.text(
        5.3,
        -0.2,
        "not good enough: another order or horizon, or another signal or fs",
        fontsize=7.5,
        ha="center",
        va="top",
    )
    fig.tight_layout()
    return fig


def implemented_loop(
    *,
    fs_hz: float = 200.0,
    anti_alias_hz: float | None = 80.0,
    anti_alias_order: int = 2,
    delay_samples: int = 1,
    voltage_limit_v: float | None = rig.VOLTAGE_LIMIT_V,
):
    """The control loop as a rig runs it: every block between the beam and its command.

    Below, the measurement path: the beam's tip, the laser sensor with its moving average,
    an analog anti-alias filter and the converter that samples ``y_k`` at ``fs_hz``. Above,
    the command path: the controller computes ``u_k`` from ``y_k``, a computation delay of
    ``delay_samples`` writes it at ``t_{k+delay}``, the DAC holds it for a sample, and the
    amplifier (gain :data:`cvib.sim.rig.AMPLIFIER_GAIN`) clips it at the patch. The blocks
    inside the dashed frame run at ``fs_hz``; the others are continuous.

    Parameters
    ----------
    fs_hz : float, default 200.0
        Sample rate of the converters and the controller (Hz).
    anti_alias_hz : float or None, default 80.0
        Cutoff of the analog Butterworth anti-alias filter (Hz); ``None`` draws the loop
        without one.
    anti_alias_order : int, default 2
        Order of that filter.
    delay_samples : int, default 1
        Computation delay in whole samples (0: the command applied at once).
    voltage_limit_v : float or None, default :data:`cvib.sim.rig.VOLTAGE_LIMIT_V`
        Clip of the voltage at the patch (V, after the amplifier); ``None``: no limit.

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    ValueError
        For a non-positive `fs_hz` or `anti_alias_hz`, or a negative `delay_samples`.

    Examples
    --------
    >>> fig = implemented_loop(fs_hz=200.0, delay_samples=1)
    >>> texts = [t.get_text() for t in fig.axes[0].texts]
    >>> any("5 ms" in t for t in texts) and any("±200 V" in t for t in texts)
    True
    >>> plt.close(fig)
    """
    fs_hz = check_positive("fs_hz", fs_hz)
    delay_samples = check_integer("delay_samples", delay_samples, minimum=0)
    if anti_alias_hz is not None:
        anti_alias_hz = check_positive("anti_alias_hz", anti_alias_hz)
        anti_alias_order = check_integer("anti_alias_order", anti_alias_order, minimum=1)
    fig, ax, box, arrow = _diagram(
        (7.0, 2.6), (-0.15, 3.55), box_fontsize=6.8, arrow_fontsize=6.8, arrow_offset=(0, 0.04)
    )
    dt_ms = 1e3 / fs_hz
    # the digital part, at fs
    ax.add_patch(Rectangle((-0.05, 0.1), 5.37, 3.3, fc="none", ec="0.45", ls="--", lw=0.9))
    ax.text(0.05, 3.27, f"digital, at {fs_hz:g} Hz", fontsize=7, style="italic", va="top")
    # command path (top row, left to right)
    box(0.1, 2.05, 1.55, 0.85, "controller\n$u_k$ from $y_k$", "#e3f1df")
    if delay_samples:
        delay = f"delay $z^{{-{delay_samples}}}$\n{delay_samples * dt_ms:g} ms\n(computing)"
    else:
        delay = "no delay\n(command\nat once)"
    box(2.0, 2.05, 1.4, 0.85, delay, "#fbe3d6")
    box(3.75, 2.05, 1.45, 0.85, "DAC\nzero-order hold", "#eeeeee")
    limit = "no limit" if voltage_limit_v is None else f"clip ±{voltage_limit_v:g} V"
    box(5.75, 2.05, 1.55, 0.85, f"amplifier ×{rig.AMPLIFIER_GAIN:g}\n{limit}", "#dbe9f6")
    box(7.9, 1.0, 1.95, 1.1, "beam\ncontrol patch,\nexciter patch", "#dbe9f6")
    arrow((1.7, 2.47), (1.95, 2.47))
    arrow((3.45, 2.47), (3.7, 2.47))
    arrow((5.25, 2.47), (5.7, 2.47), "$u(t)$", offset=(0.1, 0.04))
    ax.plot([7.35, 8.85], [2.47, 2.47], color="0.15", lw=1.2)
    arrow((8.85, 2.47), (8.85, 2.15), None)
    ax.text(8.95, 2.3, "V", fontsize=6.8, va="center")
    arrow((9.95, 3.3), (9.6, 2.15))
    ax.text(9.9, 3.4, "disturbance", fontsize=6.8, ha="right")
    # measurement path (bottom row, right to left)
    box(5.75, 0.2, 1.55, 0.85, f"laser sensor\naverage of {rig.MOVING_AVERAGE}", "#eeeeee")
    if anti_alias_hz is None:
        aaf = "no anti-alias\nfilter"
    else:
        aaf = f"anti-alias filter\nButterworth {anti_alias_order}\n{anti_alias_hz:g} Hz"
    box(3.75, 0.2, 1.45, 0.85, aaf, "#f6f0c8")
    box(2.0, 0.2, 1.4, 0.85, "ADC\nsample $y_k$", "#eeeeee")
    ax.plot([8.85, 8.85], [0.95, 0.62], color="0.15", lw=1.2)
    arrow((8.85, 0.62), (7.35, 0.62), "w(L, t)")
    arrow((5.7, 0.62), (5.25, 0.62))
    arrow((3.7, 0.62), (3.45, 0.62))
    ax.plot([1.95, 0.88], [0.62, 0.62], color="0.15", lw=1.2)
    arrow((0.88, 0.62), (0.88, 2.0), "$y_k$", offset=(0.2, 0.0))
    fig.tight_layout()
    return fig
