r"""Loops with several sensors or actuators: the numerical steps behind :mod:`cvib.loop`.

Private to :mod:`cvib.loop` (the public API is there). The convention is that of
:mod:`cvib.lqg`, negative feedback ``u = -F(z) y``, with ``P`` the plant as the controller
meets it (behind its computation delay, :meth:`cvib.lqg.LQGDesign.loop_plant`): ``p``
sensors, ``m`` actuators, ``P`` is ``p × m`` and ``F`` is ``m × p``. Broken at the outputs
the loop is ``L_o = P F`` (``p × p``), at the inputs ``L_i = F P`` (``m × m``):

.. math::

    S_o = (I_p + P F)^{-1}, \qquad S_i = (I_m + F P)^{-1}, \qquad
    P S_i = S_o P, \qquad \det(I_p + P F) = \det(I_m + F P).

The sensitivities are the frequency responses of the state-space closed loops (finite on
the unit circle for a stable loop, also where ``F`` has an undamped disturbance model).

**Disk margins of several loops**, as MATLAB's ``diskmargin``: with the balanced
perturbation ``f_j = (1 + δ_j/2) / (1 - δ_j/2)`` in channel ``j`` (skew 0), the loop stays
stable for every ``|δ_j| < α``. *Loop at a time* (the other loops closed and nominal),
``α_j = 1 / max_ω |(S - I/2)_{jj}|``. *Multi-loop* (all channels at once, independently),
``α = 1 / max_ω μ(S - I/2)``, ``μ`` the structured singular value for diagonal complex
perturbations. Here ``μ`` is bounded above by the D-scaling bound
``min_D σ̄(D M D⁻¹)`` (D diagonal, positive; the minimisation is convex in ``log D``), so
the ``α`` reported is a **guaranteed lower bound** of the multi-loop disk margin; for up to
three channels the bound equals ``μ`` (Packard and Doyle, 1993) up to the optimiser's
tolerance. A lower bound of ``μ``, ``max(ρ(M), max_j |M_jj|)``, gives the upper end
:attr:`cvib.loop.MultiLoopMargins.disk_margin_upper`. python-control's
:func:`control.disk_margins` computes the same ``μ`` bound with SLICOT's ``AB13MD`` when
slycot is installed; cvib does not require slycot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control
import numpy as np
import scipy.optimize

from ._lti import frequency_response
from ._validate import counted

__all__ = [
    "ONE_ACTUATOR",
    "ONE_SENSOR",
    "MultiLoopMargins",
    "actuator_disk_margin",
    "balanced_gain_range",
    "check_shapes",
    "disk_phase",
    "input_loop",
    "loop_gain",
    "loop_system",
    "mu_bounds",
    "multi_loop",
    "sensitivity",
    "summary",
]


def _shape(sys) -> str:
    return f"({sys.noutputs}, {sys.ninputs})"


def check_shapes(design, plant, name: str = "plant") -> None:
    """ValueError naming both shapes unless ``plant`` fits ``design.controller``."""
    ctrl = design.controller
    if plant.ninputs != ctrl.noutputs or plant.noutputs != ctrl.ninputs:
        raise ValueError(
            f"{name} has shape {_shape(plant)} (outputs × inputs: "
            f"{counted(plant.noutputs, 'sensor')}, {counted(plant.ninputs, 'actuator')}) but "
            f"the design's controller reads {counted(ctrl.ninputs, 'sensor')} and drives "
            f"{counted(ctrl.noutputs, 'actuator')}: it needs a plant of shape "
            f"({ctrl.ninputs}, {ctrl.noutputs}), as design.model {_shape(design.model)}; "
            f"select the channels the design was made for, e.g. {name}[[0, 2], :]"
        )


def _static(n: int, dt: float) -> control.StateSpace:
    return control.ss([], [], [], np.eye(n), dt)


def loop_system(design, plant, at: str) -> control.StateSpace:
    """``L_o = P F`` (``at="output"``) or ``L_i = F P`` (``"input"``) as a state-space system."""
    looped = design.loop_plant(plant)
    if at == "output":
        return control.series(design.controller, looped)  # F then P
    return control.series(looped, design.controller)  # P then F


def loop_gain(design, plant, f, at: str) -> np.ndarray:
    """``P(f) F(f)`` or ``F(f) P(f)``, shape ``(len(f), n, n)`` (may be infinite)."""
    p_f = _as_3d(frequency_response(design.loop_plant(plant), f), design.loop_plant(plant))
    c_f = _as_3d(frequency_response(design.controller, f), design.controller)
    with np.errstate(invalid="ignore"):
        return p_f @ c_f if at == "output" else c_f @ p_f


def _as_3d(h, sys) -> np.ndarray:
    return np.asarray(h, dtype=complex).reshape(-1, sys.noutputs, sys.ninputs)


def sensitivity(design, plant, f, at: str) -> np.ndarray:
    """``S_o`` or ``S_i`` on ``f`` (Hz), shape ``(len(f), n, n)``, no stability check."""
    lo = loop_system(design, plant, at)
    n = lo.noutputs
    s = control.feedback(_static(n, design.dt), lo)  # (I + L)^-1
    return _as_3d(frequency_response(s, f), s)


def actuator_disk_margin(design, plant, f) -> float:
    """The disk margin at the actuator(s) of a stable loop on the grid ``f`` (Hz): SISO
    ``1 / max |S_i - 1/2|`` for one, the multi-loop lower bound for several."""
    s = sensitivity(design, plant, f, "input")
    if plant.ninputs == 1:
        return float(1.0 / np.max(np.abs(s[:, 0, 0] - 0.5)))
    return float(1.0 / np.max(mu_bounds(s - 0.5 * np.eye(plant.ninputs))[1]))


def input_loop(design, plant, at: str = "input"):
    """The loop broken at the one actuator (or sensor), as a SISO loop the SISO margins read.

    A stand-in for the design: its ``model`` is ``L_i = F P`` (the plant behind the delay,
    then the controller; ``L_o = P F`` at the one sensor), its controller a unit gain,
    without delay, so that the SISO margin code (``loop_plant``, ``controller``,
    ``delay_samples``) sees that loop gain in negative feedback with 1: the same
    closed-loop poles, gains scaled where the loop is broken."""
    return _InputLoop(loop_system(design, plant, at), design)


class _InputLoop:
    def __init__(self, lo, design):
        self.model = lo
        self.controller = _static(1, design.dt)
        self.delay_samples = 0
        self.disturbance_hz = design.disturbance_hz
        self.disturbance_damping = design.disturbance_damping

    @property
    def dt(self) -> float:
        return float(self.model.dt)

    def loop_plant(self, plant=None):
        return self.model if plant is None else plant


# --------------------------------------------------------------------------- μ and margins
def _sigma_max(M) -> float:
    return float(np.linalg.norm(M, 2))


def _scaled(M, x):
    d = np.exp(x)
    return M * d[:, None] / d[None, :]


def _d_bound(M) -> float:
    """``min_D σ̄(D M D⁻¹)`` for one square ``M`` (an upper bound of ``μ``)."""
    n = M.shape[0]
    if n == 1:
        return float(abs(M[0, 0]))
    x0 = _osborne(M[None])[0]

    def fun(y):
        x = np.concatenate([[0.0], y])
        u, s, vh = np.linalg.svd(_scaled(M, x))
        grad = s[0] * (np.abs(u[:, 0]) ** 2 - np.abs(vh[0, :]) ** 2)  # ∂σ̄/∂x_j
        return s[0], grad[1:]

    res = scipy.optimize.minimize(fun, x0[1:] - x0[0], jac=True, method="BFGS",
                                  options={"gtol": 1e-10, "maxiter": 200})  # fmt: skip
    return min(float(res.fun), _sigma_max(_scaled(M, x0)), _sigma_max(M))


def _osborne(M, sweeps: int = 12) -> np.ndarray:
    """``log d`` (per frequency) that balances the Frobenius norm of ``D M D⁻¹``, vectorised."""
    a2 = np.abs(M) ** 2
    x = np.zeros(M.shape[:-1])
    for _ in range(sweeps):
        w = np.exp(2 * x)
        rows = np.einsum("kij,kj->ki", a2, 1 / w) * w  # |row i|² of the scaled matrix
        cols = np.einsum("kji,kj->ki", a2, w) / w
        ok = (rows > 0) & (cols > 0)
        x = x + np.where(ok, 0.25 * np.log(np.where(ok, cols, 1) / np.where(ok, rows, 1)), 0)
    return x


def _rho_lower(M, starts: int = 8) -> float:
    """``max_Q ρ(Q M)`` over diagonal unitary ``Q`` (a lower bound of ``μ``), searched
    locally from the identity and ``starts`` fixed pseudo-random phases."""
    n = M.shape[0]
    gen = np.random.default_rng(0)

    def neg(theta):
        q = np.exp(1j * np.concatenate([[0.0], theta]))
        return -float(np.max(np.abs(np.linalg.eigvals(q[:, None] * M))))

    best = -neg(np.zeros(n - 1))
    for k in range(starts):
        t0 = np.zeros(n - 1) if k == 0 else gen.uniform(0, 2 * np.pi, n - 1)
        res = scipy.optimize.minimize(neg, t0, method="Nelder-Mead" if n <= 4 else "Powell",
                                      options={"xatol": 1e-8, "fatol": 1e-12})  # fmt: skip
        best = max(best, -float(res.fun))
    return best


def mu_bounds(M) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper bounds of ``μ`` of each ``M[k]`` (diagonal complex scalar blocks).

    Upper: the D-scaling bound, optimised at each frequency whose cheap bound
    (``σ̄`` of ``M`` and of its Osborne-balanced form) could exceed the largest optimised
    one so far (the others cannot change the maximum over frequency, and keep their cheap
    bound). Lower: ``max(ρ(M), max_j |M_jj|)``.
    """
    M = np.asarray(M, dtype=complex)
    lower = np.maximum(
        np.max(np.abs(np.linalg.eigvals(M)), axis=-1),
        np.max(np.abs(np.diagonal(M, axis1=-2, axis2=-1)), axis=-1),
    )
    x = _osborne(M)
    d = np.exp(x)
    balanced = M * d[:, :, None] / d[:, None, :]
    norms = (np.linalg.norm(x_, 2, axis=(-2, -1)) for x_ in (M, balanced))
    cheap = np.minimum(*norms)
    upper = cheap.copy()
    best = -math.inf
    for k in np.argsort(-cheap):
        if cheap[k] <= best:
            break
        upper[k] = min(_d_bound(M[k]), cheap[k])
        best = max(best, upper[k])
    return lower, np.maximum(upper, lower)


def balanced_gain_range(alpha: float) -> tuple[float, float]:
    """Gain factors a balanced disk of size ``α`` guarantees (``(0, inf)`` for ``α >= 2``)."""
    if alpha >= 2.0:
        return 0.0, math.inf
    g = (1.0 + alpha / 2.0) / (1.0 - alpha / 2.0)
    return 1.0 / g, g


def disk_phase(alpha: float) -> float:
    """Phase change (degrees, at unit gain) a balanced disk of size ``α`` guarantees."""
    return math.degrees(2.0 * math.atan(alpha / 2.0)) if alpha < 2.0 else 90.0


def multi_loop(design, plant, f, at: str) -> dict:
    """Loop-at-a-time and multi-loop disk margins and the peak ``σ̄(S)`` on the grid ``f``.

    The worst frequencies are refined on a fine local grid (401 points between the grid's
    neighbours), as the SISO disk margin is.
    """
    s = sensitivity(design, plant, f, at)
    n = s.shape[-1]
    bal = s - 0.5 * np.eye(n)
    diag = np.abs(np.diagonal(bal, axis1=-2, axis2=-1))  # (k, n)
    lat, lat_hz = [], []
    for j in range(n):
        i = int(np.argmax(diag[:, j]))
        fine = _around(f, i)
        d_f = np.abs(sensitivity(design, plant, fine, at)[:, j, j] - 0.5)
        k = int(np.argmax(d_f))
        peak, hz = (d_f[k], fine[k]) if d_f[k] >= diag[i, j] else (diag[i, j], f[i])
        lat.append(float(1.0 / peak))
        lat_hz.append(float(hz))
    lower, upper = mu_bounds(bal)
    i = int(np.argmax(upper))
    fine = _around(f, i)
    lo_f, up_f = mu_bounds(sensitivity(design, plant, fine, at) - 0.5 * np.eye(n))
    k = int(np.argmax(up_f))
    mu_up, mu_hz = (up_f[k], fine[k]) if up_f[k] >= upper[i] else (upper[i], f[i])
    worst = sensitivity(design, plant, [mu_hz], at)[0] - 0.5 * np.eye(n)
    mu_lo = max(float(np.max(lower)), float(np.max(lo_f)), _rho_lower(worst))
    sig = np.linalg.norm(s, 2, axis=(-2, -1))
    i_s = int(np.argmax(sig))
    return {
        "loop_at_a_time": tuple(lat),
        "loop_at_a_time_hz": tuple(lat_hz),
        "disk_margin": float(1.0 / mu_up),
        "disk_margin_upper": float(1.0 / mu_lo),
        "disk_margin_hz": float(mu_hz),
        "peak_sensitivity": float(sig[i_s]),
        "peak_sensitivity_hz": float(f[i_s]),
    }


def _around(f, i) -> np.ndarray:
    return np.linspace(f[max(i - 1, 0)], f[min(i + 1, len(f) - 1)], 401)


def summary(m) -> str:
    """The text of a :class:`cvib.loop.MultiLoopMargins`: stability, then the margins."""
    head = f"Margins at the {m.at}s ({', '.join(m.channels)})"
    if not m.stable:
        return f"{head}: unstable (closed-loop radius {m.spectral_radius:.5g}): no margins"
    lo, hi = m.disk_gain_range
    each = ", ".join(
        f"{c} {a:.3g} at {hz:.3g} Hz"
        for c, a, hz in zip(m.channels, m.loop_at_a_time, m.loop_at_a_time_hz, strict=True)
    )
    return "\n".join(
        [
            f"{head}: stable (closed-loop radius {m.spectral_radius:.5g})",
            f"  peak σ̄(S) {m.peak_sensitivity:.3g} at {m.peak_sensitivity_hz:.3g} Hz",
            f"  disk margin loop at a time: {each}",
            f"  multi-loop disk margin {m.disk_margin:.3g} (at most "
            f"{m.disk_margin_upper:.3g}) at {m.disk_margin_hz:.3g} Hz:",
            f"    gain ×[{lo:.3g}, {hi:.3g}], phase ±{m.disk_phase_margin:.3g}° in every "
            "channel at once",
        ]
    )


#: :attr:`Margins.at` of the loop broken at the one actuator of a design with several sensors.
ONE_ACTUATOR = "input (SISO: one actuator)"
#: The same at the one sensor of a design with several actuators.
ONE_SENSOR = "output (SISO: one sensor)"


@dataclass(frozen=True, repr=False)
class MultiLoopMargins:
    """Disk margins of a loop with several channels, loop at a time and all at once.

    Result of :func:`margins` at the actuators of a design with several (``at="input"``)
    or at the sensors of one with several (``at="output"``). As MATLAB's ``diskmargin``,
    a balanced (skew 0) gain and phase change ``(1 + δ/2) / (1 - δ/2)`` with ``|δ| < α``
    in each channel keeps the loop stable; dimensionless. An unstable loop has none: its
    margins are 0, its peak and frequencies NaN.

    Attributes
    ----------
    at : str
        ``"input"`` (the actuators) or ``"output"`` (the sensors).
    channels : tuple of str
        The channels, ``u0, u1, …`` or ``y0, y1, …``.
    loop_at_a_time : tuple of float
        ``α_j = 1 / max |(S - I/2)_jj|``: one channel changed, the others nominal.
    loop_at_a_time_hz : tuple of float
        Where each is reached, Hz.
    disk_margin : float
        Multi-loop ``α = 1 / max μ(S - I/2)``, every channel changed at once and
        independently; ``μ`` by its D-scaling upper bound, so this is a guaranteed lower
        bound, equal to the margin up to three channels. At most ``min(loop_at_a_time)``.
    disk_margin_upper : float
        ``1 / max(ρ(M), max_j |M_jj|)`` with ``M = S - I/2``: the multi-loop margin is
        at most this. :attr:`disk_margin` and it bracket it.
    disk_margin_hz : float
        Where :attr:`disk_margin` is reached, Hz.
    peak_sensitivity, peak_sensitivity_hz : float
        ``max σ̄(S)`` and its frequency (Hz).
    stable : bool
        Whether the closed loop is stable.
    spectral_radius : float
        The closed loop's largest pole modulus.
    """

    at: str
    channels: tuple[str, ...]
    loop_at_a_time: tuple[float, ...] = ()
    loop_at_a_time_hz: tuple[float, ...] = ()
    disk_margin: float = 0.0
    disk_margin_upper: float = 0.0
    disk_margin_hz: float = math.nan
    peak_sensitivity: float = math.nan
    peak_sensitivity_hz: float = math.nan
    stable: bool = False
    spectral_radius: float = math.nan

    @property
    def disk_gain_range(self) -> tuple[float, float]:
        """Gain factors the multi-loop disk guarantees in every channel at once."""
        return balanced_gain_range(self.disk_margin)

    @property
    def disk_phase_margin(self) -> float:
        """Phase change (degrees) it guarantees in every channel at once."""
        return disk_phase(self.disk_margin)

    def __repr__(self) -> str:
        return summary(self)
