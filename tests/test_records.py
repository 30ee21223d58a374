"""cvib.records: loading CSV, NPZ and MAT files, their errors and warnings, the helpers.

The vendored measured records (``cvib/datasets/external/daisy-*``, MATLAB files) are
loaded as a user would; the other files are written to ``tmp_path`` by the tests themselves.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import control
import numpy as np
import pytest
import scipy.io
import scipy.signal

import cvib
from cvib import datasets
from cvib.records import Record, as_record, load_record

DATA = datasets.folder("external")
ROBOT = DATA / "daisy-robot-arm" / "robot_arm_dat.mat"
CD = DATA / "daisy-cd-player-arm" / "CD_player_arm_dat.mat"


def quiet_load(*args, **kwargs) -> Record:
    """load_record with every warning turned into an error."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        return load_record(*args, **kwargs)


def mode_record(n=4000, f_hz=30.0, dt=0.001, seed=0):
    """A lightly damped mode driven by white noise: (u, y)."""
    wn = 2 * np.pi * f_hz
    sys = control.ss(control.tf([wn**2], [1, 0.04 * wn, wn**2])).sample(dt)
    u = np.random.default_rng(seed).standard_normal(n)
    return u, control.forced_response(sys, U=u).outputs


def write_csv(path: Path, header: str, rows: list[str]) -> Path:
    path.write_text(header + "\n" + "\n".join(rows) + "\n")
    return path


# ------------------------------------------------------------------------ measured records
def test_the_robot_arm_loads_as_published():
    raw = scipy.io.loadmat(ROBOT)["robot_arm_dat"]
    rec = quiet_load(ROBOT, u="robot_arm_dat[0]", y="robot_arm_dat[1]", dt=1.0)
    assert rec.u.shape == (1024, 1) and rec.y.shape == (1024, 1)
    np.testing.assert_array_equal(rec.u[:, 0], raw[:, 0])
    np.testing.assert_array_equal(rec.y[:, 0], raw[:, 1])
    assert rec.dt == 1.0 and rec.t[-1] == 1023.0
    assert rec.source == str(ROBOT) and rec.history == (f"loaded from {ROBOT}",)
    # the sweep excites the arm's first resonance, at about 0.13 cycles per sample
    assert rec.resonances_hz() == pytest.approx([0.133], abs=0.01)


def test_the_cd_player_arm_loads_with_two_inputs_and_two_outputs():
    raw = scipy.io.loadmat(CD)["CD_player_arm_dat"]
    name = "CD_player_arm_dat"
    rec = quiet_load(
        CD,
        u=[f"{name}[0]", f"{name}[1]"],
        y=[f"{name}[2]", f"{name}[3]"],
        dt=1.0,
        units={f"{name}[0]": "N"},
    )
    assert (rec.n_inputs, rec.n_outputs, len(rec)) == (2, 2, 2048)
    np.testing.assert_array_equal(np.hstack([rec.u, rec.y]), raw)
    assert rec.units[f"{name}[0]"] == "N" and rec.units[f"{name}[3]"] == ""
    # its means are small but not zero (README): detrend removes them
    centred = rec.detrend()
    np.testing.assert_allclose(centred.y.mean(axis=0), 0.0, atol=1e-12)
    np.testing.assert_allclose(rec.u.mean(axis=0) - centred.u.mean(axis=0), raw[:, :2].mean(0))


def test_the_measured_path_loads_splits_and_identifies():
    rec = quiet_load(ROBOT, u="robot_arm_dat[0]", y="robot_arm_dat[1]", dt=1.0)
    ident, valid = rec.split(600 / 1024)
    assert (len(ident), len(valid)) == (600, 424)
    fit = cvib.n4sid(ident.u, ident.y, dt=ident.dt)
    assert fit.fit_percent(valid.u, valid.y) >= 90.0  # as tests/test_measured.py finds


# ------------------------------------------------------------------------ CSV
def test_csv_with_a_time_column(tmp_path):
    rows = [f"{0.002 * k:.3f},{np.sin(k):.6f},{np.cos(k):.6f}" for k in range(50)]
    path = write_csv(tmp_path / "run.csv", "time_s,drive,disp", rows)
    rec = quiet_load(path, u="drive", y="disp", time="time_s", units={"disp": "µm"})
    assert rec.dt == pytest.approx(0.002, rel=1e-12)
    np.testing.assert_allclose(rec.u[:, 0], np.round(np.sin(np.arange(50)), 6))
    assert rec.units == {"t": "s", "drive": "", "disp": "µm"}
    assert rec.to_frame().columns.tolist() == ["t", "drive", "disp"]


def test_csv_separator_is_detected_and_names_are_stripped(tmp_path):
    path = write_csv(tmp_path / "semi.csv", "a; b ;c", [f"{k};{2 * k};{3 * k}" for k in range(5)])
    rec = quiet_load(path, u=["a", "c"], y="b", dt=0.5)
    np.testing.assert_array_equal(rec.u[:, 1], 3.0 * np.arange(5))
    assert rec.t.tolist() == [0.0, 0.5, 1.0, 1.5, 2.0]


def test_csv_with_tabs_and_a_byte_order_mark(tmp_path):
    path = tmp_path / "excel.csv"
    path.write_bytes("\ufeffu\ty\n".encode() + b"1\t2\n3\t4\n5\t6\n")
    rec = quiet_load(path, u="u", y="y", dt=1.0)
    assert rec.y[:, 0].tolist() == [2.0, 4.0, 6.0]


def test_a_given_dt_that_agrees_with_the_time_column_is_used(tmp_path):
    rows = [f"{0.001 * k:.4f},{k % 3},{k % 5}" for k in range(20)]
    path = write_csv(tmp_path / "r.csv", "t,u,y", rows)
    assert quiet_load(path, u="u", y="y", time="t", dt=0.001).dt == 0.001


# ------------------------------------------------------------------------ NPZ, MAT
def test_npz_variables_columns_and_row_vectors(tmp_path):
    u, y = mode_record(500)
    path = tmp_path / "run.npz"
    np.savez(path, drive=u[None, :], both=np.column_stack([y, 2 * y]), t=0.001 * np.arange(500))
    rec = quiet_load(path, u="drive", y=["both[0]", "both[1]"], time="t")
    np.testing.assert_array_equal(rec.u[:, 0], u)
    np.testing.assert_array_equal(rec.y, np.column_stack([y, 2 * y]))
    assert rec.dt == pytest.approx(0.001)


def test_mat_variables_as_matlab_writes_them(tmp_path):
    u, y = mode_record(500)
    path = tmp_path / "run.mat"
    scipy.io.savemat(path, {"u": u, "y": y[:, None], "data": np.vstack([u, y])})
    rec = quiet_load(path, u="u", y="y", dt=0.001)  # savemat stores 1-D as 1 × N
    np.testing.assert_array_equal(rec.y[:, 0], y)
    wide = quiet_load(path, u="data[0]", y="data[1]", dt=0.001)  # 2 × N: one channel a row
    np.testing.assert_array_equal(wide.u[:, 0], u)


def test_integer_data_are_read_as_floats(tmp_path):
    path = tmp_path / "adc.npz"
    rng = np.random.default_rng(1)
    np.savez(path, u=rng.integers(-2000, 2000, 300, dtype=np.int16), y=rng.integers(0, 4096, 300))
    rec = quiet_load(path, u="u", y="y", dt=1e-4)
    assert rec.u.dtype == float and rec.y.dtype == float


def test_nothing_is_written_next_to_the_input_file(tmp_path):
    u, y = mode_record(300)
    write_csv(tmp_path / "a.csv", "u,y", [f"{a},{b}" for a, b in zip(u, y, strict=True)])
    np.savez(tmp_path / "b.npz", u=u, y=y)
    scipy.io.savemat(tmp_path / "c.mat", {"u": u, "y": y})
    before = sorted((p.name, p.stat().st_mtime_ns) for p in tmp_path.iterdir())
    for name in ("a.csv", "b.npz", "c.mat"):
        rec = load_record(tmp_path / name, u="u", y="y", dt=0.001)
        rec.detrend().split(0.5)[0].decimate(2)
    assert sorted((p.name, p.stat().st_mtime_ns) for p in tmp_path.iterdir()) == before


# ------------------------------------------------------------------------ errors
def test_a_missing_column_names_the_file_and_the_column(tmp_path):
    path = write_csv(tmp_path / "r.csv", "u,y", ["1,2", "3,4"])
    with pytest.raises(
        ValueError, match=r"r\.csv: no column 'force'; the header has \['u', 'y'\]"
    ):
        load_record(path, u="force", y="y", dt=1.0)


def test_a_non_numeric_value_names_column_row_and_line(tmp_path):
    path = write_csv(tmp_path / "r.csv", "u,y", ["1,2", "3,4", "5,oops", "7,8"])
    with pytest.raises(ValueError, match=r"r\.csv: column 'y', row 2 \(line 4\): 'oops' is not"):
        load_record(path, u="u", y="y", dt=1.0)


@pytest.mark.parametrize(
    "cell, what", [("", "empty or NaN"), ("nan", "empty or NaN"), ("inf", "inf")]
)
def test_nan_and_inf_name_column_and_row(tmp_path, cell, what):
    path = write_csv(tmp_path / "r.csv", "u,y", ["1,2", f"3,{cell}", "5,6"])
    with pytest.raises(ValueError, match=rf"column 'y', row 1 \(line 3\): the value is {what}"):
        load_record(path, u="u", y="y", dt=1.0)


def test_nan_in_a_mat_file_names_variable_and_row(tmp_path):
    u = np.ones(10)
    u[7] = np.nan
    scipy.io.savemat(tmp_path / "r.mat", {"u": u, "y": np.arange(10.0)})
    with pytest.raises(ValueError, match=r"r\.mat: column 'u', row 7: the value is empty or NaN"):
        load_record(tmp_path / "r.mat", u="u", y="y", dt=1.0)


def test_an_unknown_file_type(tmp_path):
    path = tmp_path / "r.xlsx"
    path.write_bytes(b"PK")
    with pytest.raises(
        ValueError, match=r"r\.xlsx: unknown file type '\.xlsx'.*\.csv, \.npz, \.mat"
    ):
        load_record(path, u="u", y="y", dt=1.0)


def test_a_mat_file_without_the_variable(tmp_path):
    scipy.io.savemat(tmp_path / "r.mat", {"u": np.ones(5), "y": np.ones(5)})
    with pytest.raises(ValueError, match=r"r\.mat: no variable 'volt'; the file has \['u', 'y'\]"):
        load_record(tmp_path / "r.mat", u="volt", y="y", dt=1.0)
    with pytest.raises(ValueError, match=r"variable 'u' has 1 column, no column 3"):
        load_record(tmp_path / "r.mat", u="u[3]", y="y", dt=1.0)


def test_a_two_column_variable_needs_a_column(tmp_path):
    np.savez(tmp_path / "r.npz", data=np.ones((20, 2)))
    with pytest.raises(ValueError, match=r"array 'data' has shape \(20, 2\).*'data\[0\]'"):
        load_record(tmp_path / "r.npz", u="data", y="data[1]", dt=1.0)


def test_a_dt_that_disagrees_with_the_time_column(tmp_path):
    path = write_csv(tmp_path / "r.csv", "t,u,y", [f"{0.01 * k:.2f},{k},{k}" for k in range(9)])
    with pytest.raises(ValueError, match=r"r\.csv: column 't', row 1 \(line 3\): dt = 0\.001 s "):
        load_record(path, u="u", y="y", time="t", dt=0.001)


@pytest.mark.parametrize(
    "times, row, text",
    [
        ([0.0, 0.1, 0.2, 0.2, 0.3], 3, "time stamp duplicated"),
        ([0.0, 0.1, 0.2, 0.15, 0.3], 3, "time stamp going backwards"),
        ([0.0, 0.1, 0.2, 0.3, 0.5, 0.6], 4, "non-uniform time stamps"),
    ],
)
def test_bad_time_stamps_name_the_row(tmp_path, times, row, text):
    rows = [f"{t},{k},{k}" for k, t in enumerate(times)]
    path = write_csv(tmp_path / "r.csv", "t,u,y", rows)
    with pytest.raises(ValueError, match=rf"column 't', row {row} \(line {row + 2}\): {text}"):
        load_record(path, u="u", y="y", time="t")


def test_neither_dt_nor_time_suggests_the_time_column(tmp_path):
    path = write_csv(tmp_path / "r.csv", "Time,u,y", ["0,1,2", "1,3,4"])
    with pytest.raises(ValueError, match=r"give dt=.*or time=.*the file has \['Time'\]"):
        load_record(path, u="u", y="y")


def test_other_argument_errors(tmp_path):
    path = write_csv(tmp_path / "r.csv", "u,y", ["1,2", "3,4"])
    with pytest.raises(ValueError, match="no such file"):
        load_record(tmp_path / "none.csv", u="u", y="y", dt=1.0)
    with pytest.raises(ValueError, match=r"column \['u'\] named more than once"):
        load_record(path, u="u", y=["y", "u"], dt=1.0)
    with pytest.raises(TypeError, match="u must be a column name"):
        load_record(path, u=3, y="y", dt=1.0)
    with pytest.raises(ValueError, match="dt must be > 0"):
        load_record(path, u="u", y="y", dt=-1.0)
    with pytest.raises(ValueError, match=r"units names column \['z'\]"):
        load_record(path, u="u", y="y", dt=1.0, units={"z": "V"})
    with pytest.raises(ValueError, match=r"1 sample;"):
        load_record(write_csv(tmp_path / "one.csv", "u,y", ["1,2"]), u="u", y="y", dt=1.0)


# ------------------------------------------------------------------------ warnings
def test_a_constant_channel_warns(tmp_path):
    u, _ = mode_record(200)
    np.savez(tmp_path / "r.npz", u=u, y=np.full(200, 3.0))
    with pytest.warns(UserWarning, match=r"r\.npz: column 'y' is constant \(3\)"):
        load_record(tmp_path / "r.npz", u="u", y="y", dt=0.001)


def test_a_clipped_channel_warns_and_names_the_column(tmp_path):
    u, y = mode_record(2000)
    clipped = np.clip(y, None, 0.8 * y.max())
    np.savez(tmp_path / "r.npz", u=u, y=clipped)
    with pytest.warns(UserWarning, match=r"column 'y' looks clipped: it sits at its maximum"):
        load_record(tmp_path / "r.npz", u="u", y="y", dt=0.001)


def test_a_sensor_dead_in_one_segment_warns_and_names_it(tmp_path):
    u, y = mode_record(3000)
    dead = y.copy()
    dead[1000:1400] = 0.0  # the sensor drops out for 400 samples, mid-record
    np.savez(tmp_path / "r.npz", u=u, y=dead)
    with pytest.warns(UserWarning, match=r"column 'y' is dead in a segment: it holds 0 for 400 "):
        load_record(tmp_path / "r.npz", u="u", y="y", dt=0.001)
    # n4sid and the stabilization diagram say the same of an array
    with pytest.warns(UserWarning, match=r"y: 1 output is dead in a segment \(y\[:, 0\] holds 0 "):
        cvib.n4sid(u, dead, 2, dt=0.001, horizon=10, feedthrough=False)
    with pytest.warns(UserWarning, match=r"y\[:, 0\] holds 0 for 400 samples from sample 1000"):
        cvib.stabilization(u, dead, dt=0.001, orders=range(2, 7))


def test_a_structure_at_rest_is_not_a_dead_sensor(tmp_path):
    u, _ = mode_record(3000)
    u[:500] = 0.0  # the excitation starts late: the output is exactly 0 until then
    y = scipy.signal.lfilter([0.0, 0.05], [1, -1.8, 0.9], u)
    np.savez(tmp_path / "r.npz", u=u, y=y)
    quiet_load(tmp_path / "r.npz", u="u", y="y", dt=0.001)  # no warning
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        cvib.n4sid(u, y, 2, dt=0.001, horizon=10, feedthrough=False)


def test_a_prbs_sits_at_its_extremes_by_design(tmp_path):
    u = np.where(np.random.default_rng(2).random(3000) > 0.5, 1.0, -1.0)  # a random binary
    y = scipy.signal.lfilter([0.1], [1, -0.9], u)
    np.savez(tmp_path / "r.npz", u=u, y=y)
    quiet_load(tmp_path / "r.npz", u="u", y="y", dt=0.001)  # no warning


def test_a_sample_rate_too_low_for_a_resonance_warns(tmp_path):
    u, y = mode_record(8000, f_hz=300.0, dt=0.001)  # 3.3 samples per period
    np.savez(tmp_path / "r.npz", u=u, y=y)
    with pytest.warns(UserWarning, match=r"sample rate 1000 Hz is too low.*at (29|30)\d\.\d+ Hz"):
        load_record(tmp_path / "r.npz", u="u", y="y", dt=0.001)
    u, y = mode_record(8000, f_hz=150.0, dt=0.001)  # 6.7 samples per period: fine
    np.savez(tmp_path / "ok.npz", u=u, y=y)
    quiet_load(tmp_path / "ok.npz", u="u", y="y", dt=0.001)


# ------------------------------------------------------------------------ the record
def test_record_checks_its_arguments():
    with pytest.raises(ValueError, match="y must have 3 samples like t, got 2"):
        Record(t=[0.0, 1.0, 2.0], u=[1.0, 2.0, 3.0], y=[1.0, 2.0], dt=1.0)
    with pytest.raises(
        ValueError, match=r"got 4 \(t of shape \(5,\), u of shape \(5, 2\), y of shape \(4, 3\)\)"
    ):
        Record.from_arrays(np.ones((5, 2)), np.ones((4, 3)), dt=1.0)
    with pytest.raises(ValueError, match=r"t must be spaced by dt = 1 s: the step to sample 2"):
        Record(t=[0.0, 1.0, 3.0], u=[1.0, 2.0, 3.0], y=[1.0, 2.0, 3.0], dt=1.0)
    with pytest.raises(ValueError, match=r"input_names must hold 2 non-empty names"):
        Record.from_arrays(np.ones((3, 2)), np.ones(3), dt=1.0, input_names=["a"])
    with pytest.raises(ValueError, match=r"channel names must differ, got \['a'\]"):
        Record.from_arrays(np.ones(3), np.ones(3), dt=1.0, input_names=["a"], output_names="a")
    with pytest.raises(ValueError, match="u must be finite: row 1"):
        Record.from_arrays([1.0, np.inf, 2.0], np.ones(3), dt=1.0)
    with pytest.raises(ValueError, match="dt must be > 0"):
        Record.from_arrays(np.ones(3), np.ones(3), dt=0.0)


def test_record_repr_is_one_line_with_shape_dt_and_duration():
    rec = Record.from_arrays(
        np.ones((1000, 2)), np.zeros(1000), dt=0.001, units={"u0": "V", "y0": "µm"}
    )
    assert repr(rec) == (
        "Record(1000 samples at dt = 0.001 s (fs = 1000 Hz), 1 s; u: u0 (V), u1; y: y0 (µm))"
    )
    # a modal test: two shakers, 36 accelerometers; still one short line, no samples
    many = Record.from_arrays(
        np.ones((500, 2)),
        np.zeros((500, 36)),
        dt=0.002,
        output_names=[f"a{k}" for k in range(1, 37)],
        units={f"a{k}": "m/s²" for k in range(1, 37)},
    )
    assert repr(many) == (
        "Record(500 samples at dt = 0.002 s (fs = 500 Hz), 1 s; u: u0, u1; "
        "y: 36 channels (a1 (m/s²), a2 (m/s²), …, a36 (m/s²)))"
    )
    assert "\n" not in repr(many) and len(repr(many)) < 120
    assert str(many) == repr(many)


def test_as_record_passes_a_record_and_converts_what_can_convert_itself():
    rec = Record.from_arrays(np.ones(4), np.zeros(4), dt=0.5)

    class Converts:
        def to_record(self):
            return rec

    class ConvertsBadly:
        def to_record(self):
            return np.ones(4)

    assert as_record(rec) is rec and as_record(Converts()) is rec
    with pytest.raises(
        TypeError,
        match=r"^data must be a cvib\.Record or have a to_record\(\) method .*, got ndarray$",
    ):
        as_record(np.ones(4), name="data")
    with pytest.raises(TypeError, match=r"^record must be a cvib\.Record .*, got dict$"):
        as_record({"u": [1.0], "y": [2.0]})
    with pytest.raises(
        TypeError, match=r"^record\.to_record\(\) must return a cvib\.Record, got ndarray$"
    ):
        as_record(ConvertsBadly())


def test_record_is_frozen_and_its_arrays_read_only():
    rec = Record.from_arrays(np.ones(3), np.ones(3), dt=1.0)
    with pytest.raises(AttributeError):
        rec.dt = 2.0
    with pytest.raises(ValueError, match="read-only"):
        rec.u[0, 0] = 5.0


def test_detrend_matches_scipy():
    rng = np.random.default_rng(3)
    u = rng.standard_normal((100, 2)) + 4.0
    y = rng.standard_normal(100) + np.linspace(0, 3, 100)
    rec = Record.from_arrays(u, y, dt=0.1)
    np.testing.assert_allclose(rec.detrend().u, u - u.mean(axis=0))
    np.testing.assert_allclose(rec.detrend("linear").y[:, 0], scipy.signal.detrend(y))
    assert rec.detrend("linear").history[-1].startswith("detrended: least-squares lines")
    with pytest.raises(ValueError, match="kind must be one of"):
        rec.detrend("quadratic")


def test_split_keeps_times_and_checks_the_fraction():
    rec = Record.from_arrays(np.arange(10.0), np.arange(10.0), dt=0.5, t0=2.0)
    first, second = rec.split(0.7)
    assert first.t.tolist() == [2.0 + 0.5 * k for k in range(7)]
    assert second.t[0] == 5.5 and second.u[0, 0] == 7.0
    assert second.history[-1] == "split: samples 7–9 of 10 (validation)"
    with pytest.raises(ValueError, match="fraction must lie strictly between 0 and 1"):
        rec.split(1.0)
    with pytest.raises(ValueError, match="leaves 9 and 1 samples"):
        rec.split(0.9)


def test_decimate_is_scipys_filter_on_every_channel():
    u, y = mode_record(3000, f_hz=20.0)
    rec = Record.from_arrays(np.column_stack([u, -u]), y, dt=0.001)
    slow = rec.decimate(5)
    np.testing.assert_allclose(slow.u[:, 1], -scipy.signal.decimate(u, 5, zero_phase=True))
    np.testing.assert_allclose(slow.y[:, 0], scipy.signal.decimate(y, 5, zero_phase=True))
    assert slow.dt == pytest.approx(0.005) and np.allclose(np.diff(slow.t), 0.005)
    # a factor above 13 runs in stages, 20 = 10 · 2
    staged = rec.decimate(20)
    twice = scipy.signal.decimate(
        scipy.signal.decimate(y, 10, zero_phase=True), 2, zero_phase=True
    )
    np.testing.assert_allclose(staged.y[:, 0], twice)
    with pytest.raises(ValueError, match="prime factor 17"):
        rec.decimate(34)
    with pytest.raises(ValueError, match="q must be >= 2"):
        rec.decimate(1)


def test_decimate_warns_when_a_resonance_is_filtered_out():
    u, y = mode_record(8000, f_hz=120.0)
    rec = Record.from_arrays(u, y, dt=0.001)
    with pytest.warns(UserWarning, match=r"resonance at 1[12]\d\.?\d* Hz lies above the new"):
        rec.decimate(5)  # new Nyquist 100 Hz
