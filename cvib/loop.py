r"""Loop analysis of a design, in Hz: sensitivity, margins, suppression band, Bode integral.

Every function here takes an :class:`cvib.lqg.LQGDesign` and, optionally, another
``plant`` with the design's sample time, so that a controller designed on an identified
model can be analysed on the plant it will actually meet (the true beam's control channel,
say). The convention is that of :mod:`cvib.lqg`, **negative feedback** ``u = -F(z) y``:

.. math::

    L = G F, \qquad S = \frac{1}{1 + G F}, \qquad T = \frac{G F}{1 + G F} = 1 - S.

With ``p`` sensors and ``m`` actuators (``G`` is ``p × m``, ``F`` is ``m × p``),
:func:`loop_gain`, :func:`sensitivity` and :func:`complementary_sensitivity` take
``at="output"`` (``S_o = (I + G F)⁻¹``, ``p × p``) or ``at="input"``
(``S_i = (I + F G)⁻¹``, ``m × m``), and :func:`margins` gives the SISO margins of the loop
broken at a single actuator, or the loop-at-a-time and multi-loop disk margins
(:class:`MultiLoopMargins`); the band, suppression, Bode-integral and implementation
functions are for SISO designs.

Frequency responses are evaluated on the state-space systems in Hz
(:func:`cvib._lti.frequency_response`, no transfer-function polynomials); grids run from 0
to the Nyquist frequency ``1 / (2 dt)``.

- frequency domain: :func:`loop_gain`, :func:`sensitivity`,
  :func:`complementary_sensitivity`, :func:`suppression_band`, :func:`band_edge`;
- robustness: :func:`margins` (:class:`Margins`) and the Bode sensitivity integral
  :func:`bode_integral` (:class:`BodeIntegral`);
- time domain: :func:`suppression` (:class:`SuppressionResult`), a simulated sinusoidal
  disturbance, open and closed loop;
- implementation: :func:`delay_line` (a computation delay of whole samples),
  :func:`anti_alias_filter` (a Butterworth low-pass at the controller rate),
  :func:`implemented_plant` (the plant the controller then meets) and
  :func:`implementation_effect` (:class:`ImplementationEffect`: ``|S|``, peak ``|S|``,
  stability and disk margin of the loop with them).

**Figures only for loops that settle.** ``|S|``, ``T``, a band, an edge, a suppression or a
margin describe a steady state; an unstable closed loop (a pole with ``|z| >= 1``, decided
by the eigenvalues of the state-space loop) has none. For it every such figure is NaN
(a disk margin 0): the functions that return a bare array or number
(:func:`sensitivity`, :func:`complementary_sensitivity`, :func:`suppression_band`,
:func:`band_edge`) also warn (:class:`UnstableLoopWarning`, naming the closed-loop radius);
the results (:class:`Margins`, :class:`SuppressionResult`, :class:`BodeIntegral`,
:class:`ImplementationEffect`) carry ``stable`` and ``spectral_radius``. :func:`loop_gain`
stays a plain frequency response.

Examples
--------
A four-state beam model identified at 200 Hz (exciter voltage to sensor), and the ``|S|``
of a fast loop on it at 35 Hz:

>>> import numpy as np, control, cvib
>>> A = [[0.4933, -0.8513, 0.0474, -0.0366], [0.8514, 0.5098, 0.0324, -0.0139],
...      [-0.1372, 0.0714, 0.3828, 0.3508], [0.0797, -0.0527, 0.0799, 0.8603]]
>>> B = [[-0.0061], [-0.0034], [-0.0288], [0.0157]]
>>> m = control.ss(A, B, [[313.457, -221.691, -53.6114, -4.8011]], 0.0, 0.005)  # 200 Hz
>>> d = cvib.lqg.design(m, *cvib.lqg.output_weighting(m, 0.1, 1e8), estimator="predictor")
>>> round(float(abs(cvib.loop.sensitivity(d, [35.0])[0])), 3)
0.265
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import control
import numpy as np
import scipy.optimize
import scipy.signal

from . import _lti, _margins, _mimo
from ._docstrings import fill_doc
from ._lti import _check_discrete, _connect, _nyquist, check_system, frequency_response, simulate
from ._margins import Margins
from ._mimo import MultiLoopMargins
from ._validate import check_choice, check_in_range, check_integer, check_positive
from .lqg import LQGDesign

__all__ = [
    "BodeIntegral",
    "ImplementationEffect",
    "Margins",
    "MultiLoopMargins",
    "SuppressionResult",
    "UnstableLoopWarning",
    "anti_alias_filter",
    "band_edge",
    "bode_integral",
    "complementary_sensitivity",
    "delay_in_samples",
    "delay_line",
    "implementation_effect",
    "implemented_plant",
    "loop_gain",
    "margins",
    "sensitivity",
    "suppression",
    "suppression_band",
]

# the result classes live beside their numerics; the API names them here
Margins.__module__ = MultiLoopMargins.__module__ = __name__
delay_in_samples = _lti.delay_in_samples  # a delay in s as samples (with the delays, in _lti)
# Shared docstring paragraphs (see cvib._docstrings.fill_doc).
_DOCS = {
    "design": """
        design : LQGDesign
            A design from :func:`cvib.lqg.design`: SISO, or for ``p`` sensors and ``m``
            actuators (then the figures are matrices, :func:`sensitivity`).""",
    "plant": """
        plant : control.StateSpace, optional
            Discrete plant from the control input(s) to the sensor(s), of the design
            model's shape and sample time; default the design model. Pass another plant
            (the true beam's control channel, say) to see the controller on a plant it
            was not designed for. The loop is closed behind the computation delay the
            design was made for (:attr:`cvib.lqg.LQGDesign.delay_samples`,
            :meth:`~cvib.lqg.LQGDesign.loop_plant`): pass the physical plant.""",
    "f_hz": """
        f_hz : array_like
            Frequencies in Hz, from 0 to the Nyquist frequency ``1 / (2 dt)``.""",
    "n_points": """
        n_points : int, optional
            Number of frequencies in the grid from 0 to Nyquist (default %d).""",
    "complex_response": """
        numpy.ndarray
            Complex, shape ``(len(f_hz),)`` for a SISO design; with several sensors or
            actuators ``(len(f_hz), n, n)``, ``n`` the channels at `at`.""",
    "at": """
        at : {"output", "input"}, default "output"
            Where the loop is broken, for a design with several channels: at the
            sensors (``G F``, ``p × p``) or at the actuators (``F G``, ``m × m``). The
            same for a SISO design.""",
}


def _docs(**defaults: int):
    """:func:`fill_doc` with the shared paragraphs (``n_points`` filled with its default)."""
    texts = dict(_DOCS)
    if "n_points" in defaults:
        texts["n_points"] = _DOCS["n_points"] % defaults["n_points"]
    return fill_doc(**texts)


# --------------------------------------------------------------------------- frequency domain
def _loop_plant(design: LQGDesign, plant, *, siso: bool = False):
    """The checked plant: discrete, the design's sample time and channel counts."""
    if not isinstance(design, LQGDesign):
        raise TypeError(f"design must be an LQGDesign, got {type(design).__name__}")
    plant = _check_discrete("plant", design.model if plant is None else plant)
    if not math.isclose(float(plant.dt), design.dt, rel_tol=1e-9):
        raise ValueError(
            f"plant must have the design's sample time {design.dt:g} s, got {float(plant.dt):g} s"
        )
    if _is_siso(design) and (plant.ninputs, plant.noutputs) != (1, 1):
        raise ValueError(
            "plant must be single-input single-output, as the design's model, got shape "
            f"({plant.noutputs}, {plant.ninputs}) (outputs × inputs)"
        )
    _mimo.check_shapes(design, plant)
    if siso and not _is_siso(design):
        raise ValueError(
            "this analysis is for single-input single-output designs only, got a controller "
            f"for {design.model.noutputs} sensors and {design.model.ninputs} actuators: use "
            "sensitivity(..., at=) and margins(..., at=) for it"
        )
    return plant


def _is_siso(design) -> bool:
    return design.controller.ninputs == 1 and design.controller.noutputs == 1


def _check_at(at: str) -> str:
    return check_choice("at", at, ("output", "input"))


class UnstableLoopWarning(UserWarning):
    """A figure of a closed loop that does not settle was asked for: it is NaN.

    Warned by :func:`sensitivity`, :func:`complementary_sensitivity`,
    :func:`suppression_band` and :func:`band_edge`, naming the closed-loop radius and the
    fix; ``warnings.simplefilter("error", cvib.loop.UnstableLoopWarning)`` makes it an error.
    """


def _settles(design, plant, what: str, stacklevel: int = 3) -> bool:
    """Whether the loop is stable; if not, an :class:`UnstableLoopWarning` about ``what``."""
    rho = _margins.closed_loop_radius(design, plant)
    if rho < 1.0:
        return True
    warnings.warn(
        f"the closed loop is unstable (closed-loop radius {rho:.5g}): {what} is NaN, as an "
        "unstable loop has no steady state; stabilise it first: redesign the controller "
        "for this plant (with its computation delay in the design model, say) or check "
        "the plant model (cvib.loop.margins gives the radius and the stable gain range)",
        UnstableLoopWarning,
        stacklevel=stacklevel,
    )
    return False


@_docs()
def loop_gain(design: LQGDesign, f_hz, *, plant=None, at: str = "output") -> np.ndarray:
    """Loop gain ``G(z) F(z)`` (negative feedback ``u = -F y``) at the frequencies ``f_hz``.

    Parameters
    ----------
    %(design)s
    %(f_hz)s
    %(plant)s
    %(at)s

    Returns
    -------
    %(complex_response)s
        With several sensors or actuators ``G F`` (``at="output"``, ``p × p``) or
        ``F G`` (``at="input"``, ``m × m``); infinite at a pole on the unit circle.

    Examples
    --------
    >>> import numpy as np, control, cvib
    >>> wn = 2 * np.pi * 30.0  # one mode at 30 Hz, 2 % damping, sampled at 500 Hz
    >>> m = control.ss(control.tf([wn**2], [1, 0.04 * wn, wn**2])).sample(0.002)
    >>> d = cvib.lqg.design(m, *cvib.lqg.output_weighting(m, 1.0, 1e4))
    >>> L = cvib.loop.loop_gain(d, [10.0, 35.0])
    >>> bool(np.allclose(1 / (1 + L), cvib.loop.sensitivity(d, [10.0, 35.0])))
    True
    """
    plant = _loop_plant(design, plant)
    at = _check_at(at)
    f = _margins.freqs(f_hz)
    if not _is_siso(design):
        return _mimo.loop_gain(design, plant, f, at)
    # behind the computation delay the design was made for (LQGDesign.loop_plant)
    return frequency_response(design.loop_plant(plant), f) * frequency_response(
        design.controller, f
    )


@_docs()
def sensitivity(design: LQGDesign, f_hz, *, plant=None, at: str = "output") -> np.ndarray:
    """Sensitivity ``S = 1 / (1 + G F)`` at the frequencies ``f_hz``.

    ``|S(f)|`` is the ratio of closed- to open-loop steady amplitude of a sinusoidal
    disturbance of frequency ``f`` at the sensor, whatever route it takes to the sensor
    (plant input, output, or a separate exciter). Only a stable loop has a steady state: for
    an unstable one ``S`` is NaN, with an :class:`UnstableLoopWarning`.

    With ``p`` sensors and ``m`` actuators, ``S_o = (I + G F)⁻¹`` (``p × p``) takes a
    disturbance at the sensors to the sensors, ``S_i = (I + F G)⁻¹`` (``m × m``) one at
    the actuators to the actuators, and ``G S_i = S_o G``: a disturbance that enters
    with one actuator (the structure's own vibration) is reduced by the scalar ``|S_i|``
    at every sensor. Both are frequency responses of the state-space closed loop.

    Parameters
    ----------
    %(design)s
    %(f_hz)s
    %(plant)s
    %(at)s

    Returns
    -------
    %(complex_response)s
        All NaN if the closed loop is unstable.

    Examples
    --------
    >>> import numpy as np, control, cvib
    >>> A = [[0.4933, -0.8513, 0.0474, -0.0366], [0.8514, 0.5098, 0.0324, -0.0139],
    ...      [-0.1372, 0.0714, 0.3828, 0.3508], [0.0797, -0.0527, 0.0799, 0.8603]]
    >>> B = [[-0.0061], [-0.0034], [-0.0288], [0.0157]]
    >>> m = control.ss(A, B, [[313.457, -221.691, -53.6114, -4.8011]], 0.0, 0.005)  # 200 Hz
    >>> d = cvib.lqg.design(m, *cvib.lqg.output_weighting(m, 0.1, 1e8), estimator="predictor")
    >>> np.round(np.abs(cvib.loop.sensitivity(d, [35.0, 50.0])), 3)
    array([0.265, 1.639])

    With one sample of computation delay this loop does not settle:

    >>> late = cvib.loop.implemented_plant(m, delay_samples=1)
    >>> import warnings
    >>> with warnings.catch_warnings(record=True) as w:
    ...     warnings.simplefilter("always")
    ...     s = cvib.loop.sensitivity(d, [35.0], plant=late)
    >>> s, w[0].category.__name__
    (array([nan+nanj]), 'UnstableLoopWarning')

    One actuator and two sensors: ``S_o`` is ``2 × 2``, ``S_i`` a scalar per frequency.

    >>> P = control.ss([[0.9, 0.2], [-0.2, 0.9]], [[0.0], [1.0]], np.eye(2), 0, 0.01)
    >>> d2 = cvib.design(P, np.eye(2), 1.0, np.eye(2), 0.1 * np.eye(2))
    >>> So = cvib.loop.sensitivity(d2, [1.0, 5.0])
    >>> Si = cvib.loop.sensitivity(d2, [1.0, 5.0], at="input")
    >>> So.shape, Si.shape
    ((2, 2, 2), (2, 1, 1))
    >>> G = cvib._lti.frequency_response(P, [1.0, 5.0])
    >>> bool(np.allclose(G @ Si, So @ G))
    True
    """
    plant = _loop_plant(design, plant)
    at = _check_at(at)
    f = _margins.freqs(f_hz)
    if _is_siso(design):
        if not _settles(design, plant, "|S|"):
            return np.full(f.shape, complex(math.nan, math.nan))
        return _margins.sensitivity(design, plant, f)
    if not _settles(design, plant, "|S|"):
        n = plant.noutputs if at == "output" else plant.ninputs
        return np.full((f.size, n, n), complex(math.nan, math.nan))
    return _mimo.sensitivity(design, plant, f, at)


@_docs()
def complementary_sensitivity(
    design: LQGDesign, f_hz, *, plant=None, at: str = "output"
) -> np.ndarray:
    """Complementary sensitivity ``T = G F / (1 + G F)`` at ``f_hz``; ``S + T = 1``.

    NaN, with an :class:`UnstableLoopWarning`, if the closed loop is unstable. With several
    channels ``T = I - S`` at the outputs or at the inputs (:func:`sensitivity`).

    Parameters
    ----------
    %(design)s
    %(f_hz)s
    %(plant)s
    %(at)s

    Returns
    -------
    %(complex_response)s

    Examples
    --------
    >>> import numpy as np, control, cvib
    >>> wn = 2 * np.pi * 30.0  # one mode at 30 Hz, 2 % damping, sampled at 500 Hz
    >>> m = control.ss(control.tf([wn**2], [1, 0.04 * wn, wn**2])).sample(0.002)
    >>> d = cvib.lqg.design(m, *cvib.lqg.output_weighting(m, 1.0, 1e4))
    >>> f = [5.0, 35.0, 80.0]
    >>> S, T = cvib.loop.sensitivity(d, f), cvib.loop.complementary_sensitivity(d, f)
    >>> bool(np.allclose(S + T, 1.0))
    True
    """
    plant = _loop_plant(design, plant)
    at = _check_at(at)
    f = _margins.freqs(f_hz)
    if _is_siso(design):
        if not _settles(design, plant, "T"):
            return np.full(f.shape, complex(math.nan, math.nan))
        return 1.0 - _margins.sensitivity(design, plant, f)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnstableLoopWarning)
        s = sensitivity(design, f, plant=plant, at=at)
    if np.isnan(s).any():
        _settles(design, plant, "T")
    return np.eye(s.shape[-1]) - s


def _grid(design, n_points):
    n_points = check_integer("n_points", n_points, minimum=16)
    return np.linspace(0.0, _nyquist(design.model), n_points)


def _refine_crossing(design, plant, f_lo, f_hi):
    def g(f):
        return abs(_margins.sensitivity(design, plant, np.array([f]))[0]) - 1.0

    return float(scipy.optimize.brentq(g, f_lo, f_hi, xtol=1e-9))


@_docs(n_points=4001)
def suppression_band(
    design: LQGDesign, *, plant=None, f_ref_hz: float | None = None, n_points: int = 4001
) -> tuple[float, float]:
    """Edges (Hz) of the band around ``f_ref_hz`` (default: the deepest notch) where ``|S| < 1``.

    Starting from ``f_ref_hz``, or from the frequency where ``|S|`` is smallest, the band
    extends down and up to where ``|S|`` reaches 1 (crossings refined by root finding on a
    grid of ``n_points`` from 0 to Nyquist). An edge is 0 or the Nyquist frequency if ``|S|``
    stays below 1 there. If ``|S(f_ref_hz)| >= 1`` there is no band: a warning, and
    ``(f_ref_hz, f_ref_hz)``. If the closed loop is unstable there is no steady state and no
    band: ``(nan, nan)``, with an :class:`UnstableLoopWarning`.

    Parameters
    ----------
    %(design)s
    %(plant)s
    f_ref_hz : float, optional
        Frequency in Hz inside the band of interest, e.g. the first natural frequency
        (default: the frequency of the smallest ``|S|`` on the grid).
    %(n_points)s

    Returns
    -------
    (f_low, f_high) : tuple of float
        Hz. ``f_high`` is :func:`band_edge`. NaN for an unstable loop.

    Examples
    --------
    >>> import numpy as np, control, cvib
    >>> A = [[0.4933, -0.8513, 0.0474, -0.0366], [0.8514, 0.5098, 0.0324, -0.0139],
    ...      [-0.1372, 0.0714, 0.3828, 0.3508], [0.0797, -0.0527, 0.0799, 0.8603]]
    >>> B = [[-0.0061], [-0.0034], [-0.0288], [0.0157]]
    >>> m = control.ss(A, B, [[313.457, -221.691, -53.6114, -4.8011]], 0.0, 0.005)  # 200 Hz
    >>> d = cvib.lqg.design(m, *cvib.lqg.output_weighting(m, 0.1, 1e8), estimator="predictor")
    >>> [round(f, 1) for f in cvib.loop.suppression_band(d, f_ref_hz=32.8)]
    [22.3, 39.9]
    """
    return _band(design, plant, f_ref_hz, n_points, "the suppression band")


def _band(design, plant, f_ref_hz, n_points, what) -> tuple[float, float]:
    """:func:`suppression_band`, its warnings addressed to the caller's caller."""
    plant = _loop_plant(design, plant, siso=True)
    f = _grid(design, n_points)
    if f_ref_hz is not None:
        f_ref_hz = check_in_range("f_ref_hz", f_ref_hz, 0.0, _nyquist(design.model))
        f = np.unique(np.append(f, f_ref_hz))
    if not _settles(design, plant, what, stacklevel=4):
        return math.nan, math.nan
    mag = np.abs(_margins.sensitivity(design, plant, f))
    i0 = int(np.argmin(mag)) if f_ref_hz is None else int(np.searchsorted(f, f_ref_hz))
    if mag[i0] >= 1.0:
        where = "nowhere" if f_ref_hz is None else f"not at f_ref_hz = {f_ref_hz:g} Hz"
        warnings.warn(f"|S| is {where} below 1: no suppression band", stacklevel=3)
        return float(f[i0]), float(f[i0])
    above = mag >= 1.0
    hi = np.nonzero(above[i0:])[0]
    f_high = (
        _refine_crossing(design, plant, f[i0 + hi[0] - 1], f[i0 + hi[0]])
        if hi.size
        else float(f[-1])
    )
    lo = np.nonzero(above[: i0 + 1])[0]
    f_low = _refine_crossing(design, plant, f[lo[-1]], f[lo[-1] + 1]) if lo.size else 0.0
    return f_low, f_high


@_docs(n_points=4001)
def band_edge(
    design: LQGDesign, *, plant=None, f_ref_hz: float | None = None, n_points: int = 4001
) -> float:
    """Upper edge of the suppression band, in Hz: where ``|S|`` first rises above 1.

    Searched upwards from ``f_ref_hz`` (default: the deepest notch of ``|S|``); the paper's
    38.7 Hz is such an edge above the first mode. See :func:`suppression_band` for both edges.
    NaN, with an :class:`UnstableLoopWarning`, if the closed loop is unstable.

    Parameters
    ----------
    %(design)s
    %(plant)s
    f_ref_hz : float, optional
        Frequency in Hz inside the band (default: the deepest notch of ``|S|``).
    %(n_points)s

    Returns
    -------
    float
        Hz (NaN for an unstable loop).

    Examples
    --------
    >>> import numpy as np, control, cvib
    >>> A = [[0.4933, -0.8513, 0.0474, -0.0366], [0.8514, 0.5098, 0.0324, -0.0139],
    ...      [-0.1372, 0.0714, 0.3828, 0.3508], [0.0797, -0.0527, 0.0799, 0.8603]]
    >>> B = [[-0.0061], [-0.0034], [-0.0288], [0.0157]]
    >>> m = control.ss(A, B, [[313.457, -221.691, -53.6114, -4.8011]], 0.0, 0.005)  # 200 Hz
    >>> d = cvib.lqg.design(m, *cvib.lqg.output_weighting(m, 0.1, 1e8), estimator="predictor")
    >>> round(cvib.loop.band_edge(d, f_ref_hz=32.8), 1)
    39.9
    """
    return _band(design, plant, f_ref_hz, n_points, "the band edge")[1]


@_docs(n_points=8001)
def margins(
    design: LQGDesign, *, plant=None, n_points: int = 8001, at: str | None = None
) -> Margins | MultiLoopMargins:
    """Stability, then gain, phase, modulus and disk margins and the stable gain range (Hz).

    Stability is decided first, by the eigenvalues of the state-space loop
    (:attr:`Margins.spectral_radius`); an unstable loop gets NaN margins and a disk margin
    0. Those of a stable loop are computed on the loop gain ``L = G F`` in Hz (no
    transfer-function polynomials): the crossovers are located on a grid of ``n_points``
    frequencies from 0 to Nyquist and refined by root finding. The conventions are those
    of :func:`control.stability_margins`: the phase crossovers are where ``L`` is real and
    negative (0 Hz and Nyquist included, where ``L`` is real), and the gain margin
    ``1 / |L|`` reported is the one closest to 1 (a value below 1 is a gain *reduction*
    margin); the phase margin ``arg L + 180°`` (wrapped to ``[-180°, 180°)``) is the
    smallest in magnitude over the gain crossovers ``|L| = 1`` (all of them are reported, each
    with its phase margin). An undamped disturbance model makes ``|L|`` infinite at its
    frequency; that is no crossover.

    Two further figures cover what a gain and a phase margin miss. The **stable gain range**
    is the interval of loop-gain factors ``k`` around 1 for which ``k G F`` is stable: its
    ends are among the ``1 / |L|`` of all phase crossovers, each interval tested by the
    eigenvalues of the state-space loop (a lower end above 0 is a conditionally stable
    loop). The balanced **disk margin** ``α = 1 / max |S - 1/2|`` is computed by
    :func:`control.disk_margins` (skew 0) on the state-space loop, its peak refined on a
    fine local grid; python-control reports the disk's gain margin in dB,
    ``20 log10((1 + α/2) / (1 - α/2))``, here converted to the factors
    ``disk_gain_range``.

    Why not :func:`control.stability_margins` for the gain and phase margins: it finds the
    crossovers as roots of transfer-function polynomials, and for the chapter-4 loop with
    the current estimator it takes the real root ``z = 1.0166`` (next to the controller's
    pole at ``1.0001`` and the plant's zero at ``1.0006``, nearly cancelling) for a 0 Hz
    phase crossover with gain margin 1.32, where the loop gain on the unit circle has
    ``L(1) = -3.51`` (a margin 0.285). Here the loop gain is evaluated on the unit circle
    from the state-space systems, and stability is decided by eigenvalues.

    **Several sensors or actuators.** With one actuator the loop broken at it is SISO,
    ``L_i = F G`` (the controller's gains over the sensors summed): its margins are all of
    the above, a :class:`Margins` with ``at = "input (SISO: one actuator)"``; a stable
    gain range is then one of the actuator's gain. With several actuators, or at the
    sensors (``at="output"``; with one sensor that loop is SISO too, ``at = "output
    (SISO: one sensor)"``), :class:`MultiLoopMargins`: the disk margins of each channel
    alone and of all at once, as MATLAB's ``diskmargin`` (multi-loop by a D-scaling bound
    of ``μ``, a guaranteed lower bound; :mod:`cvib._mimo`; python-control's
    :func:`control.disk_margins` needs slycot for it).

    Parameters
    ----------
    %(design)s
    %(plant)s
    %(n_points)s
    at : {"input", "output"}, optional
        Where a design with several channels is broken: at the actuators (default) or at
        the sensors. Ignored for a SISO design (one loop).

    Returns
    -------
    Margins or MultiLoopMargins

    Examples
    --------
    >>> import numpy as np, control, cvib
    >>> A = [[0.4933, -0.8513, 0.0474, -0.0366], [0.8514, 0.5098, 0.0324, -0.0139],
    ...      [-0.1372, 0.0714, 0.3828, 0.3508], [0.0797, -0.0527, 0.0799, 0.8603]]
    >>> B = [[-0.0061], [-0.0034], [-0.0288], [0.0157]]
    >>> m = control.ss(A, B, [[313.457, -221.691, -53.6114, -4.8011]], 0.0, 0.005)  # 200 Hz
    >>> d = cvib.lqg.design(m, *cvib.lqg.output_weighting(m, 0.1, 1e8), estimator="predictor")
    >>> mg = cvib.loop.margins(d)
    >>> round(mg.gain_margin, 2), round(mg.phase_margin), round(mg.peak_sensitivity, 2)
    (1.72, 42, 2.39)
    >>> [round(k, 3) for k in mg.stable_gain_range]
    [0.285, 1.725]
    >>> [round(x, 2) for x in mg.gain_crossovers_hz], [round(p) for p in mg.phase_margins]
    ([0.01, 26.45, 39.85], [42, -84, 60])
    >>> round(mg.disk_margin, 3), [round(g, 2) for g in mg.disk_gain_range]
    (0.53, [0.58, 1.72])
    >>> round(mg.disk_phase_margin, 1)
    29.7
    >>> print(mg)
    Margins: stable (closed-loop radius 0.99941)
      peak |S| 2.39 at 0.188 Hz (modulus margin 0.419)
      disk margin 0.53: gain ×[0.581, 1.72], phase ±29.7°
      gain margin 1.72 at 0.277 Hz, phase margin 41.9° at 0.0128 Hz
      conditionally stable: stable for gain factors 0.285 < k < 1.72

    The same controller on a plant twice as sensitive does not settle:

    >>> twice = control.ss(m.A, 2 * m.B, m.C, 0.0, 0.005)
    >>> cvib.loop.margins(d, plant=twice)
    Margins: unstable (closed-loop radius 1.0223): no margins

    One actuator, two sensors: SISO at the actuator, two loops at the sensors.

    >>> P = control.ss([[0.9, 0.2], [-0.2, 0.9]], [[0.0], [1.0]], np.eye(2), 0, 0.01)
    >>> d2 = cvib.design(P, np.eye(2), 1.0, np.eye(2), 0.1 * np.eye(2))
    >>> mi = cvib.loop.margins(d2)
    >>> mi.at, round(mi.disk_margin, 2), round(mi.gain_margin, 2)
    ('input (SISO: one actuator)', 1.11, 3.5)
    >>> print(cvib.loop.margins(d2, at="output"))
    Margins at the outputs (y0, y1): stable (closed-loop radius 0.77104)
      peak σ̄(S) 1.41 at 50 Hz
      disk margin loop at a time: y0 1.85 at 9.99 Hz, y1 1.1 at 40 Hz
      multi-loop disk margin 1.09 (at most 1.09) at 32.7 Hz:
        gain ×[0.295, 3.39], phase ±57.2° in every channel at once
    """
    plant = _loop_plant(design, plant)
    f = _grid(design, n_points)
    at = "input" if at is None else _check_at(at)
    if _is_siso(design):
        return Margins(**_margins.siso_figures(design, plant, f))
    n = plant.ninputs if at == "input" else plant.noutputs
    if n == 1:  # one actuator (or one sensor): a SISO loop there
        proxy = _mimo.input_loop(design, plant, at)
        where = _mimo.ONE_ACTUATOR if at == "input" else _mimo.ONE_SENSOR
        return Margins(**_margins.siso_figures(proxy, proxy.model, f), at=where)
    rho = _margins.closed_loop_radius(design, plant)
    name = "u" if at == "input" else "y"
    channels = tuple(f"{name}{j}" for j in range(n))
    if rho >= 1.0:
        return MultiLoopMargins(at, channels, (0.0,) * n, (math.nan,) * n, spectral_radius=rho)
    figures = _mimo.multi_loop(design, plant, f, at)
    return MultiLoopMargins(at=at, channels=channels, stable=True, spectral_radius=rho, **figures)


@dataclass(frozen=True)
class BodeIntegral:
    """Both sides of the discrete Bode sensitivity integral (:func:`bode_integral`).

    Attributes
    ----------
    integral : float
        The left side, ``(1/π) ∫_0^π ln|S(e^{jθ})| dθ``, by the trapezoidal rule
        (dimensionless; times the Nyquist frequency it is ``∫_0^{f_N} ln|S| df`` in Hz).
    prediction : float
        The right side, from the poles: ``Σ ln|p_i| + ln|S(∞)|`` over the poles ``p_i`` of
        the loop gain outside the unit circle (dimensionless).
    stable : bool
        Whether the closed loop is stable; if not, the theorem does not hold and both sides
        are NaN.
    spectral_radius : float
        The closed loop's largest pole modulus.
    """

    integral: float
    prediction: float
    stable: bool = True
    spectral_radius: float = math.nan


@_docs(n_points=20001)
def bode_integral(design: LQGDesign, *, plant=None, n_points: int = 20001) -> BodeIntegral:
    """Both sides of the discrete Bode sensitivity integral (Sung and Hara, 1988).

    For a stable closed loop,

    .. math::

        \\frac{1}{\\pi} \\int_0^{\\pi} \\ln |S(e^{j\\theta})| \\, d\\theta
        = \\sum_i \\ln |p_i| + \\ln |S(\\infty)|,

    the sum over the poles ``p_i`` of the loop gain ``G F`` outside the unit circle and
    ``S(∞) = 1 / (1 + G(∞) F(∞))`` (1 for a strictly proper plant). In Hz,
    ``∫_0^{f_N} ln|S| df = f_N × (left side)``, with ``f_N`` the Nyquist frequency.

    An undamped disturbance model makes ``S`` vanish at ``θ₀ = 2π f dt``: ``ln|S|`` has an
    integrable singularity there, which the trapezoidal rule would miss. It is taken out
    exactly: ``ln|S| = ln|S / q| + ln|q|`` with ``q(z) = z² − 2 cos θ₀ z + 1`` (zeros at
    ``e^{±jθ₀}``), and ``∫_0^π ln|q(e^{jθ})| dθ = 0`` (Jensen's formula), so only the
    smooth ``ln|S / q|`` is integrated numerically.

    Parameters
    ----------
    %(design)s
    %(plant)s
    n_points : int, optional
        Number of frequencies in the grid from 0 to Nyquist (trapezoidal rule; default
        20001).

    Returns
    -------
    BodeIntegral
        ``integral``, the left side computed by the trapezoidal rule on ``n_points``
        frequencies, and ``prediction``, the right side from the poles. Both dimensionless
        (the ``1/π`` form).

        For an unstable closed loop both are NaN, with ``stable=False``.

    Examples
    --------
    >>> import numpy as np, control, cvib
    >>> A = [[0.4933, -0.8513, 0.0474, -0.0366], [0.8514, 0.5098, 0.0324, -0.0139],
    ...      [-0.1372, 0.0714, 0.3828, 0.3508], [0.0797, -0.0527, 0.0799, 0.8603]]
    >>> B = [[-0.0061], [-0.0034], [-0.0288], [0.0157]]
    >>> m = control.ss(A, B, [[313.457, -221.691, -53.6114, -4.8011]], 0.0, 0.005)  # 200 Hz
    >>> d = cvib.lqg.design(m, *cvib.lqg.output_weighting(m, 0.1, 1e8), estimator="predictor")
    >>> b = cvib.loop.bode_integral(d)
    >>> f"{b.integral:.1e} {b.prediction:.1e}"
    '9.7e-05 9.7e-05'
    """
    plant = _loop_plant(design, plant, siso=True)
    rho = _margins.closed_loop_radius(design, plant)
    if rho >= 1.0:  # the theorem is for a stable closed loop
        return BodeIntegral(math.nan, math.nan, stable=False, spectral_radius=rho)
    f = _grid(design, n_points)
    theta = 2 * np.pi * f * design.dt
    z = np.exp(1j * theta)
    with np.errstate(divide="ignore"):
        s = np.abs(_margins.sensitivity(design, plant, f))
    ln_q = np.zeros_like(theta)
    if design.disturbance_damping == 0.0:  # (errstate: a grid point may sit on the notch)
        for f0 in design.disturbance_hz:
            with np.errstate(divide="ignore"):
                ln_q += np.log(np.abs(z**2 - 2 * np.cos(2 * np.pi * f0 * design.dt) * z + 1))
    with np.errstate(divide="ignore", invalid="ignore"):
        smooth = np.log(s) - ln_q
    # at a grid point on a notch both logs are -inf: take the limit from the neighbours
    bad = ~np.isfinite(smooth)
    if np.any(bad):
        smooth[bad] = np.interp(theta[bad], theta[~bad], smooth[~bad])
    lhs = float(np.trapezoid(smooth, theta) / np.pi)
    looped = design.loop_plant(plant)
    poles = np.concatenate([np.linalg.eigvals(looped.A), np.linalg.eigvals(design.controller.A)])
    unstable = poles[np.abs(poles) > 1.0 + 1e-12]
    d_inf = float(np.asarray(looped.D)[0, 0] * np.asarray(design.controller.D)[0, 0])
    rhs = float(np.sum(np.log(np.abs(unstable))) - np.log(abs(1.0 + d_inf)))
    return BodeIntegral(integral=lhs, prediction=rhs, stable=True, spectral_radius=rho)


# --------------------------------------------------------------------------- time domain
@dataclass(frozen=True)
class SuppressionResult:
    """Steady response to a sinusoidal disturbance, open and closed loop (:func:`suppression`).

    Attributes
    ----------
    f_hz : float
        Disturbance frequency, Hz.
    t : numpy.ndarray
        Time, s (from 0).
    y_open, y_closed : numpy.ndarray
        Sensor output without and with the controller (model units, µm for the beam).
    u_closed : numpy.ndarray
        Control input of the closed loop (model units, V for the beam).
    open_amplitude, closed_amplitude : float
        Steady amplitudes (least-squares sinusoid fit over the last ``n_measure`` samples).
    settle_samples : int
        Index of the first sample used for the fit.
    stable : bool
        Whether the closed loop is stable. If not, there is no steady amplitude: the
        closed-loop amplitude (so :attr:`ratio` and :attr:`percent`) is NaN, and the
        simulated signals show the loop diverging.
    spectral_radius : float
        The closed loop's largest pole modulus.
    """

    f_hz: float
    t: np.ndarray = field(repr=False)
    y_open: np.ndarray = field(repr=False)
    y_closed: np.ndarray = field(repr=False)
    u_closed: np.ndarray = field(repr=False)
    open_amplitude: float
    closed_amplitude: float
    settle_samples: int
    stable: bool = True
    spectral_radius: float = math.nan

    @property
    def ratio(self) -> float:
        """Closed over open steady amplitude (equals ``|S(f)|`` in steady state)."""
        return self.closed_amplitude / self.open_amplitude

    @property
    def percent(self) -> float:
        """Suppression percentage ``100 (1 - ratio)`` (negative: amplification)."""
        return 100.0 * (1.0 - self.ratio)


def _amplitude(t, y, f_hz):
    X = np.column_stack([np.sin(2 * np.pi * f_hz * t), np.cos(2 * np.pi * f_hz * t)])
    coef, *_ = np.linalg.lstsq(X, y, rcond=None)
    return float(np.hypot(*coef))


def suppression(
    design: LQGDesign,
    f_hz: float,
    amplitude: float,
    *,
    plant=None,
    disturbance="output",
    duration: float | None = None,
    n_measure: int | None = None,
) -> SuppressionResult:
    """Open- and closed-loop steady amplitude of a sinusoidal disturbance, by simulation.

    The disturbance is scaled so that its **open-loop** amplitude at the sensor is
    ``amplitude`` (the paper's "±20 µm" is read this way). The closed loop (the plant, the
    disturbance path and the controller appended by :func:`control.append` and closed by
    :func:`control.feedback`) is simulated from rest for ``duration`` s
    (:func:`cvib._lti.simulate`); the steady amplitude is fitted over the last
    ``n_measure`` samples. In steady state ``closed / open = |S(f)|``. An unstable loop has
    no steady state: its result has ``stable=False`` and a NaN closed-loop amplitude (the
    default duration is then twice the measuring window, enough to see it diverge).

    Parameters
    ----------
    design : LQGDesign
        The controller (SISO).
    f_hz : float
        Disturbance frequency, Hz, strictly between 0 and the Nyquist frequency.
    amplitude : float
        Open-loop amplitude at the sensor (µm for the beam), > 0.
    plant : control.StateSpace, optional
        SISO plant from the control input to the sensor, same ``dt`` (default: the design
        model). Use it to run the controller on the true beam.
    disturbance : {"output", "input"} or control.StateSpace, optional
        Where the disturbance enters: ``"output"`` adds it to the sensor signal, ``"input"``
        to the plant input (as ``d_u``), or a SISO system ``G_d`` (same ``dt``) from the
        disturbance to the sensor, e.g. the beam's exciter-patch channel.
    duration : float, optional
        Simulated time in s. Default: long enough for the slowest closed-loop pole to decay
        by 10⁻⁶, plus the measuring window (at most 10⁶ samples); for an unstable loop two
        measuring windows.
    n_measure : int, optional
        Samples in the fitting window (default: 20 periods, at least 200 samples).

    Returns
    -------
    SuppressionResult

    Examples
    --------
    >>> import numpy as np, control, cvib
    >>> A = [[0.4933, -0.8513, 0.0474, -0.0366], [0.8514, 0.5098, 0.0324, -0.0139],
    ...      [-0.1372, 0.0714, 0.3828, 0.3508], [0.0797, -0.0527, 0.0799, 0.8603]]
    >>> B = [[-0.0061], [-0.0034], [-0.0288], [0.0157]]
    >>> m = control.ss(A, B, [[313.457, -221.691, -53.6114, -4.8011]], 0.0, 0.005)  # 200 Hz
    >>> d = cvib.lqg.design(m, *cvib.lqg.output_weighting(m, 0.1, 1e8), estimator="predictor")
    >>> r = cvib.loop.suppression(d, 35.0, 20.0, disturbance="input")
    >>> round(r.open_amplitude, 6), round(r.percent)
    (20.0, 74)
    """
    plant = _loop_plant(design, plant, siso=True)
    nyq = _nyquist(design.model)
    f_hz = check_positive("f_hz", f_hz)
    if f_hz >= nyq:
        raise ValueError(f"f_hz must be below the Nyquist frequency {nyq:g} Hz, got {f_hz:g}")
    amplitude = check_positive("amplitude", amplitude)
    dt = design.dt
    if isinstance(disturbance, str):
        route = check_choice("disturbance", disturbance, ("output", "input"))
        gd = plant if route == "input" else control.ss([], [], [], [[1.0]], dt)
    else:
        gd = check_system("disturbance", disturbance, discrete=True, siso=True)
        if not math.isclose(float(gd.dt), dt, rel_tol=1e-9):
            raise ValueError(f"disturbance must have the sample time {dt:g} s")
    g_f = abs(frequency_response(gd, f_hz))
    if g_f == 0:
        raise ValueError(f"the disturbance path has zero gain at {f_hz:g} Hz")

    # The loop: y = G_d d + G u, u = F₊ y (positive form of the controller).
    # Blocks: plant (input u), disturbance path (input d), controller (input y).
    feed = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 0.0], [1.0, 1.0, 0.0]])
    out = np.array([[1.0, 1.0, 0.0], [0.0, 0.0, 1.0]])  # y = y_p + y_d; u
    blocks = [design.loop_plant(plant), gd, design.controller_positive]
    loop = _connect(blocks, feed, [1], out, dt)
    rho = float(np.max(np.abs(np.linalg.eigvals(loop.A)))) if loop.nstates else 0.0
    stable = bool(rho < 1.0)
    period = 1.0 / f_hz
    if n_measure is None:
        n_measure = max(200, math.ceil(20 * period / dt))
    n_measure = check_integer("n_measure", n_measure, minimum=10)
    if duration is None and not stable:
        n_total = 2 * n_measure
    elif duration is None:
        n_settle = math.ceil(math.log(1e-6) / math.log(max(rho, 1e-12)))
        n_total = min(n_settle + n_measure, 10**6)
    else:
        n_total = round(check_positive("duration", duration) / dt)
    if n_total <= n_measure:
        raise ValueError(f"duration must exceed n_measure samples ({n_measure * dt:g} s)")
    t = np.arange(n_total) * dt
    d = (amplitude / g_f) * np.sin(2 * np.pi * f_hz * t)
    with np.errstate(over="ignore", invalid="ignore"):
        yu = simulate(control.ss(*control.ssdata(loop), dt), d)
    y_ol = simulate(control.ss(*control.ssdata(gd), dt), d)[:, 0]
    k0 = n_total - n_measure
    win = slice(k0, n_total)
    return SuppressionResult(
        f_hz=f_hz,
        t=t,
        y_open=y_ol,
        y_closed=yu[:, 0],
        u_closed=yu[:, 1],
        open_amplitude=_amplitude(t[win], y_ol[win], f_hz),
        closed_amplitude=_amplitude(t[win], yu[win, 0], f_hz) if stable else math.nan,
        settle_samples=k0,
        stable=stable,
        spectral_radius=rho,
    )


# --------------------------------------------------------------------------- implementation
def delay_line(n_samples: int, dt: float) -> control.StateSpace:
    """A pure delay of ``n_samples`` samples, ``z^-n``, as a discrete state-space system.

    A controller that needs a whole sample to compute its command applies ``u_k`` at
    ``t_{k+1}``: put ``delay_line(1, dt)`` in the loop (:func:`implemented_plant`). Its
    frequency response is ``exp(-j 2π f n dt)``: gain 1, a phase lag of ``360° f n dt``.

    Parameters
    ----------
    n_samples : int
        Delay in samples (>= 0; 0 gives the static gain 1).
    dt : float
        Sample time in s (> 0); the delay is ``n_samples · dt`` s.

    Returns
    -------
    control.StateSpace
        SISO, ``n_samples`` states (a shift register), sample time ``dt``.

    Examples
    --------
    >>> import numpy as np, cvib
    >>> z1 = cvib.loop.delay_line(1, 0.005)
    >>> z1.nstates, z1.dt
    (1, 0.005)
    >>> h = cvib._lti.frequency_response(cvib.loop.delay_line(2, 0.005), 35.0)
    >>> round(float(abs(h)), 12), round(float(-np.degrees(np.angle(h))), 6)  # 360·35·0.01
    (1.0, 126.0)
    """
    n = check_integer("n_samples", n_samples, minimum=0)
    dt = check_positive("dt", dt)
    if n == 0:
        return control.ss([], [], [], [[1.0]], dt)
    A = np.eye(n, k=-1)  # x_{k+1}[0] = u_k, x_{k+1}[i] = x_k[i-1]
    B = np.zeros((n, 1))
    B[0, 0] = 1.0
    C = np.zeros((1, n))
    C[0, -1] = 1.0
    return control.ss(A, B, C, [[0.0]], dt)


def anti_alias_filter(cutoff_hz: float, dt: float, *, order: int = 2) -> control.StateSpace:
    """A Butterworth low-pass at the controller rate, as a discrete state-space system.

    Designed by :func:`scipy.signal.butter` with ``fs = 1 / dt``: the analog Butterworth
    of ``order`` mapped by the bilinear transform, its cutoff pre-warped, so that the
    discrete filter has gain 1 at 0 Hz and ``1/√2`` (−3 dB) at ``cutoff_hz`` exactly. It
    is a *digital* low-pass on the sampled sensor signal (a decimation or smoothing stage
    of the controller). As a stand-in for an *analog* anti-alias filter in front of the
    sampler it is close only for a cutoff well below the Nyquist frequency: the
    pre-warping compresses the analog filter's frequency axis, and with a cutoff near
    Nyquist the digital filter's phase lag at low frequency is far smaller than the
    analog one's (for a 2nd-order filter at 95 Hz and ``dt`` = 5 ms: 4° at 35 Hz instead
    of 31°). Nor does it remove what the analog filter removes above Nyquist (that is
    already folded into the sampled plant). The virtual rig models the analog filter
    exactly (``cvib.sim.rig.Rig(fs, anti_alias_hz=...)``, in its ``plant()``).

    Parameters
    ----------
    cutoff_hz : float
        −3 dB frequency in Hz, strictly between 0 and the Nyquist frequency ``1 / (2 dt)``.
    dt : float
        Sample time in s (> 0).
    order : int, default 2
        Filter order (>= 1); the phase lag at low frequency grows with it.

    Returns
    -------
    control.StateSpace
        SISO, ``order`` states, sample time ``dt``.

    Examples
    --------
    >>> import numpy as np, cvib
    >>> aaf = cvib.loop.anti_alias_filter(80.0, 0.005)
    >>> aaf.nstates, aaf.dt
    (2, 0.005)
    >>> h = cvib._lti.frequency_response(aaf, [0.0, 80.0])
    >>> np.round(np.abs(h), 6).tolist()  # 1 at 0 Hz, 1/√2 at the cutoff
    [1.0, 0.707107]
    """
    dt = check_positive("dt", dt)
    nyq = 0.5 / dt
    cutoff_hz = check_positive("cutoff_hz", cutoff_hz)
    if cutoff_hz >= nyq:
        raise ValueError(
            f"cutoff_hz must be below the Nyquist frequency {nyq:g} Hz, got {cutoff_hz:g}"
        )
    order = check_integer("order", order, minimum=1)
    z, p, k = scipy.signal.butter(order, cutoff_hz, btype="low", output="zpk", fs=1.0 / dt)
    A, B, C, D = scipy.signal.zpk2ss(z, p, k)
    return control.ss(A, B, C, D, dt)


def implemented_plant(plant, *, delay_samples: float = 0, anti_alias=None) -> control.StateSpace:
    """The plant as the implemented controller meets it: ``F(z) z^-k P(z)``.

    In a single loop the order of linear blocks does not change the loop gain, so a
    computation delay ``z^-k`` (:func:`delay_line`) at the controller's output and an
    anti-alias filter ``F`` (:func:`anti_alias_filter`) at the sensor's output can both
    be put in series with the plant. The loop functions (:func:`sensitivity`,
    :func:`margins`, :func:`implementation_effect`) then take the result as their
    ``plant``. ``|S|`` of that loop is still the ratio of closed- to open-loop amplitude at
    the true sensor: with ``y = d + P u``, ``u = -C F z^-k y`` gives
    ``y = d / (1 + P C F z^-k)``.

    Parameters
    ----------
    plant : control.StateSpace
        SISO discrete plant from the control input to the sensor (the design model, or the
        true beam's control channel).
    delay_samples : int or float, default 0
        Computation delay in samples (>= 0; in s: :func:`delay_in_samples`). A fraction is
        exact for the held command, at the plant's input (:func:`cvib._lti.with_input_delay`).
    anti_alias : control.StateSpace, optional
        SISO discrete filter with the plant's sample time (default: none).

    Returns
    -------
    control.StateSpace
        SISO, the plant's sample time; the plant's states first.

    Examples
    --------
    >>> import numpy as np, control, cvib
    >>> A = [[0.4933, -0.8513, 0.0474, -0.0366], [0.8514, 0.5098, 0.0324, -0.0139],
    ...      [-0.1372, 0.0714, 0.3828, 0.3508], [0.0797, -0.0527, 0.0799, 0.8603]]
    >>> B = [[-0.0061], [-0.0034], [-0.0288], [0.0157]]
    >>> m = control.ss(A, B, [[313.457, -221.691, -53.6114, -4.8011]], 0.0, 0.005)  # 200 Hz
    >>> aaf = cvib.loop.anti_alias_filter(80.0, 0.005)
    >>> p = cvib.loop.implemented_plant(m, delay_samples=1, anti_alias=aaf)
    >>> p.nstates - m.nstates
    3
    >>> f = [35.0]
    >>> h = cvib._lti.frequency_response
    >>> bool(np.allclose(h(p, f), h(m, f) * np.exp(-2j * np.pi * 35.0 * 0.005) * h(aaf, f)))
    True
    """
    plant = _check_discrete("plant", plant, siso=True)
    dt, delay = float(plant.dt), _lti.check_delay("delay_samples", delay_samples)
    frac = isinstance(delay, float)
    blocks = [_lti.with_input_delay(plant, delay, follow_rule=True) if frac else plant]
    if not frac and delay > 0:
        blocks.append(delay_line(delay, dt))
    if anti_alias is not None:
        anti_alias = check_system("anti_alias", anti_alias, discrete=True, siso=True)
        if not math.isclose(float(anti_alias.dt), dt, rel_tol=1e-9):
            raise ValueError(
                f"anti_alias must have the plant's sample time {dt:g} s, "
                f"got {float(anti_alias.dt):g} s"
            )
        blocks.append(anti_alias)
    if len(blocks) == 1:
        return blocks[0]
    out = control.ss(*control.ssdata(control.series(*blocks)), dt)  # plant, delay, filter
    return _lti.set_delay_rule(  # how it takes more delay: a fraction acts on `plant`
        out, lambda t: implemented_plant(plant, delay_samples=t, anti_alias=anti_alias), delay
    )


@dataclass(frozen=True)
class ImplementationEffect:
    """The loop of a design with a computation delay and an anti-alias filter in it.

    Result of :func:`implementation_effect`.

    Attributes
    ----------
    delay_samples : int or float
        Computation delay, samples.
    delay_s : float
        The same in s (``delay_samples · dt``).
    f_hz : tuple of float
        Frequencies of :attr:`sensitivity`, Hz.
    sensitivity : tuple of float
        ``|S|`` at :attr:`f_hz`; NaN if the loop is unstable (no steady state).
    spectral_radius : float
        Largest closed-loop pole modulus (eigenvalues of the state-space loop).
    stable : bool
        ``spectral_radius < 1``.
    peak_sensitivity : float
        ``max |S|`` over 0 to Nyquist (:func:`margins`); NaN if unstable.
    peak_sensitivity_hz : float
        Its frequency, Hz; NaN if unstable.
    disk_margin : float
        Balanced disk margin ``α`` (:func:`margins`); 0 if unstable.
    disk_phase_margin : float
        Degrees; 0 if unstable.
    stable_gain_range : tuple of float
        Loop-gain factors that keep the loop stable (:func:`margins`); ``(nan, nan)`` if
        unstable.
    """

    delay_samples: int | float
    delay_s: float
    f_hz: tuple[float, ...]
    sensitivity: tuple[float, ...]
    spectral_radius: float
    stable: bool
    peak_sensitivity: float
    peak_sensitivity_hz: float
    disk_margin: float
    disk_phase_margin: float
    stable_gain_range: tuple[float, float]


@_docs(n_points=8001)
def implementation_effect(
    design: LQGDesign,
    f_hz,
    *,
    plant=None,
    delay_samples: float = 0,
    anti_alias=None,
    n_points: int = 8001,
) -> ImplementationEffect:
    """``|S|``, peak ``|S|``, stability and disk margin with a delay and a filter in the loop.

    The design's controller, unchanged, is closed around
    :func:`implemented_plant` ``(plant, delay_samples=, anti_alias=)``; stability is
    decided by the eigenvalues of that state-space loop (:func:`control.feedback`), the
    margins by :func:`margins` and ``|S|`` by :func:`sensitivity` on the same plant. An
    unstable loop has no steady state: its ``|S|`` and peak are NaN and its disk margin 0.

    Parameters
    ----------
    %(design)s
    %(f_hz)s
    %(plant)s
    delay_samples : int or float, default 0
        Computation delay in samples (>= 0, whole or fractional; :func:`delay_in_samples`):
        the command computed from ``y_k`` is applied at ``t_{k + delay_samples}``.
    anti_alias : control.StateSpace, optional
        A SISO discrete filter on the sensor signal with the design's sample time, e.g.
        :func:`anti_alias_filter` (default: none).
    %(n_points)s

    Returns
    -------
    ImplementationEffect

    Examples
    --------
    A one-sample computation delay (5 ms) destabilises a fast loop on a four-state beam
    model identified at 200 Hz; a 2nd-order anti-alias filter at 80 Hz costs disk margin:

    >>> import numpy as np, control, cvib
    >>> A = [[0.4933, -0.8513, 0.0474, -0.0366], [0.8514, 0.5098, 0.0324, -0.0139],
    ...      [-0.1372, 0.0714, 0.3828, 0.3508], [0.0797, -0.0527, 0.0799, 0.8603]]
    >>> B = [[-0.0061], [-0.0034], [-0.0288], [0.0157]]
    >>> m = control.ss(A, B, [[313.457, -221.691, -53.6114, -4.8011]], 0.0, 0.005)  # 200 Hz
    >>> d = cvib.lqg.design(m, *cvib.lqg.output_weighting(m, 0.1, 1e8), estimator="predictor")
    >>> ideal = cvib.loop.implementation_effect(d, [35.0, 50.0])
    >>> [round(s, 3) for s in ideal.sensitivity], round(ideal.disk_margin, 2), ideal.stable
    ([0.265, 1.639], 0.53, True)
    >>> late = cvib.loop.implementation_effect(d, [35.0], delay_samples=1)
    >>> late.stable, late.delay_s, late.sensitivity
    (False, 0.005, (nan,))
    >>> aaf = cvib.loop.anti_alias_filter(80.0, 0.005)
    >>> filt = cvib.loop.implementation_effect(d, [35.0], anti_alias=aaf)
    >>> filt.stable, filt.disk_margin < ideal.disk_margin
    (True, True)
    """
    plant = _loop_plant(design, plant, siso=True)
    n = _lti.check_delay("delay_samples", delay_samples)
    if anti_alias is not None:
        anti_alias = check_system("anti_alias", anti_alias, discrete=True, siso=True)
        if not math.isclose(float(anti_alias.dt), design.dt, rel_tol=1e-9):
            raise ValueError(
                f"anti_alias must have the design's sample time {design.dt:g} s, "
                f"got {float(anti_alias.dt):g} s"
            )
    f = np.atleast_1d(np.asarray(f_hz, dtype=float))
    if f.ndim != 1 or f.size == 0:
        raise ValueError(f"f_hz must be a 1-D array of frequencies in Hz, got shape {f.shape}")
    p = implemented_plant(plant, delay_samples=n, anti_alias=anti_alias)
    rho = _margins.closed_loop_radius(design, p)
    stable = bool(rho < 1.0)
    nan = math.nan
    if stable:
        mg = margins(design, plant=p, n_points=n_points)
        s = tuple(float(x) for x in np.abs(sensitivity(design, f, plant=p)))
        peak, peak_hz = mg.peak_sensitivity, mg.peak_sensitivity_hz
        dm, dpm, sgr = mg.disk_margin, mg.disk_phase_margin, mg.stable_gain_range
    else:
        s = (nan,) * f.size
        peak, peak_hz, dm, dpm, sgr = nan, nan, 0.0, 0.0, (nan, nan)
    return ImplementationEffect(
        delay_samples=n,
        delay_s=n * design.dt,
        f_hz=tuple(float(x) for x in f),
        sensitivity=s,
        spectral_radius=rho,
        stable=stable,
        peak_sensitivity=peak,
        peak_sensitivity_hz=peak_hz,
        disk_margin=dm,
        disk_phase_margin=dpm,
        stable_gain_range=sgr,
    )
