"""cvib.n4sid against SLICOT's published IB01AD / IB01BD / IB01CD example results.

Data and results: ``cvib/datasets/external/slicot-ib01/`` (SLICOT Reference, BSD-3-Clause). The
example has one input, one output, 1000 samples, 15 block rows and no mean removed.

Tolerances follow from the printed precision. The singular values are printed with 4
decimals, so they must agree to 5e-5. IB01BD prints A, B, C, D, K with 4 decimals: rounding
each entry by up to 5e-5 moves the eigenvalues of the printed A by up to ~4e-4 (95th
percentile, checked below by perturbing the printed matrix), which bounds the A comparison.
SLICOT's combined method (METH='C') takes A and C from the MOESP observability matrix, as
``estimator="shift"`` does, but its N4SID step for B, D and the covariances is implemented
differently in detail (Sima 1996); our B, D, K come from Van Overschee & De Moor's Figure 4.8
regression, so the eigenvalues of A − KC and the frequency response agree to ~1e-3 and ~1 %,
not to 4 decimals.
"""

from __future__ import annotations

import numpy as np
import pytest

import cvib
from cvib import datasets

DATA = datasets.folder("external") / "slicot-ib01"

SV_IB01AD = [
    69.8841,
    14.9963,
    3.6675,
    1.9677,
    0.3000,
    0.2078,
    0.1651,
    0.1373,
    0.1133,
    0.1059,
    0.0856,
    0.0784,
    0.0733,
    0.0678,
    0.0571,
]
A_IB01BD = np.array(
    [
        [0.8924, 0.3887, 0.1285, 0.1716],
        [-0.0837, 0.6186, -0.6273, -0.4582],
        [0.0052, 0.1307, 0.6685, -0.6755],
        [0.0055, 0.0734, -0.2148, 0.4788],
    ]
)
C_IB01BD = np.array([[-0.4442, 0.6663, 0.3961, 0.4102]])
B_IB01BD = np.array([[-0.2142], [-0.1968], [0.0525], [0.0361]])
D_IB01BD = np.array([[-0.0041]])
K_IB01BD = np.array([[-1.9513], [-0.1867], [0.6348], [-0.3486]])


def read_ib01():
    values = np.loadtxt(DATA / "IB01AD.dat", skiprows=2)
    return values[:1000], values[1000:]


@pytest.fixture(scope="module")
def fit():
    u, y = read_ib01()
    return cvib.n4sid(
        u, y, 4, dt=1.0, horizon=15, weighting="moesp", feedthrough=True, estimator="shift"
    )


def test_published_files_parse():
    text = (DATA / "IB01AD.res").read_text()
    printed = [float(v) for v in text.split("singular values are")[1].split()]
    assert printed == SV_IB01AD
    assert "order of the system is     4" in text
    u_bd = np.loadtxt(DATA / "IB01BD.dat", skiprows=3)
    np.testing.assert_array_equal(np.r_[read_ib01()], u_bd)


@pytest.mark.parametrize("method", ["qr", "correlation"])
def test_singular_values_match_ib01ad(method):
    u, y = read_ib01()
    m = cvib.n4sid(u, y, dt=1.0, horizon=15, weighting="moesp", feedthrough=True, method=method)
    np.testing.assert_allclose(m.singular_values, SV_IB01AD, atol=5e-5, rtol=0)
    assert m.order == 4


def _sorted_eig(M):
    return np.sort_complex(np.linalg.eigvals(M))


def test_printing_precision_bound_for_eigenvalues():
    # how far can the eigenvalues of the printed A be from those of the unrounded A? Rounding
    # each entry by up to 5e-5 moves them by 1.7e-4 (median) to 3.8e-4 (95th percentile)
    rng = np.random.default_rng(0)
    shifts = [
        np.max(
            np.abs(
                _sorted_eig(A_IB01BD + rng.uniform(-5e-5, 5e-5, (4, 4))) - _sorted_eig(A_IB01BD)
            )
        )
        for _ in range(500)
    ]
    assert 3e-4 < np.percentile(shifts, 95) < 4.5e-4


def test_eigenvalues_of_a_match_ib01bd(fit):
    np.testing.assert_allclose(_sorted_eig(fit.model.A), _sorted_eig(A_IB01BD), atol=4e-4)


def test_predictor_eigenvalues_match_ib01bd(fit):
    A, C = np.asarray(fit.model.A), np.asarray(fit.model.C)
    ours = _sorted_eig(A - fit.L @ C)
    theirs = _sorted_eig(A_IB01BD - K_IB01BD @ C_IB01BD)
    np.testing.assert_allclose(ours, theirs, atol=2e-3)


def test_frequency_response_matches_ib01bd(fit):
    z = np.exp(1j * np.linspace(0.0, np.pi, 64))

    def response(A, B, C, D):
        return np.array([(C @ np.linalg.solve(zk * np.eye(4) - A, B) + D)[0, 0] for zk in z])

    ours = response(*(np.asarray(x) for x in (fit.model.A, fit.model.B, fit.model.C, fit.model.D)))
    theirs = response(A_IB01BD, B_IB01BD, C_IB01BD, D_IB01BD)
    assert np.max(np.abs(ours - theirs)) / np.max(np.abs(theirs)) < 0.015


def read_ib01cd_results():
    """A, C, B, D as printed in IB01CD.res (4 decimals)."""
    text = (DATA / "IB01CD.res").read_text()

    def block(title, rows):
        values = text.split(title)[1].split("\n\n")[0].split()
        return np.array([float(v) for v in values]).reshape(rows, -1)

    return (
        block("state matrix A is", 4),
        block("input matrix B is", 4),
        block("output matrix C is", 1),
        block("input-output matrix D is", 1),
    )


def test_output_error_estimator_matches_ib01cd():
    # IB01CD: A, C from the MOESP observability matrix (as IB01BD), then B, D (and x0) by
    # output-error least squares on the whole record, which is what estimator="output-error"
    # does. Rounding the printed A, B, C to 4 decimals alone moves the frequency response by
    # up to 2.1e-3 of its peak (95th percentile): the agreement found, 1.2e-3, is at that
    # level; D agrees to its printed precision.
    A, B, C, D = read_ib01cd_results()
    np.testing.assert_array_equal(A, A_IB01BD)  # the same A, C as IB01BD
    np.testing.assert_array_equal(C, C_IB01BD)
    assert D[0, 0] == -0.0018
    u, y = read_ib01()
    fit = cvib.n4sid(
        u, y, 4, dt=1.0, horizon=15, weighting="moesp", feedthrough=True, estimator="output-error"
    )
    z = np.exp(1j * np.linspace(0.0, np.pi, 64))

    def response(A, B, C, D):
        return np.array([(C @ np.linalg.solve(zk * np.eye(4) - A, B) + D)[0, 0] for zk in z])

    ours = response(*(np.asarray(x) for x in (fit.model.A, fit.model.B, fit.model.C, fit.model.D)))
    theirs = response(A, B, C, D)
    assert np.max(np.abs(ours - theirs)) / np.max(np.abs(theirs)) < 2e-3
    assert fit.model.D[0, 0] == pytest.approx(-0.0018, abs=5e-5)
    # IB01CD's B is closer to ours than IB01BD's (N4SID-regression) B is
    ours_bd = response(A_IB01BD, B_IB01BD, C_IB01BD, D_IB01BD)
    assert np.max(np.abs(ours - theirs)) < np.max(np.abs(ours - ours_bd))
