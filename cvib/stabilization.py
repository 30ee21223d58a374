"""The stabilization diagram: poles of every model order from one subspace factorization.

The vibration engineer's own order tool (MATLAB's ``modalsd``, the stabilization charts of
strid and pyOMA2): identify models of many orders, plot their poles' frequencies against the
order, and read the physical modes as the vertical lines of poles that persist from one
order to the next. Here all orders come from one triangular factor of the Hankel data and
one SVD (:func:`cvib.n4sid`'s steps 1–3 at one horizon, the largest order's).

Two entry points:

- ``cvib.stabilization(u, y, dt=..., orders=...)`` (the module is callable; the function is
  :func:`stabilization`) returns a :class:`Stabilization`: ``.poles`` marked stable by the
  modal-analysis criteria (frequency, damping and MAC tolerances between neighbouring
  orders, as strid; hard criteria on damping, MPC and stability, as pyOMA2), ``.modes``
  (the stable poles clustered into physical modes, in :func:`cvib.analysis.modal_table`'s
  columns) and ``.plot()``. Each order costs a triangular solve and an eigen-decomposition.
- :func:`stabilization_diagram`, the older table: persistence and a modal-contribution
  significance (at least `min_contribution`, 1 %), with an output-error ``B`` per order.
  Kept for the book's chapters that use it; the contribution cut-off can drop a real,
  weakly excited mode, which :func:`stabilization` does not have.

Examples
--------
>>> import numpy as np, control, cvib
>>> wn, zeta = 2 * np.pi * np.array([5.0, 12.0]), 0.02
>>> modes = [control.tf([w**2], [1, 2 * zeta * w, w**2]) for w in wn]
>>> plant = control.ss(modes[0] + modes[1]).sample(0.01)
>>> u = np.random.default_rng(0).standard_normal(3000)
>>> y = control.forced_response(plant, U=u).outputs
>>> result = cvib.stabilization(u, y, dt=0.01, orders=range(2, 21))
>>> result.modes["frequency_hz"].round(1).tolist()
[5.0, 12.0]
>>> table = cvib.stabilization_diagram(u, y, dt=0.01, orders=range(2, 13))  # the older table
>>> stable = table[table["stable"]]
>>> sorted(set(np.round(stable["frequency_hz"], 1)))
[5.0, 12.0]
"""

from __future__ import annotations

import sys
import types
import warnings
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
import scipy.cluster.hierarchy
import scipy.linalg
import scipy.signal
import scipy.spatial.distance

from ._lti import state_trajectory
from ._spectra import cross_spectra, default_nperseg
from ._validate import check_choice, check_in_range, check_integer, check_positive
from .analysis import _modes, pole_frequencies
from .subspace import METHODS, WEIGHTINGS
from .subspace._data import _as_columns, _lstsq_cols
from .subspace._diagnostics import _check_not_constant, _warn_dead_outputs
from .subspace._estimate import _output_error_factor, _output_error_solve
from .subspace._order import SELECTION_SAMPLES, _default_horizon, _longest_horizon
from .subspace._projections import _subspace

__all__ = [
    "CLUSTER_DISTANCE",
    "DAMPING_TOL",
    "DEFAULT_MAX_ORDER",
    "FREQ_TOL",
    "MAC_MIN",
    "MAX_DAMPING",
    "MIN_MPC",
    "MIN_ORDERS_SHARE",
    "MIN_SNR",
    "STATUSES",
    "Stabilization",
    "plot_stabilization",
    "stabilization",
    "stabilization_diagram",
]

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
        modes = _weighed_modes(A, C, u2[tail], y2[tail], dt)
        frame = _persistence(modes, previous, freq_tol, damping_tol, mac_min, l)
        frame.insert(0, "order", n)
        frames.append(frame)
        previous = modes
    return pd.concat(frames, ignore_index=True).drop(columns=["shape"])


def _weighed_modes(A, C, u2, y2, dt) -> dict:
    """:func:`cvib.analysis._modes` with an output-error ``B``, or with the ``B`` of the
    model's stable part where the fit fails (an unstable pole whose regressors overflow):
    the stable poles keep their contributions, the unstable ones get NaN."""
    B = _output_error_b(A, C, u2, y2)
    if B is not None:
        return _modes(A, B, C, dt)
    modes = _modes(A, None, C, dt)
    A1, C1 = _stable_part(A, C)
    B1 = _output_error_b(A1, C1, u2, y2) if 0 < len(A1) < len(A) else None
    if B1 is not None:
        part = _modes(A1, B1, C1, dt)
        for k, pole in enumerate(modes["pole"]):
            if abs(pole) < 1.0 and len(part["pole"]):
                j = int(np.argmin(np.abs(part["pole"] - pole)))
                modes["contribution"][k] = part["contribution"][j]
    return modes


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


# ---------------------------------------------------------------------------------------
# cvib.stabilization(u, y, ...): poles, stability as the modal-analysis tools mark it, and
# the stable poles clustered into modes
# ---------------------------------------------------------------------------------------

#: Default tolerances between neighbouring orders, as strid's ``check_mode_stability``
#: (``|Δf|/f < 1 %``, ``|Δζ|/ζ < 5 %``, ``1 − MAC < 2 %``; Gunnstein/strid, stabdiag.py).
FREQ_TOL, DAMPING_TOL, MAC_MIN = 0.01, 0.05, 0.98

#: Hard criteria of a physical pole, pyOMA2's SSI defaults (``hc``: ``xi_max`` 0.2,
#: ``mpc_lim`` 0.5; dagghe/pyOMA2, algorithms/data/run_params.py): damping ratio in
#: ``(0, 0.2]`` and, with several outputs, MPC ≥ 0.5.
MAX_DAMPING, MIN_MPC = 0.2, 0.5

#: Clustering of the stable poles (Magalhães, Cunha & Caetano 2009; pyOMA2's "Magalhaes"
#: preset): single linkage on ``|Δf|/max(f) + (1 − MAC)``, cut at 0.02; a cluster is a
#: mode when its poles come from at least ``MIN_ORDERS_SHARE`` (30 %, pyOMA2's
#: ``min_pctg``) of the orders of the largest cluster, and from at least 3 orders.
CLUSTER_DISTANCE, MIN_ORDERS_SHARE = 0.02, 0.3

#: A cluster is a mode when its response stands above the residual noise at its own
#: frequency: signal-to-noise ratio ``|H_k(f_k)|² S_uu(f_k) / S_ee(f_k)`` at least 1 (0 dB).
#: A relative rule, not a share of the response: a weakly excited, lightly damped mode has
#: a tall, narrow peak; a persistent noise pole has almost no input-to-output residue.
MIN_SNR = 1.0


@dataclass(frozen=True)
class Stabilization:
    """Result of :func:`stabilization`: the poles of every order and the modes they make.

    Attributes
    ----------
    poles : pandas.DataFrame
        One row per pole of every order (one per complex pair, upper half plane, and one
        per real pole): ``order``; ``pole`` (complex ``z``), ``magnitude`` (``|z|``),
        ``frequency_hz`` (Hz), ``damping`` (ratio); ``mpc`` (modal phase collinearity,
        0–1; with several outputs only); ``real`` (a real pole: drift, not a mode),
        ``admissible`` (inside the unit circle, complex, damping in ``(0, max_damping]``,
        MPC ≥ `min_mpc`); the marks against the previous order ``freq_stable``,
        ``damping_stable``, ``shape_stable`` (True with one output); ``stable`` (all four);
        ``status`` (one of :data:`STATUSES`, as :func:`plot_stabilization` draws it);
        ``mode`` (the row of :attr:`modes` the pole belongs to, −1 for none) and the shape
        ``shape_0 … shape_{l-1}`` (``C v``, complex, largest entry 1). ``attrs`` hold
        ``dt``, ``horizon`` and the criteria (scalars: tables concatenate).
    modes : pandas.DataFrame
        One row per physical mode, sorted by frequency, with
        :func:`cvib.analysis.modal_table`'s columns ``pole``, ``magnitude``,
        ``angle_deg``, ``frequency_hz``, ``damping``, ``contribution`` and
        ``shape_0 …`` (those of the cluster's representative pole: the one nearest the
        cluster's median frequency and damping), and ``n_orders`` (orders in the cluster),
        ``mpc`` (NaN with one output), ``order`` (the representative's),
        ``frequency_std_hz`` and ``damping_std`` (spread over the cluster) and ``snr_db``
        (the mode's peak over the residual noise at its frequency, dB). ``contribution``
        and ``snr_db`` come from the model of :attr:`reference_order` (or of the
        representative's order for a mode without a pole there); the contribution is
        shown, never used as a cut-off.
    horizon : int
        Block rows of the one factorization.
    singular_values : tuple of float
        Its singular values.
    reference_order : int or None
        The lowest order of the grid with a pole of every candidate mode (else the one
        with most); None without any.
    dt : float
        Sample time (s).
    """

    poles: pd.DataFrame
    modes: pd.DataFrame
    horizon: int
    singular_values: tuple[float, ...]
    reference_order: int | None
    dt: float

    def plot(self, y: Any = None, *, ax: Any = None, nperseg: int | None = None):
        """The stabilization diagram, with a dashed line at each clustered mode.

        Parameters
        ----------
        y : array_like, optional
            The output record: its spectrum is drawn behind (see :func:`plot_stabilization`).
        ax : matplotlib.axes.Axes, optional
            Axes to draw on; default a new figure.
        nperseg : int, optional
            Welch segment length of the background spectrum.

        Returns
        -------
        matplotlib.axes.Axes
            The diagram's axes (``ax.figure`` is the figure).
        """
        ax = plot_stabilization(self.poles, y, ax=ax, nperseg=nperseg)
        for f in self.modes["frequency_hz"]:
            ax.axvline(f, color="tab:red", lw=0.8, ls="--", alpha=0.6, zorder=0)
        return ax

    def __repr__(self) -> str:
        f = ", ".join(f"{v:.4g}" for v in self.modes["frequency_hz"])
        orders = self.poles["order"]
        return (
            f"Stabilization({len(self.modes)} modes at [{f}] Hz from orders "
            f"{int(orders.min())}–{int(orders.max())}, horizon {self.horizon})"
        )


def stabilization(
    u: Any,
    y: Any,
    *,
    dt: float,
    orders: Iterable[int] | None = None,
    horizon: int | None = None,
    freq_tol: float = FREQ_TOL,
    damping_tol: float = DAMPING_TOL,
    mac_min: float = MAC_MIN,
    max_damping: float = MAX_DAMPING,
    min_mpc: float = MIN_MPC,
    cluster_distance: float = CLUSTER_DISTANCE,
    min_orders: int | None = None,
    min_snr: float = MIN_SNR,
    weighting: str = "moesp",
    method: str = "auto",
) -> Stabilization:
    """Stabilization diagram as modal analysts read it: stable poles clustered into modes.

    All orders come from one triangular factor of the Hankel data and one SVD at the
    horizon of the largest order; the shift-invariance ``A`` of every order then comes from
    one QR of the extended observability matrix (its columns are nested: order ``n`` uses
    the first ``n``), so each order costs a triangular solve and an eigen-decomposition.
    No input matrix ``B`` is estimated per order: frequency, damping and shape need only
    ``A, C``.

    A pole is ``stable`` when it is *admissible* (inside the unit circle, complex, damping
    ratio in ``(0, max_damping]`` and, with several outputs, MPC ≥ `min_mpc`: pyOMA2's
    hard criteria) and the pole of the previous order nearest in frequency lies within
    `freq_tol` in frequency, `damping_tol` in damping and, with several outputs, has a MAC
    of at least `mac_min` with it (strid's soft criteria). An unstable or real pole is
    just not admissible; it changes nothing else. There is no cut-off on the modal
    contribution, so a weakly excited mode that repeats is kept.

    The stable poles are clustered (single linkage on ``|Δf|/max(f) + (1 − MAC)``, cut
    at `cluster_distance`: Magalhães et al. 2009), one pole per order kept per cluster
    (the nearest the cluster's median frequency). A cluster with poles from at least
    `min_orders` orders whose response stands above the residual noise at its frequency
    (`min_snr`) is a mode: that removes the persistent noise poles, which carry almost no
    input-to-output residue, without a share-of-response cut-off.

    Parameters
    ----------
    u : array_like, shape (n_samples,) or (n_samples, n_inputs)
        Input record (e.g. V), means removed.
    y : array_like, shape (n_samples,) or (n_samples, n_outputs)
        Output record (e.g. µm), same length.
    dt : float
        Sample time in s (``> 0``).
    orders : iterable of int, optional
        Model orders, positive integers (sorted, duplicates dropped). Default
        ``1 … min(40, horizon · n_outputs − 1)``. Orders above what the record allows are
        dropped with a warning.
    horizon : int, optional
        Block rows. Default :func:`cvib.subspace.default_horizon`, raised to
        ``max(orders) // n_outputs + 1`` where the orders need it, within the record.
    freq_tol : float, default 0.01
        Relative frequency tolerance between neighbouring orders (1 %).
    damping_tol : float, default 0.05
        Relative damping tolerance (5 %).
    mac_min : float, default 0.98
        Smallest MAC between the shapes of neighbouring orders (several outputs only).
    max_damping : float, default 0.2
        Largest damping ratio of an admissible pole.
    min_mpc : float, default 0.5
        Smallest MPC of an admissible pole (several outputs only; 0 switches it off).
    cluster_distance : float, default 0.02
        Cut of the single-linkage clustering.
    min_orders : int, optional
        Orders a cluster needs to be a mode. Default: 30 % of the orders of the largest
        cluster, and at least 3.
    min_snr : float, default 1.0
        Smallest signal-to-noise ratio (power, 1 = 0 dB) of a mode at its own frequency:
        the mode's peak ``|H_k(f_k)|² S_uu(f_k)`` over the residual spectrum
        ``S_ee(f_k)`` of the model it is judged in (see :attr:`Stabilization.modes`).
        0 keeps every cluster.
    weighting : {"moesp", "n4sid", "cva"}, default "moesp"
        Weighting of the SVD, as in :func:`cvib.n4sid`.
    method : {"auto", "qr", "correlation"}, default "auto"
        Triangular factor of the Hankel data, as in :func:`cvib.n4sid`.

    Returns
    -------
    Stabilization
        ``.poles``, ``.modes`` and ``.plot()``.

    Raises
    ------
    TypeError
        `orders` not an iterable of integers, `horizon` or `min_orders` not an integer.
    ValueError
        `u` and `y` of different lengths (naming both shapes); `orders` not positive,
        empty or too large for the horizon; a record too short; NaN/inf or constant
        channels; a tolerance out of range; an unknown `weighting` or `method`.

    Warns
    -----
    UserWarning
        Orders dropped because the record is too short for them; an output dead in a
        segment (one value held for 64 samples or more while the input moves), named.

    See Also
    --------
    stabilization_diagram : the older table, with a modal-contribution criterion.

    Notes
    -----
    With one output there is no MAC: two modes closer than `cluster_distance` (2 %) in
    frequency fall into one cluster (the one nearer the median represents it); pass a
    smaller `cluster_distance` for such pairs, or use several outputs.

    The defaults follow the peers: strid's ``StabilizationDiagram.check_mode_stability``
    (1 %, 5 %, 1 − MAC < 2 %), pyOMA2's SSI hard criteria (damping ≤ 0.2, MPC ≥ 0.5) and
    its "Magalhaes" clustering preset (single linkage on frequency and MAC distance, cut at
    0.02) and minimum cluster size (30 % of the largest).

    References
    ----------
    F. Magalhães, Á. Cunha and E. Caetano, "Online automatic identification of the modal
    parameters of a long span arch bridge", Mechanical Systems and Signal Processing 23(2),
    316–329, 2009.

    R. S. Pappa, K. B. Elliott and A. Schenk, "Consistent-mode indicator for the
    eigensystem realization algorithm", Journal of Guidance, Control, and Dynamics 16(5),
    852–858, 1993 (the MPC).

    Examples
    --------
    >>> import numpy as np, control, cvib
    >>> wn, zeta = 2 * np.pi * np.array([5.0, 12.0]), 0.02
    >>> modes = [control.tf([w**2], [1, 2 * zeta * w, w**2]) for w in wn]
    >>> plant = control.ss(modes[0] + modes[1]).sample(0.01)
    >>> u = np.random.default_rng(0).standard_normal(3000)
    >>> y = control.forced_response(plant, U=u).outputs
    >>> result = cvib.stabilization(u, y, dt=0.01, orders=range(2, 21))
    >>> result.modes[["frequency_hz", "damping"]].round(3).to_numpy().tolist()
    [[5.0, 0.02], [12.0, 0.02]]
    >>> bool(result.modes["n_orders"].min() >= 10)
    True
    """
    dt = check_positive("dt", dt)
    freq_tol = check_positive("freq_tol", freq_tol)
    damping_tol = check_positive("damping_tol", damping_tol)
    mac_min = check_in_range("mac_min", mac_min, 0.0, 1.0)
    max_damping = check_in_range("max_damping", max_damping, 0.0, 1.0, low_open=True)
    min_mpc = check_in_range("min_mpc", min_mpc, 0.0, 1.0)
    cluster_distance = check_positive("cluster_distance", cluster_distance)
    if min_orders is not None:
        min_orders = check_integer("min_orders", min_orders, minimum=1)
    min_snr = check_positive("min_snr", min_snr, strict=False)
    weighting = check_choice("weighting", weighting, WEIGHTINGS)
    method = check_choice("method", method, METHODS)
    u2 = _as_columns("u", u)
    y2 = _as_columns("y", y)
    if len(u2) != len(y2):
        raise ValueError(
            f"u and y must have the same number of samples: u has shape "
            f"{np.shape(u)}, y has shape {np.shape(y)}"
        )
    _check_not_constant("u", u2)
    _check_not_constant("y", y2)
    _warn_dead_outputs(u2, y2, stacklevel=3)
    grid = None if orders is None else _check_orders(orders)
    i = _diagram_horizon(u2, y2, dt, grid, horizon)
    grid = _order_grid(grid, i, *u2.shape, y2.shape[1])
    sub = _subspace(u2, y2, i, weighting, method, warn=False)
    criteria = dict(
        freq_tol=freq_tol,
        damping_tol=damping_tol,
        mac_min=mac_min,
        max_damping=max_damping,
        min_mpc=min_mpc,
        cluster_distance=cluster_distance,
    )
    poles = _pole_table(sub, grid, dt, criteria)
    candidates = _cluster(poles, cluster_distance, min_orders, y2.shape[1])
    reference = _evidence(sub, poles, candidates, u2, y2, dt)
    modes = _modes_table(poles, candidates, min_snr, y2.shape[1])
    poles.attrs.update(dt=dt, horizon=i, min_snr=min_snr, **criteria)
    return Stabilization(
        poles=poles,
        modes=modes,
        horizon=i,
        singular_values=tuple(float(v) for v in sub.sv),
        reference_order=reference,
        dt=dt,
    )


def _nested_ac(sub, grid) -> Iterator[tuple[int, np.ndarray, np.ndarray]]:
    """``(n, A_n, C_n)`` of every order from one QR of the observability matrix.

    ``Γ`` of order ``n`` is the first ``n`` columns of the largest order's, so with
    ``Γ_up = Q R`` the least-squares ``A_n = Γ_up[:, :n]⁺ Γ_down[:, :n]`` is
    ``R[:n, :n]⁻¹ (Qᵀ Γ_down)[:n, :n]`` (as pyOMA2's "FAST" SSI). Orders whose ``R[:n, :n]``
    is not of full rank fall back to a least-squares solve.
    """
    l, i, n_max = sub.rows.l, sub.rows.i, grid[-1]  # noqa: E741
    U1 = sub.Us[:, :n_max] * np.sqrt(sub.sv[:n_max])
    Gam = U1 if sub.W1inv is None else sub.W1inv @ U1
    up, down = Gam[: (i - 1) * l], Gam[l:]
    Q, R = scipy.linalg.qr(up, mode="economic", check_finite=False)
    S = Q.T @ down
    diag = np.abs(np.diag(R))
    tiny = 1e-12 * (diag.max() if diag.size else 1.0)
    for n in grid:
        if n <= len(diag) and np.all(diag[:n] > tiny):
            A = scipy.linalg.solve_triangular(R[:n, :n], S[:n, :n], check_finite=False)
        else:
            A = _lstsq_cols(up[:, :n], down[:, :n])
        yield n, A, Gam[:l, :n]


def _mpc(shapes: np.ndarray) -> np.ndarray:
    """Modal phase collinearity of each column (Pappa et al. 1993): 1 for a real shape."""
    re, im = shapes.real, shapes.imag
    sxx, syy, sxy = np.sum(re * re, 0), np.sum(im * im, 0), np.sum(re * im, 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        value = ((sxx - syy) ** 2 + 4 * sxy**2) / (sxx + syy) ** 2
    return np.where(np.isfinite(value), value, 0.0)


def _order_poles(n: int, A: np.ndarray, C: np.ndarray, dt: float) -> dict[str, np.ndarray]:
    """Poles (upper half plane and real), frequency, damping, shape and MPC of one order."""
    try:
        lam, V = np.linalg.eig(A)
    except np.linalg.LinAlgError:  # non-finite A: no poles at this order
        lam, V = np.zeros(0, complex), np.zeros((n, 0), complex)
    keep = lam.imag >= -1e-12 * np.maximum(1.0, np.abs(lam))
    lam, V = lam[keep], V[:, keep]
    freq, damping = pole_frequencies(lam, dt)
    order = np.argsort(freq, kind="stable")
    lam, V, freq, damping = lam[order], V[:, order], freq[order], damping[order]
    shapes = C @ V
    big = shapes[np.argmax(np.abs(shapes), axis=0), np.arange(shapes.shape[1])]
    shapes = shapes / np.where(np.abs(big) > 0, big, 1.0)
    return {
        "order": np.full(len(lam), n),
        "pole": lam,
        "magnitude": np.abs(lam),
        "frequency_hz": freq,
        "damping": damping,
        "mpc": _mpc(shapes),
        "real": np.abs(lam.imag) <= 1e-12 * np.maximum(1.0, np.abs(lam)),
        "shape": shapes.T,  # (poles, outputs)
    }


def _pole_table(sub, grid, dt, criteria) -> pd.DataFrame:
    """Every order's poles, with admissibility and the marks against the order before."""
    l = sub.rows.l  # noqa: E741
    parts, previous = [], None
    for n, A, C in _nested_ac(sub, grid):
        part = _order_poles(n, A, C, dt)
        part["admissible"] = (
            (part["magnitude"] < 1.0)
            & ~part["real"]
            & (part["damping"] > 0)
            & (part["damping"] <= criteria["max_damping"])
            & ((part["mpc"] >= criteria["min_mpc"]) if l > 1 else True)
        )
        part.update(_neighbour_marks(part, previous, criteria, l))
        parts.append(part)
        ok = part["admissible"]
        previous = {k: v[ok] for k, v in part.items()}
    data = {k: np.concatenate([p[k] for p in parts]) for k in parts[0] if k != "shape"}
    shapes = np.vstack([p["shape"] for p in parts])
    data["stable"] = (
        data["admissible"] & data["freq_stable"] & data["damping_stable"] & data["shape_stable"]
    )
    status = np.where(data["freq_stable"], "frequency", "new")
    status = np.where(data["freq_stable"] & data["damping_stable"], STATUSES[2], status)
    data["status"] = np.where(data["stable"], "stable", status)
    data["mode"] = np.full(len(status), -1)
    if l == 1:
        data["mpc"] = np.full(len(status), np.nan)  # one output: a scalar's MPC says nothing
    for o in range(l):
        data[f"shape_{o}"] = shapes[:, o]
    return pd.DataFrame(data)


def _neighbour_marks(part, previous, criteria, l) -> dict[str, np.ndarray]:  # noqa: E741
    """``freq_stable``, ``damping_stable``, ``shape_stable`` against the nearest pole."""
    k = len(part["pole"])
    freq_ok, damp_ok = np.zeros(k, bool), np.zeros(k, bool)
    shape_ok = np.zeros(k, bool) if l > 1 else np.ones(k, bool)
    if previous is not None and len(previous["pole"]) and k:
        f, f0 = part["frequency_hz"], previous["frequency_hz"]
        with np.errstate(invalid="ignore", divide="ignore"):
            df = np.abs(f[:, None] - f0[None, :]) / f0[None, :]
        df = np.where(np.isfinite(df), df, np.inf)
        near = np.argmin(df, axis=1)
        freq_ok = df[np.arange(k), near] <= criteria["freq_tol"]
        z, z0 = part["damping"], previous["damping"][near]
        with np.errstate(invalid="ignore", divide="ignore"):
            damp_ok = freq_ok & (np.abs(z - z0) / np.abs(z0) <= criteria["damping_tol"])
        if l > 1:
            a, b = part["shape"], previous["shape"][near]
            num = np.abs(np.sum(a.conj() * b, axis=1)) ** 2
            den = np.sum(np.abs(a) ** 2, 1) * np.sum(np.abs(b) ** 2, 1)
            with np.errstate(invalid="ignore", divide="ignore"):
                shape_ok = freq_ok & (num / den >= criteria["mac_min"])
    return {"freq_stable": freq_ok, "damping_stable": damp_ok, "shape_stable": shape_ok}


def _cluster(poles, cut, min_orders, l) -> list[tuple[dict, np.ndarray]]:  # noqa: E741
    """Clusters of stable poles with enough orders: (the representative's row, members)."""
    shape_cols = [f"shape_{o}" for o in range(l)]
    stable = poles.index[poles["stable"]].to_numpy()
    if len(stable) < 2:
        return []
    f = poles.loc[stable, "frequency_hz"].to_numpy()
    dist = np.abs(f[:, None] - f[None, :]) / np.maximum(f[:, None], f[None, :])
    if l > 1:
        phi = poles.loc[stable, shape_cols].to_numpy(complex)
        phi = phi / np.linalg.norm(phi, axis=1, keepdims=True)
        dist = dist + (1.0 - np.abs(phi.conj() @ phi.T) ** 2)
    np.fill_diagonal(dist, 0.0)
    condensed = scipy.spatial.distance.squareform(np.maximum(dist, 0.0), checks=False)
    link = scipy.cluster.hierarchy.linkage(condensed, "single")
    labels = scipy.cluster.hierarchy.fcluster(link, t=cut, criterion="distance")
    members = []
    for label in np.unique(labels):
        rows = poles.loc[stable[labels == label]]
        med = rows["frequency_hz"].median()
        # one pole per order: the nearest the cluster's median frequency
        best = (rows["frequency_hz"] - med).abs().groupby(rows["order"]).idxmin()
        members.append(best.to_numpy())
    largest = max(len(m) for m in members)
    need = min_orders or max(3, int(np.ceil(MIN_ORDERS_SHARE * largest)))
    out = []
    for m in (m for m in members if len(m) >= need):
        rows = poles.loc[m]
        f_med, z_med = rows["frequency_hz"].median(), rows["damping"].median()
        score = (rows["frequency_hz"] - f_med).abs() / f_med
        score = score + (rows["damping"] - z_med).abs() / z_med
        rep = rows.loc[score.idxmin()]
        row = {
            "pole": rep["pole"],
            "magnitude": rep["magnitude"],
            "angle_deg": float(np.degrees(np.angle(rep["pole"]))),
            "frequency_hz": rep["frequency_hz"],
            "damping": rep["damping"],
            "contribution": np.nan,
            **{c: rep[c] for c in shape_cols},
            "n_orders": len(m),
            "mpc": rep["mpc"],
            "order": int(rep["order"]),
            "frequency_std_hz": float(rows["frequency_hz"].std(ddof=0)),
            "damping_std": float(rows["damping"].std(ddof=0)),
            "snr_db": np.nan,
        }
        out.append((row, m))
    return sorted(out, key=lambda t: t[0]["frequency_hz"])


_MODE_COLUMNS = ("pole", "magnitude", "angle_deg", "frequency_hz", "damping", "contribution")
_CLUSTER_COLUMNS = ("n_orders", "mpc", "order", "frequency_std_hz", "damping_std", "snr_db")


def _evidence(sub, poles, candidates, u2, y2, dt) -> int | None:
    """Fill each candidate's ``contribution`` and ``snr_db``; return the reference order.

    Each mode is judged in the model of the reference order (the lowest order of the grid
    with a pole of every mode, else the one with most), or of its representative's order
    where it has no pole there: ``B`` and ``x₀`` by output error (``D = 0``) on at most the
    last ``SELECTION_SAMPLES`` samples, the residual ``e = y − ŷ``, and the mode's
    signal-to-noise ratio at its own frequency ``f_k``: ``Σ |H_k(f_k)|² S_uu(f_k) /
    Σ S_ee(f_k)`` (``H_k`` the mode's term of the frequency response, ``S`` Welch spectra).
    """
    if not candidates:
        return None
    by_order: dict[int, set[int]] = {}
    for k, (_, m) in enumerate(candidates):
        for o in poles.loc[m, "order"]:
            by_order.setdefault(int(o), set()).add(k)
    most = max(len(v) for v in by_order.values())
    reference = min(o for o, v in by_order.items() if len(v) == most)
    todo: dict[int, list[int]] = {reference: sorted(by_order[reference])}
    for k, (row, _) in enumerate(candidates):
        if k not in by_order[reference]:
            todo.setdefault(row["order"], []).append(k)
    n_samples = len(u2)
    tail = slice(max(0, n_samples - SELECTION_SAMPLES), n_samples)
    ut, yt = u2[tail], y2[tail]
    for order, ks in todo.items():
        ((_, A, C),) = _nested_ac(sub, [order])
        A, C = _stable_part(A, C)  # an unstable pole is no mode, and would overflow
        fit = _output_error_bx0(A, C, ut, yt) if len(A) else None
        if fit is None:
            continue
        B, x0 = fit
        with np.errstate(all="ignore"):
            resid = yt - state_trajectory(A, B, ut, x0) @ C.T
        if not np.all(np.isfinite(resid)):
            continue
        found = _modes(A, B, C, dt)
        lam, V = np.linalg.eig(A)
        try:
            W = np.linalg.solve(V, B)
        except np.linalg.LinAlgError:
            continue
        seg = default_nperseg(len(ut), minimum=64)
        f_u, s_u = scipy.signal.welch(ut, fs=1 / dt, nperseg=seg, axis=0)
        _, s_e = scipy.signal.welch(resid, fs=1 / dt, nperseg=seg, axis=0)
        at = poles[(poles["order"] == order)]
        for k in ks:
            row, m = candidates[k]
            pole = at.loc[at.index.intersection(m), "pole"]
            if not len(pole):
                continue
            p = complex(pole.iloc[0])
            j = int(np.argmin(np.abs(found["pole"] - p)))
            row["contribution"] = float(found["contribution"][j])
            i = int(np.argmin(np.abs(lam - p)))
            R = np.outer(C @ V[:, i], W[i])  # (l, m)
            z = np.exp(1j * np.angle(p))
            H = R / (z - lam[i]) + R.conj() / (z - lam[i].conj())
            f_k = row["frequency_hz"]
            su = np.array([np.interp(f_k, f_u, s_u[:, c]) for c in range(ut.shape[1])])
            se = sum(np.interp(f_k, f_u, s_e[:, c]) for c in range(yt.shape[1]))
            signal = float(np.sum(np.abs(H) ** 2 * su[None, :]))
            if se > 0 and signal > 0:
                row["snr_db"] = 10 * np.log10(signal / se)
    return reference


def _stable_part(A: np.ndarray, C: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``A, C`` restricted to the invariant subspace of the poles inside the unit circle.

    The ordered real Schur form ``A = Z T Zᵀ`` with those poles first: ``T[:k, :k]`` and
    ``C Z[:, :k]``. An unstable pole (|z| ≥ 1) would make the output-error regressors grow
    without bound over a long record, and the fit fail for every mode.
    """
    if not np.all(np.isfinite(A)):
        return np.zeros((0, 0)), np.zeros((C.shape[0], 0))
    T, Z, k = scipy.linalg.schur(A, output="real", sort="iuc")
    return T[:k, :k], C @ Z[:, :k]


def _output_error_bx0(A, C, u2, y2):
    """Output-error ``B`` and ``x₀`` (``D = 0``) for fixed ``A, C``; None where it fails."""
    n, m = A.shape[0], u2.shape[1]
    with np.errstate(all="ignore"):
        R = _output_error_factor(A, C, u2, y2, False)
    if R is None:
        return None
    G, rhs = R[:, : n * m + n], R[:, -1]
    scale = np.linalg.norm(G, axis=0)
    scale[~(scale > 0)] = 1.0
    try:
        theta, *_ = np.linalg.lstsq(G / scale, rhs, rcond=None)
    except (ValueError, np.linalg.LinAlgError):
        return None
    theta = theta / scale
    if not np.all(np.isfinite(theta)):
        return None
    return theta[: n * m].reshape(n, m), theta[n * m :]


def _modes_table(poles, candidates, min_snr, l) -> pd.DataFrame:  # noqa: E741
    """The modes: the candidates above `min_snr` (or not judged); label their poles."""
    columns = list(_MODE_COLUMNS) + [f"shape_{o}" for o in range(l)] + list(_CLUSTER_COLUMNS)
    kept = [
        (row, m)
        for row, m in candidates
        if not np.isfinite(row["snr_db"]) or 10 ** (row["snr_db"] / 10) >= min_snr
    ]
    for k, (_, m) in enumerate(kept):
        poles.loc[m, "mode"] = k
    if not kept:
        dtypes = {c: complex if c.startswith("shape") or c == "pole" else float for c in columns}
        return pd.DataFrame({c: pd.Series(dtype=t) for c, t in dtypes.items()})
    modes = pd.DataFrame([r for r, _ in kept], columns=columns)
    return modes.astype({"n_orders": int, "order": int})


class _CallableModule(types.ModuleType):
    """``cvib.stabilization`` is this module, and ``cvib.stabilization(u, y, ...)`` calls
    :func:`stabilization` (the module keeps its name: ``cvib.stabilization.plot_stabilization``
    and ``from cvib.stabilization import ...`` work)."""

    def __call__(self, *args: Any, **kwargs: Any) -> Stabilization:
        return stabilization(*args, **kwargs)


sys.modules[__name__].__class__ = _CallableModule
