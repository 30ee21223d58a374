"""Tests of cvib.metrics against hand-computed values."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from cvib import metrics


def test_rmse_closed_form():
    y = np.array([0.0, 1.0, 2.0, 3.0])
    assert metrics.rmse(y, y + 2.0) == pytest.approx(2.0)
    assert metrics.rmse(y, y) == 0.0
    assert metrics.rmse([1.0, -1.0], [0.0, 0.0]) == pytest.approx(1.0)


def test_nrmse_fit_closed_form():
    y = np.array([1.0, 2.0, 3.0, 4.0])  # ‖y − mean‖ = sqrt(5)
    assert metrics.nrmse_fit(y, y) == pytest.approx(100.0)
    assert metrics.nrmse_fit(y, np.full(4, 2.5)) == pytest.approx(0.0)
    err = np.array([1.0, -1.0, 1.0, -1.0])  # ‖err‖ = 2
    assert metrics.nrmse_fit(y, y + err) == pytest.approx(100 * (1 - 2 / np.sqrt(5)))
    assert metrics.nrmse_fit(y, -y) < 0


def test_per_channel():
    y = np.column_stack([[1.0, 2.0, 3.0], [0.0, 0.0, 3.0]])
    y_hat = y + np.array([[0.0, 1.0]])
    np.testing.assert_allclose(metrics.rmse(y, y_hat), [0.0, 1.0])
    fit = metrics.nrmse_fit(y, y_hat)
    assert fit.shape == (2,)
    assert fit[0] == pytest.approx(100.0)
    assert fit[1] == pytest.approx(100 * (1 - np.sqrt(3) / np.sqrt(6)))


def test_errors():
    with pytest.raises(ValueError, match="same shape"):
        metrics.rmse([1.0, 2.0], [1.0])
    with pytest.raises(ValueError, match="y_hat must be finite"):
        metrics.nrmse_fit([1.0, 2.0], [1.0, np.nan])
    with pytest.raises(ValueError, match="must not be constant"):
        metrics.nrmse_fit([1.0, 1.0], [1.0, 2.0])
    with pytest.raises(TypeError, match="y must be array-like"):
        metrics.rmse(["a"], [1.0])


def test_a_diverged_model_gives_finite_numbers_without_overflow():
    # a diverged simulation: finite values whose squares overflow (issue 18)
    y = np.array([1.0, -1.0, 1.0, -1.0])
    y_hat = np.array([1e200, -1e250, 1e300, -1e306])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no RuntimeWarning either
        r = metrics.rmse(y, y_hat)
        fit = metrics.nrmse_fit(y, y_hat)
    assert r == pytest.approx(1e306 / 2, rel=1e-12)  # sqrt(mean): the last term dominates
    assert fit == pytest.approx(100 * (1 - 1e306 / 2), rel=1e-12)  # ‖y − mean(y)‖ = 2
    # the two columns of a 2-D pair are each handled, and a huge y as well
    both = metrics.rmse(np.c_[y, 1e300 * y], np.c_[y + 1.0, -1e300 * y])
    np.testing.assert_allclose(both, [1.0, 2e300], rtol=1e-12)
    assert metrics.nrmse_fit(1e300 * y, -1e300 * y) == pytest.approx(-100.0, rel=1e-12)
    # and values so small that their squares underflow are not taken for a constant
    assert metrics.nrmse_fit(1e-200 * y, 0.5e-200 * y) == pytest.approx(50.0, rel=1e-12)
    assert metrics.rmse(1e-200 * y, 0.5e-200 * y) == pytest.approx(0.5e-200, rel=1e-12)


def test_a_constant_channel_is_named():
    y = np.column_stack([[1.0, 2.0, 3.0], [4.0, 4.0, 4.0]])
    with pytest.raises(ValueError, match=r"y must not be constant \(channel \[1\]\)"):
        metrics.nrmse_fit(y, y)
