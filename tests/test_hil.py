"""Hardware in the loop: the exported C, compiled with strict flags and loaded with ctypes,
in closed loop against the virtual rig (delay, ±200 V, anti-alias filter, ADC, sensor
noise, raw reading), for the design made by the core's defaults on the identified control
channel: the user path of chapter 12, "The loop as it runs"
(:func:`cvib.book.studies.hardware_in_the_loop`)."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from _chromium import in_ci

from cvib.book import studies
from cvib.export import ExportedController, export_controller
from cvib.sim import hil


@pytest.fixture(scope="module")
def run():
    if shutil.which("gcc") is None:
        if in_ci():
            pytest.fail("gcc not found on PATH: in CI the exported C must run in the loop")
        pytest.skip("gcc not found on PATH (apt-get install gcc)")
    return studies.hardware_in_the_loop(seed=0)


def test_the_compiled_controller_runs(run):
    assert run.runner == "compiled C (gcc)"
    assert "#ifdef CVIB_U_MAX" in run.source and "cvib_Baw" in run.source


def test_the_35_hz_response_falls_by_95_percent(run):
    assert run.open_amplitude == pytest.approx(20.0, rel=0.02)
    assert run.steady_amplitude <= 0.05 * run.open_amplitude  # 20 -> <= 1 µm


def test_it_equals_the_linear_prediction_to_half_a_db(run):
    assert abs(run.rms_db) <= 0.5


def test_after_a_saturating_burst_it_recovers_within_3_s(run):
    assert run.burst.saturated.any()  # the burst does saturate the amplifier
    assert run.recovery_s <= 3.0
    # the same controller blind to the clip takes longer: anti-windup is what helps
    assert run.recovery_blind_s > run.recovery_s


def test_the_c_equals_the_float64_reference_sample_by_sample(run, tmp_path):
    dt = run.budget.design.dt
    u_max = 200.0 / 30.0
    k = hil.compile_controller(run.source, dt=dt, u_max=u_max, workdir=tmp_path)
    ref = ExportedController(export_controller(run.budget.design, "json"), u_max=u_max)
    y = run.burst.y  # the raw readings of the burst run: offset, clipping and all
    u_c, u_py = k.run(y), ref.run(y)
    assert np.max(np.abs(u_c - u_py)) <= 1e-9 * u_max
    assert np.mean(np.abs(u_c) >= u_max * (1 - 1e-12)) > 0.0  # it clipped


def test_strict_compile_errors_are_reported(tmp_path):
    if shutil.which("gcc") is None:
        pytest.skip("no gcc")
    with pytest.raises(RuntimeError, match="does not compile cleanly"):
        hil.compile_controller("int f(void) { int unused; return 0; }", dt=0.005,
                               workdir=tmp_path)  # fmt: skip
    with pytest.raises(ValueError, match="u_max must be > 0"):
        hil.compile_controller("", dt=0.005, u_max=0.0, workdir=tmp_path)


def _one_by_two():
    """One actuator, two sensors (a mode read at two places), one sample of delay."""
    import control

    import cvib

    plant = control.ss(
        [[0.9, 0.2], [-0.2, 0.9]], [[0.0], [1.0]], [[1.0, 0.0], [0.4, 0.8]], 0, 0.01
    )
    return cvib.design(
        plant, plant.C.T @ plant.C, 1.0, plant.B @ plant.B.T, 0.1 * np.eye(2), delay_samples=1
    )


def test_a_mimo_source_is_loaded_through_step_n(tmp_path):
    if shutil.which("gcc") is None:
        if in_ci():
            pytest.fail("gcc not found on PATH: in CI the exported C must be compiled")
        pytest.skip("no gcc")
    d = _one_by_two()
    source = export_controller(d, "c")
    k = hil.compile_controller(source, dt=0.01, u_max=0.5, workdir=tmp_path)
    assert (k.ny, k.nu) == (2, 1) and "2 readings to 1 command" in repr(k)
    ref = ExportedController(export_controller(d, "json"), u_max=0.5)
    y = np.random.default_rng(0).standard_normal((400, 2)) * 5.0
    u_c, u_py = k.run(y), ref.run(y)
    assert u_c.shape == (400, 1) and np.any(np.abs(u_py) >= 0.5)  # it clipped
    assert np.max(np.abs(u_c - u_py)) <= 1e-9 * 0.5
    # a second library in the same folder has a state of its own
    free = hil.compile_controller(source, dt=0.01, workdir=tmp_path)
    assert free.path != k.path
    k.reset()
    free.reset()
    first = k.step(y[0])
    free.step(y[0])
    free.step(y[1])
    np.testing.assert_allclose(k.step(y[1]), ref.run(y[:2])[1], rtol=0, atol=1e-12)
    assert first.shape == (1,)
    with pytest.raises(ValueError, match=r"2 readings \(CVIB_NY\) of one tick, got 3 values"):
        k.step([1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match=r"shape \(N, 2\).* got shape \(5,\)"):
        k.run(np.zeros(5))
    with pytest.raises(ValueError, match=r"u_max must be one limit or 1 .* got 2"):
        hil.compile_controller(source, dt=0.01, u_max=[1.0, 2.0], workdir=tmp_path)
