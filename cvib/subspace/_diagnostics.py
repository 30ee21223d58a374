"""Diagnostics of :func:`cvib.subspace.n4sid`: constant channels, causality, the noise
floor, band-limited input, and the likely causes a warning names with their fixes.
"""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd
import scipy.signal

from .._spectra import default_nperseg
from .._validate import counted
from ._model import IdentifiedModel
from ._order import (
    HORIZON_PERIODS,
    HORIZON_SAMPLES_PER_ROW,
    INPUT_BAND_DB,
    VALIDATION_FRACTION,
    _longest_horizon,
    select_order,
    slowest_resonance,
    suggest_horizon,
)
from ._projections import _Subspace

#: A singular value of the weighted projection below this multiple of the median of the
#: singular values beyond it is said to lie in the noise floor (warning).
NOISE_FLOOR_FACTOR = 1.5

#: An input with power within :data:`INPUT_BAND_DB` of its peak at less than this fraction
#: of the frequencies is called band-limited in the warnings' diagnosis.
BAND_LIMITED_COVERAGE = 0.5

#: A held-back simulation fit (percent) below this gives a "fits poorly" warning.
POOR_FIT_PERCENT = 50.0


def _check_not_constant(name: str, arr: np.ndarray) -> None:
    """Raise if a channel of ``arr`` (columns) is constant: a dead sensor or exciter."""
    what = "input" if name == "u" else "output"
    flat = np.ptp(arr, axis=0) <= 8 * np.finfo(float).eps * np.max(np.abs(arr), axis=0)
    if not np.any(flat):
        return
    channels = np.flatnonzero(flat).tolist()
    columns = ", ".join(f"{name}[:, {k}]" for k in channels)
    if len(channels) == 1:
        head = f"{what} {channels[0]} is constant (column {columns})"
    else:
        head = f"{what}s {', '.join(map(str, channels))} are constant (columns {columns})"
    if name == "u":
        why = (
            "a constant input excites no dynamics, so B cannot be identified; use a varying "
            "input (noise, PRBS, chirp) or remove the channel"
        )
    else:
        why = (
            "a constant output (a disconnected sensor?) carries no information about the "
            "dynamics and no fit can be scored on it; remove the channel"
        )
    raise ValueError(f"{name}: {head}: {why}")


#: A measured output that repeats exactly one value for at least this many samples in a
#: row is called dead in that segment (a warning naming it): a working analogue sensor
#: carries noise and repeats a converter code a few samples at most.
DEAD_RUN = 64

#: A channel with at most this many distinct values (a PRBS, a stepped or binary signal)
#: holds its values by design and is not called dead.
DESIGNED_LEVELS = 8


def _dead_stretches(
    arr: np.ndarray, u: np.ndarray | None = None, min_run: int = DEAD_RUN
) -> list[tuple[int, int, int, float]]:
    """The longest stretch of one repeated value in each column, where it is ``>= min_run``.

    Returns ``(column, first sample, length, value)`` for each such column of ``arr``
    (2-D, samples in rows). Left out: columns with at most :data:`DESIGNED_LEVELS`
    distinct values (they hold values by design), columns constant throughout (refused by
    :func:`_check_not_constant`) and, given the inputs ``u`` (same rows), a stretch over
    which every input is constant too but for its last ``min_run // 2`` samples (a
    structure at rest, whose response may lag the input, not a dead sensor).
    """
    found = []
    for k in range(arr.shape[1]):
        x = arr[:, k]
        same = np.diff(x) == 0.0  # x[j + 1] == x[j]
        if not same.any() or same.all():
            continue
        edges = np.diff(np.concatenate(([0], same.astype(np.int8), [0])))
        starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
        lengths = stops - starts + 1  # samples, not steps
        for j in np.argsort(-lengths, kind="stable"):
            if lengths[j] < min_run:
                break
            start, length = int(starts[j]), int(lengths[j])
            # the input rests too (allowing the response a delay of min_run / 2 samples)
            moving = u[start : start + length - min_run // 2] if u is not None else None
            if moving is not None and not np.any(np.ptp(moving, axis=0) > 0):
                continue
            if len(np.unique(x)) <= DESIGNED_LEVELS:
                break
            found.append((k, start, length, float(x[start])))
            break
    return found


def _warn_dead_outputs(u2: np.ndarray, y2: np.ndarray, stacklevel: int) -> None:
    """Warn, naming the columns, if an output is dead (constant while excited) in a segment."""
    found = _dead_stretches(y2, u2)
    if not found:
        return
    where = "; ".join(
        f"y[:, {k}] holds {value:g} for {length} samples from sample {start}"
        for k, start, length, value in found
    )
    warnings.warn(
        f"y: {counted(len(found), 'output')} {'is' if len(found) == 1 else 'are'} dead in "
        f"a segment ({where}): a disconnected, "
        "saturated or dropped-out sensor makes that stretch fit nothing; cut the record "
        "before or after the stretch, or leave the channel out",
        UserWarning,
        stacklevel=stacklevel,
    )


#: :func:`_leads_input`: lags of the two-sided FIR regression, and the share of the output's
#: energy that the future input must explain to call a record non-causal.
LEAD_LAGS = 8

LEAD_SHARE = 0.1


def _leads_input(u2: np.ndarray, y2: np.ndarray) -> str:
    """A cause if the output seems to lead the input (a non-causal record), else ``""``.

    ``y[k]`` is regressed on ``u[k − LEAD_LAGS … k]`` and then also on ``u[k + 1 … k +
    LEAD_LAGS]``; a causal system's output owes nothing to future inputs, so when they
    explain more than :data:`LEAD_SHARE` of the output's energy, the output leads.
    """
    n_samples, m = u2.shape
    p = LEAD_LAGS
    rows = n_samples - 2 * p
    if rows < 4 * (2 * p + 1) * m:
        return ""
    lags = [u2[p - q : p - q + rows] for q in range(-p, p + 1)]  # u[k - q], k = p … N-p-1
    future = np.hstack(lags[:p])  # q = -p … -1
    past = np.hstack(lags[p:])  # q = 0 … p
    target = y2[p : p + rows] - np.mean(y2[p : p + rows], axis=0)
    energy = float(np.sum(target**2))
    if energy == 0:
        return ""

    def misfit(Z: np.ndarray) -> float:
        theta, *_ = np.linalg.lstsq(Z, target, rcond=None)
        return float(np.sum((target - Z @ theta) ** 2))

    gain = misfit(past) - misfit(np.hstack([past, future]))
    if gain <= LEAD_SHARE * energy:
        return ""
    return (
        f"the output leads the input (future inputs explain {100 * gain / energy:.0f} % of "
        "its energy: a non-causal record, e.g. a centred filter or a time shift between the "
        "channels) — shift y later against u, or filter causally"
    )


def _likely_causes(
    sub: _Subspace, u2: np.ndarray, y2: np.ndarray, dt: float, order: int, estimator: str
) -> str:
    """The likely causes of a bad model, each with the option that fixes it."""
    causes = []
    i, l = sub.rows.i, sub.rows.l  # noqa: E741
    coverage = _input_coverage(u2)
    if not sub.excited or coverage < BAND_LIMITED_COVERAGE:
        what = (
            "not persistently exciting"
            if not sub.excited
            else (
                f"power within {INPUT_BAND_DB:g} dB of its peak at only {100 * coverage:.0f} % "
                "of the frequencies"
            )
        )
        fix = (
            'use estimator="output-error" with weighting="moesp" (the defaults)'
            if estimator != "output-error"
            else "use a smaller horizon or an input richer in frequencies"
        )
        causes.append(f"band-limited input ({what}) — {fix}")
    elif estimator != "output-error":
        causes.append(
            f'estimator="{estimator}" (its regression needs a rich input and a long record) '
            '— try estimator="output-error" with weighting="moesp" (the defaults)'
        )
    floor = float(np.median(sub.sv[order:])) if order < len(sub.sv) else 0.0
    if floor > 0 and sub.sv[order - 1] < NOISE_FLOOR_FACTOR * floor:
        gap = select_order(sub.sv, max_order=max(1, min(order, i * l - 1)))
        causes.append(
            f"order too high (singular value {order} in the noise floor) — pass a lower "
            f"order (largest gap below it at {gap}) or order=None"
        )
    f_res = slowest_resonance(u2, y2, dt=dt)
    if f_res is not None and i * dt * f_res < 1.0:
        need = suggest_horizon(f_res, dt, periods=HORIZON_PERIODS)
        channels = sub.rows.m + l
        longest = _longest_horizon(len(u2), sub.rows.m, l)
        by_rows = len(u2) // (HORIZON_SAMPLES_PER_ROW * channels)  # the default's cap
        if need > longest:
            fix = f"use a longer record (this one allows at most {longest} block rows)"
        elif need <= by_rows:
            fix = f"pass horizon={need}"
        else:  # the default's cap, not the record, kept the horizon short
            fix = (
                f"pass horizon={need} (the default stops at {max(by_rows, 1)}: "
                f"{HORIZON_SAMPLES_PER_ROW} samples per block row and channel, and "
                f"{need} rows of {channels} channels want "
                f"{need * HORIZON_SAMPLES_PER_ROW * channels} samples), or use a longer record"
            )
        causes.append(
            f"horizon too short ({i} block rows span less than one period of the "
            f"{f_res:.3g} Hz resonance) — {fix}"
        )
    return "; ".join(causes) if causes else "none recognised — check the order and the data"


def _input_coverage(u2: np.ndarray) -> float:
    """Fraction of the frequencies (0 … Nyquist) where the input has power within
    :data:`INPUT_BAND_DB` of its peak (Welch estimate, summed over the inputs); 1 for
    white noise, small for a sweep or a low-pass input."""
    n_samples = len(u2)
    nperseg = default_nperseg(n_samples, minimum=16)
    _, s_uu = scipy.signal.welch(u2, axis=0, nperseg=nperseg)
    power = s_uu.sum(axis=1)[1:]
    if power.size == 0 or power.max() <= 0:
        return 0.0
    return float(np.mean(power >= power.max() * 10 ** (-INPUT_BAND_DB / 10)))


def _warn_if_poor(
    fit: IdentifiedModel, sub: _Subspace, u2: np.ndarray, y2: np.ndarray, table: pd.DataFrame
) -> None:
    if not table["chosen"].any():
        return
    row = table[table["chosen"]].iloc[0]
    held_back = row["fit, D free (%)"] if row["chosen, D free"] else row["fit, D = 0 (%)"]
    if np.isfinite(held_back) and held_back < POOR_FIT_PERCENT:
        causes = _likely_causes(sub, u2, y2, fit.dt, fit.order, fit.estimator)
        warnings.warn(
            f"the model fits the held-back last {100 * VALIDATION_FRACTION:.0f} % of the "
            f"record poorly ({held_back:.1f} % simulation fit); likely cause: {causes}",
            stacklevel=2,
        )


def _check_noise_floor(sv: np.ndarray, n: int) -> None:
    if n >= len(sv):
        return
    floor = float(np.median(sv[n:]))
    if floor > 0 and sv[n - 1] < NOISE_FLOOR_FACTOR * floor:
        warnings.warn(
            f"order {n} lies in the noise floor: singular value {n} is {sv[n - 1]:.4g}, less "
            f"than {NOISE_FLOOR_FACTOR:g}× the median {floor:.4g} of those beyond it; the "
            "extra states fit noise — consider a lower order or order=None",
            stacklevel=2,
        )
