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

import control
import numpy as np

from ._validate import counted

__all__ = [
    "check_system",
    "frequency_response",
    "observability_rows",
    "simulate",
    "state_trajectory",
    "with_input_delay",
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
            f"and {counted(sys.noutputs, 'output')}: select one channel, e.g. {name}[0, 1]"
        )
    if not all(np.all(np.isfinite(np.asarray(m, dtype=float))) for m in control.ssdata(sys)):
        raise ValueError(f"{name} has non-finite entries in its (A, B, C, D) matrices")
    return sys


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


def with_input_delay(plant, n_samples: int) -> control.StateSpace:
    """``plant`` preceded by ``n_samples`` samples of delay at each of its inputs.

    The states are the plant's, then the shift registers (``n_samples`` per input, the
    newest first): ``s[k+1]_0 = u[k]``, ``s[k+1]_i = s[k]_{i-1}``, and the plant sees the
    oldest, ``u[k - n_samples]``. ``n_samples = 0`` returns ``plant`` itself. For a single
    loop this is the loop :func:`cvib.loop.implemented_plant` builds (the delay there sits
    at the plant's output; the loop gain is the same).
    """
    if n_samples == 0:
        return plant
    A, B, C, D = (np.asarray(x, dtype=float) for x in control.ssdata(plant))
    n, m = B.shape
    k = int(n_samples)
    shift = np.kron(np.eye(k, k=-1), np.eye(m))  # block i takes block i - 1
    last = np.zeros((m, k * m))
    last[:, -m:] = np.eye(m)
    first = np.zeros((k * m, m))
    first[:m] = np.eye(m)
    Ad = np.block([[A, B @ last], [np.zeros((k * m, n)), shift]])
    Bd = np.vstack([np.zeros((n, m)), first])
    Cd = np.hstack([C, D @ last])
    return control.ss(Ad, Bd, Cd, np.zeros_like(D), plant.dt)
