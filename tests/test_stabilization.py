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


def test_the_module_is_the_module_and_calling_it_is_the_new_diagram():
    import cvib.stabilization as module

    assert module.plot_stabilization is plot_stabilization  # the reported AttributeError
    assert cvib.stabilization.plot_stabilization is plot_stabilization
    assert module.stabilization_diagram is cvib.stabilization_diagram
    from cvib.stabilization import stabilization

    u, y = three_modes(0, n_samples=1000)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no deprecation any more: the call is the new API
        by_module = cvib.stabilization(u, y, dt=DT, orders=range(2, 13))
    assert isinstance(by_module, cvib.Stabilization)
    pd.testing.assert_frame_equal(
        by_module.poles, stabilization(u, y, dt=DT, orders=range(2, 13)).poles
    )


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


# --- cvib.stabilization(u, y, ...): the diagram as modal analysts read it ---------------

F4 = np.array([8.0, 21.0, 47.0, 70.0])
ZETA4 = np.array([0.02, 0.015, 0.01, 0.005])
GAIN4 = np.array([1.0, 0.7, 0.5, 0.025])  # the 70 Hz mode: lightly damped, ~0.3 % share
SHAPES4 = np.array([[1.0, 0.8, 0.5], [0.6, -0.9, 1.0], [0.3, -0.5, -0.9], [1.0, -1.0, 0.7]])


def four_modes(seed, n_samples=4000, snr_db=20.0, outputs=1):
    """Four modes at 200 Hz sampling, the fourth weak; white-noise input, output noise."""
    rng = np.random.default_rng(seed)
    wn = 2 * np.pi * F4
    A = np.zeros((8, 8))
    B = np.zeros((8, 1))
    C = np.zeros((outputs, 8))
    for k in range(4):
        A[2 * k : 2 * k + 2, 2 * k : 2 * k + 2] = [[0, 1], [-(wn[k] ** 2), -2 * ZETA4[k] * wn[k]]]
        B[2 * k + 1, 0] = wn[k] ** 2 * GAIN4[k]
        C[:, 2 * k] = SHAPES4[k, :outputs] if outputs > 1 else 1.0
    plant = control.ss(A, B, C, 0).sample(DT)
    u = rng.standard_normal(n_samples)
    y = np.atleast_2d(control.forced_response(plant, U=u).outputs).T
    y = y + 10 ** (-snr_db / 20) * y.std(axis=0) * rng.standard_normal(y.shape)
    return u, y, plant


#: Tolerances of the recovered modes against the truth at 20 dB, 4 000 samples: frequency
#: within 0.2 % (the poles' scatter over orders is ~0.05 %), damping within 15 % relative
#: (its scatter ~5 %: damping is the worst-conditioned modal parameter).
F_RTOL, ZETA_RTOL = 0.002, 0.15


def test_the_weak_mode_is_below_the_old_one_percent_rule():
    # the premise of the next test: the 70 Hz mode carries well under 1 % of the response
    truth = cvib.modal_table(four_modes(0)[2])
    share = truth.loc[np.argmin(np.abs(truth["frequency_hz"] - 70.0)), "contribution"]
    assert 0.001 < share < 0.01


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("outputs", [1, 3])
def test_modes_recover_every_true_mode_and_no_other(seed, outputs):
    u, y, _ = four_modes(seed, outputs=outputs)
    result = cvib.stabilization(u, y, dt=DT, orders=range(1, 31))
    modes = result.modes
    assert len(modes) == len(F4), modes[["frequency_hz", "damping", "n_orders", "snr_db"]]
    np.testing.assert_allclose(modes["frequency_hz"], F4, rtol=F_RTOL)
    np.testing.assert_allclose(modes["damping"], ZETA4, rtol=ZETA_RTOL)
    assert modes["n_orders"].min() >= 15  # each mode repeats over most orders above 8
    if outputs > 1:
        # the shapes are those of the truth (MAC) and nearly real (MPC)
        shapes = modes[[f"shape_{o}" for o in range(outputs)]].to_numpy(complex)
        for k in range(4):
            phi, true = shapes[k], SHAPES4[k, :outputs]
            mac = np.abs(phi.conj() @ true) ** 2 / (np.vdot(phi, phi).real * true @ true)
            assert mac > 0.99, (k, mac)
        assert modes["mpc"].min() > 0.95
    else:
        assert modes["mpc"].isna().all()


def test_the_modes_table_has_the_modal_table_columns():
    u, y, plant = four_modes(0, outputs=3)
    result = cvib.stabilization(u, y, dt=DT, orders=range(1, 31))
    truth = cvib.modal_table(plant)
    assert list(result.modes.columns[: len(truth.columns)]) == list(truth.columns)
    for column in ("n_orders", "mpc", "order", "snr_db"):
        assert column in result.modes
    # the contribution is reported, not used as a cut-off: the weak mode is there with it
    np.testing.assert_allclose(
        result.modes["contribution"], truth["contribution"], rtol=0.5, atol=0.002
    )
    assert result.modes["contribution"].iloc[3] < 0.01
    # every pole of a mode is stable and within the cluster's spread
    members = result.poles[result.poles["mode"] >= 0]
    assert members["stable"].all()
    for k, mode in result.modes.iterrows():
        f = members.loc[members["mode"] == k, "frequency_hz"]
        assert len(f) == mode["n_orders"] and f.nunique() == len(f)
        assert np.all(np.abs(f - mode["frequency_hz"]) <= 0.02 * mode["frequency_hz"])


def test_the_snr_criterion_removes_a_persistent_noise_pole():
    # seed 1 with one output has a noise pole near 50 Hz stable over 15 orders (no MAC
    # to reject it); its residue is ~1e-6 of the response, far below the noise floor
    u, y, _ = four_modes(1)
    everything = cvib.stabilization(u, y, dt=DT, orders=range(1, 31), min_snr=0.0)
    judged = cvib.stabilization(u, y, dt=DT, orders=range(1, 31))
    extra = everything.modes[~_near(everything.modes["frequency_hz"], F4)]
    assert len(extra) >= 1 and extra["snr_db"].max() < 0.0
    assert len(judged.modes) == len(F4)
    assert (judged.modes["snr_db"] > 10.0).all()


def _near(f_hz, truth, tol=0.02):
    return np.min(np.abs(np.asarray(f_hz)[:, None] - truth) / truth, axis=1) <= tol


def test_an_unstable_pole_is_not_a_mode_and_breaks_nothing():
    # a slowly growing drift on the output: the models get a real pole outside the unit
    # circle at every order; it is marked not admissible, the rest is unchanged
    u, y, _ = four_modes(0, outputs=3)
    k = np.arange(len(u))
    drifting = y + 0.5 * y.std() * np.exp(k / len(u) * 3.0)[:, None] * [1.0, 0.5, -0.3]
    result = cvib.stabilization(u, drifting, dt=DT, orders=range(1, 31))
    poles = result.poles
    outside = poles[poles["magnitude"] >= 1.0]
    assert len(outside) > 0, "the drift gives no unstable pole: the test shows nothing"
    assert not outside["admissible"].any() and not outside["stable"].any()
    assert (outside["mode"] == -1).all()
    assert np.all(np.isfinite(poles["frequency_hz"]))
    assert len(result.modes) == len(F4)
    np.testing.assert_allclose(result.modes["frequency_hz"], F4, rtol=F_RTOL)
    assert np.all(np.isfinite(result.modes[["frequency_hz", "damping", "snr_db"]]))


def test_real_poles_are_flagged_and_never_modes():
    u, y, _ = four_modes(0)
    poles = cvib.stabilization(
        u, np.cumsum(y, axis=0) * 0.01 + y, dt=DT, orders=range(1, 21)
    ).poles
    real = poles[poles["real"]]
    assert len(real) > 0
    assert not real["admissible"].any() and (real["mode"] == -1).all()


def test_the_poles_of_every_order_come_from_one_factorization():
    # order n's A is the shift-invariance least squares of the first n columns of the
    # largest order's observability matrix: the same poles as n4sid's "shift" estimator
    # would give at that horizon, within rounding
    u, y, _ = four_modes(0)
    result = cvib.stabilization(u, y, dt=DT, orders=[8, 12, 20], horizon=30)
    fit = cvib.n4sid(u, y, 8, dt=DT, horizon=30, estimator="shift", feedthrough=False)
    ours = np.sort_complex(result.poles.loc[result.poles["order"] == 8, "pole"].to_numpy())
    theirs = np.linalg.eigvals(fit.model.A)
    theirs = np.sort_complex(theirs[theirs.imag >= -1e-12])
    np.testing.assert_allclose(ours, theirs, rtol=1e-8, atol=1e-10)


def test_poles_tables_of_two_records_concatenate():
    results = [
        cvib.stabilization(*three_modes(seed, n_samples=1000), dt=DT, orders=range(2, 13))
        for seed in (0, 1)
    ]
    both = pd.concat([r.poles for r in results], ignore_index=True)
    assert len(both) == sum(len(r.poles) for r in results)
    assert all(np.isscalar(v) for v in results[0].poles.attrs.values())


def test_bad_input_is_a_value_error_naming_the_argument_and_shapes():
    u, y = three_modes(0, n_samples=1000, outputs=3)
    with pytest.raises(ValueError, match=r"u and y .*\(1000,\).*\(999, 3\)"):
        cvib.stabilization(u, y[:999], dt=DT, orders=[2, 4])
    for orders in ([0, 2], [-3], []):
        with pytest.raises(ValueError, match="orders"):
            cvib.stabilization(u, y, dt=DT, orders=orders)
    for orders in ([2.5, 4], "abc", [True]):
        with pytest.raises(TypeError, match="orders"):
            cvib.stabilization(u, y, dt=DT, orders=orders)
    for kwargs, match in (
        ({"freq_tol": 0.0}, "freq_tol"),
        ({"mac_min": 2.0}, "mac_min"),
        ({"max_damping": 0.0}, "max_damping"),
        ({"min_snr": -1.0}, "min_snr"),
        ({"cluster_distance": 0.0}, "cluster_distance"),
        ({"min_orders": 0}, "min_orders"),
        ({"dt": -1.0}, "dt"),
    ):
        with pytest.raises(ValueError, match=match):
            cvib.stabilization(u, y, **{"dt": DT, "orders": [2, 4], **kwargs})


def test_plot_draws_the_poles_and_a_line_at_each_mode():
    import matplotlib

    matplotlib.use("Agg")
    u, y, _ = four_modes(0, n_samples=2000)
    result = cvib.stabilization(u, y, dt=DT, orders=range(1, 21))
    ax = result.plot(y)
    markers = [line for line in ax.get_lines() if line.get_label() in STATUSES]
    assert sum(len(line.get_xdata()) for line in markers) == len(result.poles)
    stable_line = next(line for line in markers if line.get_label() == "stable")
    assert len(stable_line.get_xdata()) == int(result.poles["stable"].sum())
    vertical = [line for line in ax.get_lines() if line.get_label() not in STATUSES]
    np.testing.assert_allclose(
        sorted(line.get_xdata()[0] for line in vertical), result.modes["frequency_hz"]
    )
    assert "4 modes" in repr(result)


def test_a_strongly_unstable_pole_does_not_stop_the_modes_evidence():
    # the modes' contribution and SNR come from an output-error fit over the record: with
    # a pole at z = 1.2 its regressors overflow (the fit fails for every mode, the old
    # table's all-NaN contributions); the stable part of the model fits as it should
    import scipy.linalg

    from cvib._lti import frequency_response
    from cvib.stabilization import _output_error_bx0, _stable_part

    u, y, plant = four_modes(0)
    A = scipy.linalg.block_diag(plant.A, [[1.2]])
    C = np.hstack([plant.C, [[1.0]]])
    assert _output_error_bx0(A, C, u[:, None], y) is None
    A1, C1 = _stable_part(A, C)
    assert A1.shape == (8, 8)
    np.testing.assert_allclose(
        np.sort_complex(np.linalg.eigvals(A1)), np.sort_complex(plant.poles()), rtol=1e-10
    )
    B1, _ = _output_error_bx0(A1, C1, u[:, None], y)
    fitted = control.ss(A1, B1, C1, 0, DT)
    # at the four resonances the fitted response is the true one (20 dB noise, 4000 samples)
    np.testing.assert_allclose(
        np.abs(frequency_response(fitted, F4)), np.abs(frequency_response(plant, F4)), rtol=0.05
    )


def test_the_older_table_keeps_the_contributions_beside_a_strongly_unstable_pole(
    monkeypatch,
):
    # the report: one unstable pole turned every contribution into NaN (its output-error
    # regressors overflow, so the fit of B failed for the whole order); now the stable
    # part of that order's model is weighed and only the unstable pole gets NaN
    import scipy.linalg

    import cvib.stabilization as module

    real_shift_ac = module._shift_ac

    def with_unstable_pole(sub, n):
        A, C = real_shift_ac(sub, n)
        if n != 10:
            return A, C
        return scipy.linalg.block_diag(A, [[1.2]]), np.hstack([C, np.ones((C.shape[0], 1))])

    u, y = three_modes(0)
    reference = cvib.stabilization_diagram(u, y, dt=DT, orders=[9, 10, 11])
    monkeypatch.setattr(module, "_shift_ac", with_unstable_pole)
    table = cvib.stabilization_diagram(u, y, dt=DT, orders=[9, 10, 11])
    at10 = table[table["order"] == 10]
    assert at10["magnitude"].max() == pytest.approx(1.2)
    unstable = at10["magnitude"] >= 1.0
    assert at10.loc[unstable, "contribution"].isna().all()
    assert at10.loc[~unstable, "contribution"].notna().all()
    # the true modes keep their marks: the same stable frequencies as without the pole
    stable = np.sort(at10.loc[at10["stable"], "frequency_hz"].to_numpy())
    before = reference[reference["order"] == 10]
    np.testing.assert_allclose(
        stable, np.sort(before.loc[before["stable"], "frequency_hz"].to_numpy())
    )
    assert len(stable) == 3
