"""cvib.book.own_data: the explorer's computation against the core functions, bad files
refused with a message, and the widget built and driven without a browser."""

import control
import matplotlib
import numpy as np
import pytest

import cvib
from cvib import datasets
from cvib.book import own_data

matplotlib.use("Agg")

ROBOT = datasets.path("robot-arm")


def _two_modes_csv(n=3000, seed=4):
    modes = [control.tf([w**2], [1, 0.04 * w, w**2]) for w in (2 * np.pi * 5, 2 * np.pi * 17)]
    plant = control.ss(control.parallel(*modes)).sample(0.01)
    rng = np.random.default_rng(seed)
    u = rng.standard_normal(n)
    y0 = control.forced_response(plant, U=u).outputs
    y = y0 + 0.1 * np.std(y0) * rng.standard_normal(n)
    t = 0.01 * np.arange(n)
    lines = ["time,force,accel"] + [
        f"{a:.5f},{b:.9g},{c:.9g}" for a, b, c in zip(t, u, y, strict=True)
    ]
    return ("\n".join(lines) + "\n").encode(), u, y


@pytest.fixture(scope="module")
def robot():
    return cvib.load_record(ROBOT, u="robot_arm_dat[0]", y="robot_arm_dat[1]", dt=1.0)


def test_analysis_agrees_with_the_core_path(robot):
    a = own_data.analyse(robot)
    ident, valid = robot.detrend().split(own_data.FRACTION)
    fit = cvib.n4sid(ident.u, ident.y, dt=1.0)
    assert a.fit.order == fit.order
    assert a.validation_fit == pytest.approx(fit.fit_percent(valid.u, valid.y), rel=1e-9)
    r = cvib.residual_test(fit, valid.u, valid.y)
    assert (a.residuals.white, a.residuals.independent) == (r.white, r.independent)
    assert a.budget is not None and a.budget.s_peak <= 2.0 + 1e-9
    assert a.u_peak == pytest.approx(np.max(np.abs(robot.detrend().u)))
    np.testing.assert_allclose(a.s_abs, np.abs(cvib.sensitivity(a.budget.design, a.f_hz)))
    assert '"A"' in a.controller_json and "cvib_controller_step" in a.controller_c
    table = own_data.summary_table(a)
    assert table.loc[table.quantity == "model order (n4sid)", "value"].item() == str(fit.order)


def test_the_summary_states_the_loops_stability_before_any_margin(robot):
    import dataclasses

    a = own_data.analyse(robot)
    m = a.margins
    table = own_data.summary_table(a).set_index("quantity")["value"]
    kind = "conditionally stable" if m.stable_gain_range[0] > 0 else "stable"
    assert m.stable and table["closed loop"] == f"{kind} (radius {m.spectral_radius:.5g})"
    assert table["peak |S|"] == f"{a.budget.s_peak:.3g}"
    # on a plant more sensitive than its stable gain range allows, the same controller
    # does not settle
    g = a.budget.design.model
    k = 2.0 * m.stable_gain_range[1]
    m_late = cvib.margins(a.budget.design, plant=control.ss(g.A, k * g.B, g.C, k * g.D, g.dt))
    assert not m_late.stable
    table = own_data.summary_table(dataclasses.replace(a, margins=m_late))
    rows = table.set_index("quantity")["value"]
    assert rows["closed loop"] == (f"unstable (radius {m_late.spectral_radius:.5g}): no margins")
    for figure in ("peak |S|", "|S| at the disturbance", "gain margin", "phase margin"):
        assert figure not in rows.index
    assert not table.value.str.contains("nan", case=False).any()


def test_a_simulated_two_mode_csv_passes_every_check():
    content, _, _ = _two_modes_csv()
    rec = own_data.record_from_csv(content, u="force", y="accel", time="time")
    assert rec.dt == pytest.approx(0.01)
    a = own_data.analyse(rec, fraction=0.75)
    assert (
        a.fit.order == 4 and a.residuals.passed and a.validation_fit > 85
    )  # 10 % noise: at most about 90 %
    assert a.budget.u_peak <= a.u_peak * (1 + 1e-9)


def test_values_out_of_range_are_clamped(robot):
    a = own_data.analyse(robot, fraction=5.0, disturbance_hz=10.0, order=2)
    assert len(a.identification) == round(own_data.FRACTION_RANGE[1] * len(robot))
    assert a.disturbance_hz < 0.5 and a.fit.order == 2


@pytest.mark.parametrize(
    ("content", "kwargs", "match"),
    [
        (b"", {}, "empty"),
        (b"\xff\xfe\x00garbage", {}, "UTF-8"),
        (b"justone\n1\n2\n", {}, "at least"),
        (b"a,b\n1,2\n3,x\n4,5\n", {}, "b.*row|row.*b"),
        (b"a,b\n1,2\n3,4\n", {"y": "c"}, "c"),
        (b"a,b\n1,2\n3,4\n", {"y": "a"}, "different"),
        (b"a,b\n1,2\n3,4\n", {"fs": None}, "fs"),
    ],
)
def test_bad_files_are_refused_with_a_message(content, kwargs, match):
    args = {"u": "a", "y": "b", "fs": 10.0} | kwargs
    with pytest.raises(ValueError, match=match):
        own_data.record_from_csv(content, **args)


def test_the_message_names_the_upload_not_a_temporary_file():
    with pytest.raises(ValueError) as err:
        own_data.record_from_csv(b"a,b\n1,2\n3,nan\n4,5\n", u="a", y="b", fs=1.0, name="mine.csv")
    assert "mine.csv" in str(err.value) and "tmp" not in str(err.value)


def test_a_record_of_the_virtual_rig_is_analysed_as_its_core_record():
    from cvib.sim import Rig  # the book's layer may import the rig; the core does not

    u = 0.1 * np.random.default_rng(3).standard_normal(4000)  # V before the ×30 amplifier
    run = Rig(1000.0).run(u, rng=5)
    a = own_data.analyse(run)  # (its caveats are collected in a.notes, not raised)
    b = own_data.analyse(run.to_record())
    assert isinstance(a.record, cvib.Record) and a.record.dt == 1.0 / run.fs
    # the same samples through the same steps (rtol for arrays that may sit differently
    # in memory, which some BLAS kernels round differently)
    assert a.fit.order == b.fit.order
    assert a.validation_fit == pytest.approx(b.validation_fit, rel=1e-9)
    # and the data are the beam's: the dominant identified mode is its first, 32.8 Hz
    # (white input, 4 s: the frequency of a lightly damped mode is well conditioned)
    f1 = run.settings["natural_frequencies_hz"][0]
    top = a.modes.loc[a.modes.contribution.idxmax(), "frequency_hz"]
    assert top == pytest.approx(f1, rel=0.01)


def test_a_wrong_type_is_refused_naming_the_argument():
    with pytest.raises(TypeError, match=r"^record must be a cvib\.Record or have a to_record"):
        own_data.analyse(np.ones((100, 2)))
    with pytest.raises(TypeError, match=r"^record must be a cvib\.Record .*, got str$"):
        own_data.default_disturbance_hz("run.csv")


def test_a_mimo_record_is_refused():
    rec = cvib.Record.from_arrays(np.ones((10, 2)), np.ones(10), dt=1.0)
    with pytest.raises(ValueError, match="one input and one output"):
        own_data.analyse(rec)


def test_the_widget_builds_and_updates_without_a_browser():
    pytest.importorskip("ipywidgets")
    content, _, _ = _two_modes_csv(n=1500)
    box = own_data.own_data_explorer(content, name="two_modes.csv")
    parts = box._own_data
    assert "controller.json" in parts["text"].value and parts["image"].value[:4] == b"\x89PNG"
    parts["u"].value, parts["y"].value = "force", "accel"
    parts["time"].value = "time"
    assert "controller.c" in parts["text"].value
    parts["y"].value = "force"  # u == y: a message, no exception
    assert "different columns" in parts["text"].value and parts["image"].value == b""
    parts["load"](b"\xff\xfe", "bad.csv")
    assert "UTF-8" in parts["text"].value


def test_the_widget_starts_empty_with_an_instruction():
    pytest.importorskip("ipywidgets")
    box = own_data.own_data_explorer()
    assert "Upload a CSV file" in box._own_data["text"].value
    # a long description beside a slider of the default width leaves it no track
    # (tests/test_jupyterlab.py measures the track in the browser)
    for slider in ("fraction", "budget"):
        assert box._own_data[slider].layout.width == own_data.SLIDER_WIDTH


def _rig_csv(n=2000, time=True):
    """A record of the virtual rig as a CSV file: time (s), command (V), sensor (µm)."""
    from cvib.sim import Rig

    u = 0.1 * np.random.default_rng(3).standard_normal(n)
    rec = Rig(1000.0).run(u, rng=5).to_record()
    rows = zip(rec.t, rec.u[:, 0], rec.y[:, 0], strict=True)
    lines = ["time_s,command_V,sensor_um"] + [f"{t:.3f},{a:.9g},{b:.9g}" for t, a, b in rows]
    if not time:
        lines = [line.split(",", 1)[1] for line in lines]
    return ("\n".join(lines) + "\n").encode()


def test_a_loader_warning_names_the_upload_not_a_temporary_file():
    content = _rig_csv()  # a mode of the beam in the upper half of the Nyquist band
    with pytest.warns(UserWarning, match="sample rate 1000 Hz is too low") as caught:
        own_data.record_from_csv(
            content, u="command_V", y="sensor_um", time="time_s", name="mine.csv"
        )
    for w in caught:
        assert str(w.message).startswith("mine.csv: ") and "tmp" not in str(w.message)


@pytest.mark.slow
def test_the_widget_shows_the_loaders_warnings_in_its_report_not_in_stderr():
    import warnings

    pytest.importorskip("ipywidgets")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        box = own_data.own_data_explorer(_rig_csv(time=False), name="rig.csv")  # fs 1 Hz
    assert [str(w.message) for w in caught] == []  # nothing reaches the cell's stderr
    shown = box._own_data["text"].value
    assert "Warnings on the way" in shown and "rig.csv: the sample rate 1 Hz is too low" in shown
    assert "controller.c" in shown
