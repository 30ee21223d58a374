"""cvib.sim.rig: the Rig (exact ZOH simulation, the sensor's moving average, noise, records,
the exact sampled model) and its errors."""

import dataclasses
import json
import warnings
from pathlib import Path

import control
import numpy as np
import pytest
import scipy.linalg

import cvib
import cvib.sim
from cvib import signals
from cvib.sim import rig
from cvib.sim.beam import CantileverBeam

BEAM = CantileverBeam()


def volts(fs, beam=BEAM, **settings):
    """A rig whose commands are the patch voltages themselves (amplifier gain 1)."""
    return rig.Rig(fs, beam=beam, amplifier_gain=1.0, **settings)


def _zoh_reference(beam, v, fs, n_modes=3):
    """x_{k+1} = e^{AT} x_k + ∫e^{As}ds B v_k, y_k = C x_k: the matrix-exponential solution."""
    sysc = beam.state_space(n_modes)
    n, m = sysc.nstates, sysc.ninputs
    big = np.zeros((n + m, n + m))
    big[:n, :n], big[:n, n:] = sysc.A, sysc.B
    e = scipy.linalg.expm(big / fs)
    Ad, Bd = e[:n, :n], e[:n, n:]
    x = np.zeros(n)
    y = np.empty(v.shape[0])
    for k in range(v.shape[0]):
        y[k] = (sysc.C @ x)[0]
        x = Ad @ x + Bd @ v[k]
    return y


def test_simulation_matches_the_matrix_exponential_solution():
    fs = 2000.0
    v = np.random.default_rng(0).standard_normal((3000, 2))
    y = volts(fs, n_modes=3, moving_average=1).simulate(v[:, 0], v[:, 1])
    ref = _zoh_reference(BEAM, v, fs)
    assert np.max(np.abs(y - ref)) < 1e-9 * np.max(np.abs(ref))


def test_simulation_of_the_patched_beam_matches_too():
    beam = CantileverBeam(include_patch_dynamics=True)
    fs = 1500.0
    v = np.random.default_rng(1).standard_normal((1000, 2))
    y = volts(fs, beam, n_modes=2, moving_average=1).simulate(v[:, 0], v[:, 1])
    ref = _zoh_reference(beam, v, fs, n_modes=2)
    assert np.max(np.abs(y - ref)) < 1e-9 * np.max(np.abs(ref))


@pytest.mark.parametrize("length", [2, 37, 50, 265])
def test_analytic_moving_average_equals_averaging_at_the_internal_rate(length):
    fs, over = 1000.0, 50
    n = 300
    v = np.random.default_rng(2).standard_normal((n, 2))
    fine = _zoh_reference(BEAM, np.repeat(v, over, axis=0), fs * over)  # held input
    padded = np.concatenate((np.zeros(length - 1), fine))  # at rest before t = 0
    ref = np.array([padded[k * over : k * over + length].mean() for k in range(n)])
    bench = volts(fs, moving_average=length, sensor_rate_hz=fs * over)
    y = bench.simulate(v[:, 0], v[:, 1])
    assert np.max(np.abs(y - ref)) < 1e-9 * np.max(np.abs(ref))


def test_moving_average_response_closed_form():
    f = np.array([0.0, 10.0, 32.8, 195.0, 400.0])
    N, fss = 265, 50_000.0
    h = rig.moving_average_response(f, length=N, sensor_rate_hz=fss)
    x = np.pi * f / fss
    with np.errstate(invalid="ignore"):
        closed = np.where(f == 0, 1.0, np.sin(N * x) / (N * np.sin(x)))
    np.testing.assert_allclose(np.abs(h), np.abs(closed), atol=1e-12)
    np.testing.assert_allclose(np.angle(h[1:3]), -np.pi * f[1:3] * (N - 1) / fss, atol=1e-12)
    # at the DAQ rate the same average would null 1000/265 = 3.77 Hz
    assert abs(rig.moving_average_response(1000.0 / 265, sensor_rate_hz=1000.0)) < 1e-12


def test_sinusoid_through_the_sensor_is_scaled_by_the_filter():
    """Steady state at 33 Hz: the averaged reading = H_MA(f) × the instantaneous one."""
    fs = 1000.0
    u = signals.sine(4.0, fs, frequency_hz=33.0, amplitude=1.0)
    raw = rig.Rig(fs, moving_average=1).simulate(u)
    avg = rig.Rig(fs, moving_average=265, sensor_rate_hz=50_000.0).simulate(u)
    tail = slice(3000, None)  # decay time 1/(ζω) ≈ 0.37 s: transients gone after 3 s
    t = np.arange(u.size)[tail] / fs
    basis = np.c_[np.cos(2 * np.pi * 33 * t), np.sin(2 * np.pi * 33 * t)]
    c_raw = np.linalg.lstsq(basis, raw[tail], rcond=None)[0]
    c_avg = np.linalg.lstsq(basis, avg[tail], rcond=None)[0]
    ratio = complex(c_avg[0], -c_avg[1]) / complex(c_raw[0], -c_raw[1])
    h = complex(rig.moving_average_response(33.0, sensor_rate_hz=50_000.0))
    assert abs(ratio - h) < 1e-3 * abs(h)


def test_sensor_noise_has_the_averaged_variance_and_overlap_correlation():
    N, M = 265, 50
    e = rig.sensor_noise(
        400_000, std=2.0, moving_average=N, oversampling=M, rng=np.random.default_rng(3)
    )
    assert e.std() == pytest.approx(2.0 / np.sqrt(N), rel=0.03)
    for lag in (1, 3, 5, 6):
        expected = max(N - lag * M, 0) / N
        assert np.corrcoef(e[:-lag], e[lag:])[0, 1] == pytest.approx(expected, abs=0.03)


def test_sensor_noise_without_overlap_is_white():
    e = rig.sensor_noise(
        100_000, std=1.0, moving_average=10, oversampling=20, rng=np.random.default_rng(4)
    )
    assert e.std() == pytest.approx(1 / np.sqrt(10), rel=0.02)
    assert abs(np.corrcoef(e[:-1], e[1:])[0, 1]) < 0.02


def test_run_record_contents_and_detrending():
    fs = 1000.0
    u = signals.chirp(5.0, fs, f0_hz=0.0, f1_hz=100.0, amplitude=0.05)
    rec = rig.Rig(fs).run(u, rng=7, excitation={"kind": "chirp", "f0": 0, "f1": 100})
    assert len(rec) == u.size and rec.dt == pytest.approx(1e-3)
    np.testing.assert_array_equal(rec.u, u)
    s = rec.settings
    assert s["seed"] == 7 and s["amplifier_gain"] == 30.0 and s["moving_average"] == 265
    assert s["sensor_rate_hz"] == 50_000.0 and s["excitation"]["kind"] == "chirp"
    assert rec.y_raw.mean() == pytest.approx(rig.OFFSET_UM, abs=100)
    assert abs(rec.y.mean()) < 1e-6  # linear detrend removes offset and drift
    # the noise is what separates y from y_true, at the delivered level
    resid = rec.y - rec.y_true
    assert resid.std() == pytest.approx(s["noise_std_delivered_um"], rel=0.1)
    # y_true is the exact simulation (amplifier ×30, moving average), detrended
    clean = rig.Rig(fs).simulate(u)
    t = rec.t
    fit = np.polyval(np.polyfit(t, clean, 1), t)
    np.testing.assert_allclose(rec.y_true, clean - fit, atol=1e-8 * np.abs(clean).max())
    json.dumps(s)  # settings are JSON-able


def test_run_is_reproducible_from_its_recorded_seed_or_state():
    u = signals.white_noise(1.0, 500.0, std=0.1, rng=0)
    bench = rig.Rig(500.0)
    a = bench.run(u, rng=11)
    b = bench.run(u, rng=11)
    np.testing.assert_array_equal(a.y, b.y)
    gen = np.random.default_rng(5)
    c = bench.run(u, rng=gen)
    again = np.random.default_rng()
    again.bit_generator.state = c.settings["bit_generator_state"]
    np.testing.assert_array_equal(c.y, bench.run(u, rng=again).y)
    d = bench.run(u)  # fresh entropy, recorded as a seed
    np.testing.assert_array_equal(d.y, bench.run(u, rng=d.settings["seed"]).y)
    assert d.settings["rng"] == "seed" and isinstance(d.settings["seed"], int)


@pytest.mark.parametrize(
    ("rng", "error", "match"),
    [
        (-3, ValueError, r"^rng must be a non-negative int seed, got -3"),
        (0.5, TypeError, r"^rng must be a numpy.random.Generator or an int seed, got float"),
        ("seed", TypeError, r"^rng must be a numpy.random.Generator or an int seed, got str"),
    ],
)
def test_run_checks_its_seed(rng, error, match):
    with pytest.raises(error, match=match):
        rig.Rig(1000.0).run(np.zeros(10), rng=rng)


def test_control_input_and_disturbance_routes():
    fs = 1000.0
    u = signals.sine(1.0, fs, frequency_hz=30.0, amplitude=0.1)
    uc = signals.sine(1.0, fs, frequency_hz=20.0, amplitude=0.2)
    bare = rig.Rig(fs, noise_std_um=0.0, detrend="none", offset_um=0.0, drift_um_per_s=0.0)
    rec = bare.run(u, u_control=uc)
    expected = volts(fs).simulate(30 * u, 30 * uc)
    np.testing.assert_allclose(rec.y, expected, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(rec.y, bare.simulate(u, uc))
    assert rec.settings["control_input"] and not bare.run(u).settings["control_input"]
    dist = rig.Rig(fs, disturbance_std_v=0.5, noise_std_um=0.0).run(u, rng=1)
    quiet = rig.Rig(fs, noise_std_um=0.0).run(u, rng=1)
    np.testing.assert_allclose(dist.y_true, quiet.y_true)
    assert np.std(dist.y - dist.y_true) > 0.01


def test_record_save_load_and_frame(tmp_path):
    u = signals.prbs(0.5, 200.0, amplitude=0.1, rng=1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rec = rig.Rig(200.0).run(u, rng=2)
    path = rec.save(tmp_path / "rec")
    assert path.suffix == ".npz" and path.with_suffix(".json").exists()
    back = rig.RigRecord.load(path)
    np.testing.assert_array_equal(back.y, rec.y)
    np.testing.assert_array_equal(back.y_true, rec.y_true)
    assert back.fs == rec.fs and back.settings == rec.settings
    frame = rec.to_frame()
    assert list(frame.columns) == ["t_s", "u_V", "y_um", "y_true_um", "y_raw_um"]
    assert len(frame) == 100


def test_aliasing_warning():
    u = signals.white_noise(0.5, 200.0, rng=0)
    with pytest.warns(UserWarning, match=r"205.5 Hz mode, .* gain 0.081: it aliases to 5.5 Hz"):
        rig.Rig(200.0).run(u, rng=0)  # 205 Hz mode, sensor gain 0.08
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        rig.Rig(1000.0).run(signals.white_noise(0.5, 1000.0, rng=0), rng=0)


# Each pattern names the argument and what was expected (anchored at the message's start).
@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"u": np.array([0.0, np.nan, 1.0])}, r"^u must be finite: it holds 1 NaN or inf"),
        ({"u": np.array([0.0, np.inf])}, r"^u must be finite: it holds 1 NaN or inf"),
        ({"u_control": np.zeros(5)}, r"^u_control must have 10 samples like u, got 5"),
        ({"u_control": np.full(10, np.nan)}, r"^u_control must be finite"),
    ],
)
@pytest.mark.parametrize("method", ["run", "simulate"])
def test_bad_commands(kwargs, match, method):
    args = {"u": np.zeros(10)} | kwargs
    with pytest.raises(ValueError, match=match):
        getattr(rig.Rig(1000.0), method)(args.pop("u"), u_control=args.pop("u_control", None))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"fs": 0.0}, r"^fs must be > 0, got 0"),
        ({"fs": np.nan}, r"^fs must be finite, got nan"),
        ({"n_modes": 0}, r"^n_modes must be >= 1, got 0"),
        ({"noise_std_um": -1.0}, r"^noise_std_um must be >= 0, got -1"),
        ({"moving_average": 0}, r"^moving_average must be >= 1, got 0"),
        ({"amplifier_gain": -30.0}, r"^amplifier_gain must be > 0, got -30"),
        ({"amplifier_gain": 0.0}, r"^amplifier_gain must be > 0, got 0"),
        ({"detrend": "quadratic"}, r"^detrend must be one of \('linear', 'constant', 'none'\)"),
        ({"disturbance_std_v": -0.1}, r"^disturbance_std_v must be >= 0, got -0.1"),
        ({"sensor_rate_hz": -1.0}, r"^sensor_rate_hz must be > 0, got -1"),
        ({"offset_um": np.inf}, r"^offset_um must be finite, got inf"),
        ({"drift_um_per_s": np.nan}, r"^drift_um_per_s must be finite, got nan"),
        (
            {"beam": CantileverBeam(include_patch_dynamics=True), "n_modes": 13},
            r"^n_modes must be <= n_ritz // 2 = 12",
        ),
    ],
)
def test_bad_settings(kwargs, match):
    args = {"fs": 1000.0} | kwargs
    with pytest.raises(ValueError, match=match):
        rig.Rig(**args)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"beam": "steel"}, r"^beam must be a CantileverBeam, got str"),
        ({"n_modes": 2.0}, r"^n_modes must be an integer, got float"),
        ({"moving_average": 26.5}, r"^moving_average must be an integer, got float"),
        ({"noise_std_um": "1"}, r"^noise_std_um must be a real number, got str"),
    ],
)
def test_wrong_setting_types(kwargs, match):
    with pytest.raises(TypeError, match=match):
        rig.Rig(1000.0, **kwargs)


def test_settings_are_checked_once_and_cleaned():
    bench = rig.Rig(np.float32(500.0), moving_average=np.int64(10), sensor_rate_hz=7300)
    assert type(bench.fs) is float and type(bench.moving_average) is int
    assert bench.oversampling == 15 and bench.internal_rate_hz == 7500.0
    assert rig.Rig(300.0).internal_rate_hz == 50_100.0  # the nearest multiple of fs
    assert rig.Rig(1000.0, sensor_rate_hz=300.0).oversampling == 1  # never below fs
    with pytest.raises(dataclasses.FrozenInstanceError):
        bench.fs = 1.0  # type: ignore[misc]
    assert dataclasses.replace(bench, fs=1000.0).internal_rate_hz == 7000.0


# ---------------------------------------------------------------------------------------
# RigRecord: its short repr, its core Record, the deprecated name
# ---------------------------------------------------------------------------------------


def test_to_record_is_the_same_run_as_columns_at_dt_one_over_fs():
    fs = 1234.5  # a rate whose sample time is no short decimal: dt must still be 1 / fs
    u = 0.1 * np.random.default_rng(0).standard_normal(617)
    run = rig.Rig(fs).run(u, rng=3)
    rec = run.to_record()
    assert isinstance(rec, cvib.Record)
    assert rec.u.shape == (617, 1) and rec.y.shape == (617, 1) and rec.t.shape == (617,)
    assert rec.dt == 1.0 / fs and rec.fs == fs  # exactly: the same float, not a rounded one
    # the samples are copied, not recomputed: equal to the bit
    np.testing.assert_array_equal(rec.t, run.t)
    np.testing.assert_array_equal(rec.u[:, 0], run.u)
    np.testing.assert_array_equal(rec.y[:, 0], run.y)
    assert (rec.input_names, rec.output_names) == (("u",), ("y",))
    assert rec.units == {"t": "s", "u": "V", "y": "µm"}
    assert rec.source is None and "RigRecord.to_record" in rec.history[0]
    assert rec.metadata["settings"] == run.settings
    rec.metadata["settings"]["seed"] = -1  # a copy: the rig record keeps its own
    assert run.settings["seed"] == 3
    # the core's helpers take it as they take a loaded record
    ident, valid = rec.detrend().split(0.5)
    assert len(ident) + len(valid) == 617 and ident.dt == rec.dt


def test_to_record_keeps_the_control_command_as_a_second_input():
    n = 400
    u, c = np.sin(0.05 * np.arange(n)), np.cos(0.03 * np.arange(n))
    run = rig.Rig(1000.0).run(u, u_control=c, rng=1)
    rec = run.to_record()
    assert rec.u.shape == (n, 2) and rec.input_names == ("u", "u_control")
    np.testing.assert_array_equal(rec.u, np.column_stack([u, c]))
    assert rec.units["u_control"] == "V"


def test_to_record_refuses_what_the_core_refuses():
    odd = rig.RigRecord(t=[0.0, 1.0, 3.0], u=np.zeros(3), y=np.zeros(3), fs=1.0)
    with pytest.raises(ValueError, match=r"^t must be spaced by dt = 1 s"):
        odd.to_record()


def test_reprs_are_one_line_without_the_arrays():
    run = rig.RigRecord(t=np.arange(4) / 2.0, u=np.zeros(4), y=np.ones(4), fs=2.0)
    assert repr(run) == "RigRecord(4 samples at fs = 2 Hz, 2 s; u (V), y (µm))"
    assert repr(run.to_record()) == (
        "Record(4 samples at dt = 0.5 s (fs = 2 Hz), 2 s; u: u (V); y: y (µm))"
    )
    full = rig.Rig(1000.0).run(np.zeros(3000), u_control=np.zeros(3000), rng=0)
    text = repr(full)
    assert text == (
        "RigRecord(3000 samples at fs = 1000 Hz, 3 s; u (V), y (µm), u_control, y_true, y_raw)"
    )


def test_the_old_name_still_imports_with_a_deprecation_warning():
    with pytest.warns(DeprecationWarning, match=r"^cvib\.sim\.rig\.Record is now cvib\.sim"):
        old = rig.Record
    assert old is rig.RigRecord
    with pytest.warns(DeprecationWarning, match=r"^cvib\.sim\.Record is now cvib\.sim\.RigRecord"):
        from cvib.sim import Record
    assert Record is rig.RigRecord
    assert "Record" not in rig.__all__ and "Record" not in cvib.sim.__all__
    with pytest.raises(AttributeError, match=r"has no attribute 'Recorder'"):
        _ = rig.Recorder
    with pytest.raises(AttributeError, match=r"has no attribute 'Recorder'"):
        _ = cvib.sim.Recorder


def test_record_validation():
    with pytest.raises(ValueError, match=r"^y must have 3 samples like t, got 4"):
        rig.RigRecord(t=np.arange(3.0), u=np.zeros(3), y=np.zeros(4), fs=1.0)
    with pytest.raises(ValueError, match=r"^fs must be > 0, got -1"):
        rig.RigRecord(t=np.arange(3.0), u=np.zeros(3), y=np.zeros(3), fs=-1.0)


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"oversampling": 0}, ValueError, r"^oversampling must be >= 1, got 0"),
        ({"moving_average": 0}, ValueError, r"^moving_average must be >= 1, got 0"),
        ({"std": -1.0}, ValueError, r"^std must be >= 0, got -1"),
        ({"n": -1}, ValueError, r"^n must be >= 0, got -1"),
        ({"n": 10.0}, TypeError, r"^n must be an integer, got float"),
        ({"rng": -3}, ValueError, r"^rng must be a non-negative int seed, got -3"),
        ({"rng": 0.5}, TypeError, r"^rng must be a numpy.random.Generator or an int seed"),
        ({"rng": None}, TypeError, r"^rng must be a numpy.random.Generator or an int seed"),
    ],
)
def test_sensor_noise_validates_arguments(kwargs, error, match):
    args = {"n": 10, "std": 1.0, "moving_average": 265, "oversampling": 50, "rng": 0} | kwargs
    with pytest.raises(error, match=match):
        rig.sensor_noise(args.pop("n"), **args)


def test_sensor_noise_takes_an_int_seed_like_a_generator():
    kw = {"std": 1.0, "moving_average": 265, "oversampling": 50}
    a = rig.sensor_noise(50, rng=7, **kw)
    b = rig.sensor_noise(50, rng=np.random.default_rng(7), **kw)
    np.testing.assert_array_equal(a, b)
    assert rig.sensor_noise(0, rng=7, **kw).shape == (0,)
    np.testing.assert_array_equal(rig.sensor_noise(5, rng=7, **{**kw, "std": 0.0}), np.zeros(5))


def test_record_save_writes_where_the_caller_says(tmp_path, monkeypatch):
    rec = rig.RigRecord(t=[0.0, 0.5], u=[1.0, -1.0], y=[0.1, 0.2], fs=2.0, settings={"k": 1})
    monkeypatch.chdir(tmp_path)
    path = rec.save("bare")  # a bare name: the current directory, as numpy.save
    assert path == Path("bare.npz") and (tmp_path / "bare.npz").exists()
    assert (tmp_path / "bare.json").exists()
    back = rig.RigRecord.load("bare")
    np.testing.assert_array_equal(back.y, rec.y)
    nested = rec.save(tmp_path / "sub" / "dir" / "rec.npz")
    assert nested == tmp_path / "sub" / "dir" / "rec.npz" and nested.exists()
    assert not hasattr(rig, "DATA_DIR")


# ---------------------------------------------------------------------------------------
# Rig.plant: the exact discrete model of the chain commands → averaged reading
# ---------------------------------------------------------------------------------------

ALIAS_OK = pytest.mark.filterwarnings("ignore:fs = .* aliases:UserWarning")


@ALIAS_OK
@pytest.mark.parametrize(
    ("fs", "moving_average", "sensor_rate_hz"),
    [
        (200.0, rig.MOVING_AVERAGE, rig.SENSOR_RATE_HZ),  # reaches back 2 samples: 22 states
        (1000.0, rig.MOVING_AVERAGE, rig.SENSOR_RATE_HZ),  # 8 samples back
        (50.0, rig.MOVING_AVERAGE, rig.SENSOR_RATE_HZ),  # window inside one sample interval
        (1000.0, 37, 7300.0),  # sensor rate rounded to 7 kHz, window of 36/7 ≈ 5.1 intervals
    ],
)
def test_plant_reproduces_simulate_on_held_commands(fs, moving_average, sensor_rate_hz):
    u = np.random.default_rng(3).standard_normal((400, 2))  # V before the amplifier
    bench = rig.Rig(fs, beam=BEAM, moving_average=moving_average, sensor_rate_hz=sensor_rate_hz)
    plant = bench.plant()
    y = control.forced_response(plant, T=np.arange(400) / fs, U=u.T).outputs
    ref = bench.simulate(u[:, 0], u[:, 1])
    assert np.max(np.abs(y - ref)) < 1e-9 * np.max(np.abs(ref))
    # the voltages after the ×30 amplifier, on a rig of gain 1: the same reading
    np.testing.assert_array_equal(
        ref,
        volts(fs, moving_average=moving_average, sensor_rate_hz=sensor_rate_hz).simulate(
            rig.AMPLIFIER_GAIN * u[:, 0], rig.AMPLIFIER_GAIN * u[:, 1]
        ),
    )


def test_plant_labels_state_and_sample_time():
    with pytest.warns(UserWarning, match="205.5 Hz"):
        plant = rig.Rig(200.0).plant()
    assert plant.input_labels == ["exciter_cmd", "control_cmd"]
    assert plant.output_labels == ["y_um"]
    assert plant.dt == 0.005
    # h = ceil(264 / 250) = 2 samples back: x[k], x[k-1], x[k-2] (6 each), v[k-1], v[k-2]
    assert plant.nstates == 3 * 6 + 2 * 2
    assert plant.state_labels[-1] == "control_V[k-2]"
    np.testing.assert_array_equal(plant.D, np.zeros((1, 2)))  # the window ends at t_k


def test_plant_without_the_average_is_the_plain_zoh_model():
    fs, gain = 2000.0, 12.5
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # 2 kHz: no mode aliases
        plant = rig.Rig(fs, beam=BEAM, moving_average=1, amplifier_gain=gain).plant()
    sysc = BEAM.state_space(3)
    n, m = sysc.nstates, sysc.ninputs
    big = np.zeros((n + m, n + m))
    big[:n, :n], big[:n, n:] = sysc.A, sysc.B
    e = scipy.linalg.expm(big / fs)
    assert plant.nstates == n
    np.testing.assert_allclose(plant.A, e[:n, :n], rtol=0, atol=1e-12)
    np.testing.assert_allclose(plant.B, gain * e[:n, n:], rtol=1e-12, atol=0)
    np.testing.assert_array_equal(plant.C, sysc.C)
    np.testing.assert_array_equal(plant.D, np.zeros((1, 2)))


@ALIAS_OK
@pytest.mark.parametrize(("fs", "n_modes"), [(200.0, 3), (1000.0, 2), (5000.0, 1)])
def test_plant_dc_gain_is_the_beams_times_the_amplifier(fs, n_modes):
    sysc = BEAM.state_space(n_modes)
    static = -sysc.C @ np.linalg.solve(sysc.A, sysc.B)  # µm per V at the patch
    plant = rig.Rig(fs, beam=BEAM, n_modes=n_modes).plant()
    np.testing.assert_allclose(plant.dcgain(), rig.AMPLIFIER_GAIN * static, rtol=1e-9)


def test_plant_warns_like_run():
    u = signals.white_noise(0.2, 200.0, rng=0)
    bench = rig.Rig(200.0)  # making the rig does not warn: running it does
    with pytest.warns(UserWarning) as from_rig:
        bench.run(u, rng=0)
    with pytest.warns(UserWarning) as from_plant:
        bench.plant()
    assert [str(w.message) for w in from_plant] == [str(w.message) for w in from_rig]
    assert from_plant[0].filename == __file__  # stacklevel points at the caller
    assert from_rig[0].filename == __file__
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        rig.Rig(1000.0).plant()  # 575 Hz mode passed with gain 0.016: silent
    with pytest.warns(UserWarning, match="575.3 Hz"):
        rig.Rig(1000.0, moving_average=1).plant()  # no average: the 3rd mode aliases


# --------------------------------------------------------------------------- closed loop
def _quiet_plant(bench):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        return bench.plant()


def _radius(plant, controller, delay, dt):
    z_inv = control.ss(control.tf([1.0], [1.0, 0.0], dt))
    p = plant
    for _ in range(delay):
        p = control.series(p, z_inv)
    return float(np.max(np.abs(control.feedback(p, controller).poles())))


def test_closed_loop_without_limit_is_the_linear_loop():
    bench = rig.Rig(1000.0, noise_std_um=0.0)
    c = control.ss([[0.5]], [[1.0]], [[0.002]], [[0.001]], 0.001)
    u = np.sin(2 * np.pi * 35.0 * np.arange(3000) / 1000.0)
    run = bench.run_closed_loop(c, u, reading="zeroed", rng=0)
    p = bench.plant()
    s = control.feedback(1, control.series(c, p[0, 1]))
    y = control.forced_response(control.series(p[0, 0], s), U=u).outputs
    # the same linear recursion in two orders of summation: rounding only
    np.testing.assert_allclose(run.y_true, y, atol=1e-9 * np.abs(y).max())
    np.testing.assert_array_equal(run.v_control, 30.0 * run.u_control)
    assert not run.saturated.any()


def test_closed_loop_noise_is_the_runs_sensor_noise():
    bench = rig.Rig(1000.0)
    c = control.ss([], [], [], [[0.0]], 0.001)  # no feedback: the open loop
    u = np.zeros(500)
    run = bench.run_closed_loop(c, u, rng=3)
    rec = bench.run(u, rng=3)
    # the same noise draw on the same raw reading (stand-off and drift): equal to rounding
    # of the 25 000 µm offset
    np.testing.assert_allclose(run.y, rec.y_raw, rtol=0, atol=1e-8)
    np.testing.assert_array_equal(run.y_true, 0.0)


def test_closed_loop_delay_destabilises_as_the_linear_analysis_says():
    # a static gain (c = +0.03 y: u = -C y with C = -0.03 V/µm) that is stable without a
    # delay and unstable with two samples of it, by python-control's feedback (radii
    # 0.94 and 1.04, well away from 1); the simulated loop must do the same
    fs, delay, k = 200.0, 2, -0.03
    bench = rig.Rig(fs, noise_std_um=0.0)
    p = _quiet_plant(bench)[0, 1]
    c = control.ss([], [], [], [[k]], 1 / fs)
    assert _radius(p, c, 0, 1 / fs) < 0.95 and _radius(p, c, delay, 1 / fs) > 1.03
    u = np.zeros(2000)
    u[:5] = 1.0  # a kick
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        calm = bench.run_closed_loop(c, u, reading="zeroed")
        late = bench.run_closed_loop(c, u, reading="zeroed", delay_samples=delay)
    assert np.abs(calm.y_true[-200:]).max() < 1e-3 * np.abs(calm.y_true).max()
    assert np.abs(late.y_true[-200:]).max() > 1e6 * np.abs(late.y_true[:200]).max()
    assert late.settings["delay_samples"] == delay


def test_voltage_limit_clips_the_control_patch_only():
    fs = 1000.0
    u = 20.0 * np.sin(2 * np.pi * 35.0 * np.arange(2000) / fs)
    free, lim = rig.Rig(fs), rig.Rig(fs, voltage_limit_v=100.0)
    # the exciter is not limited: 20 V × 30 = 600 V on it, as without a limit
    np.testing.assert_array_equal(free.simulate(u), lim.simulate(u))
    zero = np.zeros_like(u)
    np.testing.assert_allclose(
        lim.simulate(zero, u), free.simulate(zero, np.clip(u, -100 / 30, 100 / 30))
    )
    assert lim.run(zero, u_control=u, rng=0).settings["voltage_limit_v"] == 100.0
    assert "voltage_limit_v" not in free.run(zero, rng=0).settings
    c = control.ss([], [], [], [[-0.5]], 1 / fs)  # positive feedback of 0.5 V/µm: clips
    run = lim.run_closed_loop(c, u, reading="zeroed", rng=0)
    assert np.abs(run.v_control).max() == 100.0 and run.saturated.any()
    np.testing.assert_array_equal(run.saturated, np.abs(30.0 * run.u_control) > 100.0)


def test_closed_loop_argument_errors():
    bench = rig.Rig(1000.0)
    with pytest.raises(ValueError, match="voltage_limit_v must be > 0"):
        rig.Rig(1000.0, voltage_limit_v=0.0)
    with pytest.raises(ValueError, match="controller must have the rig's sample time"):
        bench.run_closed_loop(control.ss([], [], [], [[1.0]], 0.005), np.zeros(10))
    with pytest.raises(TypeError, match=r"controller must be an LQGDesign, a control\.StateSpace"):
        bench.run_closed_loop(1.0, np.zeros(10))
    with pytest.raises(ValueError, match="delay_samples"):
        bench.run_closed_loop(
            control.ss([], [], [], [[1.0]], 0.001), np.zeros(10), delay_samples=-1
        )


def test_anti_alias_filter_in_the_plant_is_the_zoh_model_of_beam_and_filter():
    import scipy.signal

    from cvib._lti import frequency_response

    fs = 1000.0
    bench = rig.Rig(fs, moving_average=1, anti_alias_hz=120.0, anti_alias_order=3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # the 575 Hz mode aliases: intended
        plant = bench.plant()
        h0 = frequency_response(rig.Rig(fs, moving_average=1).plant()[0, 1], 35.0)
    beam = bench.beam.state_space(3)
    b, a = scipy.signal.butter(3, 2 * np.pi * 120.0, analog=True)
    chain = control.series(beam, control.ss(control.tf(b, a)))
    ref = control.c2d(30.0 * chain, 1 / fs, method="zoh")
    f = np.linspace(1.0, 450.0, 60)
    for j in range(2):  # exact ZOH models of the same chain: agreement to rounding
        np.testing.assert_allclose(
            frequency_response(plant[0, j], f), frequency_response(ref[0, j], f), rtol=1e-7
        )
    # the filter adds the analog Butterworth's lag: at 35 Hz about its phase
    h1 = frequency_response(plant[0, 1], 35.0)
    _, hf = scipy.signal.freqs(b, a, worN=[2 * np.pi * 35.0])
    assert abs(np.angle(h1 / h0) - np.angle(hf[0])) < np.radians(0.5)
    # run() and simulate() model the filter too: the exact chain, without noise
    cmd = np.random.default_rng(0).standard_normal(400)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        y = bench.simulate(np.zeros(400), cmd)
    ref_y = control.forced_response(plant[0, 1], U=cmd).outputs
    np.testing.assert_allclose(y, ref_y, atol=1e-9 * np.abs(ref_y).max())
    with pytest.raises(ValueError, match="anti_alias_order"):
        rig.Rig(fs, anti_alias_hz=100.0, anti_alias_order=0)


def test_the_adc_and_dac_round_to_their_steps():
    fs = 200.0
    coarse = rig.Rig(fs, adc_bits=8, noise_std_um=0.0)
    u = 0.5 * np.sin(2 * np.pi * 5.0 * np.arange(400) / fs)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        rec = coarse.run(u, rng=0)
        exact = rig.Rig(fs, noise_std_um=0.0).run(u, rng=0)
    step = rig.SENSOR_SPAN_UM / 2**8
    lo = coarse.offset_um - 0.5 * rig.SENSOR_SPAN_UM
    k = (rec.y_raw - lo) / step
    np.testing.assert_allclose(k, np.round(k), atol=1e-6)  # on the ADC's grid
    assert np.max(np.abs(rec.y_raw - exact.y_raw)) <= step  # within a step (and the DAC's)
    assert rec.settings["adc_bits"] == 8 and "adc_bits" not in exact.settings
    with pytest.raises(ValueError, match="adc_bits must be >= 2"):
        rig.Rig(fs, adc_bits=1)


def test_a_design_runs_as_exported_on_the_raw_reading():
    # the design's washout and steady start: a 25 mm stand-off and drift give no command
    fs = 200.0
    bench = rig.Rig(fs, noise_std_um=0.0, voltage_limit_v=200.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        p = bench.plant()[0, 1]
    Q, R, QN, RN = cvib.lqg.output_weighting(p, 1e-4, 1e2)
    d = cvib.design(p, Q, R, QN, RN, delay_samples=1, washout_hz=1.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        run = bench.run_closed_loop(d, np.zeros(2000), rng=0)
    assert run.settings["reading"] == "raw" and run.y[0] == pytest.approx(25_000.0)
    assert np.max(np.abs(run.u_control)) < 1e-3  # volts, from 0.2 µm/s of drift only
    assert "ExportedController" in run.settings["controller"]
