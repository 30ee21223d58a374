"""Numerical steps behind :func:`cvib.loop.margins`: closed-loop radius, stable gain range,
disk margin, roots on a grid, and the one-paragraph summary of a :class:`cvib.loop.Margins`.

Private to :mod:`cvib.loop` (the public API is there). ``design`` is a SISO
:class:`cvib.lqg.LQGDesign`, ``plant`` a checked SISO discrete plant with its sample time;
the loop is ``plant``, behind the computation delay the design was made for
(:meth:`cvib.lqg.LQGDesign.loop_plant`), in negative feedback with ``design.controller``.
"""

from __future__ import annotations

import math

import control
import numpy as np
import scipy.optimize

from ._lti import frequency_response

__all__ = [
    "closed_loop_radius",
    "disk_margin",
    "freqs",
    "radius_at_gain",
    "roots",
    "sensitivity",
    "stable_gain_range",
    "summary",
]


def closed_loop_radius(design, plant) -> float:
    """Spectral radius of ``plant`` (behind the design's delay, :meth:`LQGDesign.loop_plant`)
    in negative feedback with the controller (``< 1``: stable)."""
    loop = control.feedback(design.loop_plant(plant), design.controller)
    return float(np.max(np.abs(loop.poles())))


def freqs(f_hz) -> np.ndarray:
    """``f_hz`` as a 1-D float array (Hz), or a ValueError naming it."""
    f = np.atleast_1d(np.asarray(f_hz, dtype=float))
    if f.ndim != 1:
        raise ValueError(f"f_hz must be a 1-D array of frequencies in Hz, got shape {f.shape}")
    return f


def sensitivity(design, plant, f) -> np.ndarray:
    """``S`` of the loop on the frequencies ``f`` (Hz), without a stability check."""
    with np.errstate(invalid="ignore"):
        lg = frequency_response(design.loop_plant(plant), f)
        lg = lg * frequency_response(design.controller, f)
    # an undamped disturbance model makes G F infinite at its frequency: there S = 0
    finite = np.isfinite(lg)
    return np.where(finite, 1.0 / (1.0 + np.where(finite, lg, 0.0)), 0.0)


def radius_at_gain(design, plant, k: float) -> float:
    """Spectral radius of the state-space loop ``k G`` in negative feedback with ``F``."""
    if isinstance(design.delay_samples, float):  # a fraction acts on the plant as built
        lp = design.loop_plant(plant)  # (a scaled copy would lose its delay rule, _lti)
        scaled = control.ss(lp.A, k * lp.B, lp.C, k * lp.D, lp.dt)
        return float(np.max(np.abs(control.feedback(scaled, design.controller).poles())))
    scaled = control.ss(plant.A, k * plant.B, plant.C, k * plant.D, plant.dt)
    return closed_loop_radius(design, scaled)


def stable_gain_range(design, plant, critical) -> tuple[float, float]:
    """The interval of gain factors around 1 with a stable loop.

    Stability can change only at a gain ``k = 1 / |L|`` of a phase crossover (``critical``,
    where ``-1/k`` is on the Nyquist curve); between two such gains it is constant. Each
    interval is tested by the eigenvalues of the state-space loop at an inner point.
    """
    if radius_at_gain(design, plant, 1.0) >= 1.0:
        return math.nan, math.nan
    above = sorted(c for c in critical if c > 1.0)
    below = sorted((c for c in critical if c < 1.0), reverse=True)
    k_high = math.inf
    for i, c in enumerate(above):
        nxt = above[i + 1] if i + 1 < len(above) else 2.0 * c
        if radius_at_gain(design, plant, math.sqrt(c * nxt)) >= 1.0:
            k_high = c
            break
    k_low = 0.0
    for i, c in enumerate(below):
        nxt = below[i + 1] if i + 1 < len(below) else 0.5 * c
        if radius_at_gain(design, plant, math.sqrt(c * nxt)) >= 1.0:
            k_low = c
            break
    return float(k_low), float(k_high)


def disk_margin(design, plant, f) -> tuple[float, float, float, float]:
    """Balanced disk margin by :func:`control.disk_margins`, its peak refined locally.

    Returns ``(α, upper gain factor, phase margin in degrees, frequency in Hz)``.
    """
    lp = control.series(design.controller, design.loop_plant(plant))  # the loop F then G
    w = 2 * np.pi * f
    with np.errstate(all="ignore"):
        dm = np.asarray(control.disk_margins(lp, w, skew=0.0, returnall=True)[0])
    i = int(np.nanargmin(dm))
    fine = np.linspace(f[max(i - 1, 0)], f[min(i + 1, len(f) - 1)], 401)
    with np.errstate(all="ignore"):
        dm_f, dgm_f, dpm_f = control.disk_margins(lp, 2 * np.pi * fine, returnall=True)
    j = int(np.nanargmin(dm_f))
    if dm_f[j] > dm[i]:  # (cannot happen on a finer grid through the same points)
        fine, j = f, i
        dm_f, dgm_f, dpm_f = control.disk_margins(lp, w, returnall=True)
    # python-control gives the gain margin in dB, 20 log10 of the upper gain factor
    g = 10.0 ** (float(dgm_f[j]) / 20.0)
    return float(dm_f[j]), g, float(dpm_f[j]), float(fine[j])


def roots(fun, f, g) -> list[float]:
    """Zeros of ``fun`` between grid points ``f`` where its samples ``g`` change sign."""
    out = [float(x) for x in f[g == 0]]
    for i in np.nonzero(np.sign(g[:-1]) * np.sign(g[1:]) < 0)[0]:
        out.append(float(scipy.optimize.brentq(fun, f[i], f[i + 1], xtol=1e-12, rtol=1e-14)))
    return out


def _at(value: float, f_hz: float, unit: str = "") -> str:
    """``"1.72 at 41.3 Hz"``; ``"∞ (no crossover)"`` for an infinite margin."""
    if math.isinf(value):
        return "∞ (no crossover)"
    return f"{value:.3g}{unit} at {f_hz:.3g} Hz"


def summary(m) -> str:
    """The text of a :class:`cvib.loop.Margins`: stability first, then the margins.

    An unstable loop reads ``"Margins: unstable (closed-loop radius 1.0078): no margins"``;
    a stable one gives its peak ``|S|`` (and modulus margin), disk margin, gain and phase
    margins and stable gain range, a conditionally stable one says so.
    """
    if not m.stable:
        return f"Margins: unstable (closed-loop radius {m.spectral_radius:.5g}): no margins"
    lo, hi = m.stable_gain_range
    if lo > 0:
        gains = f"conditionally stable: stable for gain factors {lo:.3g} < k < {hi:.3g}"
    elif math.isinf(hi):
        gains = "stable for every gain factor k > 0"
    else:
        gains = f"stable for gain factors 0 < k < {hi:.3g}"
    g_lo, g_hi = m.disk_gain_range
    lines = [
        f"Margins: stable (closed-loop radius {m.spectral_radius:.5g})",
        f"  peak |S| {m.peak_sensitivity:.3g} at {m.peak_sensitivity_hz:.3g} Hz "
        f"(modulus margin {1.0 / m.peak_sensitivity:.3g})",
        f"  disk margin {m.disk_margin:.3g}: gain ×[{g_lo:.3g}, {g_hi:.3g}], "
        f"phase ±{m.disk_phase_margin:.3g}°",
        f"  gain margin {_at(m.gain_margin, m.phase_crossover_hz)}, "
        f"phase margin {_at(m.phase_margin, m.gain_crossover_hz, '°')}",
        f"  {gains}",
    ]
    return "\n".join(lines)
