"""The residual test's statistics and its per-output report (:mod:`cvib.validation`).

:func:`cvib.validation.residual_test` computes the one-step prediction errors; here are the
joint statistics (the multivariate Ljung–Box ``Q``, Ljung's independence statistic ``ζ``,
the correlations and their bands), the same tests on each output alone at a Bonferroni
level (the table :attr:`~cvib.validation.ResidualTest.outputs`), the verdict in words
(:attr:`~cvib.validation.ResidualTest.message`) and the grid of small multiples of
:meth:`~cvib.validation.ResidualTest.plot`. The formulas are in the module docstring of
:mod:`cvib.validation`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np
import pandas as pd
import scipy.stats

from .records import CLIP_RUN, _runs
from .subspace import IdentifiedModel
from .subspace._diagnostics import DEAD_RUN, DESIGNED_LEVELS, _dead_stretches

__all__ = [
    "EXPLAINED_MIN",
    "INPUT_RANK_RTOL",
    "correlations",
    "cross_correlation",
    "independence",
    "per_output",
    "plot_grid",
    "verdict_message",
    "whiteness",
]

#: Relative eigenvalue threshold below which a direction of the input regressor
#: covariance ``R_φ`` counts as not excited (it is left out, with its degrees of freedom).
INPUT_RANK_RTOL = 1e-10

#: An output whose one-step predictor explains less than this share of its variance (on
#: the tested record) is named in :attr:`ResidualTest.message` as possibly dead, saturated
#: or measuring no mode of the band.
EXPLAINED_MIN = 0.05


def whiteness(e: np.ndarray, C0: np.ndarray, max_lag: int) -> tuple[np.ndarray, float, int]:
    """Normalised autocorrelation of ``e``, the (multivariate) Ljung–Box ``Q`` and its dof."""
    n = len(e)
    auto = correlations(e, e, max_lag, n)  # (M+1, l, l), unnormalised
    sd_e = np.sqrt(np.diag(C0))
    auto_n = auto / np.outer(sd_e, sd_e)
    C0_inv = np.linalg.inv(C0)
    terms = [
        np.trace(auto[tau].T @ C0_inv @ auto[tau] @ C0_inv) / (n - tau)
        for tau in range(1, max_lag + 1)
    ]
    l = e.shape[1]  # noqa: E741
    return auto_n, float(n * (n + 2) * np.sum(terms)), l * l * max_lag


def cross_correlation(e, u, C0, auto_n, max_lag, z) -> tuple[np.ndarray, np.ndarray]:
    """Normalised cross-correlation ``e[k] u[k-τ]`` and its Bartlett bands, ``(M+1, l, m)``."""
    n, l, m = len(e), e.shape[1], u.shape[1]  # noqa: E741
    sd_e = np.sqrt(np.diag(C0))
    cross = correlations(e, u, max_lag, n)  # (M+1, l, m): e[k] u[k-τ]
    sd_u = np.sqrt(np.mean(u**2, axis=0))
    sd_u = np.where(sd_u > 0, sd_u, 1.0)
    cross_n = cross / np.outer(sd_e, sd_u)
    uu = correlations(u, u, max_lag, n)
    rho_uu = np.array([uu[:, j, j] / max(uu[0, j, j], np.finfo(float).tiny) for j in range(m)])
    rho_ee = np.array([auto_n[:, i, i] for i in range(l)])
    # Σ_{|k|<=M} ρ_ee(k) ρ_uu(k) = 1 + 2 Σ_{k>=1}
    bartlett = 1 + 2 * np.einsum("ik,jk->ij", rho_ee[:, 1:], rho_uu[:, 1:])
    cross_bound = z * np.sqrt(np.maximum(bartlett, 0.0) / n)
    return cross_n, np.broadcast_to(cross_bound, (max_lag + 1, l, m)).copy()


def correlations(a: np.ndarray, b: np.ndarray, max_lag: int, n: int) -> np.ndarray:
    """``R[τ] = (1/n) Σ_k a[k] b[k-τ]ᵀ`` for ``τ = 0 … max_lag``, shape (M+1, p, q)."""
    out = np.empty((max_lag + 1, a.shape[1], b.shape[1]))
    for tau in range(max_lag + 1):
        out[tau] = a[tau:].T @ b[: len(b) - tau] / n
    return out


def independence(e: np.ndarray, u: np.ndarray, max_lag: int) -> tuple[float, int, np.ndarray]:
    """Ljung's χ² statistic of the correlation of ``e[k]`` with ``u[k], …, u[k-M]``."""
    N = u.shape[0]
    rows = N - max_lag
    # φ[k] = [u[k]; u[k-1]; …; u[k-M]] for k = M … N-1
    phi = np.hstack([u[max_lag - tau : N - tau] for tau in range(max_lag + 1)])
    ek = e[max_lag:]
    r = phi.T @ ek / rows  # (m(M+1), l)
    R_phi = phi.T @ phi / rows
    S_e = ek.T @ ek / rows
    w, V = np.linalg.eigh(R_phi)
    keep = w > INPUT_RANK_RTOL * max(float(w.max()), np.finfo(float).tiny)
    proj = V[:, keep].T @ r  # whitened coordinates of r
    zeta = rows * float(np.trace(np.linalg.solve(S_e, (proj / w[keep, None]).T @ proj)))
    # each output alone: ζ_i = N' r_iᵀ R_φ⁻¹ r_i / S_e[i, i], χ²(rank R_φ)
    each = rows * np.sum(proj**2 / w[keep, None], axis=0) / np.diag(S_e)
    return zeta, int(keep.sum()) * e.shape[1], each


def per_output(auto_n, n, max_lag, zeta_each, dof_each, confidence, e, y, u) -> pd.DataFrame:
    """The two tests on each output's errors alone, at a Bonferroni level, and diagnostics."""
    l = e.shape[1]  # noqa: E741
    level = 1.0 - (1.0 - confidence) / l
    taus = np.arange(1, max_lag + 1)
    rho = auto_n[1:, np.arange(l), np.arange(l)]  # (M, l)
    q_each = n * (n + 2) * np.sum(rho**2 / (n - taus)[:, None], axis=0)
    q_limit = float(scipy.stats.chi2.ppf(level, max_lag))
    zeta_limit = float(scipy.stats.chi2.ppf(level, dof_each))
    var_y = np.var(y, axis=0)
    explained = 1.0 - np.mean(e**2, axis=0) / np.where(var_y > 0, var_y, np.inf)
    runs = np.zeros(l, dtype=int)
    for k, _, length, _ in _dead_stretches(y, u):
        runs[k] = length
    clipped = np.array([_clipped_samples(y[:, i]) for i in range(l)], dtype=int)
    table = pd.DataFrame(
        {
            "output": np.arange(l),
            "whiteness_statistic": q_each,
            "whiteness_threshold": q_limit,
            "white": q_each <= q_limit,
            "independence_statistic": zeta_each,
            "independence_threshold": zeta_limit,
            "independent": zeta_each <= zeta_limit,
        }
    )
    table["passed"] = table["white"] & table["independent"]
    table["explained"] = explained
    table["constant_run"] = runs
    table["clipped"] = clipped
    table.attrs["confidence_per_output"] = level
    return table


def _clipped_samples(x: np.ndarray) -> int:
    """Samples of ``x`` in runs of at least ``CLIP_RUN`` at its own maximum or minimum (as
    :func:`cvib.load_record` calls a channel clipped); 0 for a signal of few levels."""
    if len(np.unique(x)) <= DESIGNED_LEVELS:
        return 0
    total = 0
    for level in (x.max(), x.min()):
        runs = _runs(x == level)
        total += int(runs[runs >= CLIP_RUN].sum())
    return total


def _ratio(x: float) -> str:
    """A statistic over its threshold, to two digits (no exponent below 10⁴)."""
    return f"{x:.2g}" if x < 100 else f"{x:.0f}"


def _listed(outputs: Iterable[int], total: int = 0) -> str:
    """``"output 3"``, ``"outputs 3, 7 and 12"`` (columns of y, from 0) or ``"all 28 outputs"``."""
    k = [str(int(i)) for i in outputs]
    if total > 1 and len(k) == total:
        return f"all {total} outputs"
    if len(k) == 1:
        return f"output {k[0]}"
    return f"outputs {', '.join(k[:-1])} and {k[-1]}"


def verdict_message(fit, white, independent, table, confidence) -> str:
    """The verdict in words: which outputs fail which test, and what to try next."""
    l = len(table)  # noqa: E741
    level = f"{100 * confidence:g} %"
    if white and independent and bool(table["passed"].all()):
        every = "the output" if l == 1 else f"all {l} outputs"
        return (
            f"passes at {level}: the errors of {every} are white and independent of the "
            "input; the model leaves nothing the record could still explain"
        )
    joint = []
    if not white:
        joint.append("whiteness")
    if not independent:
        joint.append("independence of the input")
    if joint:
        parts = [
            f"fails {' and '.join(joint)} at {level}"
            + ("" if l == 1 else f" (the joint test of the {l} outputs)")
        ]
    else:
        parts = [f"passes the joint tests at {level}, but some outputs fail alone"]
    not_white = table.loc[~table["white"], "output"].tolist()
    not_indep = table.loc[~table["independent"], "output"].tolist()
    if l > 1:
        if not_white:
            parts.append(f"{_listed(not_white, l)} not white")
        if not_indep:
            parts.append(f"{_listed(not_indep, l)} not independent of the input")
        if not not_white and not not_indep:
            parts.append(
                "no output fails alone: the errors of different outputs are correlated "
                "with each other across lags (dynamics shared by the sensors are missing)"
            )
    hints = []
    dead = table.loc[table["constant_run"] >= DEAD_RUN, "output"].tolist()
    silent = table.loc[
        (table["explained"] < EXPLAINED_MIN) & (table["constant_run"] < DEAD_RUN), "output"
    ].tolist()
    clipped = table.loc[(table["clipped"] > 0) & (table["constant_run"] < DEAD_RUN), "output"]
    if len(clipped):
        hints.append(
            f"{_listed(clipped.tolist())} {'sits' if len(clipped) == 1 else 'sit'} at "
            "its maximum or minimum for stretches (a saturated sensor or converter: the "
            "record is nonlinear there): lower the excitation or the gain, or cut them"
        )
    if dead:
        hints.append(
            f"{_listed(dead)} {'holds' if len(dead) == 1 else 'hold'} one value over a "
            "stretch (a dead or saturated sensor): check the channel, cut the stretch or "
            "leave it out"
        )
    if silent:
        share = f"{100 * EXPLAINED_MIN:g} %"
        hints.append(
            f"the model explains less than {share} of {_listed(silent)} (a dead or "
            "disconnected sensor, or one that sees no mode of the band): check it or "
            "leave it out"
        )
    order = getattr(fit, "order", None)
    horizon = getattr(fit, "horizon", None)
    if not independent or not_indep:
        higher = f" (above {order})" if order else ""
        longer = f" (more than {horizon} block rows)" if horizon else ""
        hints.append(
            "the input still explains part of the errors, so dynamics are missing: try a "
            f"higher order{higher} or a longer horizon{longer}, and look for a mode the "
            "stabilization diagram shows but the model lacks"
        )
    if (not white or not_white) and (independent and not not_indep):
        if isinstance(fit, IdentifiedModel):
            hints.append(
                "the dynamics from the input pass, the noise model does not: the errors are "
                "coloured by a disturbance the input does not explain or by the Kalman "
                "gain; a longer horizon or a higher order gives the noise model room; "
                "margins and |S| of a design do not depend on it, its Kalman filter does"
            )
        else:
            hints.append(
                "a plain StateSpace has no noise model (L = 0), so its errors are the "
                "coloured simulation errors; test the IdentifiedModel to judge the predictor"
            )
    elif not white and not independent:
        hints.append("once the input explains nothing more, test the whiteness again")
    text = "; ".join(parts)
    return text + (". Next: " + "; ".join(hints) + "." if hints else ".")


def plot_grid(result, scale: float, unit: str):
    """Small multiples of a :class:`~cvib.validation.ResidualTest`: one panel per output,
    every correlation over its band (``ResidualTest.plot(layout="grid")``)."""
    from matplotlib.figure import Figure

    l, m = result.cross_correlation.shape[1:]  # noqa: E741
    cols = min(l, 7)
    rows = math.ceil(l / cols)
    fig = Figure(figsize=(1.45 * cols + 0.6, 1.25 * rows + 1.0), layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False, sharex=True, sharey=True)
    lags = result.lags * scale
    table = result.outputs
    auto = result.autocorrelation[1:, np.arange(l), np.arange(l)] / result.autocorrelation_bound
    cross = result.cross_correlation / result.cross_correlation_bound
    top = max(2.0, min(8.0, 1.05 * float(np.max(np.abs(np.r_[auto.ravel(), cross.ravel()])))))
    for i, ax in enumerate(axes.ravel()):
        if i >= l:
            ax.set_axis_off()
            continue
        ax.axhspan(-1.0, 1.0, color="0.85", lw=0)
        ax.vlines(lags[1:], 0.0, np.clip(auto[:, i], -top, top), color="C0", lw=1.2)
        for j in range(m):
            ax.plot(lags, np.clip(cross[:, i, j], -top, top), color=f"C{1 + j}", lw=0.8)
        row = table.iloc[i]
        q = row["whiteness_statistic"] / row["whiteness_threshold"]
        zeta = row["independence_statistic"] / row["independence_threshold"]
        ax.set_title(
            f"y{i}: Q {_ratio(q)}, ζ {_ratio(zeta)}",
            fontsize="x-small",
            color="black" if row["passed"] else "tab:red",
        )
        ax.tick_params(labelsize="x-small")
    ax.set_ylim(-top, top)
    fig.supxlabel(f"lag ({unit})", fontsize="small")
    fig.supylabel("correlation / band", fontsize="small")
    inputs = ", ".join(f"C{1 + j}: u{j}" for j in range(m))
    fig.suptitle(
        f"{result._title()}\nper output: Q, ζ over their thresholds at "
        f"{100 * table.attrs['confidence_per_output']:.4g} %; stems: autocorrelation, "
        f"lines: cross-correlation with the input ({inputs}); grey: ±band",
        fontsize="small",
    )
    return fig
