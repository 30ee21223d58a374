"""The stabilization diagram (cvib.stabilization): its target on a 3-mode record, bad input."""

import warnings

import control
import numpy as np
import pandas as pd
import pytest

import cvib
from cvib.stabilization import STATUSES, plot_stabilization

DT = 0.005
F_TRUE = np.array([8.0, 21.0, 47.0])
ZETA_TRUE = np.array([0.02, 0.015, 0.01])
ORDERS = range(1, 31)
TRUE_ORDER = 6


def three_modes(seed, n_samples=4000, snr_db=20.0, outputs=1):
    """A 3-mode structure sampled at 200 Hz, white-noise input, output noise at `snr_db`."""
    rng = np.random.default_rng(seed)
    wn = 2 * np.pi * F_TRUE
    A = np.zeros((6, 6))
    B = np.zeros((6, 1))
    C = np.zeros((outputs, 6))
    shapes = np.array([[1.0, 0.8, 0.5, 0.2], [0.6, -0.9, 1.0, -0.4], [0.3, -0.5, -0.9, 1.0]])
    for k in range(3):
        block = [[0, 1], [-(wn[k] ** 2), -2 * ZETA_TRUE[k] * wn[k]]]
        A[2 * k : 2 * k + 2, 2 * k : 2 * k + 2] = block
        B[2 * k + 1, 0] = wn[k] ** 2 * [1.0, 0.7, 0.5][k]
        C[:, 2 * k] = shapes[k, :outputs] if outputs > 1 else 1.0
    plant = control.ss(A, B, C, 0).sample(DT)
    u = rng.standard_normal(n_samples)
    y = np.atleast_2d(control.forced_response(plant, U=u).outputs).T
    y = y + 10 ** (-snr_db / 20) * y.std(axis=0) * rng.standard_normal(y.shape)
    return u, y


def _near_true(f_hz, tol=0.02):
    return np.min(np.abs(np.asarray(f_hz)[:, None] - F_TRUE) / F_TRUE, axis=1) <= tol


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("outputs", [1, 3])
def test_three_modes_at_20_db_meet_the_target(seed, outputs):
    u, y = three_modes(seed, outputs=outputs)
    table = cvib.stabilization_diagram(u, y, dt=DT, orders=ORDERS)
    stable = table[table["stable"]]
    spurious = ~_near_true(stable["frequency_hz"])
    assert spurious.mean() <= 0.2, stable[spurious]
    above = [n for n in ORDERS if n > TRUE_ORDER]
    for f in F_TRUE:
        hit = stable.loc[np.abs(stable["frequency_hz"] - f) / f <= 0.02, "order"].unique()
        share = np.isin(above, hit).mean()
        assert share >= 0.8, (f, share)


def test_significance_is_what_removes_the_spurious_poles():
    # without the contribution criterion, persistent noise poles are marked stable
    u, y = three_modes(0)
    plain = cvib.stabilization_diagram(u, y, dt=DT, orders=ORDERS, min_contribution=0.0)
    marked = cvib.stabilization_diagram(u, y, dt=DT, orders=ORDERS)
    plain_spurious = (~_near_true(plain.loc[plain["stable"], "frequency_hz"])).sum()
    assert (~_near_true(marked.loc[marked["stable"], "frequency_hz"])).sum() < plain_spurious


def test_table_columns_and_true_damping():
    u, y = three_modes(1)
    table = cvib.stabilization_diagram(u, y, dt=DT, orders=range(6, 13))
    for column in ("order", "frequency_hz", "damping", "stable", "contribution", "status"):
        assert column in table
    assert set(table["status"]) <= set(STATUSES)
    assert table.attrs["horizon"] * 1 > 12
    stable = table[table["stable"]]
    for f, zeta in zip(F_TRUE, ZETA_TRUE, strict=True):
        rows = stable[np.abs(stable["frequency_hz"] - f) / f <= 0.01]
        assert len(rows) > 0
        assert np.all(np.abs(rows["damping"] - zeta) <= 0.3 * zeta)


@pytest.mark.parametrize("orders", [[0, 2], [-1], []])
def test_bad_orders_are_a_value_error_naming_orders(orders):
    u, y = three_modes(0, n_samples=1000)
    with pytest.raises(ValueError, match="orders"):
        cvib.stabilization_diagram(u, y, dt=DT, orders=orders)


@pytest.mark.parametrize("orders", [[2.0, 3], [True], "abc", 5, [2, np.nan]])
def test_orders_that_are_not_integers_are_a_type_error_naming_orders(orders):
    # as n4sid's order: a float or a bool is a TypeError, not silently rounded
    u, y = three_modes(0, n_samples=1000)
    with pytest.raises(TypeError, match="orders"):
        cvib.stabilization_diagram(u, y, dt=DT, orders=orders)


@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        ({"horizon": 2.0}, TypeError, "horizon must be an integer"),
        ({"horizon": 0}, ValueError, "horizon must be >= 1"),
        ({"method": "bogus"}, ValueError, "method must be one of"),
        ({"weighting": "bogus"}, ValueError, "weighting must be one of"),
        ({"mac_min": 1.5}, ValueError, "mac_min"),
        ({"min_contribution": 1.0}, ValueError, "min_contribution"),
        ({"freq_tol": 0.0}, ValueError, "freq_tol"),
    ],
)
def test_arguments_are_checked_as_n4sid_checks_them(kwargs, error, match):
    u, y = three_modes(0, n_samples=1000)
    with pytest.raises(error, match=match):
        cvib.stabilization_diagram(u, y, dt=DT, orders=[2, 4], **kwargs)
    if "horizon" in kwargs or "method" in kwargs or "weighting" in kwargs:
        with pytest.raises(error, match=match):  # the same error as n4sid's
            cvib.n4sid(u, y, 2, dt=DT, **kwargs)


def test_the_module_is_the_module_and_the_old_call_is_deprecated():
    import cvib.stabilization as module

    assert module.plot_stabilization is plot_stabilization
    assert module.stabilization_diagram is cvib.stabilization_diagram
    u, y = three_modes(0, n_samples=1000)
    new = cvib.stabilization_diagram(u, y, dt=DT, orders=[2, 4])
    with pytest.warns(DeprecationWarning, match="stabilization_diagram"):
        old = cvib.stabilization(u, y, dt=DT, orders=[2, 4])
    pd.testing.assert_frame_equal(old, new)
    with pytest.warns(DeprecationWarning, match="stabilization_diagram"):
        from cvib.stabilization import stabilization  # noqa: F401


def test_tables_of_two_records_concatenate():
    tables = [
        cvib.stabilization_diagram(*three_modes(seed, n_samples=1000), dt=DT, orders=[2, 4])
        for seed in (0, 1)
    ]
    both = pd.concat(tables, ignore_index=True)
    assert len(both) == sum(len(t) for t in tables)
    assert isinstance(tables[0].attrs["singular_values"], tuple)


def test_orders_at_or_above_horizon_times_outputs_are_rejected():
    u, y = three_modes(0, n_samples=1000)
    with pytest.raises(ValueError, match="orders"):
        cvib.stabilization_diagram(u, y, dt=DT, orders=[2, 10], horizon=10)


def test_orders_too_high_for_the_record_are_dropped_with_a_warning():
    u, y = three_modes(0, n_samples=200)  # at most 33 block rows of one output
    with pytest.warns(UserWarning, match="orders"):
        table = cvib.stabilization_diagram(u, y, dt=DT, orders=[4, 6, 40, 80])
    assert set(table["order"]) == {4, 6}


def test_a_record_too_short_for_any_order_is_a_clear_error():
    u, y = three_modes(0, n_samples=200)
    with pytest.raises(ValueError, match="orders"):
        cvib.stabilization_diagram(u, y, dt=DT, orders=[60, 80])
    with pytest.raises(ValueError, match="too short"):
        cvib.stabilization_diagram(u[:5], y[:5], dt=DT)


def test_no_linalg_error_from_inside_on_nasty_data():
    rng = np.random.default_rng(3)
    u = rng.standard_normal(600)
    y = np.cumsum(rng.standard_normal(600))  # a random walk: unstable-looking poles
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        table = cvib.stabilization_diagram(u, y, dt=DT, orders=range(1, 21))
    assert len(table) > 0


def test_plot_draws_every_status():
    import matplotlib

    matplotlib.use("Agg")
    u, y = three_modes(0, n_samples=2000)
    table = cvib.stabilization_diagram(u, y, dt=DT, orders=range(1, 16))
    ax = plot_stabilization(table, y)
    lines = ax.get_lines()
    assert [line.get_label() for line in lines] == list(STATUSES)
    # each status's poles, every one of them and no other, in a marker of its own
    finite = table[np.isfinite(table["frequency_hz"])]
    for status, line in zip(STATUSES, lines, strict=True):
        rows = finite[finite["status"] == status]
        assert len(rows) > 0, f"the record gives no {status!r} pole: the test shows nothing"
        np.testing.assert_array_equal(line.get_xdata(), rows["frequency_hz"], err_msg=status)
        np.testing.assert_array_equal(line.get_ydata(), rows["order"], err_msg=status)
        assert line.get_linestyle() == "None" and line.get_marker() not in ("", "None")
    looks = {(line.get_marker(), line.get_color()) for line in lines}
    assert len(looks) == len(STATUSES)
    assert sum(len(line.get_xdata()) for line in lines) == len(finite)
    # the legend names the four statuses; the output spectrum is drawn behind
    assert [t.get_text() for t in ax.get_legend().get_texts()] == list(STATUSES)
    (back,) = [other for other in ax.figure.axes if other is not ax]
    assert len(back.get_lines()) == 1 and len(back.get_lines()[0].get_xdata()) > 10
    assert ax.get_xlim() == (0.0, 100.0)
