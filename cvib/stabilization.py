"""The stabilization diagram: poles of every model order from one subspace factorization.

The vibration engineer's own order tool (MATLAB's ``modalsd``, the stabilization charts of
strid and pyOMA): identify models of many orders, plot their poles' frequencies against the
order, and read the physical modes as the vertical lines of poles that persist from one
order to the next. Here all orders come from one triangular factor of the Hankel data and
one SVD (:func:`cvib.n4sid`'s steps 1–3 at one horizon); each order then costs its
shift-invariance ``A, C`` and an output-error ``B`` (:func:`cvib.subspace.output_error_bd`).

Persistence alone marks spurious poles stable: noise modes of a high-order model often
repeat from order to order. A pole is therefore marked ``stable`` only when it also carries
a significant part of the response: its *modal contribution* (the share of the mode pair in
the summed impulse-response energies of all modes, :func:`cvib.analysis.modal_table`) is
at least `min_contribution`.

Examples
--------
>>> import numpy as np, control, cvib
>>> wn, zeta = 2 * np.pi * np.array([5.0, 12.0]), 0.02
>>> modes = [control.tf([w**2], [1, 2 * zeta * w, w**2]) for w in wn]
>>> plant = control.ss(modes[0] + modes[1]).sample(0.01)
>>> u = np.random.default_rng(0).standard_normal(3000)
>>> y = control.forced_response(plant, U=u).outputs
>>> table = cvib.stabilization_diagram(u, y, dt=0.01, orders=range(2, 13))
>>> stable = table[table["stable"]]
>>> sorted(set(np.round(stable["frequency_hz"], 1)))
[5.0, 12.0]
"""

from __future__ import annotations

import sys
import types
import warnings
from collections.abc import Iterable
from typing import Any

import numpy as np
import pandas as pd

from ._spectra import cross_spectra
from ._validate import check_choice, check_in_range, check_integer, check_positive
from .analysis import _modes
from .subspace import METHODS, WEIGHTINGS
from .subspace._data import _as_columns, _lstsq_cols
from .subspace._diagnostics import _check_not_constant
from .subspace._estimate import _output_error_factor, _output_error_solve
from .subspace._order import SELECTION_SAMPLES, _default_horizon, _longest_horizon
from .subspace._projections import _subspace

__all__ = ["DEFAULT_MAX_ORDER", "STATUSES", "plot_stabilization", "stabilization_diagram"]

#: Largest order of the default grid (``orders=None``), also capped by ``horizon · l − 1``.
DEFAULT_MAX_ORDER = 40

#: Status of a pole in the diagram, from least to most persistent.
STATUSES = ("new", "frequency", "frequency and damping", "stable")


def stabilization_diagram(
    u: Any,
    y: Any,
    *,
    dt: float,
    orders: Iterable[int] | None = None,
    horizon: int | None = None,
    freq_tol: float = 0.01,
    damping_tol: float = 0.05,
    mac_min: float = 0.98,
    min_contribution: float = 0.01,
    weighting: str = "moesp",
    method: str = "auto",
) -> pd.DataFrame:
    """Poles of the models of every order in `orders`, with their persistence marks.

    Parameters
    ----------
    u : array_like, shape (n_samples,) or (n_samples, n_inputs)
        Input record (e.g. V before the ×30 amplifier), means removed.
    y : array_like, shape (n_samples,) or (n_samples, n_outputs)
        Output record (e.g. µm), same length.
    dt : float
        Sample time in s (``> 0``).
    orders : iterable of int, optional
        Model orders, positive integers with the largest below ``horizon · n_outputs``
        (sorted, duplicates dropped). Default ``1 … min(40, horizon · n_outputs − 1)``.
        Orders above what the record allows (the longest horizon that fits it) are
        dropped, with a warning.
    horizon : int, optional
        Block rows ``i``. Default: :func:`cvib.subspace.default_horizon`, raised to
        ``max(orders) // n_outputs + 1`` where the orders need it, within the record.
    freq_tol : float, default 0.01
        A pole is frequency-stable when a pole of the previous order of the grid lies
        within this relative distance in frequency (1 %).
    damping_tol : float, default 0.05
        ... and damping-stable when that pole's damping ratio is within this relative
        distance (5 %).
    mac_min : float, default 0.98
        With several outputs, the two poles' mode shapes (``C`` · eigenvector) must also
        have a MAC of at least this.
    min_contribution : float, default 0.01
        The significance criterion: a pole is ``stable`` only if its modal contribution
        (its share of the summed impulse-response energies of the model's modes, over all
        input/output pairs) is at least this (1 %).
    weighting : {"moesp", "n4sid", "cva"}, default "moesp"
        Weighting of the SVD, as in :func:`cvib.n4sid`.
    method : {"auto", "qr", "correlation"}, default "auto"
        Triangular factor of the Hankel data, as in :func:`cvib.n4sid`.

    Returns
    -------
    pandas.DataFrame
        One row per pole per order (one per complex pair, upper half plane): ``order``,
        ``frequency_hz`` (Hz), ``damping`` (damping ratio), ``magnitude`` (``|z|``),
        ``contribution`` (modal contribution, 0–1; NaN where the model is unstable),
        ``freq_stable``, ``damping_stable``, ``shape_stable`` (True with one output),
        ``significant``, ``stable`` and ``status`` (one of :data:`STATUSES`). The table's
        ``attrs`` hold ``horizon``, ``singular_values`` (a tuple of floats) and the
        criteria, so that tables of two records concatenate (``pandas.concat``).

    Raises
    ------
    TypeError
        `horizon` not an integer, `orders` not an iterable of integers (as
        :func:`cvib.n4sid`).
    ValueError
        `orders` not positive, empty, or with the largest ``>= horizon · n_outputs``; a
        record too short for any order of the grid; NaN/inf or constant channels in the
        data (as :func:`cvib.n4sid`); a tolerance out of range; an unknown `weighting` or
        `method`.

    Warns
    -----
    UserWarning
        Orders dropped because the record is too short for them.

    Examples
    --------
    >>> import numpy as np, control, cvib
    >>> plant = control.ss(control.tf([1.0], [1, 0.4, 100.0])).sample(0.01)
    >>> u = np.random.default_rng(1).standard_normal(2000)
    >>> y = control.forced_response(plant, U=u).outputs
    >>> table = cvib.stabilization_diagram(u, y, dt=0.01, orders=[2, 3, 4, 5, 6])
    >>> row = table[table["stable"]].iloc[0]
    >>> int(row["order"]), round(float(row["frequency_hz"]), 3), round(float(row["damping"]), 3)
    (3, 1.592, 0.02)
    """
    dt = check_positive("dt", dt)
    check_positive("freq_tol", freq_tol)
    check_positive("damping_tol", damping_tol)
    mac_min = check_in_range("mac_min", mac_min, 0.0, 1.0)
    min_contribution = check_in_range(
        "min_contribution", min_contribution, 0.0, 1.0, high_open=True
    )
    weighting = check_choice("weighting", weighting, WEIGHTINGS)
    method = check_choice("method", method, METHODS)
    u2 = _as_columns("u", u)
    y2 = _as_columns("y", y, length=len(u2))
    _check_not_constant("u", u2)
    _check_not_constant("y", y2)
    grid = None if orders is None else _check_orders(orders)
    i = _diagram_horizon(u2, y2, dt, grid, horizon)
    grid = _order_grid(grid, i, *u2.shape, y2.shape[1])
    sub = _subspace(u2, y2, i, weighting, method, warn=False)
    table = _poles_of_every_order(sub, grid, u2, y2, dt, freq_tol, damping_tol, mac_min)
    _mark(table, min_contribution)
    table.attrs.update(
        horizon=i,
        singular_values=tuple(float(v) for v in sub.sv),
        freq_tol=freq_tol,
        damping_tol=damping_tol,
        mac_min=mac_min,
        min_contribution=min_contribution,
        dt=dt,
    )
    return table


def _diagram_horizon(u2, y2, dt, grid, horizon) -> int:
    """The block rows: given and checked, or n4sid's default raised to what `grid` needs."""
    n_samples, m = u2.shape
    l = y2.shape[1]  # noqa: E741
    i_max = _longest_horizon(n_samples, m, l)
    if i_max < 1 or i_max * l < 2:
        raise ValueError(
            f"u and y ({n_samples} samples) are too short for any order: need at least "
            f"{2 * (2 * (m + l) + 2) - 1} samples"
        )
    if horizon is None:
        i = _default_horizon(u2, y2, dt, None)
        if grid is not None:
            i = max(i, grid[-1] // l + 1)
        return min(i, i_max)
    i = check_integer("horizon", horizon, minimum=1)
    if grid is not None and grid[-1] >= i * l:
        raise ValueError(
            f"orders: the largest order must be < horizon·n_outputs = {i * l}, got "
            f"{grid[-1]}; pass a larger horizon or smaller orders"
        )
    if i > i_max:
        raise ValueError(
            f"horizon={i} is too long for {n_samples} samples: at most {i_max} block "
            f"rows fit (n_samples − 2·horizon + 1 >= 2·horizon·(n_inputs + n_outputs))"
        )
    return i


def _order_grid(grid, i, n_samples, m, l) -> list[int]:  # noqa: E741
    """The orders to identify: the default grid, or `grid` less what ``i`` cannot hold."""
    if grid is None:
        return list(range(1, min(DEFAULT_MAX_ORDER, i * l - 1) + 1))
    if grid[-1] < i * l:
        return grid
    kept = [n for n in grid if n < i * l]
    if not kept:
        raise ValueError(
            f"orders: {n_samples} samples allow at most {i} block rows, so orders "
            f"< {i * l}; got orders from {grid[0]}: pass a longer record or smaller orders"
        )
    warnings.warn(
        f"orders: {n_samples} samples allow at most {i} block rows, so orders < "
        f"{i * l}; the orders {[n for n in grid if n >= i * l]} are dropped",
        UserWarning,
        stacklevel=3,
    )
    return kept


def _poles_of_every_order(sub, grid, u2, y2, dt, freq_tol, damping_tol, mac_min):
    """One row per pole of every order, with its persistence marks against the order before."""
    # B by output error on (at most) the last SELECTION_SAMPLES samples: enough to weigh
    # the modes, at a cost independent of the record's length
    n_samples, l = len(u2), y2.shape[1]  # noqa: E741
    tail = slice(max(0, n_samples - SELECTION_SAMPLES), n_samples)
    frames = []
    previous = None
    for n in grid:
        A, C = _shift_ac(sub, n)
        B = _output_error_b(A, C, u2[tail], y2[tail])
        modes = _modes(A, B, C, dt)
        frame = _persistence(modes, previous, freq_tol, damping_tol, mac_min, l)
        frame.insert(0, "order", n)
        frames.append(frame)
        previous = modes
    return pd.concat(frames, ignore_index=True).drop(columns=["shape"])


def _mark(table: pd.DataFrame, min_contribution: float) -> None:
    """Add ``significant``, ``stable`` and ``status`` to the table, in place."""
    table["significant"] = table["contribution"] >= min_contribution
    table["stable"] = (
        table["freq_stable"]
        & table["damping_stable"]
        & table["shape_stable"]
        & table["significant"]
        & (table["magnitude"] < 1.0)
    )
    status = np.where(table["freq_stable"], "frequency", "new")
    status = np.where(table["freq_stable"] & table["damping_stable"], STATUSES[2], status)
    table["status"] = np.where(table["stable"], "stable", status)


def _check_orders(orders: Any) -> list[int]:
    try:
        values = list(orders)
    except TypeError:
        raise TypeError(
            f"orders must be an iterable of positive integers, got {orders!r}"
        ) from None
    if not values:
        raise ValueError("orders must not be empty")
    return sorted({check_integer("orders", v, minimum=1) for v in values})


def _shift_ac(sub, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``A, C`` of order ``n`` by the shift invariance of ``Γ_i`` (as ``estimator="shift"``)."""
    l = sub.rows.l  # noqa: E741
    U1 = sub.Us[:, :n] * np.sqrt(sub.sv[:n])
    Gam = U1 if sub.W1inv is None else sub.W1inv @ U1
    return _lstsq_cols(Gam[: (sub.rows.i - 1) * l], Gam[l:]), Gam[:l]


def _output_error_b(A, C, u2, y2):
    """Output-error ``B`` (``D = 0``) for fixed ``A, C``; None where it cannot run."""
    fallback = None  # (a mildly unstable spurious pole still leaves finite regressors)
    with np.errstate(all="ignore"):
        factor = _output_error_factor(A, C, u2, y2, False)
    if factor is None:
        return fallback
    try:
        B, _ = _output_error_solve(factor, A.shape[0], u2.shape[1], y2.shape[1], False)
    except (ValueError, np.linalg.LinAlgError):
        return fallback
    return B if np.all(np.isfinite(B)) else fallback


def _mac(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """MAC of the columns of ``a`` against the columns of ``b`` (complex shapes)."""
    num = np.abs(a.conj().T @ b) ** 2
    den = np.outer(np.sum(np.abs(a) ** 2, axis=0), np.sum(np.abs(b) ** 2, axis=0))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, num / np.where(den > 0, den, 1.0), 0.0)


def _persistence(modes, previous, freq_tol, damping_tol, mac_min, l):  # noqa: E741
    """The order's poles with the marks against the previous order's poles."""
    frame = pd.DataFrame(
        {
            "frequency_hz": modes["f_hz"],
            "damping": modes["zeta"],
            "magnitude": modes["magnitude"],
            "contribution": modes["contribution"],
            "shape": list(modes["shape"].T),
        }
    )
    k = len(frame)
    freq_ok = np.zeros(k, bool)
    damp_ok = np.zeros(k, bool)
    shape_ok = np.zeros(k, bool) if l > 1 else np.ones(k, bool)
    if previous is not None and len(previous["f_hz"]):
        f0, z0 = previous["f_hz"], previous["zeta"]
        with np.errstate(invalid="ignore", divide="ignore"):
            df = np.abs(modes["f_hz"][:, None] - f0[None, :]) / np.maximum(f0[None, :], 1e-300)
        nearest = np.argmin(np.where(np.isfinite(df), df, np.inf), axis=1)
        d_near = df[np.arange(k), nearest]
        freq_ok = d_near <= freq_tol
        with np.errstate(invalid="ignore", divide="ignore"):
            dz = np.abs(modes["zeta"] - z0[nearest]) / np.abs(z0[nearest])
        damp_ok = freq_ok & (dz <= damping_tol)
        if l > 1:
            mac = _mac(modes["shape"], previous["shape"])[np.arange(k), nearest]
            shape_ok = freq_ok & (mac >= mac_min)
    frame["freq_stable"] = freq_ok
    frame["damping_stable"] = damp_ok
    frame["shape_stable"] = shape_ok
    return frame


def plot_stabilization(
    table: pd.DataFrame,
    y: Any = None,
    *,
    ax: Any = None,
    nperseg: int | None = None,
):
    """Draw a stabilization diagram: frequency (Hz) on x, order on y.

    Markers: ``·`` a new pole, ``o`` frequency-stable, ``d`` frequency- and
    damping-stable, ``+`` stable (persistent and significant). With `y`, the largest
    singular value of the outputs' cross-spectral matrix (Welch, dB) is drawn behind, on
    a second axis.

    Parameters
    ----------
    table : pandas.DataFrame
        The table of :func:`stabilization_diagram`.
    y : array_like, shape (n_samples,) or (n_samples, n_outputs), optional
        The output record the table was computed from.
    ax : matplotlib.axes.Axes, optional
        Axes to draw on; default a new figure.
    nperseg : int, optional
        Welch segment length of the background spectrum; default ``min(N, 1024)``.

    Returns
    -------
    matplotlib.axes.Axes
        The axes of the diagram.

    Examples
    --------
    >>> import numpy as np, control, cvib
    >>> import matplotlib
    >>> matplotlib.use("Agg")
    >>> plant = control.ss(control.tf([1.0], [1, 0.4, 100.0])).sample(0.01)
    >>> u = np.random.default_rng(1).standard_normal(2000)
    >>> y = control.forced_response(plant, U=u).outputs
    >>> table = cvib.stabilization_diagram(u, y, dt=0.01, orders=range(2, 9))
    >>> from cvib.stabilization import plot_stabilization
    >>> ax = plot_stabilization(table, y)
    >>> ax.get_xlabel()
    'frequency (Hz)'
    """
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(figsize=(8, 4.5))
    dt = float(table.attrs.get("dt", np.nan))
    if y is not None and np.isfinite(dt):
        y2 = _as_columns("y", y)
        seg = min(len(y2), 1024) if nperseg is None else nperseg
        spectra = cross_spectra(y2, y2, dt=dt, nperseg=seg)  # s_uu: the outputs' matrix
        f, sv1 = spectra.f_hz, np.linalg.svd(spectra.s_uu, compute_uv=False)[:, 0]
        back = ax.twinx()
        back.plot(f, 10 * np.log10(np.maximum(sv1, 1e-300)), color="0.6", lw=1.0)
        back.set_ylabel("output spectrum (dB)", color="0.4")
        ax.set_zorder(back.get_zorder() + 1)
        ax.patch.set_visible(False)
    styles = {
        "new": dict(marker=".", color="0.55", ls="none", ms=4),
        "frequency": dict(marker="o", mfc="none", color="tab:blue", ls="none", ms=5),
        "frequency and damping": dict(marker="d", mfc="none", color="tab:orange", ls="none", ms=5),
        "stable": dict(marker="+", color="tab:red", ls="none", ms=8, mew=1.6),
    }
    finite = table[np.isfinite(table["frequency_hz"])]
    for status, style in styles.items():
        rows = finite[finite["status"] == status]
        ax.plot(rows["frequency_hz"], rows["order"], label=status, **style)
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("model order")
    if np.isfinite(dt):
        ax.set_xlim(0, 0.5 / dt)
    ax.legend(loc="lower right", fontsize="x-small", ncol=2, framealpha=0.9)
    return ax


# The function was called ``stabilization``, the module's own name, which hid the module
# (``cvib.stabilization`` was the function). Until the next release the old calls still
# work, with a DeprecationWarning: ``cvib.stabilization(u, y, ...)`` and
# ``from cvib.stabilization import stabilization``.
_RENAMED = (
    "cvib.stabilization(...) is now cvib.stabilization_diagram(...); "
    "cvib.stabilization is the module"
)


def __getattr__(name: str) -> Any:
    if name == "stabilization":
        warnings.warn(_RENAMED, DeprecationWarning, stacklevel=2)
        return stabilization_diagram
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


class _CallableModule(types.ModuleType):
    def __call__(self, *args: Any, **kwargs: Any) -> pd.DataFrame:
        warnings.warn(_RENAMED, DeprecationWarning, stacklevel=2)
        return stabilization_diagram(*args, **kwargs)


sys.modules[__name__].__class__ = _CallableModule
