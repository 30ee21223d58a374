"""Numerical steps behind :func:`cvib.loop.margins`: closed-loop radius, stable gain range,
disk margin, roots on a grid, and the one-paragraph summary of a :class:`cvib.loop.Margins`.

Private to :mod:`cvib.loop` (the public API is there). ``design`` is a SISO
:class:`cvib.lqg.LQGDesign`, ``plant`` a checked SISO discrete plant with its sample time;
the loop is ``plant``, behind the computation delay the design was made for
(:meth:`cvib.lqg.LQGDesign.loop_plant`), in negative feedback with ``design.controller``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control
import numpy as np
import scipy.optimize

from ._lti import frequency_response

__all__ = [
    "Margins",
    "closed_loop_radius",
    "disk_margin",
    "freqs",
    "loop_gain",
    "radius_at_gain",
    "roots",
    "sensitivity",
    "siso_figures",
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


def loop_gain(design, plant, f) -> np.ndarray:
    """``G F`` of the SISO loop on the frequencies ``f`` (Hz), behind the design's delay."""
    f = freqs(f)
    return frequency_response(design.loop_plant(plant), f) * frequency_response(
        design.controller, f
    )


def siso_figures(design, plant, f) -> dict:
    """The fields of a :class:`cvib.loop.Margins` of the SISO loop on the grid ``f`` (Hz)."""
    rho = closed_loop_radius(design, plant)
    with np.errstate(invalid="ignore"):
        lg = loop_gain(design, plant, f)

    def at(x):
        return complex(loop_gain(design, plant, [x])[0])

    with np.errstate(invalid="ignore"):
        f_gc = roots(lambda x: abs(at(x)) - 1.0, f, np.abs(lg) - 1.0)
        if rho >= 1.0:  # no margins: only the loop gain's crossovers
            nan = math.nan
            return dict(
                gain_margin=nan, phase_margin=nan, gain_crossover_hz=nan,
                phase_crossover_hz=nan, peak_sensitivity=nan, peak_sensitivity_hz=nan,
                gain_crossovers_hz=tuple(sorted(f_gc)),
                phase_margins=(nan,) * len(f_gc),
                spectral_radius=rho,
            )  # fmt: skip
        f_pc = roots(lambda x: at(x).imag, f[1:-1], lg.imag[1:-1])
    f_pc += [float(f[k]) for k in (0, -1) if lg[k].real < 0]  # L is real at 0 and Nyquist
    f_pc = [x for x in f_pc if np.isfinite(at(x)) and at(x).real < 0]
    f_pc = [x for x in f_pc if abs(at(x).imag) <= 1e-6 * abs(at(x))]  # not a pole of L
    gm, f_gm = math.inf, math.nan
    if f_pc:
        with np.errstate(divide="ignore"):
            gms = np.array([1.0 / abs(at(x)) for x in f_pc])
        k = int(np.argmin(np.abs(np.log(gms))))
        gm, f_gm = float(gms[k]), float(f_pc[k])
    pm, f_pm = math.inf, math.nan
    if f_gc:
        pms = np.array([np.remainder(np.degrees(np.angle(at(x))), 360.0) - 180.0 for x in f_gc])
        k = int(np.argmin(np.abs(pms)))
        pm, f_pm = float(pms[k]), float(f_gc[k])
    pms_all = tuple(
        float(np.remainder(np.degrees(np.angle(at(x))), 360.0) - 180.0) for x in sorted(f_gc)
    )
    with np.errstate(divide="ignore"):
        critical = [1.0 / abs(at(x)) for x in f_pc]
    k_range = stable_gain_range(design, plant, critical)
    mag = np.abs(sensitivity(design, plant, f))
    i = int(np.argmax(mag))
    dm, g_dm, dpm, f_dm = disk_margin(design, plant, f)
    return dict(
        gain_margin=gm,
        phase_margin=pm,
        gain_crossover_hz=f_pm,
        phase_crossover_hz=f_gm,
        peak_sensitivity=float(mag[i]),
        peak_sensitivity_hz=float(f[i]),
        gain_crossovers_hz=tuple(sorted(f_gc)),
        phase_margins=pms_all,
        stable_gain_range=k_range,
        disk_margin=dm,
        disk_gain_range=(1.0 / g_dm, g_dm),
        disk_phase_margin=dpm,
        disk_margin_hz=f_dm,
        stable=True,
        spectral_radius=rho,
    )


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
    where = "" if m.at == "SISO loop" else f" at the {m.at}"
    if not m.stable:
        return f"Margins{where}: unstable (closed-loop radius {m.spectral_radius:.5g}): no margins"
    lo, hi = m.stable_gain_range
    if lo > 0:
        gains = f"conditionally stable: stable for gain factors {lo:.3g} < k < {hi:.3g}"
    elif math.isinf(hi):
        gains = "stable for every gain factor k > 0"
    else:
        gains = f"stable for gain factors 0 < k < {hi:.3g}"
    g_lo, g_hi = m.disk_gain_range
    lines = [
        f"Margins{where}: stable (closed-loop radius {m.spectral_radius:.5g})",
        f"  peak |S| {m.peak_sensitivity:.3g} at {m.peak_sensitivity_hz:.3g} Hz "
        f"(modulus margin {1.0 / m.peak_sensitivity:.3g})",
        f"  disk margin {m.disk_margin:.3g}: gain ×[{g_lo:.3g}, {g_hi:.3g}], "
        f"phase ±{m.disk_phase_margin:.3g}°",
        f"  gain margin {_at(m.gain_margin, m.phase_crossover_hz)}, "
        f"phase margin {_at(m.phase_margin, m.gain_crossover_hz, '°')}",
        f"  {gains}",
    ]
    return "\n".join(lines)


@dataclass(frozen=True, repr=False)
class Margins:
    """Stability margins of the loop ``G F`` (negative feedback), for a loop that settles.

    Stability comes first (:attr:`stable`, :attr:`spectral_radius`). An unstable loop has
    no margins: its gain, phase and modulus figures are NaN, its disk margin 0, and its
    ``str``/``repr`` reads ``"Margins: unstable (closed-loop radius 1.0078): no margins"``.
    A stable loop prints a summary that names a conditionally stable loop and its stable
    gain range.

    Attributes
    ----------
    gain_margin : float
        Factor (not dB) by which the loop gain may change before instability, at the phase
        crossover where it is nearest 1: above 1 the gain may grow by it, below 1 it may
        shrink by it (a gain-reduction margin, as at 0 Hz when ``L(1) < -1``); inf if there
        is no phase crossover. One-sided: :attr:`stable_gain_range` gives both sides. NaN
        if the loop is unstable (as :attr:`phase_margin`, the peak and their frequencies).
    phase_margin : float
        Degrees: ``arg L + 180°`` at the gain crossover, wrapped to ``[-180°, 180°)`` (inf if
        the loop gain never crosses 1), the smallest in magnitude over the crossovers
        (:attr:`phase_margins` has them all). Its magnitude is the phase change that brings
        the Nyquist curve to -1; the sign says whether a lag (positive) or a lead
        (negative) does. A negative value does not by itself mean an unstable loop when
        the loop gain crosses 1 several times.
    gain_crossover_hz, phase_crossover_hz : float
        Frequencies of ``|GF| = 1`` (of :attr:`phase_margin`) and ``arg GF = -180°`` (of
        :attr:`gain_margin`), Hz (NaN if absent or if the loop is unstable).
    peak_sensitivity : float
        ``max |S|``; its inverse is the modulus margin, the least distance of the Nyquist
        curve from -1.
    peak_sensitivity_hz : float
        Frequency of ``max |S|``, Hz.
    gain_crossovers_hz : tuple of float
        Every gain crossover ``|GF| = 1``, Hz, ascending: a fact of the loop gain, kept for
        an unstable loop too.
    phase_margins : tuple of float
        The phase margin (degrees, wrapped to ``[-180°, 180°)``) at each of
        :attr:`gain_crossovers_hz`; NaN each if the loop is unstable.
    stable_gain_range : tuple of float
        ``(k_low, k_high)``: the loop ``k G F`` is stable for every gain factor
        ``k_low < k < k_high`` (``k_low`` may be 0, ``k_high`` inf). A ``k_low > 0`` means a
        conditionally stable loop: reducing the gain destabilises it. ``(nan, nan)`` if the
        loop is unstable at ``k = 1``.
    disk_margin : float
        Balanced disk margin ``α = 1 / max |S - 1/2|`` (skew 0, as
        :func:`control.disk_margins`): the loop stays stable for every simultaneous gain
        and phase change ``f`` in the disk with diameter :attr:`disk_gain_range` on the
        real axis. 0 if the loop is unstable.
    disk_gain_range : tuple of float
        ``((1 - α/2) / (1 + α/2), (1 + α/2) / (1 - α/2))``: gain factors (not dB) the disk
        guarantees; ``(1, 1)`` if the loop is unstable.
    disk_phase_margin : float
        Degrees, the phase change (at unit gain) the disk guarantees; 0 if unstable.
    disk_margin_hz : float
        Frequency of ``max |S - 1/2|``, Hz (NaN if the loop is unstable).
    stable : bool
        Whether the closed loop is stable (``spectral_radius < 1``).
    spectral_radius : float
        The closed loop's largest pole modulus (eigenvalues of the state-space loop).
    at : str
        Which loop: ``"SISO loop"``, or ``"input (SISO: one actuator)"`` for the loop
        of a design with several sensors broken at its one actuator (``L = F G``, the
        controller's gains over the sensors summed; gain factors are the actuator's),
        or ``"output (SISO: one sensor)"`` for one sensor and several actuators.
    """

    gain_margin: float
    phase_margin: float
    gain_crossover_hz: float
    phase_crossover_hz: float
    peak_sensitivity: float
    peak_sensitivity_hz: float
    gain_crossovers_hz: tuple[float, ...] = ()
    phase_margins: tuple[float, ...] = ()
    stable_gain_range: tuple[float, float] = (math.nan, math.nan)
    disk_margin: float = 0.0
    disk_gain_range: tuple[float, float] = (1.0, 1.0)
    disk_phase_margin: float = 0.0
    disk_margin_hz: float = math.nan
    stable: bool = False
    spectral_radius: float = math.nan
    at: str = "SISO loop"

    def __repr__(self) -> str:
        return summary(self)
