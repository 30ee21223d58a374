"""The result of :func:`cvib.subspace.n4sid`: :class:`IdentifiedModel`, and its file.

A model pickles (:mod:`pickle`, :func:`copy.deepcopy`) and saves to a NumPy ``.npz`` file
(:meth:`IdentifiedModel.save`, :func:`load_model`, whose docstring gives the layout) that
holds no Python objects: it loads with ``allow_pickle=False``, in any NumPy, on any
machine.
"""

from __future__ import annotations

import json
import os
import pathlib
from dataclasses import dataclass, field, fields
from typing import Any

import control
import numpy as np
import pandas as pd

from .._lti import state_trajectory
from .._validate import check_array, check_integer, counted, renamed
from ._data import _as_columns, _matrices
from ._estimate import _simulate

__all__ = ["FORMAT_VERSION", "IdentifiedModel", "load_model"]

#: Version of the ``.npz`` layout that :meth:`IdentifiedModel.save` writes and
#: :func:`load_model` reads (its notes give the layout). A change of the layout that an
#: older :func:`load_model` cannot read raises it.
FORMAT_VERSION = 1
_KIND = "cvib.IdentifiedModel"
_ARRAYS = ("singular_values", "L", "noise_covariance", "QN", "RN", "NN")
_INTS = ("order", "horizon", "n_columns")
_STRS = ("weighting", "estimator")

#: Why the Kalman gain and the noise covariances were renamed (the warnings say it).
_RENAMED = " (python-control's name; K, Q, R are kept for the regulator's gain and weights)"


@dataclass(frozen=True)
class IdentifiedModel:
    """A discrete state-space model identified by :func:`n4sid`, with its diagnostics.

    The model is the innovation form ``x[k+1] = A x + B u + K e``, ``y = C x + D u + e``.
    It pickles, and :meth:`save` writes it to a ``.npz`` file that :func:`load_model`
    (``cvib.load_model``) reads back.

    **Names** (python-control's, as in :func:`control.lqe`): ``L`` is the predictor *Kalman
    gain* and ``QN``, ``RN``, ``NN`` the process, measurement and cross *noise covariances*
    of the identified model. ``K``, ``Q`` and ``R`` are kept for the regulator gain and the
    LQ weights of :func:`cvib.lqg.design`, where ``design(fit.model, Q, R, noise=fit)`` takes
    ``QN``, ``RN`` and ``NN`` from here, so that its predictor gain ``L`` equals this ``L``.
    The old names ``K``, ``Q``, ``R``, ``S`` of these four still read, with a
    ``DeprecationWarning``.

    Parameters
    ----------
    model : control.StateSpace
        The deterministic part ``(A, B, C, D)`` with sample time ``dt`` (s).
    order : int
        State dimension ``n``.
    singular_values : ndarray, shape (horizon · n_outputs,)
        Singular values of the weighted oblique projection ``W₁ O_i W₂`` (unscaled: they grow
        as the square root of the number of Hankel columns; divide by ``sqrt(n_columns)``
        for a record-length-free scale). With ``weighting="moesp"`` they are the ones
        SLICOT IB01AD prints.
    horizon : int
        Number of block rows ``i`` of the past and of the future Hankel matrices.
    weighting : str
        ``"n4sid"``, ``"moesp"`` or ``"cva"``.
    L : ndarray, shape (n, n_outputs)
        Predictor (innovation-form) Kalman gain (not a regulator gain).
    noise_covariance : ndarray, shape (n_outputs, n_outputs)
        Covariance of the innovation ``e`` (output units squared, e.g. µm²).
    QN : ndarray, shape (n, n)
        Covariance of the state residual ``ρ_w`` of the regression (process noise; not an
        LQ weight).
    RN : ndarray, shape (n_outputs, n_outputs)
        Covariance of the output residual ``ρ_v`` (measurement noise; not an LQ weight).
    NN : ndarray, shape (n, n_outputs)
        Cross-covariance of ``ρ_w`` and ``ρ_v``.
    estimator : str, default "output-error"
        ``"output-error"`` (``A, C`` by the shift invariance of ``Γ``, ``B, D`` by
        output-error least squares; :func:`n4sid`'s default), ``"shift"`` (all four from
        ``Γ`` and the projections) or ``"states"`` (the paper's eq. (8)).
    n_columns : int
        Number of Hankel columns ``j = n_samples − 2 i + 1`` used.
    order_selection : pandas.DataFrame or None
        With ``order=None`` or ``feedthrough="auto"``: the table of the candidates, one row
        per order (``A, C`` from the whole record or the first 75 %, ``B, D`` from the
        rest before the held-back part; see :func:`n4sid`): ``order``, ``singular value``,
        ``log10 gap`` (to the next one), ``largest gap`` (the order :func:`select_order`
        picks), ``max |pole|``, ``stable``, ``fit, D = 0 (%)`` and ``fit, D free (%)`` (the
        simulation fit on the held-back last 25 %; NaN when unstable or not tried),
        ``chosen`` and ``chosen, D free``. None when order and feedthrough were both given
        or the record was too short to hold data back.
    """

    model: control.StateSpace
    order: int
    singular_values: np.ndarray
    horizon: int
    weighting: str
    L: np.ndarray
    noise_covariance: np.ndarray
    QN: np.ndarray = field(repr=False)
    RN: np.ndarray = field(repr=False)
    NN: np.ndarray = field(repr=False)
    estimator: str = "output-error"
    n_columns: int = 0
    order_selection: pd.DataFrame | None = field(default=None, repr=False, compare=False)

    @property
    def dt(self) -> float:
        """Sample time in s."""
        return float(self.model.dt)

    K = renamed("K", "L", _RENAMED)
    Q = renamed("Q", "QN", _RENAMED)
    R = renamed("R", "RN", _RENAMED)
    S = renamed("S", "NN", _RENAMED)

    @property
    def poles(self) -> np.ndarray:
        """Eigenvalues of ``A`` (discrete poles, dimensionless)."""
        return np.linalg.eigvals(self.model.A)

    # ------------------------------------------------------------------ persistence
    def __getstate__(self) -> dict[str, Any]:
        # control.StateSpace holds lambdas (it does not pickle): keep its matrices and names
        state = {f.name: getattr(self, f.name) for f in fields(self)}
        state["model"] = _system_state(self.model)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        state = dict(state)
        state["model"] = _system_from_state(state["model"])
        for name, value in state.items():
            object.__setattr__(self, name, value)

    def save(self, path: str | os.PathLike) -> pathlib.Path:
        """Write the model to a ``.npz`` file that :func:`load_model` reads back.

        The layout (format version :data:`FORMAT_VERSION`) is in :func:`load_model`'s
        notes: the matrices, ``dt``, the noise covariances, the singular values, the
        settings and the order-selection table, all as plain arrays (no pickled objects).
        The numbers are stored exactly, so the loaded model simulates to the bit as this
        one does.

        Parameters
        ----------
        path : str or os.PathLike
            File to write; ``.npz`` is appended when the name does not end in it
            (:func:`numpy.savez_compressed`'s rule). An existing file is replaced.

        Returns
        -------
        pathlib.Path
            The file written.

        Examples
        --------
        >>> import pathlib, tempfile
        >>> import numpy as np, control, cvib
        >>> sys = control.ss([[0.8]], [[1.0]], [[2.0]], [[0.0]], 0.01)
        >>> u = np.random.default_rng(5).standard_normal(400)
        >>> y = control.forced_response(sys, U=u).outputs
        >>> fit = cvib.n4sid(u, y, 1, dt=0.01, horizon=5, feedthrough=False)
        >>> with tempfile.TemporaryDirectory() as folder:
        ...     path = fit.save(pathlib.Path(folder) / "beam")
        ...     back = cvib.load_model(path)
        >>> path.name, bool(np.array_equal(back.simulate(u), fit.simulate(u)))
        ('beam.npz', True)
        """
        target = pathlib.Path(os.fspath(path))
        if target.suffix != ".npz":
            target = target.with_name(target.name + ".npz")
        A, B, C, D = _matrices(self.model)
        data: dict[str, Any] = {
            "format_version": np.int64(FORMAT_VERSION),
            "kind": np.str_(_KIND),
            "A": A,
            "B": B,
            "C": C,
            "D": D,
            "dt": np.float64(self.dt),
            "input_labels": np.array(self.model.input_labels, dtype=str),
            "output_labels": np.array(self.model.output_labels, dtype=str),
            "state_labels": np.array(self.model.state_labels, dtype=str),
            "name": np.str_(self.model.name),
        }
        data |= {name: np.asarray(getattr(self, name), dtype=float) for name in _ARRAYS}
        data |= {name: np.int64(getattr(self, name)) for name in _INTS}
        data |= {name: np.str_(getattr(self, name)) for name in _STRS}
        table = self.order_selection
        if table is not None:
            data["order_selection_columns"] = np.array([str(c) for c in table.columns], dtype=str)
            for k, column in enumerate(table.columns):
                data[f"order_selection_{k}"] = table[column].to_numpy()
            data["order_selection_attrs"] = np.str_(json.dumps(table.attrs, default=_jsonable))
        with open(target, "wb") as handle:
            np.savez_compressed(handle, **data)
        return target

    def predictor(self) -> control.StateSpace:
        """The one-step predictor as a state-space system.

        Returns
        -------
        control.StateSpace
            ``x̂[k+1] = (A − K C) x̂ + [B − K D, K] [u; y]``, ``ŷ = C x̂ + [D, 0] [u; y]``:
            inputs ``[u, y]``, output the one-step prediction of ``y``.

        Examples
        --------
        >>> import numpy as np, control, cvib
        >>> sys = control.ss([[0.5]], [[1.0]], [[1.0]], [[0.0]], 1.0)
        >>> u = np.random.default_rng(1).standard_normal(300)
        >>> y = control.forced_response(sys, U=u).outputs
        >>> fit = cvib.n4sid(u, y, 1, dt=1.0, horizon=5, feedthrough=False)
        >>> fit.predictor().ninputs, fit.predictor().noutputs
        (2, 1)
        """
        A, B, C, D = _matrices(self.model)
        K = self.L
        n_y = C.shape[0]
        return control.ss(
            A - K @ C,
            np.hstack([B - K @ D, K]),
            C,
            np.hstack([D, np.zeros((n_y, n_y))]),
            self.dt,
        )

    def simulate(self, u: Any, y: Any = None, *, x0: Any = None) -> np.ndarray:
        """Simulate the deterministic model (no output feedback) from an input record.

        Parameters
        ----------
        u : array_like, shape (n_samples,) or (n_samples, n_inputs)
            Input, sampled at :attr:`dt` (same units as in identification).
        y : array_like, optional
            Measured output of the same length. When given, the initial state is estimated
            by least squares so that the simulation matches `y` best (what MATLAB's
            ``compare`` does); when omitted, the initial state is `x0` (default zero).
        x0 : array_like, shape (n,), optional
            Initial state, used only when `y` is None.

        Returns
        -------
        ndarray
            Simulated output, shape ``(n_samples,)`` for a single output, else
            ``(n_samples, n_outputs)``.

        Examples
        --------
        >>> import numpy as np, control, cvib
        >>> sys = control.ss([[0.8]], [[1.0]], [[2.0]], [[0.0]], 0.01)
        >>> u = np.random.default_rng(2).standard_normal(400)
        >>> y = control.forced_response(sys, U=u, X0=[3.0]).outputs  # off a zero state
        >>> fit = cvib.n4sid(u, y, 1, dt=0.01, horizon=5, feedthrough=False)
        >>> bool(np.allclose(fit.simulate(u, y), y, atol=1e-8))  # x0 estimated from y
        True
        """
        A, B, C, D = _matrices(self.model)
        u2, target = _signals(B, C, u, y)
        if target is None and x0 is not None:
            x0 = check_array("x0", x0, shape=(A.shape[0],))
        out, _ = _simulate(A, B, C, D, u2, target, x0)
        return out[:, 0] if out.shape[1] == 1 else out

    def predict(self, u: Any, y: Any, steps: int = 1) -> np.ndarray:
        """k-step-ahead prediction of the output with the Kalman predictor.

        ``ŷ[t | t − steps]``: the one-step predictor (gain :attr:`L`) uses ``y`` up to
        ``t − steps``, then the model runs open loop (known input) for ``steps − 1`` samples.
        The predictor's initial state is estimated by least squares from the data. For the
        first ``steps − 1`` samples, which have no output that old, the prediction is the
        open-loop response from that initial state.

        Parameters
        ----------
        u : array_like, shape (n_samples,) or (n_samples, n_inputs)
            Input record.
        y : array_like, shape (n_samples,) or (n_samples, n_outputs)
            Measured output record.
        steps : int, default 1
            Prediction horizon in samples, ``>= 1``.

        Returns
        -------
        ndarray
            Predicted output, same shape convention as :meth:`simulate`.

        Examples
        --------
        >>> import numpy as np, control, cvib
        >>> # innovation form: x+ = 0.9 x + u + 0.6 e, y = x + e (inputs u and e)
        >>> sys = control.ss([[0.9]], [[1.0, 0.6]], [[1.0]], [[0.0, 1.0]], 1.0)
        >>> rng = np.random.default_rng(3)
        >>> u, e = rng.standard_normal(4000), 0.5 * rng.standard_normal(4000)
        >>> y = control.forced_response(sys, U=[u, e]).outputs.reshape(-1)
        >>> fit = cvib.n4sid(u, y, 1, dt=1.0, horizon=10, feedthrough=False)
        >>> round(float(fit.model.C[0, 0] * fit.L[0, 0]), 1)  # C L: the 0.6 of the noise model
        0.6
        >>> bool(fit.fit_percent(u, y, steps=1) > fit.fit_percent(u, y, steps=5))
        True
        """
        steps = check_integer("steps", steps, minimum=1)
        A, B, C, D = _matrices(self.model)
        u2, y2 = _signals(B, C, u, y)
        K = self.L
        # one-step predictor with estimated initial state: states x̂[t|t-1], t = 0..N-1
        Ap, Bp = A - K @ C, np.hstack([B - K @ D, K])
        uy = np.hstack([u2, y2])
        _, x0 = _simulate(
            Ap, Bp, C, np.hstack([D, np.zeros((C.shape[0], C.shape[0]))]), uy, y2, None
        )
        X = state_trajectory(Ap, Bp, uy, x0)  # (N, n), X[t] = x̂[t|t-1]
        bu = u2 @ B.T
        for _ in range(steps - 1):  # X[t] <- A X[t-1] + B u[t-1]: one more open-loop step
            new = np.empty_like(X)
            new[0] = x0
            new[1:] = X[:-1] @ A.T + bu[:-1]
            X = new
        out = X @ C.T + u2 @ D.T
        return out[:, 0] if out.shape[1] == 1 else out

    def fit_percent(self, u: Any, y: Any, steps: int | None = None) -> float | np.ndarray:
        """Percentage fit (:func:`cvib.metrics.nrmse_fit`) of simulation or prediction.

        ``100 · (1 − ‖y − ŷ‖ / ‖y − mean(y)‖)`` per output, with ``ŷ`` the simulation
        (:meth:`simulate`, initial state fitted to `y`) or, with `steps`, the
        ``steps``-ahead prediction (:meth:`predict`): say which one you report.

        Parameters
        ----------
        u : array_like
            Input record.
        y : array_like
            Measured output record.
        steps : int, optional
            None (default) for the simulation fit (initial state estimated), else the fit of
            the ``steps``-ahead prediction.

        Returns
        -------
        float or ndarray
            Fit in percent (one value per output channel for several outputs).

        Examples
        --------
        >>> import numpy as np, control, cvib
        >>> sys = control.ss([[0.5]], [[1.0]], [[1.0]], [[0.0]], 1.0)
        >>> u = np.random.default_rng(4).standard_normal(300)
        >>> y = control.forced_response(sys, U=u).outputs
        >>> fit = cvib.n4sid(u, y, 1, dt=1.0, horizon=5, feedthrough=False)
        >>> round(float(fit.fit_percent(u, y)), 6)
        100.0
        """
        from ..metrics import nrmse_fit

        y_hat = self.simulate(u, y) if steps is None else self.predict(u, y, steps)
        y_arr = np.asarray(y, dtype=float)
        return nrmse_fit(y_arr.reshape(y_hat.shape), y_hat)


def _signals(B: np.ndarray, C: np.ndarray, u: Any, y: Any) -> tuple[np.ndarray, Any]:
    """``u`` (and ``y`` unless None) as columns that fit the model, else a ValueError that
    gives the record's shape and the model's matrix it does not fit."""
    u_arr = check_array("u", u, ndim=(1, 2), min_length=1)
    if (1 if u_arr.ndim == 1 else u_arr.shape[1]) != B.shape[1]:
        raise ValueError(
            f"u must have {counted(B.shape[1], 'channel')} like the model's inputs (B of "
            f"shape {B.shape}), got shape {u_arr.shape}"
        )
    if y is None:
        return _as_columns("u", u_arr, B.shape[1]), None
    y_arr = check_array("y", y, ndim=(1, 2), min_length=1)
    if (1 if y_arr.ndim == 1 else y_arr.shape[1]) != C.shape[0]:
        raise ValueError(
            f"y must have {counted(C.shape[0], 'channel')} like the model's outputs (C of "
            f"shape {C.shape}), got shape {y_arr.shape}"
        )
    if y_arr.shape[0] != u_arr.shape[0]:
        raise ValueError(
            f"y must have {u_arr.shape[0]} samples like u (shape {u_arr.shape}), got shape "
            f"{y_arr.shape}"
        )
    return _as_columns("u", u_arr, B.shape[1]), _as_columns("y", y_arr, C.shape[0])


def _jsonable(value: Any) -> Any:
    """NumPy scalars and arrays in ``DataFrame.attrs`` as JSON numbers and lists."""
    if isinstance(value, (np.generic, np.ndarray)):
        return value.tolist()
    raise TypeError(f"order_selection.attrs holds a {type(value).__name__}, not JSON-able")


def _system_state(sys: control.StateSpace) -> dict[str, Any]:
    A, B, C, D = _matrices(sys)
    return {
        "A": A,
        "B": B,
        "C": C,
        "D": D,
        "dt": sys.dt,
        "inputs": list(sys.input_labels),
        "outputs": list(sys.output_labels),
        "states": list(sys.state_labels),
        "name": sys.name,
    }


def _system_from_state(state: dict[str, Any]) -> control.StateSpace:
    return control.ss(
        state["A"],
        state["B"],
        state["C"],
        state["D"],
        state["dt"],
        inputs=list(state["inputs"]),
        outputs=list(state["outputs"]),
        states=list(state["states"]),
        name=state["name"],
    )


def load_model(path: str | os.PathLike) -> IdentifiedModel:
    """Read a model written by :meth:`IdentifiedModel.save`.

    The file is a NumPy ``.npz`` read with ``allow_pickle=False`` (it runs no code).

    Parameters
    ----------
    path : str or os.PathLike
        The ``.npz`` file.

    Returns
    -------
    IdentifiedModel
        The saved model: the same matrices, ``dt``, noise covariances, settings,
        order-selection table and ``repr``, so the same simulation and prediction, to
        the bit.

    Raises
    ------
    FileNotFoundError
        No such file.
    ValueError
        A file that is not a saved cvib model, or one of a ``format_version`` this cvib
        does not read.

    Notes
    -----
    The layout, format version 1 (:data:`FORMAT_VERSION`), one array per key:

    - ``format_version`` (int, :data:`FORMAT_VERSION`; a file of another version is
      refused) and ``kind`` (the string ``"cvib.IdentifiedModel"``);
    - ``A``, ``B``, ``C``, ``D`` (float64) and ``dt`` (s): the matrices and sample time of
      :attr:`IdentifiedModel.model`; ``input_labels``, ``output_labels``,
      ``state_labels`` (strings) and ``name``: its python-control signal names;
    - ``singular_values``, ``L``, ``noise_covariance``, ``QN``, ``RN``, ``NN`` (float64):
      the attributes of the same names (the noise covariances and the Kalman gain);
    - ``order``, ``horizon``, ``n_columns`` (int) and ``weighting``, ``estimator``
      (strings): the identification's settings;
    - only when :attr:`IdentifiedModel.order_selection` is not None:
      ``order_selection_columns`` (its column names), ``order_selection_0``,
      ``order_selection_1``, … (its columns, with their dtypes) and
      ``order_selection_attrs`` (its ``attrs`` as JSON).

    Examples
    --------
    See :meth:`IdentifiedModel.save`; the file is a plain ``.npz``:

    >>> import numpy as np, control, cvib
    >>> sys = control.ss([[0.5]], [[1.0]], [[1.0]], [[0.0]], 1.0)
    >>> u = np.random.default_rng(6).standard_normal(300)
    >>> fit = cvib.n4sid(u, control.forced_response(sys, U=u).outputs, 1, dt=1.0,
    ...                  horizon=5, feedthrough=False)
    >>> import tempfile, pathlib
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     with np.load(fit.save(pathlib.Path(folder) / "m.npz")) as data:
    ...         int(data["format_version"]), str(data["kind"]), data["A"].shape
    (1, 'cvib.IdentifiedModel', (1, 1))
    """
    source = pathlib.Path(os.fspath(path))
    try:
        archive = np.load(source, allow_pickle=False)
    except FileNotFoundError:
        raise
    except (OSError, ValueError) as err:
        raise ValueError(f"{source} is not a saved cvib model (.npz): {err}") from None
    if not isinstance(archive, np.lib.npyio.NpzFile):
        raise ValueError(f"{source} is not a saved cvib model: a .npy array, not an .npz")
    with archive as data:
        keys = set(data.files)
        if "format_version" not in keys or "kind" not in keys or str(data["kind"]) != _KIND:
            raise ValueError(
                f"{source} is not a saved cvib model: it has no format_version and kind "
                f"{_KIND!r} (keys: {sorted(keys)[:8]})"
            )
        version = int(data["format_version"])
        if version != FORMAT_VERSION:
            raise ValueError(
                f"{source} has format_version {version}; this cvib reads format_version "
                f"{FORMAT_VERSION} only (a file of a newer cvib needs that cvib)"
            )
        missing = sorted({"A", "B", "C", "D", "dt", *_ARRAYS, *_INTS, *_STRS} - keys)
        if missing:
            raise ValueError(f"{source} is an incomplete cvib model file: no {missing}")
        model = _system_from_state(
            {
                "A": data["A"],
                "B": data["B"],
                "C": data["C"],
                "D": data["D"],
                "dt": float(data["dt"]),
                "inputs": data["input_labels"].tolist(),
                "outputs": data["output_labels"].tolist(),
                "states": data["state_labels"].tolist(),
                "name": str(data["name"]),
            }
        )
        table = None
        if "order_selection_columns" in keys:
            names = data["order_selection_columns"].tolist()
            table = pd.DataFrame(
                {name: data[f"order_selection_{k}"] for k, name in enumerate(names)}
            )
            table.attrs.update(json.loads(str(data["order_selection_attrs"])))
        return IdentifiedModel(
            model=model,
            order_selection=table,
            **{name: np.array(data[name]) for name in _ARRAYS},
            **{name: int(data[name]) for name in _INTS},
            **{name: str(data[name]) for name in _STRS},
        )
