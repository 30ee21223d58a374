"""cvib.book.ac_estimators.estimate_ac: the three estimators of A, C, exact and biased.

In a file of its own (not test_subspace.py) so that it stays apart from n4sid's tests.
"""

from __future__ import annotations

import control
import numpy as np
import pytest

from cvib.book import studies
from cvib.book.ac_estimators import AC_ESTIMATORS, ACEstimate, estimate_ac
from cvib.book.protocol import nearest_mode


def _system(n_in: int, n_out: int) -> control.StateSpace:
    """A 4th-order discrete system, two pole pairs (|z| 0.95 and 0.8), random B, C, D."""
    rng = np.random.default_rng(3)
    blocks = [
        r * np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        for r, a in ((0.95, 0.3), (0.8, 1.2))
    ]
    A = np.block([[blocks[0], np.zeros((2, 2))], [np.zeros((2, 2)), blocks[1]]])
    T = rng.standard_normal((4, 4)) + 3 * np.eye(4)
    A = np.linalg.solve(T, A @ T)
    B = rng.standard_normal((4, n_in))
    C = rng.standard_normal((n_out, 4))
    D = rng.standard_normal((n_out, n_in))
    return control.ss(A, B, C, D, 1.0)


@pytest.mark.parametrize("estimator", AC_ESTIMATORS)
@pytest.mark.parametrize("n_in, n_out", [(1, 1), (2, 2)])
def test_noise_free_data_give_the_true_poles(estimator, n_in, n_out):
    # Noise-free data of a minimal system: O_i = Γ_i X_i exactly, and each estimator's
    # least squares is consistent with zero residual. The poles are simple and the
    # record well excited, so they come out to rounding: 1e-8 is far above it.
    true = _system(n_in, n_out)
    u = np.random.default_rng(0).standard_normal((1500, n_in))
    y = control.forced_response(true, U=u.T).outputs.T.reshape(1500, n_out)
    for feedthrough in (False, True):
        est = estimate_ac(u, y, 4, horizon=6, estimator=estimator, feedthrough=feedthrough)
        assert isinstance(est, ACEstimate) and est.estimator == estimator
        assert est.A.shape == (4, 4) and est.C.shape == (n_out, 4)
        want = np.linalg.eigvals(true.A)
        got = est.poles
        assert np.max(np.abs(np.sort_complex(got) - np.sort_complex(want))) < 1e-8
        # four singular values carry the system, the rest are rounding
        assert est.singular_values[4] < 1e-8 * est.singular_values[0]


def _zeta_errors(n_samples: int, horizon: int, seeds: range) -> dict[str, np.ndarray]:
    f1 = studies.two_mode_hz()[0]
    out: dict[str, list[float]] = {e: [] for e in AC_ESTIMATORS}
    for seed in seeds:
        u, y = studies.two_mode_record(n_samples, 20.0, rng=seed)
        for e in AC_ESTIMATORS:
            poles = estimate_ac(u, y, 4, horizon=horizon, estimator=e).poles
            zeta = nearest_mode(poles, 1e-3, f1)[1]
            out[e].append(100 * (zeta / studies.TWO_MODE_ZETA - 1))
    return {e: np.array(v) for e, v in out.items()}


def test_shifted_states_carry_the_short_horizon_bias():
    # Two-mode beam, 1e4 samples at 20 dB, 10 block rows (a third of the 32.8 Hz period):
    # the shifted-states estimator overestimates ζ₁ by about 30 % on every record, the
    # other two are within the scatter of a few percent (chapter 08 measures all three).
    # The thresholds sit far from both sides, so any CPU's rounding is irrelevant.
    short = _zeta_errors(10_000, 10, range(2))
    assert np.all(short["shifted-states"] > 15.0)
    assert np.all(np.abs(short["gamma-shift"]) < 5.0)
    assert np.all(np.abs(short["two-windows"]) < 5.0)
    # a bias of the horizon: at 40 block rows the same estimator is within a few percent
    long = _zeta_errors(10_000, 40, range(1))
    assert np.all(np.abs(long["shifted-states"]) < 5.0)


def test_errors_name_the_argument():
    u = np.random.default_rng(1).standard_normal(400)
    y = np.convolve(u, [0.0, 1.0, 0.5])[:400]
    with pytest.raises(ValueError, match="estimator"):
        estimate_ac(u, y, 2, horizon=5, estimator="states")
    with pytest.raises(ValueError, match="horizon=80 is too long"):
        estimate_ac(u, y, 2, horizon=80)
    with pytest.raises(ValueError, match="order must be at most"):
        estimate_ac(u, y, 5, horizon=5)
    with pytest.raises(ValueError, match="y must have 400 samples"):
        estimate_ac(u, y[:-1], 2, horizon=5)
    with pytest.raises(TypeError, match="horizon"):
        estimate_ac(u, y, 2, horizon=5.0)
    with pytest.raises(TypeError, match="feedthrough"):
        estimate_ac(u, y, 2, horizon=5, feedthrough="yes")
