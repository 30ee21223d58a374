"""Drawings of the paper's two conceptual figures, made from code.

:func:`end_effector_model` draws the paper's Fig. 3 (the end-effector of a substrate-handling
robot reduced to a cantilever) and :func:`identification_procedure` its Fig. 7 (the off-line
identification procedure), with the book's names for each step. Both return a
:class:`matplotlib.figure.Figure`; nothing here computes anything. The numbers they write
come from the rig (:data:`cvib.sim.rig.AMPLIFIER_GAIN`) and the paper
(:func:`cvib.book.paper.claims`).
"""

from __future__ import annotations

import matplotlib.pyplot as plt
from matplotlib.patches import FancyArrowPatch, Polygon, Rectangle

from ..sim import rig
from . import paper
from .plots import _diagram

__all__ = ["end_effector_model", "identification_procedure"]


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
