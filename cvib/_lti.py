r"""The one LTI layer of cvib: system checks, frequency response in Hz, fast simulation.

Every module that takes a linear system goes through these functions:

- :func:`check_system` — one checker: a ``control.StateSpace`` (a ``TransferFunction`` is
  converted), continuous or discrete as required, never with an unspecified sample time
  (``dt=True``), single-input single-output where required; errors name the argument.
- :func:`frequency_response` — ``G(e^{j 2π f dt})`` or ``G(j 2π f)`` with ``f`` in Hz.
- :func:`state_trajectory` and :func:`simulate` — the discrete recursion
  ``x[k+1] = A x[k] + B u[k]`` without a Python loop over the samples (a blocked recursion,
  see :func:`state_trajectory`), exact to rounding.
- :func:`observability_rows` — ``C A^k`` for ``k = 0 … N-1``, the free responses that fit an
  initial state by least squares.
- computation delays: :func:`with_input_delay` (a whole or fractional number of samples at
  a plant's inputs, exact for a zero-order-held command), :func:`zoh_to_continuous` (the
  continuous model a ZOH model samples), :func:`delay_in_samples` (a delay in s as samples),
  :func:`check_delay`, :func:`set_delay_rule` (how a built plant takes more delay) and
  :func:`sampled_average` (a continuous plant read by an averaging sensor, each input
  with its own delay: the virtual rig's sampled chain).

Examples
--------
>>> import numpy as np, control
>>> from cvib import _lti
>>> sys = _lti.check_system("sys", control.tf([1.0], [1.0, -0.5], 0.01))
>>> y = _lti.simulate(sys, np.ones(200))
>>> round(float(y[-1, 0]), 6)  # the DC gain 1 / (1 - 0.5)
2.0
"""

from __future__ import annotations

import math
import numbers
import warnings

import control
import numpy as np
import scipy.linalg

from ._validate import check_integer, check_positive, counted

__all__ = [
    "check_delay",
    "check_system",
    "delay_in_samples",
    "frequency_response",
    "observability_rows",
    "sampled_average",
    "set_delay_rule",
    "simulate",
    "state_trajectory",
    "with_input_delay",
    "zoh_to_continuous",
]

#: Samples per block of the blocked state recursion (:func:`state_trajectory`). A choice of
#: speed only: the Python loop runs over ``N / BLOCK`` block boundaries (recursively), the
#: vectorised part costs ``O(N · BLOCK · n · m)``.
BLOCK = 32

#: Largest number of entries of the in-block convolution tensor ``(L + 1, L, n, m)``; the
#: block length ``L`` shrinks below :data:`BLOCK` for systems with many states and inputs.
_MAX_TENSOR = 2**21


# --------------------------------------------------------------------------- checks
def check_system(
    name: str, sys: object, *, discrete: bool | None = None, siso: bool = False
) -> control.StateSpace:
    """Check an LTI system argument and return it as a ``control.StateSpace``.

    Parameters
    ----------
    name : str
        The argument's name, used in the error messages.
    sys : control.StateSpace or control.TransferFunction
        The system; a transfer function is converted with :func:`control.ss`.
    discrete : bool, optional
        ``True``: the system must be discrete (sample time ``dt`` > 0, in s); ``False``: it
        must be continuous (``dt`` = 0); ``None`` (default): either. A static gain without
        a time base (python-control gives it ``dt=None``) passes in every case.
    siso : bool, default False
        Require one input and one output.

    Returns
    -------
    control.StateSpace

    Raises
    ------
    TypeError
        If ``sys`` is not a ``StateSpace`` or ``TransferFunction``.
    ValueError
        If the sample time is unspecified (``dt=True``, or ``dt=None`` for a system with
        states), the time base is not the one required, the system is not SISO when
        ``siso=True``, or a matrix is not finite.

    Examples
    --------
    >>> import control
    >>> from cvib._lti import check_system
    >>> check_system("plant", control.tf([1.0], [1.0, 0.5], 0.005), discrete=True).dt
    0.005
    >>> check_system("plant", control.tf([1.0], [1.0, 0.5], True))
    Traceback (most recent call last):
    ...
    ValueError: plant has an unspecified sample time (dt=True): give it in s, e.g. \
control.ss(A, B, C, D, 0.005), or dt=0 for a continuous system
    """
    if discrete not in (None, True, False):
        raise TypeError(f"discrete must be None, True or False, got {discrete!r}")
    if isinstance(sys, control.TransferFunction):
        sys = control.ss(sys)
    if not isinstance(sys, control.StateSpace):
        raise TypeError(
            f"{name} must be a control.StateSpace or control.TransferFunction, "
            f"got {type(sys).__name__}"
        )
    dt = sys.dt
    if dt is True or (dt is None and sys.nstates > 0):
        raise ValueError(
            f"{name} has an unspecified sample time (dt={dt!r}): give it in s, e.g. "
            "control.ss(A, B, C, D, 0.005), or dt=0 for a continuous system"
        )
    if dt is not None:
        if discrete is True and not dt > 0:
            raise ValueError(
                f"{name} must be a discrete-time system (dt > 0 s), got a continuous one: "
                f"discretise it first, e.g. control.c2d({name}, dt) or "
                "CantileverBeam.discrete(fs)"
            )
        if discrete is False and dt != 0:
            raise ValueError(
                f"{name} must be a continuous-time system (dt = 0), got dt = {dt:g} s"
            )
    if siso and (sys.ninputs != 1 or sys.noutputs != 1):
        raise ValueError(
            f"{name} must be single-input single-output, got {counted(sys.ninputs, 'input')} "
            f"and {counted(sys.noutputs, 'output')}: {_channel_hint(name, sys)}"
        )
    if not all(np.all(np.isfinite(np.asarray(m, dtype=float))) for m in control.ssdata(sys)):
        raise ValueError(f"{name} has non-finite entries in its (A, B, C, D) matrices")
    return sys


def _channel_hint(name: str, sys) -> str:
    """How to select one channel of ``sys`` (indexing is ``[outputs, inputs]``)."""
    if sys.ninputs == 1:
        return f"select one sensor (output), e.g. {name}[0, :] or {name}[{sys.noutputs - 1}, :]"
    if sys.noutputs == 1:
        return f"select one actuator (input), e.g. {name}[:, 0] or {name}[:, {sys.ninputs - 1}]"
    return f"select one channel, {name}[i, j] for output i and input j, e.g. {name}[0, 1]"


def _is_discrete(sys: control.StateSpace) -> bool:
    """Whether a checked system is discrete (``dt`` > 0); static gains without a time base
    count as continuous."""
    return sys.dt is not None and sys.dt > 0


def _nyquist(sys: control.StateSpace) -> float:
    """Nyquist frequency ``1 / (2 dt)`` in Hz of a discrete system."""
    return 0.5 / float(sys.dt)


# --------------------------------------------------------------------------- frequency
def _evaluate(sys: control.StateSpace, points: np.ndarray) -> np.ndarray:
    """Transfer matrix ``C (x I − A)⁻¹ B + D`` at complex ``points`` x, shape ``(k, p, m)``.

    One batched LU solve (in the system's own basis: a similarity transformation to Schur
    or Hessenberg form, though cheaper per point, was found to cost up to 10⁴ × the
    rounding error on lightly damped, fast-sampled models). ``points`` are
    ``z = e^{j ω dt}`` for a discrete system and ``s = j ω`` for a continuous one (the
    caller chooses). At a point on an eigenvalue the value is infinite.
    """
    A, B, C, D = (np.asarray(m, dtype=float) for m in control.ssdata(sys))
    x = np.atleast_1d(np.asarray(points, dtype=complex)).ravel()
    if A.shape[0] == 0:
        return np.broadcast_to(D.astype(complex), (x.size, *D.shape)).copy()
    eye = np.eye(A.shape[0])
    try:
        X = np.linalg.solve(x[:, None, None] * eye - A, np.broadcast_to(B, (x.size, *B.shape)))
    except np.linalg.LinAlgError:  # a point on a pole (an undamped mode): G is infinite there
        X = np.empty((x.size, *B.shape), dtype=complex)
        for k, xk in enumerate(x):
            try:
                X[k] = np.linalg.solve(xk * eye - A, B)
            except np.linalg.LinAlgError:
                X[k] = np.inf
    return C @ X + D


def frequency_response(sys: object, f_hz: object) -> np.ndarray:
    """Complex frequency response at frequencies ``f_hz`` in Hz.

    ``G(e^{j 2π f dt})`` for a discrete system (sample time ``dt`` in s), ``G(j 2π f)`` for a
    continuous one, with ``G(x) = C (x I − A)⁻¹ B + D`` evaluated by one batched solve (no
    transfer-function polynomials, so lightly damped high-order models keep their accuracy).

    Parameters
    ----------
    sys : control.StateSpace or control.TransferFunction
        The system, continuous or discrete (see :func:`check_system`).
    f_hz : float or array_like
        Frequencies in Hz, finite and ``>= 0``; for a discrete system at most the Nyquist
        frequency ``1 / (2 dt)``.

    Returns
    -------
    numpy.ndarray of complex
        SISO: the shape of ``f_hz`` (a complex scalar for a scalar). MIMO: shape ``(k, p, m)``
        with ``k`` the number of frequencies, ``p`` outputs, ``m`` inputs. Units: the
        system's output per input (e.g. µm/V). At a pole on the evaluation contour (an
        undamped mode exactly at ``f``) the value is infinite.

    Raises
    ------
    ValueError
        If a frequency is negative, not finite, or above the Nyquist frequency.

    Examples
    --------
    >>> import numpy as np, control
    >>> from cvib._lti import frequency_response
    >>> g = control.tf([1.0], [1.0, 2 * np.pi * 10.0])  # first-order low-pass, 10 Hz corner
    >>> round(float(abs(frequency_response(g, 10.0)) * 2 * np.pi * 10.0), 6)
    0.707107
    >>> g = control.ss([[0.5]], [[1.0]], [[1.0]], 0, 0.01)  # 1 / (z - 0.5), dt = 10 ms
    >>> np.round(frequency_response(g, [0.0, 50.0]).real, 4)  # z = 1 and z = -1
    array([ 2.    , -0.6667])
    """
    sys = check_system("sys", sys)
    f = np.asarray(f_hz, dtype=float)
    if not np.all(np.isfinite(f)) or np.any(f < 0):
        raise ValueError("f_hz must hold finite frequencies >= 0 Hz")
    w = 2 * np.pi * f.ravel()
    if _is_discrete(sys):
        nyquist = _nyquist(sys)
        if np.any(f > nyquist * (1 + 1e-9)):
            raise ValueError(
                f"f_hz must not exceed the Nyquist frequency {nyquist:g} Hz of the system, "
                f"got {float(np.max(f)):g} Hz"
            )
        H = _evaluate(sys, np.exp(1j * w * float(sys.dt)))
    else:
        H = _evaluate(sys, 1j * w)
    if sys.ninputs == 1 and sys.noutputs == 1:
        return H[:, 0, 0].reshape(f.shape)[()]  # [()]: a scalar for a scalar f_hz
    return H


# --------------------------------------------------------------------------- time domain
def _as_matrix(name: str, value: object, shape: tuple[int | None, int | None]) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    if a.ndim != 2 or any(s is not None and s != t for s, t in zip(shape, a.shape, strict=True)):
        want = " × ".join("any" if s is None else str(s) for s in shape)
        raise ValueError(f"{name} must be a 2-D array of shape {want}, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite")
    return a


def _as_input(u: object, m: int) -> np.ndarray:
    """Input record as shape (N, m); a 1-D array is one input channel."""
    a = np.asarray(u, dtype=float)
    if a.ndim == 1 and m == 1:
        a = a[:, None]
    if a.ndim != 2 or a.shape[1] != m:
        hint = "(N,) or (N, 1)" if m == 1 else f"(N, {m})"
        raise ValueError(
            f"u must have shape {hint} for {counted(m, 'input')}, got shape {a.shape}"
        )
    if not np.all(np.isfinite(a)):
        raise ValueError("u must be finite")
    return a


def _powers(A: np.ndarray, count: int) -> np.ndarray:
    """``A⁰, A¹, …, A^(count-1)``, shape ``(count, n, n)``, by repeated doubling."""
    n = A.shape[0]
    out = np.empty((max(count, 1), n, n))
    out[0] = np.eye(n)
    have, step = 1, A
    while have < count:
        take = min(have, count - have)
        out[have : have + take] = out[:take] @ step  # A^(have + j) = A^j A^have
        have += take
        step = step @ step if have < count else step
    return out[:count]


def _recursion(A: np.ndarray, B: np.ndarray, u: np.ndarray, x0: np.ndarray) -> np.ndarray:
    """States ``x[0..N-1]`` of ``x[k+1] = A x[k] + B u[k]`` from ``x0``, shape ``(N, n)``.

    Within a block of ``L`` samples, ``x[bL + r] = A^r x[bL] + Σ_{q<r} A^(r-1-q) B u[bL+q]``
    (one tensor contraction for all blocks). The block-boundary states obey the same kind
    of recursion, ``x[(b+1)L] = A^L x[bL] + w[b]``, which is solved by this function again:
    the Python loop is over ``L`` samples per level and ``log_L N`` levels.
    """
    N, n = u.shape[0], A.shape[0]
    m = u.shape[1]
    if N == 0 or n == 0:
        return np.zeros((N, n))
    L = int(max(2, min(BLOCK, np.sqrt(_MAX_TENSOR / (n * max(m, 1))))))
    if N <= L:  # short record: the plain recursion
        X = np.empty((N, n))
        x = x0
        for k in range(N):
            X[k] = x
            x = A @ x + B @ u[k]
        return X
    nb = -(-N // L)
    up = np.zeros((nb * L, m))
    up[:N] = u
    up = up.reshape(nb, L, m)
    F = _powers(A, L + 1)  # (L+1, n, n)
    G = F[:L] @ B  # (L, n, m): A^j B
    lag = np.arange(L + 1)[:, None] - 1 - np.arange(L)[None, :]  # r - 1 - q
    T = np.where((lag >= 0)[:, :, None, None], G[np.clip(lag, 0, L - 1)], 0.0)  # (L+1,L,n,m)
    Xin = np.tensordot(up, T, axes=([1, 2], [1, 3]))  # (nb, L+1, n): forced part per block
    xb = _recursion(F[L], np.eye(n), Xin[:, L], x0)  # (nb, n): x[bL]
    free = xb @ F[:L].transpose(2, 0, 1).reshape(n, L * n)  # (nb, L n): A^r x[bL]
    X = free.reshape(nb, L, n) + Xin[:, :L]
    return X.reshape(nb * L, n)[:N]


def state_trajectory(A: object, B: object, u: object, x0: object = None) -> np.ndarray:
    """States ``x[0], …, x[N-1]`` of ``x[k+1] = A x[k] + B u[k]``, without a per-sample loop.

    The recursion is evaluated in blocks of :data:`BLOCK` samples: inside a block every
    state is the free response of the block's first state plus a convolution of the
    block's inputs with ``A^j B`` (one tensor contraction for all blocks at once); the
    block-boundary states follow the recursion ``x[(b+1)L] = A^L x[bL] + w[b]``, solved the
    same way, so Python touches only ``L log_L N`` samples. The result agrees with the plain
    loop to rounding (the same products, grouped differently); for a stable ``A`` the
    relative difference is of the order of ``1e-15 · L · ‖A‖`` per block.

    Parameters
    ----------
    A : array_like, shape (n, n)
        State matrix (discrete, dimensionless).
    B : array_like, shape (n, m)
        Input matrix (state units per input unit).
    u : array_like, shape (N,) or (N, m)
        Input samples ``u[0..N-1]`` (a 1-D array for a single input).
    x0 : array_like, shape (n,), optional
        Initial state ``x[0]``; default zero.

    Returns
    -------
    numpy.ndarray, shape (N, n)
        ``X[k] = x[k]``: the state *before* input ``u[k]`` acts (``X[0] = x0``).

    Raises
    ------
    ValueError
        If the shapes do not agree or an argument is not finite.

    Examples
    --------
    >>> import numpy as np
    >>> from cvib._lti import state_trajectory
    >>> X = state_trajectory([[0.5]], [[1.0]], np.ones(5), x0=[2.0])
    >>> X[:, 0]
    array([2., 2., 2., 2., 2.])
    """
    A = _as_matrix("A", A, (None, None))
    n = A.shape[0]
    if A.shape[1] != n:
        raise ValueError(f"A must be square, got shape {A.shape}")
    B = _as_matrix("B", B, (n, None))
    u2 = _as_input(u, B.shape[1])
    if x0 is None:
        x0 = np.zeros(n)
    else:
        x0 = np.asarray(x0, dtype=float)
        if x0.shape != (n,) or not np.all(np.isfinite(x0)):
            raise ValueError(f"x0 must be a finite vector of {n} states, got shape {x0.shape}")
    return _recursion(A, B, u2, x0)


def simulate(sys: object, u: object, *, x0: object = None) -> np.ndarray:
    """Output of a discrete LTI system driven by ``u``: ``y[k] = C x[k] + D u[k]``.

    The states come from :func:`state_trajectory` (no per-sample Python loop), so a record
    of 10⁶ samples takes tens of milliseconds. The same numbers as
    :func:`control.forced_response` on a discrete system, to rounding.

    Parameters
    ----------
    sys : control.StateSpace or control.TransferFunction
        Discrete system (``dt`` > 0, in s), ``m`` inputs, ``p`` outputs, ``n >= 0`` states
        (``n = 0``: a static gain ``y = D u``).
    u : array_like, shape (N,) or (N, m)
        Input samples, one row per sample time ``k dt``, in the system's input units
        (e.g. V before the ×30 amplifier).
    x0 : array_like, shape (n,), optional
        Initial state; default zero.

    Returns
    -------
    numpy.ndarray, shape (N, p)
        Output samples in the system's output units (e.g. µm).

    Examples
    --------
    >>> import numpy as np, control
    >>> from cvib._lti import simulate
    >>> sys = control.ss([[0.0, 1.0], [-0.5, 1.0]], [[0.0], [1.0]], [[1.0, 0.0]], 0, 0.01)
    >>> u = np.sin(0.3 * np.arange(1000))
    >>> y_ref = control.forced_response(sys, U=u).outputs
    >>> bool(np.allclose(simulate(sys, u)[:, 0], y_ref, rtol=1e-12, atol=1e-12))
    True
    """
    sys = check_system("sys", sys, discrete=True)
    A, B, C, D = (np.asarray(m, dtype=float) for m in control.ssdata(sys))
    u2 = _as_input(u, B.shape[1] if B.size else sys.ninputs)
    n = A.shape[0]
    if n == 0:
        return u2 @ D.reshape(sys.noutputs, sys.ninputs).T
    X = state_trajectory(A, B, u2, x0)
    return X @ C.T + u2 @ D.T


def observability_rows(A: object, C: object, N: int) -> np.ndarray:
    """The free responses ``C A^k``, ``k = 0 … N-1``, shape ``(N, p, n)``.

    Row block ``k`` maps an initial state to the output at sample ``k`` when the input is
    zero, so ``observability_rows(A, C, N).reshape(N * p, n)`` is the matrix of the least
    squares problem that fits an initial state to a record (``y - y_forced = O x0``).
    Computed by blocks of powers (``C A^r`` for ``r < L`` times ``A^(bL)``), not by ``N``
    matrix products in a loop.

    Parameters
    ----------
    A : array_like, shape (n, n)
        Discrete state matrix.
    C : array_like, shape (p, n)
        Output matrix.
    N : int
        Number of samples, ``>= 0``.

    Returns
    -------
    numpy.ndarray, shape (N, p, n)

    Examples
    --------
    >>> import numpy as np
    >>> from cvib._lti import observability_rows
    >>> observability_rows([[0.5]], [[2.0]], 4)[:, 0, 0]
    array([2.  , 1.  , 0.5 , 0.25])
    """
    A = _as_matrix("A", A, (None, None))
    n = A.shape[0]
    if A.shape[1] != n:
        raise ValueError(f"A must be square, got shape {A.shape}")
    C = _as_matrix("C", C, (None, n))
    if isinstance(N, bool) or not isinstance(N, int | np.integer) or N < 0:
        raise ValueError(f"N must be an integer >= 0, got {N!r}")
    N = int(N)
    L = max(1, min(BLOCK, N))
    nb = -(-N // L) if N else 0
    CF = C @ _powers(A, L)  # (L, p, n): C A^r
    ALb = _powers(_powers(A, L + 1)[L], nb)  # (nb, n, n): A^(bL)
    out = np.einsum("rpi,bij->brpj", CF, ALb).reshape(nb * L, C.shape[0], n)
    return out[:N]


def _check_discrete(name: str, sys, *, siso: bool = False) -> control.StateSpace:
    """:func:`cvib._lti.check_system` for a discrete system with at least one state."""
    sys = check_system(name, sys, discrete=True, siso=siso)
    if sys.nstates < 1:
        raise ValueError(f"{name} must have at least one state, got a static gain")
    return sys


def _connect(blocks, feed, inputs, outputs, dt) -> control.StateSpace:
    """Blocks closed by a static interconnection, as :func:`control.connect` does.

    The blocks are appended (:func:`control.append`; state: theirs, in order) and closed by
    :func:`control.feedback` with the static positive feedback ``feed``: block inputs
    ``u_b = e + feed y_b``. Returned: the map from the external inputs ``e[inputs]`` to
    ``outputs @ y_b``. (``control.interconnect`` resolves algebraic loops by iteration and
    fails on a biproper controller with a biproper plant; ``feedback`` solves them.)
    """
    sys = control.append(*blocks)
    closed = control.feedback(sys, control.ss([], [], [], feed), sign=1)
    A, B, C, D = (np.asarray(x, dtype=float) for x in control.ssdata(closed))
    outputs = np.asarray(outputs, dtype=float)
    return control.ss(A, B[:, inputs], outputs @ C, outputs @ D[:, inputs], dt)


# --------------------------------------------------------------------------- delays
#: Delays within this many samples of a whole number are that whole number
#: (:func:`check_delay`, :func:`delay_in_samples`): 1e-9 of a 5 ms sample is 5 fs.
_WHOLE_TOL = 1e-9


def check_delay(name: str, value: object) -> int | float:
    """A computation delay in samples: an ``int`` if it is whole, else a ``float``.

    Parameters
    ----------
    name : str
        The argument's name, used in the error messages.
    value : int or float
        The delay in samples, finite and ``>= 0``. A whole number (``1``, ``1.0``, or a
        float within ``1e-9`` of one) is returned as an ``int``, so it takes the exact
        shift-register path of :func:`with_input_delay`.

    Returns
    -------
    int or float

    Raises
    ------
    TypeError
        If `value` is not a real number (a bool is not).
    ValueError
        If it is negative, NaN or infinite.

    Examples
    --------
    >>> from cvib._lti import check_delay
    >>> check_delay("delay_samples", 2.0), check_delay("delay_samples", 0.6)
    (2, 0.6)
    >>> check_delay("delay_samples", -1)
    Traceback (most recent call last):
    ...
    ValueError: delay_samples must be >= 0, got -1
    """
    if isinstance(value, numbers.Integral) and not isinstance(value, bool):
        return check_integer(name, value, minimum=0)
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(
            f"{name} must be a number of samples (int or float), got {type(value).__name__}"
        )
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number of samples >= 0, got {value}")
    if value < 0:
        raise ValueError(f"{name} must be >= 0, got {value:g}")
    whole = round(value)
    if abs(value - whole) <= _WHOLE_TOL * max(1.0, value):
        return int(whole)
    return value


def delay_in_samples(delay_s: float, dt: float) -> int | float:
    """A computation delay given in seconds, in samples of ``dt``: ``delay_s / dt``.

    The number every ``delay_samples=`` argument of cvib takes (:func:`cvib.lqg.design`,
    :func:`cvib.loop.implemented_plant`, :func:`cvib.loop.implementation_effect`,
    :func:`cvib.budgets.design_for_budget`), whole or fractional. A whole number of samples
    (to ``1e-9`` of a sample) is returned as an ``int``, so the design is the one an integer
    delay gives; otherwise a float, rounded to ``1e-12`` of a sample.

    Parameters
    ----------
    delay_s : float
        The delay in s, finite and ``>= 0``: the time from the sensor's sample ``t_k`` to
        the moment the command computed from it reaches the amplifier.
    dt : float
        The controller's sample time in s (> 0).

    Returns
    -------
    int or float
        Samples, ``>= 0``.

    Raises
    ------
    ValueError
        If `delay_s` is negative or not finite, or `dt` is not > 0.

    Examples
    --------
    The computation takes 3 ms at 200 Hz:

    >>> import cvib
    >>> cvib.loop.delay_in_samples(0.003, 1 / 200)
    0.6
    >>> cvib.loop.delay_in_samples(0.005, 1 / 200)  # a whole sample: the integer path
    1
    """
    delay_s = check_positive("delay_s", delay_s, strict=False)
    dt = check_positive("dt", dt)
    samples = check_delay("delay_s / dt", delay_s / dt)
    return samples if isinstance(samples, int) else round(samples, 12)


def _scale(A: np.ndarray, B: np.ndarray) -> float:
    """A factor for ``B`` that balances ``[[A, s B], [0, 0]]`` (a similarity: exact)."""
    nb = float(np.linalg.norm(B, 1))
    return float(max(np.linalg.norm(A, 1), 1.0) / nb) if nb > 0 else 1.0


def zoh_to_continuous(plant: object) -> control.StateSpace:
    """The continuous system whose zero-order-hold sampling is the discrete ``plant``.

    The ZOH model is ``[[A_d, B_d], [0, I]] = expm([[A_c, B_c], [0, 0]] dt)``, so the
    continuous model is the principal matrix logarithm (:func:`scipy.linalg.logm`) of the
    augmented matrix, divided by ``dt``; ``C`` and ``D`` are unchanged. The principal
    branch puts every mode below the Nyquist frequency (``|Im λ| < π / dt``): the one
    continuous system with this ZOH model whose modes the sampling does not fold. It is
    what a fractional computation delay of an identified model needs
    (:func:`with_input_delay`): the response between the samples.

    Parameters
    ----------
    plant : control.StateSpace or control.TransferFunction
        Discrete system (``dt`` > 0 s) with at least one state.

    Returns
    -------
    control.StateSpace
        Continuous (``dt = 0``), the same states, inputs and outputs.

    Raises
    ------
    ValueError
        If a pole of `plant` is at ``z = 0`` or on the negative real axis (a real mode at
        the Nyquist frequency): no real continuous system samples to it, so no fractional
        delay can be derived from it. Use a whole number of samples, or build the delayed
        plant from its continuous model (``with_input_delay(continuous, delay, dt=dt)``).

    Examples
    --------
    >>> import numpy as np, control
    >>> from cvib._lti import zoh_to_continuous
    >>> cont = control.ss([[0.0, 1.0], [-400.0, -2.0]], [[0.0], [1.0]], [[1.0, 0.0]], 0)
    >>> back = zoh_to_continuous(control.c2d(cont, 0.005))
    >>> bool(np.allclose(back.A, cont.A, rtol=1e-9, atol=1e-9)), back.dt
    (True, 0)
    """
    plant = _check_discrete("plant", plant)
    A, B, C, D = (np.asarray(x, dtype=float) for x in control.ssdata(plant))
    n, m = B.shape
    dt = float(plant.dt)
    poles = np.linalg.eigvals(A)
    tiny = np.sqrt(np.finfo(float).eps) * max(1.0, float(np.max(np.abs(poles))))
    bad = [p for p in poles if abs(p) <= tiny or (p.imag == 0.0 and p.real < 0.0)]
    hint = (
        "no continuous system samples to it (ZOH), so a fractional computation delay "
        "cannot be derived from this discrete model: use a whole number of samples "
        "(delay_samples = 0, 1, ...), or build the delayed plant from the continuous "
        "model, cvib._lti.with_input_delay(continuous, delay_samples, dt=dt)"
    )
    if bad:
        pole = f"{bad[0].real:.4g}" if bad[0].imag == 0 else f"{complex(bad[0]):.4g}"
        raise ValueError(
            f"plant has the pole {pole} "
            f"{'at z = 0' if abs(bad[0]) <= tiny else 'on the negative real axis'}: {hint}"
        )
    key = (A.tobytes(), B.tobytes(), n, m)
    if key not in _LOGM_CACHE:  # (the loop functions ask for the same plant many times)
        _LOGM_CACHE[key] = _log_zoh(A, B, hint, poles)
        while len(_LOGM_CACHE) > 64:
            _LOGM_CACHE.pop(next(iter(_LOGM_CACHE)))
    Ac, Bc = (x / dt for x in _LOGM_CACHE[key])
    return control.ss(Ac, Bc, C, D, 0)


#: ``(A_c dt, B_c dt)`` of recent discrete ``(A, B)`` (:func:`zoh_to_continuous`).
_LOGM_CACHE: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}


def _log_zoh(A, B, hint: str, poles) -> tuple[np.ndarray, np.ndarray]:
    """``(A_c dt, B_c dt)`` from the principal logarithm of ``[[A, B], [0, I]]``, checked."""
    n, m = B.shape
    s = _scale(A, B)
    M = np.block([[A, s * B], [np.zeros((m, n)), np.eye(m)]])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # its accuracy is checked below
        Lg = np.asarray(scipy.linalg.logm(M))
    size = max(1.0, float(np.max(np.abs(Lg))))
    residual = float(np.max(np.abs(scipy.linalg.expm(Lg) - M)))
    if (
        float(np.max(np.abs(Lg.imag))) > 1e-9 * size
        or float(np.max(np.abs(Lg.real[n:]))) > 1e-9 * size
        or residual > 1e-9 * max(1.0, float(np.max(np.abs(M))))
    ):
        raise ValueError(
            f"plant's ZOH model has no accurate real matrix logarithm (poles {poles}): {hint}"
        )
    Lg = Lg.real
    Ac, Bc = Lg[:n, :n].copy(), Lg[:n, n:] / s
    Ac.flags.writeable = Bc.flags.writeable = False
    return Ac, Bc


def _zoh_blocks(Ac, Bc, h: float) -> tuple[np.ndarray, np.ndarray]:
    """``(e^{A h}, ∫₀^h e^{As} ds B)`` from one :func:`scipy.linalg.expm`."""
    n, m = Bc.shape
    s = _scale(Ac, Bc)
    E = scipy.linalg.expm(np.block([[Ac, s * Bc], [np.zeros((m, n + m))]]) * h)
    return E[:n, :n], E[:n, n:] / s


def _delayed(Phi, Bd, G0, G1, C, D, d: int, frac: bool, inputs, dt) -> control.StateSpace:
    """The sampled plant with ``d`` (+ a fraction, if ``frac``) samples of delay on `inputs`.

    ``x[k+1] = Φ x + Γ₀ u[k-d] + Γ₁ u[k-d-1]`` on the delayed inputs (``Γ₁ = 0`` unless
    ``frac``), ``B_d u[k]`` on the others. The registers hold the delayed inputs' past
    values, ``r = d + frac`` blocks, newest first (``s_i[k] = u[k-1-i]``); the output sees
    at ``t_k`` the command then applied, ``u[k-r]``.
    """
    n, m = G0.shape
    J = np.asarray(inputs, dtype=int)
    U = np.setdiff1d(np.arange(m), J)
    j, r = J.size, d + int(frac)
    A = np.zeros((n + r * j, n + r * j))
    B = np.zeros((n + r * j, m))
    Cd = np.zeros((C.shape[0], n + r * j))
    Dd = np.zeros_like(D)
    A[:n, :n], Cd[:, :n] = Phi, C
    B[:n, U], Dd[:, U] = Bd[:, U], D[:, U]

    def block(i):  # the columns of register block i (u[k-1-i])
        return slice(n + i * j, n + (i + 1) * j)

    if d == 0:
        B[:n, J] = G0[:, J]
    else:
        A[:n, block(d - 1)] = G0[:, J]
    if frac:
        A[:n, block(d)] = G1[:, J]
    if r == 0:
        Dd[:, J] = D[:, J]
    else:
        Cd[:, block(r - 1)] = D[:, J]
        B[block(0), J] = np.eye(j)
        for i in range(1, r):
            A[block(i), block(i - 1)] = np.eye(j)
    return control.ss(A, B, Cd, Dd, dt)


def with_input_delay(
    plant, n_samples: float, *, dt: float | None = None, inputs=None, follow_rule: bool = False
) -> control.StateSpace:
    """``plant`` preceded by ``n_samples`` samples of delay at its inputs, whole or fractional.

    A command written at ``t_k`` and held (ZOH) reaches the plant ``τ = (d + f) dt`` later
    (``d`` whole samples, ``0 <= f < 1``). Over ``[t_k, t_{k+1})`` the plant's input is
    then ``u[k-d-1]`` for the first ``f dt`` and ``u[k-d]`` for the rest, so, exactly (the
    modified z-transform),

    .. math::

        x[k+1] = Φ x[k] + Γ_1 u[k-d-1] + Γ_0 u[k-d], \\quad
        Γ_0 = \\int_0^{(1-f)dt} e^{A s} ds\\, B, \\quad
        Γ_1 = e^{A(1-f)dt} \\int_0^{f\\,dt} e^{A s} ds\\, B = B_d - Γ_0,

    with ``Φ = e^{A dt}``, ``B_d = Γ_0 + Γ_1`` the ZOH model's (``Γ_0`` from one
    :func:`scipy.linalg.expm` of the augmented matrix ``[[A, B], [0, 0]] (1-f) dt``). The
    output at ``t_k`` sees the command then applied, ``D u[k-d-1]`` (``D u[k-d]`` for
    ``f = 0``). At the sample instants this is exactly the continuous plant driven by the
    command ``τ`` late. Its frequency response is close to ``G(e^{jω dt}) e^{-jωτ}`` for a
    plant slow against the sample rate; a fast one reacts within the sample, and for a
    first-order plant ``a / (s + a)`` the added low-frequency lag is ``ω dt (d + Γ_1/B_d)``
    with ``Γ_1/B_d = (1 - e^{-a f dt}) e^{-a(1-f)dt} / (1 - e^{-a dt})`` (``f`` for
    ``a dt → 0``).

    Parameters
    ----------
    plant : control.StateSpace
        Discrete (``dt`` > 0 s) or continuous (``dt = 0``, with `dt` given) plant. For a
        *discrete* plant and a fractional delay the continuous model comes from
        :func:`zoh_to_continuous` (the matrix logarithm; a pole at ``z = 0`` or on the
        negative real axis raises); a whole delay needs no continuous model.
    n_samples : int or float
        The delay ``d + f`` in samples, ``>= 0`` (:func:`check_delay`). Whole delays on all
        inputs of a discrete plant give the shift-register model of before, unchanged.
    dt : float, optional
        Sample time in s; required for a continuous plant, and if given for a discrete one
        it must be the plant's.
    inputs : sequence of int, optional
        The inputs that are delayed (default: all), e.g. ``[1]`` for the control command
        of a plant whose input 0 is a disturbance.
    follow_rule : bool, default False
        If `plant` carries a delay rule (:func:`set_delay_rule`: it was built with a delay
        ``d₀`` from a ZOH plant, e.g. by this function or :func:`cvib.loop.implemented_plant`)
        and a fraction is involved, build it again with ``d₀ + n_samples`` from that
        plant, instead of delaying it as a whole: a fractional delay acts on the physical
        plant, not on the digital blocks or the registers after it. The loop functions
        (:meth:`cvib.lqg.LQGDesign.loop_plant`) follow rules; the design does not (its
        states must be the model's, then the registers).

    Returns
    -------
    control.StateSpace
        Discrete. States: the plant's (for a discrete plant, in its own basis), then the
        registers of the delayed inputs, ``d`` (+1 for ``f > 0``) per input, the newest
        first. ``n_samples = 0`` returns a discrete `plant` itself.

    Raises
    ------
    ValueError
        For a negative, NaN or infinite delay, a continuous plant without `dt`, a `dt`
        that is not the plant's, an input index out of range, or a discrete plant with no
        continuous model (:func:`zoh_to_continuous`) and a fractional delay.

    Examples
    --------
    A 3 ms computation at 200 Hz, 0.6 of a sample, on a slow first-order plant: one
    register state, and the phase lag of the delay, ``360° f τ``, at low frequency:

    >>> import numpy as np, control
    >>> from cvib._lti import with_input_delay, frequency_response
    >>> g = control.c2d(control.ss([[-2.0]], [[2.0]], [[1.0]], 0), 0.005)
    >>> p = with_input_delay(g, 0.6)
    >>> p.nstates
    2
    >>> lag = np.angle(frequency_response(g, 1.0) / frequency_response(p, 1.0), deg=True)
    >>> round(float(lag), 2), round(360 * 1.0 * 0.003, 2)
    (1.08, 1.08)
    """
    delay = check_delay("n_samples", n_samples)
    plant = check_system("plant", plant)
    continuous = not _is_discrete(plant)
    if continuous:
        if dt is None:
            raise ValueError("dt (s) is required to sample a continuous plant with a delay")
        dt = check_positive("dt", dt)
    elif dt is not None and not math.isclose(check_positive("dt", dt), float(plant.dt)):
        raise ValueError(f"dt must be the plant's sample time {float(plant.dt):g} s, got {dt:g}")
    m = plant.ninputs
    if inputs is None:
        J = list(range(m))
    else:
        J = sorted({int(i) for i in np.atleast_1d(np.asarray(inputs, dtype=int))})
        if any(i < 0 or i >= m for i in J):
            raise ValueError(f"inputs must be indices of the plant's {m} inputs, got {inputs!r}")
    rule = getattr(plant, _RULE, None) if follow_rule and inputs is None else None
    if (
        rule is not None
        and delay != 0
        and not (isinstance(delay, int) and isinstance(rule[1], int))
    ):
        build, d0 = rule
        total = check_delay("n_samples", d0 + delay)
        return set_delay_rule(build(total), build, total)
    if inputs is None and delay != 0:  # how this result takes more delay: from `plant`
        return set_delay_rule(
            with_input_delay(plant, delay, dt=dt, inputs=[*J]),
            lambda more: with_input_delay(plant, more, dt=dt, follow_rule=True),
            delay,
        )
    if not continuous and isinstance(delay, int) and len(J) == m:
        return _shift_registers(plant, delay)
    A, B, C, D = (np.asarray(x, dtype=float) for x in control.ssdata(plant))
    d = math.floor(delay)
    f = delay - d
    if continuous:
        Ac, Bc = A, B
        h = float(dt)
        Phi, Bd = _zoh_blocks(Ac, Bc, h)
    else:
        h = float(plant.dt)
        Phi, Bd = A, B
        if f > 0:
            cont = zoh_to_continuous(plant)
            Ac, Bc = np.asarray(cont.A, float), np.asarray(cont.B, float)
    if f > 0:
        _, G0 = _zoh_blocks(Ac, Bc, (1.0 - f) * h)
        G1 = Bd - G0
    else:
        G0, G1 = Bd, np.zeros_like(Bd)
    if delay == 0 and not continuous:
        return plant
    return _delayed(Phi, Bd, G0, G1, C, D, d, f > 0, J, h)


#: The attribute that holds a plant's delay rule (:func:`set_delay_rule`).
_RULE = "_cvib_delay_rule"


def set_delay_rule(sys: control.StateSpace, build, delay: float) -> control.StateSpace:
    """Record on `sys` how it takes more computation delay: ``build(total_delay)``.

    A fractional delay acts on the continuous plant before any digital block, so it
    cannot be put in front of a discrete system that already holds registers or a
    digital filter (:func:`with_input_delay` refuses a pole at ``z = 0``, and would read
    a digital filter as part of a sampled plant). A plant built with a delay therefore
    keeps the rule that rebuilds it with another, and the loop functions follow it
    (``with_input_delay(sys, extra, follow_rule=True)`` returns ``build(delay + extra)``).
    :func:`with_input_delay` and :func:`cvib.loop.implemented_plant` record their rule;
    a model of the rig can record its own (e.g. a sensor average whose taps move with the
    delay). The rule is an attribute of the object: an operation that makes a new system
    (:func:`control.series`, indexing) drops it.

    Parameters
    ----------
    sys : control.StateSpace
        The plant with ``delay`` samples of computation delay in it.
    build : callable
        ``build(total)`` returns the plant with ``total`` samples of delay (int or float,
        >= ``delay``), discrete with the same sample time, inputs and outputs.
    delay : int or float
        The delay in `sys`, samples (:func:`check_delay`).

    Returns
    -------
    control.StateSpace
        `sys` itself, with the rule recorded.

    Examples
    --------
    >>> import control
    >>> from cvib._lti import set_delay_rule, with_input_delay
    >>> g = control.c2d(control.ss([[-20.0]], [[20.0]], [[1.0]], 0), 0.005)
    >>> late = with_input_delay(g, 1)  # records: with_input_delay(g, total)
    >>> with_input_delay(late, 0.6, follow_rule=True).nstates  # g with 1.6 samples
    3
    """
    if not isinstance(sys, control.StateSpace) or not callable(build):
        raise TypeError("sys must be a control.StateSpace and build a callable")
    setattr(sys, _RULE, (build, check_delay("delay", delay)))
    return sys


def _shift_registers(plant, k: int) -> control.StateSpace:
    """``plant`` behind ``k`` whole samples of delay at each input (shift registers).

    The states are the plant's, then the shift registers (``k`` per input, the newest
    first): ``s[k+1]_0 = u[k]``, ``s[k+1]_i = s[k]_{i-1}``, and the plant sees the oldest,
    ``u[k - k]``. ``k = 0`` returns ``plant`` itself. For a single loop this is the loop
    :func:`cvib.loop.implemented_plant` builds (the delay there sits at the plant's
    output; the loop gain is the same).
    """
    if k == 0:
        return plant
    A, B, C, D = (np.asarray(x, dtype=float) for x in control.ssdata(plant))
    n, m = B.shape
    k = int(k)
    shift = np.kron(np.eye(k, k=-1), np.eye(m))  # block i takes block i - 1
    last = np.zeros((m, k * m))
    last[:, -m:] = np.eye(m)
    first = np.zeros((k * m, m))
    first[:m] = np.eye(m)
    Ad = np.block([[A, B @ last], [np.zeros((k * m, n)), shift]])
    Bd = np.vstack([np.zeros((n, m)), first])
    Cd = np.hstack([C, D @ last])
    return control.ss(Ad, Bd, Cd, np.zeros_like(D), plant.dt)


def sampled_average(cont, dt: float, taps_s, *, input_delays_s=None) -> control.StateSpace:
    """Exact discrete model of a continuous plant read by an averaging sensor, ZOH inputs.

    The reading at ``t_k`` is the mean ``(1/N) Σ_j y(t_k − τ_j)`` of the continuous
    output over the taps ``τ_j`` (one tap ``0``: a point sample); input ``i`` is held
    from ``t_k + δ_i`` to ``t_{k+1} + δ_i`` (``δ_i`` its delay, whole or fractional). By
    superposition the inputs with one delay form one group, and a group's delay moves its
    taps: ``y_i(t_k − τ_j)`` of the delayed input is ``y_i(t_k − τ_j − δ_i)`` of the
    undelayed one. Write ``τ = p dt − σ`` with ``p = ⌈τ / dt⌉`` and ``0 <= σ < dt``; then
    ``y(t_k − τ) = C e^{Aσ} x[k − p] + (C Γ(σ) + D) v[k − p]`` with
    ``Γ(σ) = ∫₀^σ e^{As} ds B``, so keeping ``x[k], …, x[k − h]`` and ``v[k − 1], …,
    v[k − h]`` (``h = max p``) makes the model exact. This is how the virtual rig builds
    its plant (``cvib.sim.rig.Rig.plant``: with no delays, the same arithmetic).

    Parameters
    ----------
    cont : control.StateSpace
        Continuous plant (``dt = 0``), ``m`` inputs, ``p`` outputs.
    dt : float
        Sample time in s (> 0).
    taps_s : array_like
        The sensor's taps ``τ_j`` in s, each ``>= 0`` (``[0.0]``: a point sample at
        ``t_k``); the reading is their mean.
    input_delays_s : array_like, optional
        Delay ``δ_i`` of each input in s, ``>= 0`` (default all 0): e.g. ``[0, 0.003]`` for
        an exciter written at ``t_k`` and a control command 3 ms late.

    Returns
    -------
    control.StateSpace
        Discrete, sample time `dt`. States: per group of inputs with one delay (in the
        order of first appearance), ``[x[k], x[k−1], …, x[k−h], v[k−1], …, v[k−h]]``
        (``v`` the group's inputs); the groups' outputs add up.

    Raises
    ------
    ValueError
        If `cont` is not continuous, a tap or a delay is negative or not finite, or the
        delays are not one per input.

    Examples
    --------
    A point sample (one tap at 0) with a 3 ms delay at 200 Hz is the plant of
    :func:`with_input_delay` with 0.6 of a sample:

    >>> import numpy as np, control
    >>> from cvib._lti import sampled_average, with_input_delay, frequency_response
    >>> cont = control.ss([[0.0, 1.0], [-3.6e4, -7.5]], [[0.0], [3.6e4]], [[1.0, 0.0]], 0)
    >>> p = sampled_average(cont, 0.005, [0.0], input_delays_s=[0.003])
    >>> q = with_input_delay(cont, 0.6, dt=0.005)
    >>> f = [5.0, 30.0, 90.0]
    >>> bool(np.allclose(frequency_response(p, f), frequency_response(q, f), rtol=1e-9))
    True
    """
    cont = check_system("cont", cont, discrete=False)
    if cont.nstates == 0:
        raise ValueError("cont must have at least one state")
    dt = check_positive("dt", dt)
    taps = np.atleast_1d(np.asarray(taps_s, dtype=float)).ravel()
    if taps.size == 0 or not np.all(np.isfinite(taps)) or np.any(taps < 0):
        raise ValueError("taps_s must hold one or more finite taps >= 0 s")
    m = cont.ninputs
    delays = np.zeros(m) if input_delays_s is None else np.asarray(input_delays_s, float)
    if delays.shape != (m,) or not np.all(np.isfinite(delays)) or np.any(delays < 0):
        raise ValueError(f"input_delays_s must hold {m} finite delays >= 0 s, one per input")
    A, B, C, D = (np.asarray(x, dtype=float) for x in control.ssdata(cont))
    groups: dict[float, list[int]] = {}
    for i, delay in enumerate(delays):
        groups.setdefault(float(delay), []).append(i)
    parts = [_averaged(A, B[:, J], C, D[:, J], dt, taps + delay) for delay, J in groups.items()]
    size = sum(a.shape[0] for a, *_ in parts)
    Aa, Ba, Ca = np.zeros((size, size)), np.zeros((size, m)), np.zeros((C.shape[0], size))
    Da = np.zeros((C.shape[0], m))
    at = 0
    for (a, b, c, d), J in zip(parts, groups.values(), strict=True):
        k = a.shape[0]
        Aa[at : at + k, at : at + k], Ba[at : at + k, J], Ca[:, at : at + k] = a, b, c
        Da[:, J] = d
        at += k
    return control.ss(Aa, Ba, Ca, Da, dt)


def _averaged(A, B, C, D, dt, taps) -> tuple[np.ndarray, ...]:
    """``(A, B, C, D)`` of :func:`sampled_average` for inputs that share their taps."""
    n, m = B.shape
    n_avg = taps.size
    lag = np.ceil(taps / dt - 1e-12).astype(int)  # y(t_k − τ) uses x[k − lag], v[k − lag]
    sigma = np.clip(lag * dt - taps, 0.0, None)
    big = np.zeros((n + m, n + m))
    big[:n, :n], big[:n, n:] = A, B
    h = int(lag.max())
    F = np.zeros((h + 1, C.shape[0], n))  # output map of x[k − p]
    G = np.zeros((h + 1, C.shape[0], m))  # output map of v[k − p]
    for p_, s_ in zip(lag, sigma, strict=True):
        E = scipy.linalg.expm(big * s_)
        F[p_] += C @ E[:n, :n] / n_avg
        G[p_] += C @ E[:n, n:] / n_avg
        if np.any(D):
            G[p_] += D / n_avg
    E = scipy.linalg.expm(big * dt)  # [[Ad, Bd], [0, I]]
    size = n * (h + 1) + m * h
    Aa, Ba, Ca = np.zeros((size, size)), np.zeros((size, m)), np.zeros((C.shape[0], size))
    Aa[:n, :n], Ba[:n] = E[:n, :n], E[:n, n:]
    o = n * (h + 1)  # first past-input state
    for i in range(1, h + 1):
        Aa[i * n : (i + 1) * n, (i - 1) * n : i * n] = np.eye(n)
        Ca[:, i * n : (i + 1) * n] = F[i]
        Ca[:, o + (i - 1) * m : o + i * m] = G[i]
    Ca[:, :n] = F[0]
    if h > 0:
        Ba[o : o + m] = np.eye(m)
        for i in range(1, h):
            Aa[o + i * m : o + (i + 1) * m, o + (i - 1) * m : o + i * m] = np.eye(m)
    return Aa, Ba, Ca, G[0]
