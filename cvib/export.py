r"""Export a controller for a real-time target: JSON matrices or C99 source.

:func:`export_controller` writes the controller of an :class:`~cvib.lqg.LQGDesign` as the
discrete system that a target runs once per sample,

.. math::

    u[k] = C_K x[k] + D_K y[k], \qquad x[k+1] = A_K x[k] + B_K y[k],

from the measured output ``y`` to the command ``u``, **with the feedback sign included**:
the design's controller is ``F(z)`` with ``u = -F(z) y`` (negative feedback, the
book's notation), and the export is ``-F(z)``, so the target applies ``u`` as computed.
The sample time is the design's. With the ``"current"`` estimator ``D_K ≠ 0``: ``u[k]``
depends on ``y[k]``, so apply it as soon as it is computed (the computation delay is not
in the design); a ``"predictor"`` design has ``D_K = 0``, and ``u[k]`` can be computed
before ``y[k]`` arrives.

**Realisation.** The transfer function is fixed by the design; its state basis is not,
and it matters once the coefficients are rounded (to float32 on a microcontroller, or by
printing). The default is a **real modal form**: ``A_K`` block diagonal with one 1 × 1
block per real pole and one 2 × 2 block ``[[σ, ω], [−ω, σ]]`` per complex pair
``σ ± jω``, each mode's state scaled so that its rows of ``B_K`` and columns of ``C_K``
have equal norms. Rounding a coefficient then moves only the pole of its own block, by
about the rounding itself. In a companion (polynomial) form the coefficients are those of
the characteristic polynomial, and the roots of a polynomial with clustered roots (the
lightly damped poles of a fast-sampled structure, all near ``z = 1``) move by orders of
magnitude more than its coefficients. A balanced realisation is also insensitive, but it
needs a stable controller, and an LQG controller need not be stable (nor is one with an
undamped disturbance model); the modal form needs only distinct poles. If the eigenvector
matrix is too ill-conditioned (repeated poles, condition number above
:data:`MODAL_CONDITION_LIMIT`), the real Schur form (an orthogonal change of basis,
quasi-triangular ``A_K``) is exported instead, and the export says so.
:func:`rounding_effect` measures what rounding the coefficients of a realisation to
float32 does to the loop's ``|S|``.

**Several sensors and actuators.** A design with ``p`` sensors and ``m`` actuators (one
shaker and three accelerometers: ``m × p = 1 × 3``) exports the same way: ``B_K`` is
``n × p``, ``C_K`` is ``m × n``, the modal form is the same (its scaling uses all the
columns of a mode's rows of ``B_K`` and all the rows of its columns of ``C_K``), and the C
has ``cvib_controller_step_n(y, u)`` on arrays of ``CVIB_NY = p`` readings and
``CVIB_NU = m`` commands (:func:`export_controller`).

Examples
--------
>>> import json, numpy as np, control, cvib
>>> plant = control.ss([[0.9, 0.2], [-0.2, 0.9]], [[0.0], [1.0]], [[1.0, 0.0]], 0, 0.01)
>>> d = cvib.design(plant, plant.C.T @ plant.C, 1.0, plant.B @ plant.B.T, 0.1)
>>> k = json.loads(cvib.export_controller(d, "json"))
>>> list(k)[:5], k["dt"], k["realization"]
(['A', 'B', 'C', 'D', 'dt'], 0.01, 'modal')
>>> K = control.ss(k["A"], k["B"], k["C"], k["D"], k["dt"])
>>> f = np.array([0.0, 5.0, 20.0])
>>> bool(np.allclose(cvib.analysis.frequency_response(K, f),
...                  -cvib.analysis.frequency_response(d.controller, f)))
True
"""

from __future__ import annotations

import json
import math
import warnings
from dataclasses import dataclass, field

import control
import numpy as np
import scipy.linalg
import scipy.signal

from ._c_code import _c_source, _c_source_n, _states, _when
from ._lti import check_delay, check_system, frequency_response, with_input_delay
from ._validate import check_choice, check_integer, check_positive, counted
from .lqg import LQGDesign

__all__ = [
    "CONVENTION",
    "MIN_DISK_MARGIN",
    "ExportedController",
    "RoundingEffect",
    "controller_realization",
    "export_controller",
    "rounding_effect",
]

FORMATS = ("json", "c")
REALIZATIONS = ("modal", "companion", "design")

#: Largest condition number of the eigenvector matrix for which the modal form is used;
#: above it (nearly repeated poles) the real Schur form is exported instead.
MODAL_CONDITION_LIMIT = 1e8


# --------------------------------------------------------------------------------------
# Realisations
# --------------------------------------------------------------------------------------
def controller_realization(
    design: LQGDesign, realization: str = "modal"
) -> tuple[control.StateSpace, str]:
    """The exported controller ``-F(z)`` (``u = -F(z) y``) in a chosen state basis.

    Parameters
    ----------
    design : LQGDesign
        The design (:func:`cvib.lqg.design`); any number of inputs and outputs for
        ``"modal"`` and ``"design"``.
    realization : {"modal", "companion", "design"}, default "modal"
        ``"modal"``: the real modal form of the module docstring (the Schur form if the
        poles are nearly repeated); ``"companion"``: the reachable canonical (companion)
        form of the transfer function's polynomials (:func:`scipy.signal.ss2tf`, then
        :func:`scipy.signal.tf2ss`; SISO; shown to be sensitive to rounding); ``"design"``:
        the design's own basis (estimated plant states, then disturbance and integrator
        states).

    Returns
    -------
    (controller, form) : (control.StateSpace, str)
        The controller from ``y`` to ``u`` with the design's sample time, and the form
        used: ``"modal"``, ``"schur"``, ``"companion"`` or ``"design"``.

    Raises
    ------
    TypeError
        `design` not an ``LQGDesign``.
    ValueError
        An unknown `realization`; ``"companion"`` for a MIMO controller.

    Examples
    --------
    >>> import numpy as np, control, cvib
    >>> from cvib.export import controller_realization
    >>> plant = control.ss([[0.9, 0.2], [-0.2, 0.9]], [[0.0], [1.0]], [[1.0, 0.0]], 0, 0.01)
    >>> d = cvib.design(plant, plant.C.T @ plant.C, 1.0, plant.B @ plant.B.T, 0.1)
    >>> K, form = controller_realization(d)
    >>> form, bool(np.allclose(sorted(np.linalg.eigvals(K.A), key=np.angle),
    ...                        sorted(np.linalg.eigvals(d.controller.A), key=np.angle)))
    ('modal', True)
    """
    sys, form, _ = _realized(design, realization)
    return sys, form


def _realized(design: LQGDesign, realization: str):
    """:func:`controller_realization`, and the anti-windup column in its basis."""
    if not isinstance(design, LQGDesign):
        raise TypeError(f"design must be an LQGDesign, got {type(design).__name__}")
    realization = check_choice("realization", realization, REALIZATIONS)
    ctrl = check_system("design.controller", design.controller, discrete=True)
    _check_shapes(design, ctrl)
    A, B, C, D = (np.asarray(x, dtype=float) for x in control.ssdata(ctrl))
    B, C, D = B, -C, -D  # u = -F(z) y: the export is -F(z), the sign included
    b_aw = np.asarray(design.anti_windup_input, dtype=float)
    dt = float(ctrl.dt)
    if realization == "design":
        return control.ss(A, B, C, D, dt), "design", b_aw
    if realization == "companion":
        if ctrl.ninputs != 1 or ctrl.noutputs != 1:
            raise ValueError('realization="companion" is for SISO controllers only')
        # the polynomial route a transfer function takes: ss -> (num, den) -> companion
        num, den = scipy.signal.ss2tf(A, B, C, D)
        comp = control.ss(*scipy.signal.tf2ss(num, den), dt)
        # the same state in the companion basis: x_c = T⁻¹ x with T = W W_c⁻¹ (W, W_c
        # the two controllability matrices); a column of zeros if the map is singular
        n = A.shape[0]
        W = np.column_stack([np.linalg.matrix_power(A, i) @ B[:, 0] for i in range(n)])
        Ac, Bc = np.asarray(comp.A), np.asarray(comp.B)
        Wc = np.column_stack([np.linalg.matrix_power(Ac, i) @ Bc[:, 0] for i in range(n)])
        try:
            T = W @ np.linalg.inv(Wc)
            b_c = np.linalg.solve(T, b_aw)
        except np.linalg.LinAlgError:
            b_c = np.zeros_like(b_aw)
        return comp, "companion", b_c
    (A, Bx, C), form = _modal(A, np.hstack([B, b_aw]), C, n_scaled=B.shape[1])
    m = B.shape[1]
    return control.ss(A, Bx[:, :m], C, D, dt), form, Bx[:, m:]


def _check_shapes(design: LQGDesign, ctrl: control.StateSpace) -> None:
    """The controller reads the plant's outputs and drives its inputs, or ValueError."""
    model = check_system("design.model", design.model, discrete=True)
    plant = (model.noutputs, model.ninputs)
    got = (ctrl.ninputs, ctrl.noutputs)
    b_aw = np.shape(design.anti_windup_input)
    if got != plant or b_aw != (ctrl.nstates, ctrl.noutputs):
        raise ValueError(
            f"design's shapes do not match: its plant (design.model) has "
            f"{counted(model.noutputs, 'output')} and {counted(model.ninputs, 'input')} "
            f"(shape {plant}), its controller reads {counted(ctrl.ninputs, 'output')} and "
            f"drives {counted(ctrl.noutputs, 'input')} (expected {counted(plant[0], 'output')}"
            f" and {counted(plant[1], 'input')}), and its anti_windup_input has shape {b_aw} "
            f"(expected {(ctrl.nstates, ctrl.noutputs)}): rebuild it with cvib.design(model, "
            "...)"
        )


def _modal(A: np.ndarray, B: np.ndarray, C: np.ndarray, n_scaled: int | None = None):
    """Real modal form with per-mode scaling, or the real Schur form; and its name.

    Each mode is scaled by the norms of its rows of ``B[:, :n_scaled]`` (the further
    columns, the anti-windup input, are carried along in the same basis)."""
    n = A.shape[0]
    if n == 0:
        return (A, B, C), "modal"
    # work on the balanced matrix (a diagonal scaling by powers of two, exact): in a basis
    # whose states differ by orders of magnitude the eigenvectors look nearly dependent
    _, (scale, _) = scipy.linalg.matrix_balance(A, permute=False, separate=True)
    Ab = A * scale[None, :] / scale[:, None]
    Bb, Cb = B / scale[:, None], C * scale[None, :]
    w, V = np.linalg.eig(Ab)
    # one column per real pole, two (Re v, Im v) per pair with Im λ > 0; sorted by
    # frequency, then radius, so the order does not depend on LAPACK's
    picks = [k for k in range(n) if w[k].imag >= 0]
    # (a pole at rounding level from 0, such as a delay's, counts as angle 0: its sign, and
    # so its angle 0 or π, is the CPU's rounding)
    tiny = 1e-9 * max(1.0, float(np.max(np.abs(w))))
    picks.sort(
        key=lambda k: (0.0 if abs(w[k]) < tiny else abs(np.angle(w[k])), abs(w[k]), w[k].real)
    )
    cols, blocks = [], []
    for k in picks:
        if w[k].imag == 0:
            cols.append(V[:, k].real)
            blocks.append(1)
        else:
            cols += [V[:, k].real, V[:, k].imag]
            blocks.append(2)
    T = np.column_stack(cols) if len(cols) == n else None
    if T is None or np.linalg.cond(T) > MODAL_CONDITION_LIMIT:
        As, Z = scipy.linalg.schur(Ab, output="real")
        return (As, Z.T @ Bb, Cb @ Z), "schur"
    Am = np.linalg.solve(T, Ab @ T)
    Bm = np.linalg.solve(T, Bb)
    Cm = Cb @ T
    # zero the rounding-level couplings between blocks, and scale each mode's state
    start = 0
    mask = np.zeros_like(Am, dtype=bool)
    for size in blocks:
        s = slice(start, start + size)
        mask[s, s] = True
        nb, nc = np.linalg.norm(Bm[s, :n_scaled]), np.linalg.norm(Cm[:, s])
        if nb > 0 and nc > 0:
            c = math.sqrt(nb / nc)
            Bm[s] /= c
            Cm[:, s] *= c
        start += size
    Am = np.where(mask, Am, 0.0)
    return (Am, Bm, Cm), "modal"


# --------------------------------------------------------------------------------------
# Export
# --------------------------------------------------------------------------------------
def export_controller(
    design: LQGDesign,
    fmt: str = "json",
    *,
    realization: str = "modal",
    delay_samples: int | None = None,
    check: bool = True,
) -> str:
    """The controller as JSON matrices or as C99 source, checked for the loop it will run in.

    Both give ``u = C x[k] + D y[k]``, ``x[k+1] = A x[k] + B y[k]`` with ``u`` the
    command to apply (the design's ``u = -F(z) y`` with its minus sign folded in), in the
    realisation of :func:`controller_realization` (default the real modal form; see the
    module docstring for why). Nothing is written to disk: save the string where you
    want it.

    **Timing.** At each tick ``t[k]`` the target reads ``y[k]``, calls the step with it,
    and writes the returned command at ``t[k + delay_samples]`` (the next tick for the
    default of a design made for one sample of computation delay,
    :attr:`cvib.lqg.LQGDesign.delay_samples`). Both formats state it.

    **Check** (``check=True``): before anything is written, the loop as it will run, the
    design's model behind `delay_samples` of delay, is tested; an unstable loop, or one
    whose balanced disk margin is below :data:`MIN_DISK_MARGIN`, raises ``ValueError``
    naming the radius or the margin and the fix. ``check=False`` exports anyway, with a
    ``UserWarning`` saying what failed. With several sensors or actuators the radius is
    that of the MIMO closed loop, and the balanced disk margin is taken at the actuator
    inputs, ``1 / max_f μ(S_i - I/2)`` with ``S_i`` the input sensitivity on 2001
    frequencies: for one actuator the loop broken there is SISO and this is its disk
    margin; for several, ``μ`` (one complex perturbation per input, all at once) is
    replaced by its upper bound ``σ̄(D (S_i - I/2) D⁻¹)`` (``D = I`` or the Perron
    scaling, the smaller), so the margin checked is a lower bound.

    ``"json"``: an object with ``"A"``, ``"B"``, ``"C"``, ``"D"`` (lists of rows;
    ``n × n``, ``n × p``, ``m × n``, ``m × p`` for ``p`` sensors and ``m`` actuators),
    ``"dt"`` (s), ``"B_aw"`` (the anti-windup columns, ``n × m``), ``"X0"`` (the state at
    rest per unit of reading, ``n × p``), ``"washout_hz"``, ``"delay_samples"``,
    ``"realization"``, ``"convention"`` (:data:`CONVENTION`) and ``"timing"`` saying what
    they are, and ``"ny"`` (``p``) and ``"nu"`` (``m``);
    :class:`ExportedController` runs it. Floats are written with Python's shortest
    round-trip representation, so reading them back gives the same doubles.

    ``"c"``, single-input single-output designs: a self-contained C99 translation unit
    that includes only ``<string.h>`` and ``<math.h>`` and defines
    ``void cvib_controller_reset(void)`` (zero state) and
    ``double cvib_controller_step(double y)`` (one sample: returns ``u``, then advances
    the state). With ``CVIB_U_MAX`` defined (``-DCVIB_U_MAX=10.0``) the returned ``u`` is
    clipped to ``±CVIB_U_MAX`` and the state update is fed the clipped command
    (anti-windup: ``x += B_aw (u_clipped - u)``, so the Kalman filter's model sees what
    the actuator applied and the controller recovers as soon as the actuator leaves its
    limit). The first call after a reset starts the state at rest on its reading
    (``x = X0 y``): with a washout (:attr:`cvib.lqg.LQGDesign.washout_hz`, the default of
    :func:`cvib.design_for_budget`) the command is then 0 and the raw reading, its
    stand-off and drift included, needs no offset removed. A non-finite ``y`` resets the
    state and returns 0 (no command). Coefficients are printed as doubles that round-trip
    exactly.

    ``"c"``, designs with ``p`` sensors and ``m`` actuators (either above 1, e.g. one
    shaker and three accelerometers, ``m × p = 1 × 3``): the same translation unit with
    ``#define CVIB_NY p`` and ``#define CVIB_NU m`` and, instead of the scalar step,
    ``void cvib_controller_step_n(const double *y, double *u)``: it reads the ``p``
    readings of the tick from ``y`` (the design's output order) and writes the ``m``
    commands to ``u`` (its input order; ``u`` may overlap ``y``). The steady start is
    ``x = X0 y`` with ``X0 = (I - A)⁻¹ B`` (``n × p``), the anti-windup term
    ``B_aw (u_clipped - u)`` (``n × m``), and a non-finite ``y[i]`` resets the state and
    writes ``u = 0``. ``-DCVIB_U_MAX=10.0`` clips every command to the same limit;
    ``-DCVIB_U_MAX_EACH="{10.0, 5.0}"`` gives one limit per actuator (a list of other
    than ``m`` values does not compile). A SISO design keeps the scalar source above,
    unchanged; its JSON has ``"ny" = "nu" = 1``.

    Parameters
    ----------
    design : LQGDesign
        The design (:func:`cvib.lqg.design`; e.g. ``design_for_budget(...).design``).
    fmt : {"json", "c"}, default "json"
        Output format.
    realization : {"modal", "companion", "design"}, default "modal"
        State basis (:func:`controller_realization`).
    delay_samples : int, optional
        The target's computation delay in samples: the command computed from ``y[k]`` is
        written at ``t[k + delay_samples]``. Default: the design's own
        (:attr:`~cvib.lqg.LQGDesign.delay_samples`, 1 for
        :func:`cvib.design_for_budget`). A design made for no delay (its ``u[k]`` needs
        ``y[k]``) is exported for a target without delay only when ``delay_samples=0`` is
        given explicitly; with the default it is checked with one sample of delay.
        Not below the design's own.
    check : bool, default True
        Refuse an unsafe loop (above); ``False`` exports it with a warning.

    Returns
    -------
    str
        JSON text or C source.

    Raises
    ------
    TypeError
        `design` not an ``LQGDesign``.
    ValueError
        An unknown `fmt` or `realization`; a design whose plant and controller shapes
        do not match; a `delay_samples` below the design's; with `check`, a loop that
        is unstable or has a disk margin below :data:`MIN_DISK_MARGIN` with that delay.

    Warns
    -----
    UserWarning
        With ``check=False``, when the check would have refused the loop.

    Examples
    --------
    >>> import control, cvib
    >>> plant = control.ss([[0.9, 0.2], [-0.2, 0.9]], [[0.0], [1.0]], [[1.0, 0.0]], 0, 0.01)
    >>> d = cvib.design(plant, plant.C.T @ plant.C, 1.0, plant.B @ plant.B.T, 0.1,
    ...                 delay_samples=1)
    >>> source = cvib.export_controller(d, "c")
    >>> [line for line in source.splitlines() if line.startswith(("double", "void"))]
    ['void cvib_controller_reset(void)', 'double cvib_controller_step(double y)']
    >>> [line for line in source.splitlines() if "next tick" in line]
    [' * and write the returned u at the next tick, t[k+1]:']

    Three sensors, one actuator:

    >>> import numpy as np
    >>> p3 = control.ss(plant.A, plant.B, [[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]], 0, 0.01)
    >>> d3 = cvib.design(p3, p3.C.T @ p3.C, 1.0, p3.B @ p3.B.T, 0.1 * np.eye(3),
    ...                  delay_samples=1)
    >>> source = cvib.export_controller(d3, "c")
    >>> [line for line in source.splitlines() if line.startswith(("#define CVIB_N", "void"))]
    ... # doctest: +NORMALIZE_WHITESPACE
    ['#define CVIB_NY 3', '#define CVIB_NU 1', '#define CVIB_N 3',
     'void cvib_controller_reset(void)',
     'void cvib_controller_step_n(const double *y, double *u)']
    """
    fmt = check_choice("fmt", fmt, FORMATS)
    sys, form, b_aw = _realized(design, realization)
    delay = _check_delay(design, delay_samples)
    if not isinstance(check, bool):
        raise TypeError(f"check must be a bool, got {type(check).__name__}")
    problem = _unsafe(design, delay)
    if problem and check:
        raise ValueError(problem)
    if problem:
        warnings.warn(f"exported anyway (check=False): {problem}", UserWarning, stacklevel=2)
    A, B, C, D = (np.asarray(x, dtype=float) for x in control.ssdata(sys))
    dt = float(sys.dt)
    x0 = _steady_start(A, B)
    if fmt == "json":
        return json.dumps(
            {
                "A": A.tolist(),
                "B": B.tolist(),
                "C": C.tolist(),
                "D": D.tolist(),
                "dt": dt,
                "B_aw": b_aw.tolist(),
                "X0": x0.tolist(),
                "washout_hz": design.washout_hz,
                "realization": form,
                "delay_samples": delay,
                "timing": _timing(delay, siso=sys.ninputs == 1 and sys.noutputs == 1),
                "convention": CONVENTION,
                "ny": sys.ninputs,
                "nu": sys.noutputs,
            },
            indent=1,
        )
    if sys.ninputs != 1 or sys.noutputs != 1:
        return _c_source_n(A, B, C, D, dt, form, delay, b_aw, x0, design.washout_hz)
    return _c_source(
        A, B[:, 0], C[0], float(D[0, 0]), dt, form, delay, b_aw[:, 0], x0[:, 0], design.washout_hz
    )


#: What the exported matrices mean (the JSON's ``"convention"``).
CONVENTION = (
    "u[k] = C x[k] + D y[k] is the command; the target applies u_a[k] = clip(u[k]) and "
    "x[k+1] = A x[k] + B y[k] + B_aw (u_a[k] - u[k]) (anti-windup: the estimator sees the "
    "command applied); x[0] = X0 y[0] (a steady start on the first reading); y the raw "
    "reading, u the command to apply (negative feedback included), dt in s"
)


def _steady_start(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``X0 = (I - A)⁻¹ B``: the state at rest under a constant reading (zeros if a pole is
    at ``z = 1``). With a washout the command there is 0, so the loop starts bumplessly on
    a raw reading."""
    n = A.shape[0]
    I_A = np.eye(n) - A
    if n == 0 or np.linalg.cond(I_A) > 1e12:
        return np.zeros_like(B)
    return np.linalg.solve(I_A, B)


#: Least balanced disk margin (:func:`cvib.margins`) of a loop :func:`export_controller`
#: writes: 0.3 guarantees gain factors in [0.74, 1.35] and ±17° of phase together.
MIN_DISK_MARGIN = 0.3


def _check_delay(design: LQGDesign, delay_samples) -> int | float:
    if not isinstance(design, LQGDesign):
        raise TypeError(f"design must be an LQGDesign, got {type(design).__name__}")
    own = design.delay_samples
    if delay_samples is None:  # a delay-free design is checked with one sample
        return own if own else 1
    delay = check_delay("delay_samples", delay_samples)
    if delay < own:
        raise ValueError(
            f"delay_samples = {delay:g} is below the {own:g} sample(s) of computation delay "
            f"the design was made for: export with delay_samples >= {own:g}, or redesign "
            f"with delay_samples={delay:g}"
        )
    return delay


def _timing(delay: int | float, siso: bool = True) -> str:
    call = "step(y[k])" if siso else "step_n(y[k], u) (y[k] all the readings, u all the commands)"
    if delay == 0:
        return (
            f"at each tick t[k] read y[k], call {call} and write the returned u at once, "
            "within the same tick (no computation delay)"
        )
    return (
        f"at each tick t[k] read y[k], call {call} and write the returned u "
        f"{'' if isinstance(delay, float) else 'at '}{_when(delay)} ({delay:g} sample"
        f"{'' if delay == 1 else 's'} of computation delay, as checked)"
    )


def _unsafe(design: LQGDesign, delay: int) -> str:
    """Why the loop on the design's model with `delay` samples is unsafe ("" if it is not)."""
    from .loop import implemented_plant, margins  # (loop imports lqg, as export does)

    extra = delay - design.delay_samples
    fix = (
        "redesign with delay_samples="
        f"{delay} (cvib.design_for_budget does by default) or a lower gain"
        if extra
        else "redesign with more robustness (a larger rho, a lower max_sensitivity)"
    )
    siso = design.controller.ninputs == 1 and design.controller.noutputs == 1
    if siso:
        plant = implemented_plant(design.model, delay_samples=extra)
    else:  # the delay at the actuators' inputs (cvib.loop's analysis is SISO)
        plant = with_input_delay(design.model, extra, follow_rule=True) if extra else None
    loop = design.loop_plant(plant)
    radius = _radius(loop, -design.controller)
    if radius >= 1.0:
        return (
            f"the loop on the design's model with {delay} sample(s) of computation delay is "
            f"unstable (closed-loop radius {radius:.4f}): {fix}; or, if the target writes "
            "u[k] within the tick that read y[k], export with delay_samples=0"
        )
    m = design.controller.noutputs
    if siso:
        alpha = margins(design, plant=plant, n_points=2001).disk_margin
        what = f"a disk margin of {alpha:.3f} < {MIN_DISK_MARGIN}"
    else:
        alpha = margins(design, plant=plant, n_points=2001).disk_margin  # at the inputs
        what = (
            f"a disk margin at the actuator input of {alpha:.3f} < {MIN_DISK_MARGIN}"
            if m == 1
            else f"a disk margin at the {m} actuator inputs (all varied at once) not shown "
            f"above {MIN_DISK_MARGIN}: its lower bound (cvib.loop.margins) is {alpha:.3f}"
        )
    if alpha < MIN_DISK_MARGIN:
        return (
            f"the loop on the design's model with {delay} sample(s) of computation delay has "
            f"{what} (closed-loop radius {radius:.4f}): {fix}"
        )
    return ""


class ExportedController:
    """The exported controller as a real-time target runs it: the C's step, in float64.

    The reference the compiled C is checked against, and what
    :meth:`cvib.sim.rig.Rig.run_closed_loop` runs for a design: at each tick
    :meth:`step` takes the reading ``y[k]`` and returns the command, clipped to
    ``±u_max`` if given, and updates the state with the command applied (anti-windup,
    :attr:`cvib.lqg.LQGDesign.anti_windup_input`); the first reading after
    :meth:`reset` starts the state at rest on it (``x = X0 y``).

    A single-input single-output controller (``ny = nu = 1``) steps on floats, as the C's
    ``double cvib_controller_step(double y)``; one with ``p = ny`` readings or
    ``m = nu`` commands above 1 steps on arrays, as ``cvib_controller_step_n(y, u)``:
    :meth:`step` takes the ``p`` readings of one tick and returns the ``m`` commands,
    :meth:`run` takes an ``N × p`` record and returns ``N × m``.

    Parameters
    ----------
    source : str or dict or LQGDesign
        The JSON text of ``export_controller(design, "json")``, its parsed dict, or a
        design (exported here in the modal form, unchecked, for the design's own
        computation delay).
    u_max : float or array_like, optional
        The actuators' limit in command units (> 0; the C's ``CVIB_U_MAX``), or one per
        actuator (``m`` values; the C's ``CVIB_U_MAX_EACH``). None: no clipping.
    anti_windup : bool, default True
        Feed the state the clipped command, as the C does; False runs the same
        controller with its state blind to the clip (to show what anti-windup does).

    Attributes
    ----------
    A, B, C, D, B_aw, X0 : numpy.ndarray
        The exported matrices (module docstring, :data:`CONVENTION`): ``n × n``,
        ``n × p``, ``m × n``, ``m × p``, ``n × m``, ``n × p``.
    ny, nu : int
        Readings ``p`` and commands ``m`` per tick (the C's ``CVIB_NY``, ``CVIB_NU``).
    dt : float
        Sample time, s.
    delay_samples : int
        The computation delay the export states.
    washout_hz : float or None
        The design's washout corner, Hz.
    state : numpy.ndarray
        The controller's state after the last :meth:`step`.

    Raises
    ------
    ValueError
        `source` not an export's JSON, or its matrices' shapes disagree; a non-positive
        `u_max`, or one with neither 1 nor ``m`` values.

    Examples
    --------
    >>> import numpy as np, control, cvib
    >>> plant = control.ss([[0.9, 0.2], [-0.2, 0.9]], [[0.0], [1.0]], [[1.0, 0.0]], 0, 0.01)
    >>> d = cvib.design(plant, plant.C.T @ plant.C, 1.0, plant.B @ plant.B.T, 0.1,
    ...                 delay_samples=1, washout_hz=0.5)
    >>> k = ExportedController(cvib.export_controller(d, "json"), u_max=1.0)
    >>> k.reset()
    >>> round(k.step(25_000.0), 12)  # a raw reading at rest: no command
    0.0
    >>> k.step(25_010.0)  # a step of 10 in the reading: clipped to u_max
    -1.0

    One actuator and two sensors: arrays in and out.

    >>> p2 = control.ss(plant.A, plant.B, [[1.0, 0.0], [0.0, 1.0]], 0, 0.01)
    >>> d2 = cvib.design(p2, p2.C.T @ p2.C, 1.0, p2.B @ p2.B.T, 0.1 * np.eye(2),
    ...                  delay_samples=1)
    >>> k2 = ExportedController(cvib.export_controller(d2, "json"))
    >>> k2.ny, k2.nu, k2.step([0.0, 0.0]).shape, k2.run(np.zeros((5, 2))).shape
    (2, 1, (1,), (5, 1))
    """

    def __init__(self, source, *, u_max=None, anti_windup: bool = True):
        if isinstance(source, LQGDesign):
            sys, _, b_aw = _realized(source, "modal")
            A, B, C, D = (np.asarray(x, dtype=float) for x in control.ssdata(sys))
            k = {"A": A, "B": B, "C": C, "D": D, "B_aw": b_aw, "X0": _steady_start(A, B)}
            k |= {"dt": float(sys.dt), "delay_samples": source.delay_samples}
            k["washout_hz"] = source.washout_hz
        else:
            k = json.loads(source) if isinstance(source, str) else dict(source)
        try:
            D = np.asarray(k["D"], dtype=float)
            D = D.reshape(1, 1) if D.ndim == 0 else D.reshape(D.shape[0], -1)
            m, p = D.shape
            n = len(k["A"])
            self.A = np.asarray(k["A"], dtype=float).reshape(n, n)
            self.B = np.asarray(k["B"], dtype=float).reshape(n, p)
            self.C = np.asarray(k["C"], dtype=float).reshape(m, n)
            self.D = D
            self.B_aw = np.asarray(k.get("B_aw", np.zeros((n, m))), dtype=float).reshape(n, m)
            self.X0 = np.asarray(k.get("X0", np.zeros((n, p))), dtype=float).reshape(n, p)
            self.dt = float(k["dt"])
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(
                f"source must be an export_controller JSON (A, B, C, D, dt) with matrices of "
                f"matching shapes: {exc}"
            ) from None
        for name, value in (("ny", p), ("nu", m)):
            if name in k and k[name] != value:
                raise ValueError(
                    f'source\'s "{name}" = {k[name]} does not match its D, which is '
                    f"{m} × {p} (commands × readings)"
                )
        self.ny, self.nu = p, m
        self._siso = m == 1 and p == 1
        self.delay_samples = check_delay("delay_samples", k.get("delay_samples", 0))
        self.washout_hz = k.get("washout_hz")
        self.u_max, self._limit = _check_u_max(u_max, m)
        if not isinstance(anti_windup, bool):
            raise TypeError(f"anti_windup must be a bool, got {type(anti_windup).__name__}")
        if not anti_windup:
            self.B_aw = np.zeros_like(self.B_aw)
        self.anti_windup = anti_windup
        self.reset()

    def __repr__(self) -> str:
        if self.u_max is None:
            limit = "no limit"
        elif np.ndim(self.u_max) == 0:
            limit = f"u_max {self.u_max:g}"
        else:
            limit = "u_max [" + ", ".join(f"{v:g}" for v in self.u_max) + "]"
        if self.u_max is not None and not self.anti_windup:
            limit += ", no anti-windup"
        shape = "" if self._siso else f"{self.ny} readings to {counted(self.nu, 'command')}, "
        return (
            f"ExportedController({shape}{_states(self.A.shape[0])}, dt {self.dt:g} s, "
            f"delay {self.delay_samples}, washout {self.washout_hz}, {limit})"
        )

    def reset(self) -> None:
        """Zero the state; the next :meth:`step` starts it at rest on its reading."""
        self.state = np.zeros(self.A.shape[0])
        self._started = False

    def step(self, y):
        """One tick: the command for the reading ``y`` (clipped), and the state update.

        Parameters
        ----------
        y : float or array_like
            The reading ``y[k]`` (the controller's input unit, e.g. µm); the ``ny``
            readings of the tick for a controller with several.

        Returns
        -------
        float or numpy.ndarray
            The command to apply (clipped to ``±u_max``); the ``nu`` commands as an array
            for a controller with several readings or commands.

        Raises
        ------
        ValueError
            `y` with other than ``ny`` values.
        """
        if self._siso:
            y = float(y)
            if not math.isfinite(y):
                self.reset()
                return 0.0
            if not self._started:
                self.state = self.X0[:, 0] * y
                self._started = True
            v = float(self.C[0] @ self.state + self.D[0, 0] * y)
            u = v if self.u_max is None else min(max(v, -self.u_max), self.u_max)
            self.state = self.A @ self.state + self.B[:, 0] * y + self.B_aw[:, 0] * (u - v)
            return u
        y = np.asarray(y, dtype=float).ravel()
        if y.size != self.ny:
            raise ValueError(
                f"y must hold the controller's {counted(self.ny, 'reading')} (ny, the C's "
                f"CVIB_NY) of one tick, got {y.size} value{'' if y.size == 1 else 's'}"
            )
        if not np.all(np.isfinite(y)):
            self.reset()
            return np.zeros(self.nu)
        if not self._started:
            self.state = self.X0 @ y
            self._started = True
        v = self.C @ self.state + self.D @ y
        u = v if self._limit is None else np.clip(v, -self._limit, self._limit)
        self.state = self.A @ self.state + self.B @ y + self.B_aw @ (u - v)
        return u

    def run(self, y) -> np.ndarray:
        """:meth:`step` over a record of readings from a reset state.

        Parameters
        ----------
        y : array_like
            The readings, one per tick (``N``); ``N × ny`` for a controller with several
            readings or commands (``N`` for ``ny = 1``).

        Returns
        -------
        numpy.ndarray
            The commands: ``N``; ``N × nu`` for a controller with several readings or
            commands.

        Raises
        ------
        ValueError
            `y` not ``N × ny``.
        """
        self.reset()
        if self._siso:
            y = np.asarray(y, dtype=float).ravel()
            return np.array([self.step(v) for v in y])
        y = _record(y, self.ny)
        out = np.empty((y.shape[0], self.nu))
        for i, row in enumerate(y):
            out[i] = self.step(row)
        return out


def _record(y, ny: int) -> np.ndarray:
    """Readings as ``N × ny`` (an ``N`` vector for one reading), or ValueError."""
    y = np.asarray(y, dtype=float)
    if y.ndim == 1 and ny == 1:
        y = y[:, None]
    if y.ndim != 2 or y.shape[1] != ny:
        raise ValueError(
            f"y must have shape (N, {ny}), one row of {counted(ny, 'reading')} per tick "
            f"(ny, the C's CVIB_NY), got shape {y.shape}"
        )
    return y


def _check_u_max(u_max, m: int):
    """``u_max`` as given (float or array of ``m``) and as an array of ``m`` (or None)."""
    if u_max is None:
        return None, None
    if np.ndim(u_max) == 0:
        value = check_positive("u_max", u_max)
        return value, np.full(m, value)
    limits = np.asarray(u_max, dtype=float).ravel()
    if limits.size != m:
        raise ValueError(
            f"u_max must be one limit or {m} (one per actuator, nu), got {limits.size}"
        )
    for j, v in enumerate(limits):
        check_positive(f"u_max[{j}]", v)
    if m == 1:
        return float(limits[0]), limits
    return limits, limits


# --------------------------------------------------------------------------------------
# Rounding
# --------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class RoundingEffect:
    """What rounding the exported coefficients does to the loop (:func:`rounding_effect`).

    Attributes
    ----------
    realization : str
        The form whose coefficients were rounded (``"modal"``, ``"schur"``,
        ``"companion"``, ``"design"``).
    dtype : str
        The precision rounded to (``"float32"``, ``"float16"``).
    f_hz : numpy.ndarray
        Frequencies, Hz, 0 to Nyquist.
    sensitivity : numpy.ndarray
        ``S = 1 / (1 + P C)`` of the design, complex (float64 controller); NaN if that
        loop is unstable (no steady state). With ``p`` sensors or ``m`` actuators: the
        output sensitivity ``S_o = (I + P C)⁻¹`` (at the sensors, ``n_f × p × p``).
    sensitivity_rounded : numpy.ndarray
        The same with the rounded coefficients (NaN if the rounded loop is unstable).
    max_change_db : float
        ``max_f |20 log10 |S_rounded| − 20 log10 |S||`` in dB (inf if the rounded loop
        is unstable: no threshold passes it; NaN if the float64 loop already is). MIMO:
        the largest change of any principal gain (singular value) of ``S_o`` or of
        ``S_i``, which is the SISO number for ``m = p = 1``.
    peak, peak_rounded : float
        ``max |S|`` before and after (NaN for an unstable loop); MIMO: ``max_f σ̄(S_o)``.
    closed_loop_radius, closed_loop_radius_rounded : float
        Largest closed-loop pole magnitude before and after (``< 1``: stable).
    sensitivity_input, sensitivity_input_rounded : numpy.ndarray
        The input sensitivity ``S_i = (I + C P)⁻¹`` (at the actuators, ``n_f × m × m``;
        for one actuator the loop broken there is SISO and this is ``n_f``); for a SISO
        design the same as ``sensitivity``, ``sensitivity_rounded``.
    peak_input, peak_input_rounded : float
        ``max_f σ̄(S_i)`` before and after (``peak``, ``peak_rounded`` for a SISO design).
    """

    realization: str
    dtype: str
    f_hz: np.ndarray = field(repr=False)
    sensitivity: np.ndarray = field(repr=False)
    sensitivity_rounded: np.ndarray = field(repr=False)
    max_change_db: float
    peak: float
    peak_rounded: float
    closed_loop_radius: float
    closed_loop_radius_rounded: float
    sensitivity_input: np.ndarray | None = field(default=None, repr=False)
    sensitivity_input_rounded: np.ndarray | None = field(default=None, repr=False)
    peak_input: float = math.nan
    peak_input_rounded: float = math.nan

    @property
    def stable(self) -> bool:
        """Whether the loop with the rounded controller is stable."""
        return bool(self.closed_loop_radius_rounded < 1.0)


def rounding_effect(
    design: LQGDesign,
    *,
    realization: str = "modal",
    dtype: str = "float32",
    n_points: int = 2001,
) -> RoundingEffect:
    """How much ``|S|`` moves when the exported controller's coefficients are rounded.

    The controller of :func:`controller_realization` has its ``A, B, C, D`` rounded to
    `dtype` (the coefficients a float32 target stores; its arithmetic is not modelled)
    and is closed around the design's plant (float64). Compared: ``|S|`` on a grid from 0
    to Nyquist and the closed-loop poles.

    Parameters
    ----------
    design : LQGDesign
        The design, any number of sensors and actuators (``|S|`` then means the
        principal gains of the output and input sensitivities, :class:`RoundingEffect`).
    realization : {"modal", "companion", "design"}, default "modal"
        The state basis whose coefficients are rounded (``"companion"``: SISO only).
    dtype : {"float32", "float16"}, default "float32"
        Precision of the stored coefficients.
    n_points : int, default 2001
        Frequencies on the grid.

    Returns
    -------
    RoundingEffect

    Raises
    ------
    ValueError
        An unknown `realization` or `dtype`; ``"companion"`` for a MIMO design.

    Examples
    --------
    >>> import numpy as np, control, cvib
    >>> from cvib.export import rounding_effect
    >>> plant = control.ss([[0.9, 0.2], [-0.2, 0.9]], [[0.0], [1.0]], [[1.0, 0.0]], 0, 0.01)
    >>> d = cvib.design(plant, plant.C.T @ plant.C, 1.0, plant.B @ plant.B.T, 0.1)
    >>> r = rounding_effect(d)
    >>> r.stable, bool(r.max_change_db < 1e-4)
    (True, True)

    Two sensors, one actuator: ``S_o`` is 2 × 2, ``S_i`` a scalar per frequency.

    >>> p2 = control.ss(plant.A, plant.B, np.eye(2), 0, 0.01)
    >>> d2 = cvib.design(p2, p2.C.T @ p2.C, 1.0, p2.B @ p2.B.T, 0.1 * np.eye(2))
    >>> r2 = rounding_effect(d2, n_points=101)
    >>> r2.sensitivity.shape, r2.sensitivity_input.shape, bool(r2.max_change_db < 1e-4)
    ((101, 2, 2), (101,), True)
    """
    dtype = check_choice("dtype", dtype, ("float32", "float16"))
    n_points = check_integer("n_points", n_points, minimum=16)
    sys, form = controller_realization(design, realization)
    plant = design.loop_plant()  # behind the computation delay the design was made for
    mats = [np.asarray(x, dtype=float) for x in control.ssdata(sys)]
    rounded = control.ss(*[m.astype(dtype).astype(float) for m in mats], sys.dt)
    exact = control.ss(*mats, sys.dt)
    f = np.linspace(0.0, 0.5 / float(sys.dt), n_points)
    if sys.ninputs != 1 or sys.noutputs != 1:
        return _rounding_effect_mimo(plant, exact, rounded, f, form, dtype)
    p = frequency_response(plant, f)
    with np.errstate(all="ignore"):
        s = 1.0 / (1.0 - p * frequency_response(exact, f))
        s_r = 1.0 / (1.0 - p * frequency_response(rounded, f))
    radius = _radius(plant, exact)
    radius_r = _radius(plant, rounded)
    with np.errstate(divide="ignore", invalid="ignore"):
        change = np.abs(20 * np.log10(np.abs(s_r)) - 20 * np.log10(np.abs(s)))
    finite = np.isfinite(change)
    max_change = float(np.max(change[finite])) if np.any(finite) else math.inf
    # |S| only of a loop that settles (cvib.loop's rule)
    if radius_r >= 1.0:
        max_change = math.inf
        s_r = np.full_like(s_r, complex(math.nan, math.nan))
    if radius >= 1.0:
        max_change = math.nan
        s = np.full_like(s, complex(math.nan, math.nan))
    return RoundingEffect(
        realization=form,
        dtype=dtype,
        f_hz=f,
        sensitivity=s,
        sensitivity_rounded=s_r,
        max_change_db=max_change,
        peak=float(np.nanmax(np.abs(s))) if radius < 1.0 else math.nan,
        peak_rounded=float(np.nanmax(np.abs(s_r))) if radius_r < 1.0 else math.nan,
        closed_loop_radius=radius,
        closed_loop_radius_rounded=radius_r,
        sensitivity_input=s,
        sensitivity_input_rounded=s_r,
        peak_input=float(np.nanmax(np.abs(s))) if radius < 1.0 else math.nan,
        peak_input_rounded=float(np.nanmax(np.abs(s_r))) if radius_r < 1.0 else math.nan,
    )


def _sensitivities(plant: control.StateSpace, k: control.StateSpace, f: np.ndarray):
    """Output and input sensitivities ``(I - P k)⁻¹`` (``n_f × p × p``) and ``(I - k P)⁻¹``
    (``n_f × m × m``) of the loop ``u = k y``, from the closed loop's state space."""
    dt = float(plant.dt)
    out = []
    for first, second, size in ((k, plant, plant.noutputs), (plant, k, plant.ninputs)):
        eye = control.ss([], [], [], np.eye(size), dt)
        loop = control.feedback(eye, control.series(first, second), sign=1)
        out.append(np.asarray(frequency_response(loop, f)).reshape(len(f), size, size))
    return out


def _rounding_effect_mimo(plant, exact, rounded, f, form, dtype) -> RoundingEffect:
    """:func:`rounding_effect` for several sensors or actuators: principal gains."""
    radius, radius_r = _radius(plant, exact), _radius(plant, rounded)
    s_o, s_i = _sensitivities(plant, exact, f)
    r_o, r_i = _sensitivities(plant, rounded, f)
    with np.errstate(divide="ignore", invalid="ignore"):
        change = np.concatenate(
            [
                np.abs(
                    20 * np.log10(np.linalg.svd(b, compute_uv=False))
                    - 20 * np.log10(np.linalg.svd(a, compute_uv=False))
                ).ravel()
                for a, b in ((s_o, r_o), (s_i, r_i))
            ]
        )
    finite = np.isfinite(change)
    max_change = float(np.max(change[finite])) if np.any(finite) else math.inf

    def peak(h, rho):
        return float(np.max(np.linalg.norm(h, ord=2, axis=(1, 2)))) if rho < 1.0 else math.nan

    peaks = [peak(s_o, radius), peak(r_o, radius_r), peak(s_i, radius), peak(r_i, radius_r)]
    nan = complex(math.nan, math.nan)
    if radius_r >= 1.0:
        max_change = math.inf
        r_o, r_i = np.full_like(r_o, nan), np.full_like(r_i, nan)
    if radius >= 1.0:
        max_change = math.nan
        s_o, s_i = np.full_like(s_o, nan), np.full_like(s_i, nan)
    one = s_i.shape[1] == 1  # one actuator: the loop broken at its input is SISO
    return RoundingEffect(
        realization=form,
        dtype=dtype,
        f_hz=f,
        sensitivity=s_o,
        sensitivity_rounded=r_o,
        max_change_db=max_change,
        peak=peaks[0],
        peak_rounded=peaks[1],
        closed_loop_radius=radius,
        closed_loop_radius_rounded=radius_r,
        sensitivity_input=s_i[:, 0, 0] if one else s_i,
        sensitivity_input_rounded=r_i[:, 0, 0] if one else r_i,
        peak_input=peaks[2],
        peak_input_rounded=peaks[3],
    )


def _radius(plant: control.StateSpace, k: control.StateSpace) -> float:
    """Largest closed-loop pole magnitude of ``plant`` with ``u = k y``."""
    loop = control.feedback(plant, k, sign=1)
    A = np.asarray(loop.A, dtype=float)
    return float(np.max(np.abs(np.linalg.eigvals(A)))) if A.size else 0.0
