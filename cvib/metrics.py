"""Goodness-of-fit measures for identified models.

Both functions compare a measured output ``y`` with a model output ``y_hat`` of the same
shape, channel by channel (columns of a 2-D array). They do not care whether ``y_hat`` is a
*simulation* (the model driven by the input alone, e.g.
:meth:`cvib.subspace.IdentifiedModel.simulate`) or a *k-step-ahead prediction* (the model
corrected by the measured output up to ``k`` samples earlier,
:meth:`cvib.subspace.IdentifiedModel.predict`): say which one you report, because a one-step
prediction fit of a fast-sampled system is close to 100 % whatever the model (even
"the next sample equals the last one" scores high when the signal barely moves between
samples).

Definitions (``N`` samples, one channel)::

    rmse      = sqrt( (1/N) · Σ (y[k] − ŷ[k])² )                 (units of y)
    nrmse_fit = 100 · (1 − ‖y − ŷ‖₂ / ‖y − mean(y)‖₂)           (percent)

``nrmse_fit`` is the percentage fit that MATLAB's ``compare`` and ``goodnessOfFit(…,
'NRMSE')`` report (as ``100·(1 − cost)``): 100 % is a perfect fit, 0 % is no better than the
constant ``mean(y)``, and it is negative for a model worse than that constant.

Examples
--------
>>> import numpy as np
>>> from cvib import metrics
>>> y = np.array([1.0, 2.0, 3.0, 4.0])
>>> float(metrics.rmse(y, y + 0.5))
0.5
>>> round(float(metrics.nrmse_fit(y, y + 0.1 * np.array([1, -1, 1, -1]))), 3)
91.056
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ._validate import check_array, noun

__all__ = ["nrmse_fit", "rmse"]


def _pair(y: Any, y_hat: Any) -> tuple[np.ndarray, np.ndarray]:
    y = check_array("y", y, ndim=(1, 2), min_length=1)
    y_hat = check_array("y_hat", y_hat, ndim=(1, 2), min_length=1)
    if y.shape != y_hat.shape:
        raise ValueError(f"y and y_hat must have the same shape, got {y.shape} and {y_hat.shape}")
    return y, y_hat


def rmse(y: Any, y_hat: Any) -> float | np.ndarray:
    """Root-mean-square error between a measured and a model output.

    Parameters
    ----------
    y : array_like, shape (n_samples,) or (n_samples, n_channels)
        Measured output (any unit, e.g. µm).
    y_hat : array_like, same shape as `y`
        Model output: simulated or k-step-ahead predicted.

    Returns
    -------
    float or ndarray
        ``sqrt(mean((y - y_hat)**2))`` in the units of `y`: a float for 1-D input, one value
        per channel (shape ``(n_channels,)``) for 2-D input.

    Raises
    ------
    ValueError
        If the shapes differ, or either array holds NaN or inf.

    Examples
    --------
    >>> rmse([0.0, 0.0, 0.0, 0.0], [1.0, -1.0, 1.0, -1.0])
    1.0
    >>> rmse([[0.0, 1.0], [0.0, 1.0]], [[3.0, 1.0], [-3.0, 1.0]]).tolist()  # per channel
    [3.0, 0.0]
    """
    y, y_hat = _pair(y, y_hat)
    with np.errstate(over="ignore", under="ignore"):
        value = np.sqrt(np.mean((y - y_hat) ** 2, axis=0))
    if not np.all(np.isfinite(value)) or np.any((value == 0) & np.any(y != y_hat, axis=0)):
        # squares beyond the float range (a diverged model) or below it: scaled first
        value = 2.0 * (_half_norm(y, y_hat) / np.sqrt(len(y)))
    return float(value) if np.ndim(value) == 0 else value


def nrmse_fit(y: Any, y_hat: Any) -> float | np.ndarray:
    """Normalised-RMSE percentage fit, as MATLAB's ``compare`` reports it.

    ``fit = 100 · (1 − ‖y − y_hat‖₂ / ‖y − mean(y)‖₂)`` per channel, where the mean is over
    time. 100 % is perfect, 0 % equals predicting the constant mean, negative is worse.

    Parameters
    ----------
    y : array_like, shape (n_samples,) or (n_samples, n_channels)
        Measured output (any unit).
    y_hat : array_like, same shape as `y`
        Model output: simulated or k-step-ahead predicted (say which when you report it).

    Returns
    -------
    float or ndarray
        Fit in percent: a float for 1-D input, one value per channel for 2-D input.

    Raises
    ------
    ValueError
        If the shapes differ, either array holds NaN or inf, or a channel of `y` is constant
        (the fit is undefined: ``‖y − mean(y)‖ = 0``).

    Examples
    --------
    >>> y = [1.0, -1.0, 1.0, -1.0]
    >>> nrmse_fit(y, y), nrmse_fit(y, [0.0, 0.0, 0.0, 0.0]), nrmse_fit(y, [0.5, -0.5, 0.5, -0.5])
    (100.0, 0.0, 50.0)
    """
    y, y_hat = _pair(y, y_hat)
    with np.errstate(over="ignore", under="ignore"):
        spread = np.linalg.norm(y - np.mean(y, axis=0), axis=0)
        misfit = np.linalg.norm(y - y_hat, axis=0)
    if not (np.all(np.isfinite(misfit)) and np.all(np.isfinite(spread)) and np.all(spread > 0)):
        # squares beyond the float range (a diverged model, or values below 1e-154 whose
        # squares underflow): the same norms, scaled before squaring
        spread = _half_norm(y, np.mean(y / 2.0, axis=0) * 2.0)
        misfit = _half_norm(y, y_hat)
    if np.any(spread == 0):
        flat = np.flatnonzero(np.atleast_1d(spread) == 0).tolist()
        where = "" if y.ndim == 1 else f" ({noun(len(flat), 'channel')} {flat})"
        raise ValueError(
            f"y must not be constant{where}: nrmse_fit divides by ‖y − mean(y)‖, found 0"
        )
    value = 100.0 * (1.0 - misfit / spread)
    return float(value) if np.ndim(value) == 0 else value


def _half_norm(a: np.ndarray, b: Any = 0.0) -> np.ndarray:
    """``‖a − b‖ / 2`` over axis 0, without overflow for any finite ``a`` and ``b``.

    The halves ``a / 2 − b / 2`` cannot overflow, and are scaled by their largest magnitude
    before they are squared.
    """
    d = a / 2.0 - np.asarray(b) / 2.0
    scale = np.max(np.abs(d), axis=0)
    return scale * np.linalg.norm(d / np.where(scale > 0, scale, 1.0), axis=0)
