"""cvib.export: the JSON controller against the design, the C controller compiled with gcc
against a float64 simulation of the JSON one, the realisations and the float32 rounding.
"""

from __future__ import annotations

import copy
import json
import shutil
import subprocess

import control
import numpy as np
import pytest
from _chromium import in_ci

import cvib
from cvib import _lti
from cvib.export import (
    ExportedController,
    _modal,
    controller_realization,
    export_controller,
    rounding_effect,
)
from cvib.sim import hil
from cvib.sim.beam import CantileverBeam

GCC = shutil.which("gcc")


@pytest.fixture
def gcc():
    """gcc on PATH; without it the C tests are skipped on a developer's machine and fail in
    CI (``CI`` set, as for the browser tests), where ``.ci/run`` installs it."""
    if GCC is None:
        reason = "gcc not found on PATH (apt-get install gcc)"
        if in_ci():
            pytest.fail(f"{reason}: in CI the exported C controller must be compiled")
        pytest.skip(f"{reason}: the C export is compiled and checked in CI")
    return GCC


needs_gcc = pytest.mark.usefixtures("gcc")

HARNESS = r"""
#include <stdio.h>
void cvib_controller_reset(void);
double cvib_controller_step(double y);
int main(void)
{
    double y;
    cvib_controller_reset();
    while (scanf("%lf", &y) == 1) {
        printf("%.17g\n", cvib_controller_step(y));
    }
    return 0;
}
"""


def modes(freqs_hz, dt, zeta=0.02) -> control.StateSpace:
    """Modes ω²/(s² + 2ζωs + ω²) in parallel, one well-scaled 2 × 2 block each, ZOH."""
    blocks = [np.array([[0.0, w], [-w, -2 * zeta * w]]) for w in 2 * np.pi * np.asarray(freqs_hz)]
    n = 2 * len(blocks)
    A = np.zeros((n, n))
    for k, block in enumerate(blocks):
        A[2 * k : 2 * k + 2, 2 * k : 2 * k + 2] = block
    B = (
        np.tile([[0.0], [1.0]], (len(blocks), 1))
        * np.repeat(2 * np.pi * np.asarray(freqs_hz), 2)[:, None]
    )
    C = np.tile([1.0, 0.0], len(blocks))[None, :]
    return control.c2d(control.ss(A, B, C, 0), dt)


def lqg(plant, estimator="current", delay_samples=1, **kw):
    """LQG designed for one sample of computation delay (what export checks by default)."""
    B, C = plant.B, plant.C
    return cvib.design(
        plant, 1.0 * C.T @ C, 1.0, 0.1 * B @ B.T, 1e-3, estimator=estimator,
        delay_samples=delay_samples, **kw,
    )  # fmt: skip


@pytest.fixture(scope="module")
def beam():
    """Two modes at 1 kHz (the paper's beam, roughly), current-estimator LQG."""
    return lqg(modes([32.8, 195.0], 0.001))


def simulate_json(k: dict, y: np.ndarray, u_max: float | None = None) -> np.ndarray:
    """u of the JSON controller as its "convention" states, in float64, one sample at a
    time: a steady start on the first reading, the clip, the anti-windup column."""
    A, B, C, D, B_aw, X0 = (np.asarray(k[name], dtype=float) for name in "A B C D B_aw X0".split())
    x = X0[:, 0] * y[0]
    u = np.empty(len(y))
    for i, yk in enumerate(y):
        v = C[0] @ x + D[0, 0] * yk
        u[i] = v if u_max is None else np.clip(v, -u_max, u_max)
        x = A @ x + B[:, 0] * yk + B_aw[:, 0] * (u[i] - v)
    return u


def compile_controller(tmp_path, source: str, *defines: str):
    (tmp_path / "controller.c").write_text(source)
    (tmp_path / "main.c").write_text(HARNESS)
    exe = tmp_path / "controller"
    flags = ["-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror", "-O2", *defines]
    subprocess.run(
        [GCC, *flags, "controller.c", "main.c", "-o", str(exe)],
        cwd=tmp_path,
        check=True,
        capture_output=True,
        text=True,
    )
    return exe


def run(exe, y: np.ndarray) -> np.ndarray:
    text = "\n".join(repr(float(v)) for v in y) + "\n"
    out = subprocess.run([str(exe)], input=text, capture_output=True, text=True, check=True)
    return np.array([float(v) for v in out.stdout.split()])


# ------------------------------------------------------------------------ JSON
@pytest.mark.parametrize("realization", ["modal", "design", "companion"])
def test_the_json_frequency_response_is_the_designs(beam, realization):
    k = json.loads(export_controller(beam, "json", realization=realization))
    K = control.ss(k["A"], k["B"], k["C"], k["D"], k["dt"])
    f = np.linspace(0.0, 500.0, 801)
    expected = -_lti.frequency_response(beam.controller, f)  # u = -C(z) y
    got = _lti.frequency_response(K, f)
    tol = 1e-9 if realization != "companion" else 1e-6  # the polynomial route loses digits
    assert np.max(np.abs(got - expected) / np.abs(expected)) < tol
    assert k["dt"] == 0.001 and k["realization"] == realization


def test_the_json_sign_closes_the_designs_loop(beam):
    k = json.loads(export_controller(beam, "json"))
    K = control.ss(k["A"], k["B"], k["C"], k["D"], k["dt"])
    loop = control.feedback(beam.model, K, sign=+1)  # u = K y, applied as computed
    reference = control.feedback(beam.model, beam.controller)  # u = -C y
    key = lambda p: (round(p.real, 9), round(p.imag, 9))  # noqa: E731
    np.testing.assert_allclose(
        sorted(loop.poles(), key=key), sorted(reference.poles(), key=key), atol=1e-9
    )
    assert np.max(np.abs(loop.poles())) < 1


def test_the_json_floats_round_trip(beam):
    text = export_controller(beam, "json", realization="design")
    k = json.loads(text)
    np.testing.assert_array_equal(k["A"], beam.controller.A)
    np.testing.assert_array_equal(k["C"], -beam.controller.C)
    assert list(k)[:5] == ["A", "B", "C", "D", "dt"]


def two_by_two(q: float = 1.0, delay_samples: int = 0):
    """Two modes (20, 50 Hz at 500 Hz), two coupled actuators, two sensors."""
    plant = control.append(modes([20.0], 0.002), modes([50.0], 0.002))
    plant = control.ss(plant.A, plant.B @ [[1.0, 0.3], [0.2, 1.0]], plant.C, plant.D, 0.002)
    W = q * plant.C.T @ plant.C
    return cvib.design(
        plant, W, np.eye(2), plant.B @ plant.B.T, 1e-3 * np.eye(2), delay_samples=delay_samples
    )


def test_mimo_json_and_its_frequency_response():
    d = two_by_two()
    k = json.loads(export_controller(d, "json", delay_samples=0))  # as designed: no delay
    K = control.ss(k["A"], k["B"], k["C"], k["D"], k["dt"])
    f = np.array([0.0, 10.0, 20.0, 50.0, 200.0])
    np.testing.assert_allclose(
        _lti.frequency_response(K, f), -_lti.frequency_response(d.controller, f), rtol=1e-9
    )
    assert (k["ny"], k["nu"]) == (2, 2) and np.shape(k["X0"]) == (d.controller.nstates, 2)
    assert np.shape(k["B_aw"]) == (d.controller.nstates, 2) and "step_n" in k["timing"]


# ------------------------------------------------------------------------ C
@needs_gcc
@pytest.mark.parametrize("estimator", ["current", "predictor"])
def test_the_c_controller_matches_the_json_one(tmp_path, beam, estimator):
    design = beam if estimator == "current" else beam.with_estimator("predictor")
    exe = compile_controller(tmp_path, export_controller(design, "c"))
    y = np.random.default_rng(0).standard_normal(2000) * 10.0
    u_c = run(exe, y)
    k = json.loads(export_controller(design, "json"))
    u_py = simulate_json(k, y)
    assert len(u_c) == 2000
    assert np.max(np.abs(u_c - u_py)) <= 1e-9 * np.max(np.abs(u_py))
    np.testing.assert_allclose(ExportedController(k).run(y), u_py, rtol=0, atol=1e-12)
    # and the design's own controller, simulated by python-control from its state at
    # rest on the first reading (the export's steady start)
    A, B = np.asarray(design.controller.A), np.asarray(design.controller.B)
    x0 = np.linalg.solve(np.eye(A.shape[0]) - A, B[:, 0] * y[0])
    u_ref = -control.forced_response(design.controller, U=y, X0=x0).outputs
    assert np.max(np.abs(u_c - u_ref)) <= 1e-9 * np.max(np.abs(u_ref))


@needs_gcc
def test_the_clamp_limits_u_and_feeds_the_state_the_command_applied(tmp_path, beam):
    source = export_controller(beam, "c")
    y = np.random.default_rng(1).standard_normal(2000) * 10.0
    free = run(compile_controller(tmp_path, source), y)
    u_max = float(0.5 * np.max(np.abs(free)))
    clamped = run(compile_controller(tmp_path, source, f"-DCVIB_U_MAX={u_max!r}"), y)
    k = json.loads(export_controller(beam, "json"))
    expected = simulate_json(k, y, u_max)
    assert np.max(np.abs(clamped - expected)) <= 1e-9 * u_max
    np.testing.assert_allclose(
        ExportedController(k, u_max=u_max).run(y), expected, rtol=0, atol=1e-12
    )
    assert np.max(np.abs(clamped)) <= u_max and np.any(np.abs(free) > u_max)
    # anti-windup: after the first clip the state differs from the unclipped one's
    first = int(np.argmax(np.abs(free) > u_max))
    assert np.max(np.abs(clamped[first + 1 :] - np.clip(free, -u_max, u_max)[first + 1 :])) > (
        1e-6 * u_max
    )


@needs_gcc
def test_a_non_finite_measurement_resets_the_controller(tmp_path, beam):
    exe = compile_controller(tmp_path, export_controller(beam, "c"))
    y = np.random.default_rng(2).standard_normal(300)
    y_bad = y.copy()
    y_bad[100] = np.nan
    u = run(exe, y_bad)
    assert u[100] == 0.0
    np.testing.assert_allclose(u[101:], run(exe, y[101:]), rtol=0, atol=1e-15)


def test_the_c_source_needs_only_string_and_math(beam):
    source = export_controller(beam, "c")
    includes = [line for line in source.splitlines() if line.startswith("#include")]
    assert includes == ["#include <string.h>", "#include <math.h>"]
    assert "void cvib_controller_reset(void)" in source
    assert "double cvib_controller_step(double y)" in source
    assert "#ifdef CVIB_U_MAX" in source


# ------------------------------------------------------------------------ realisations
def test_the_modal_form_is_block_diagonal_with_balanced_modes(beam):
    K, form = controller_realization(beam)
    A, B, C = (np.asarray(x, float) for x in (K.A, K.B, K.C))
    assert form == "modal"
    k = 0
    while k < A.shape[0]:
        size = 2 if k + 1 < A.shape[0] and A[k + 1, k] != 0 else 1
        block = A[k : k + size, k : k + size]
        assert np.all(A[k : k + size, :k] == 0) and np.all(A[k : k + size, k + size :] == 0)
        if size == 2:  # [[σ, ω], [-ω, σ]]
            assert block[0, 0] == pytest.approx(block[1, 1], rel=1e-9)
            assert block[0, 1] == pytest.approx(-block[1, 0], rel=1e-9)
        assert np.linalg.norm(B[k : k + size]) == pytest.approx(np.linalg.norm(C[:, k : k + size]))
        k += size


def test_repeated_poles_fall_back_to_the_schur_form():
    A = np.array([[0.9, 1.0], [0.0, 0.9]])  # a Jordan block: no eigenvector basis
    (As, Bs, Cs), form = _modal(A, np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]]))
    assert form == "schur"
    g = lambda A, B, C, z: (C @ np.linalg.solve(z * np.eye(2) - A, B)).item()  # noqa: E731
    assert g(As, Bs, Cs, 0.3j) == pytest.approx(
        g(A, np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]]), 0.3j)
    )


def test_a_disturbance_model_exports_its_undamped_poles():
    plant = modes([32.8, 195.0], 0.001)
    d = lqg(plant, disturbance_hz=20.0)
    k = json.loads(export_controller(d, "json"))
    poles = np.linalg.eigvals(np.asarray(k["A"]))
    assert np.min(np.abs(np.abs(poles) - 1.0)) < 1e-12  # the internal model, on the circle
    K = control.ss(k["A"], k["B"], k["C"], k["D"], k["dt"])
    f = np.array([10.0, 50.0, 300.0])
    np.testing.assert_allclose(
        _lti.frequency_response(K, f), -_lti.frequency_response(d.controller, f), rtol=1e-9
    )


def test_float32_rounding_hurts_the_companion_form_and_not_the_modal_one():
    # three modes at 5 kHz: six controller poles crowded near z = 1
    d = lqg(modes([32.8, 80.0, 195.0], 0.0002))
    modal = rounding_effect(d)
    companion = rounding_effect(d, realization="companion")
    assert modal.realization == "modal" and modal.stable and modal.max_change_db < 1e-3
    assert companion.max_change_db > 100 * modal.max_change_db
    assert modal.peak == pytest.approx(companion.peak, rel=1e-6)
    assert rounding_effect(d, dtype="float16").max_change_db > modal.max_change_db
    # float16 in companion form destabilises the loop: no |S| of it, only its radius
    bad = rounding_effect(d, realization="companion", dtype="float16")
    rounded = control.ss(
        *[
            np.asarray(m, dtype=np.float16).astype(float)
            for m in control.ssdata(controller_realization(d, "companion")[0])
        ],
        d.dt,
    )
    rho = np.max(np.abs(control.feedback(d.loop_plant(), rounded, sign=1).poles()))
    assert rho > 1.1 and not bad.stable
    assert bad.closed_loop_radius_rounded == pytest.approx(rho, rel=1e-9)
    assert np.isnan(bad.peak_rounded) and np.all(np.isnan(bad.sensitivity_rounded))
    assert bad.max_change_db == np.inf  # fails every threshold
    assert bad.peak == pytest.approx(modal.peak, rel=1e-6)  # the float64 loop settles


def test_argument_errors(beam):
    with pytest.raises(ValueError, match="fmt must be one of"):
        export_controller(beam, "matlab")
    with pytest.raises(ValueError, match="realization must be one of"):
        export_controller(beam, "json", realization="balanced")
    with pytest.raises(TypeError, match="design must be an LQGDesign"):
        export_controller(beam.controller, "json")
    with pytest.raises(ValueError, match="dtype must be one of"):
        rounding_effect(beam, dtype="int8")


# ------------------------------------------------------------------ the export's check
A4 = [[0.4933, -0.8513, 0.0474, -0.0366], [0.8514, 0.5098, 0.0324, -0.0139],
      [-0.1372, 0.0714, 0.3828, 0.3508], [0.0797, -0.0527, 0.0799, 0.8603]]  # fmt: skip
B4 = [[-0.0061], [-0.0034], [-0.0288], [0.0157]]
BEAM200 = control.ss(A4, B4, [[313.457, -221.691, -53.6114, -4.8011]], 0.0, 0.005)


def _no_delay_design():
    """Chapter 6's kind of design: current estimator, 35 Hz disturbance model, no delay
    (q = 0.03: its disk margin without delay is 0.38, above the export's 0.3)."""
    Q, R, QN, RN = cvib.lqg.output_weighting(BEAM200, 0.03, 1e8)
    return cvib.design(BEAM200, Q, R, QN, RN, disturbance_hz=35.0)


def _radius(plant, d):
    return float(np.max(np.abs(control.feedback(plant, d.controller).poles())))


def test_export_refuses_a_loop_that_the_computation_delay_destabilises():
    d = _no_delay_design()
    assert _radius(d.loop_plant(), d) < 1.0  # stable as designed, without delay
    late = cvib.loop.implemented_plant(BEAM200, delay_samples=1)
    radius = _radius(late, d)
    assert radius > 1.0  # independent: the delayed loop is unstable
    with pytest.raises(ValueError, match=rf"unstable \(closed-loop radius {radius:.4f}\)"):
        export_controller(d, "c")
    with pytest.warns(UserWarning, match="exported anyway"):
        source = export_controller(d, "c", check=False)
    assert "cvib_controller_step" in source
    # a target that writes u[k] within the tick may say so explicitly
    k = json.loads(export_controller(d, "json", delay_samples=0))
    assert k["delay_samples"] == 0 and "same tick" in k["timing"]


def test_a_design_for_the_delay_exports_and_states_its_timing():
    Q, R, QN, RN = cvib.lqg.output_weighting(BEAM200, 0.03, 1e8)
    d = cvib.design(BEAM200, Q, R, QN, RN, disturbance_hz=35.0, delay_samples=1)
    assert _radius(d.loop_plant(), d) < 1.0
    k = json.loads(export_controller(d, "json"))
    assert k["delay_samples"] == 1 and "t[k+1]" in k["timing"]
    assert "t[k+1]" in export_controller(d, "c")
    with pytest.raises(ValueError, match="below the 1 sample"):
        export_controller(d, "json", delay_samples=0)


def test_export_refuses_a_small_disk_margin():
    Q, R, QN, RN = cvib.lqg.output_weighting(BEAM200, 0.1, 1e8)  # chapter 6's q
    d = cvib.design(BEAM200, Q, R, QN, RN, disturbance_hz=35.0)
    assert _radius(d.loop_plant(), d) < 1.0
    # independently: the balanced disk margin 1 / max|S - 1/2| on a dense grid
    f = np.linspace(0.0, 100.0, 200001)
    alpha = 1.0 / np.max(np.abs(cvib.loop.sensitivity(d, f) - 0.5))
    assert 0.2 < alpha < cvib.export.MIN_DISK_MARGIN
    with pytest.raises(ValueError, match=r"disk margin of 0\.2\d\d < 0\.3"):
        export_controller(d, "json", delay_samples=0)


def test_a_fractional_computation_delay_is_exported_and_stated():
    plant = modes([32.8, 195.0], 0.005)
    tau = cvib.loop.delay_in_samples(0.003, 0.005)  # 3 ms at 200 Hz
    d = lqg(plant, delay_samples=tau)
    k = json.loads(export_controller(d, "json"))
    assert k["delay_samples"] == pytest.approx(0.6)
    assert "0.6 of a sample after t[k]" in k["timing"]
    assert ExportedController(k).delay_samples == pytest.approx(0.6)
    with pytest.raises(ValueError, match=r"below the 0\.6 sample"):
        export_controller(d, "json", delay_samples=0)
    # the rig runs whole samples only: a fractional delay is refused with the fix
    from cvib.sim.rig import Rig

    with pytest.raises(ValueError, match="the rig runs whole samples"):
        Rig(200.0).run_closed_loop(d, np.zeros(10), delay_samples=0.6)


# ------------------------------------------------------- several sensors and actuators
def one_by_three() -> cvib.lqg.LQGDesign:
    """One actuator, three sensors: the paper's beam's first two modes at 1 kHz, read at
    50, 120 and 210 mm from the clamp (the cantilever's mode shapes there, so the second
    mode changes sign along the beam), designed for one sample of computation delay,
    with a washout (raw readings)."""
    beam = CantileverBeam()
    x = np.array([0.05, 0.12, 0.21])
    shapes = np.column_stack([beam.mode_shape(k, x) for k in (1, 2)]) / 6.0
    single = modes(beam.natural_frequencies(2), 0.001)  # the sum of the two modes
    T = control.ss(single.A, single.B, np.eye(4), 0, 0.001)  # the modal states
    C = np.zeros((3, 4))
    C[:, 0::2] = shapes  # each mode's first state is its displacement
    plant = control.ss(T.A, T.B, C, 0, 0.001)
    return cvib.design(
        plant, plant.C.T @ plant.C, 1.0, 0.1 * plant.B @ plant.B.T, 1e-3 * np.eye(3),
        delay_samples=1, washout_hz=1.0,
    )  # fmt: skip


@pytest.fixture(scope="module")
def mimo_designs():
    return {"1x3": one_by_three(), "2x2": two_by_two(delay_samples=1)}


def readings(design, n=2000, seed=0) -> np.ndarray:
    """Random readings, N × p, with a stand-off on each sensor if the design washes out."""
    rng = np.random.default_rng(seed)
    p = design.model.noutputs
    offset = 50.0 * np.arange(1, p + 1) if design.washout_hz else np.zeros(p)
    return offset + 10.0 * rng.standard_normal((n, p))


@needs_gcc
@pytest.mark.parametrize("shape", ["1x3", "2x2"])
def test_the_mimo_c_equals_the_float64_reference(mimo_designs, shape, tmp_path):
    d = mimo_designs[shape]
    m, p = d.model.ninputs, d.model.noutputs
    source = export_controller(d, "c")
    assert f"#define CVIB_NY {p}" in source and f"#define CVIB_NU {m}" in source
    assert "void cvib_controller_step_n(const double *y, double *u)" in source
    assert "double cvib_controller_step(double y)" not in source
    y = readings(d)
    compiled = hil.compile_controller(source, dt=d.dt, workdir=tmp_path)
    assert (compiled.ny, compiled.nu) == (p, m)
    ref = ExportedController(export_controller(d, "json"))
    u_c, u_py = compiled.run(y), ref.run(y)
    assert u_c.shape == u_py.shape == (len(y), m)
    # the same products summed in another order: rounding, well below 1e-9 of the range
    assert np.max(np.abs(u_c - u_py)) <= 1e-9 * np.max(np.abs(u_py))
    assert np.max(np.abs(u_py)) > 1.0  # (a test that cannot pass on zeros)


@needs_gcc
@pytest.mark.parametrize("shape", ["1x3", "2x2"])
def test_the_mimo_clip_feeds_the_state_the_commands_applied(mimo_designs, shape, tmp_path):
    d = mimo_designs[shape]
    m = d.model.ninputs
    source, text = export_controller(d, "c"), export_controller(d, "json")
    y = readings(d, seed=1)
    free = ExportedController(text).run(y)
    top = 0.5 * np.max(np.abs(free), axis=0)  # half of each command's range
    limits = [float(np.min(top))] + ([top] if m > 1 else [])  # one for all; one each
    for k, u_max in enumerate(limits):
        compiled = hil.compile_controller(source, dt=d.dt, u_max=u_max, workdir=tmp_path / str(k))
        ref = ExportedController(text, u_max=u_max)
        u_c, u_py = compiled.run(y), ref.run(y)
        bound = np.broadcast_to(u_max, (m,))
        assert np.max(np.abs(u_c - u_py)) <= 1e-9 * np.max(bound)
        assert np.all(np.abs(u_c) <= bound * (1 + 1e-15)) and np.any(np.abs(free) > bound)
        # anti-windup: the state saw the clipped commands, so after the first clip the
        # commands differ from the free run's clipped (and from a blind state's)
        blind = ExportedController(text, u_max=u_max, anti_windup=False).run(y)
        first = int(np.argmax(np.any(np.abs(free) > bound, axis=1)))
        later = slice(first + 1, None)
        assert (
            np.max(np.abs(u_py[later] - np.clip(free, -bound, bound)[later])) > 1e-6 * bound.max()
        )
        assert np.max(np.abs(u_py[later] - blind[later])) > 1e-6 * bound.max()


@pytest.mark.parametrize("shape", ["1x3", "2x2"])
def test_the_mimo_reference_equals_the_designs_controller(mimo_designs, shape):
    """ExportedController (modal basis, sign folded in) against python-control's
    simulation of the design's own -F(z), from its state at rest on the first readings."""
    d = mimo_designs[shape]
    y = readings(d, seed=2)
    u = ExportedController(export_controller(d, "json")).run(y)
    A, B = np.asarray(d.controller.A), np.asarray(d.controller.B)
    x0 = np.linalg.solve(np.eye(A.shape[0]) - A, B @ y[0])
    u_ref = -control.forced_response(d.controller, U=y.T, X0=x0).outputs
    u_ref = np.atleast_2d(u_ref).T
    assert u.shape == u_ref.shape
    # modal basis against the design's: the state basis changes rounding only
    assert np.max(np.abs(u - u_ref)) <= 1e-9 * np.max(np.abs(u_ref))
    if d.washout_hz:  # raw readings at rest: no command
        k = ExportedController(export_controller(d, "json"))
        assert np.max(np.abs(k.run(np.tile(y[0], (50, 1))))) <= 1e-9 * np.max(np.abs(u_ref))


@needs_gcc
def test_a_non_finite_reading_resets_the_mimo_controller(mimo_designs, tmp_path):
    d = mimo_designs["1x3"]
    compiled = hil.compile_controller(export_controller(d, "c"), dt=d.dt, workdir=tmp_path)
    ref = ExportedController(export_controller(d, "json"))
    y = readings(d, n=300, seed=3)
    bad = y.copy()
    bad[100, 2] = np.inf
    for k in (compiled, ref):
        u = k.run(bad)
        assert np.all(u[100] == 0.0)
        np.testing.assert_allclose(u[101:], k.run(y[101:]), rtol=0, atol=1e-12)


def test_the_siso_source_keeps_its_scalar_step(beam):
    source = export_controller(beam, "c")
    assert "double cvib_controller_step(double y)" in source
    assert "CVIB_NY" not in source and "step_n" not in source
    k = json.loads(export_controller(beam, "json"))
    assert (k["ny"], k["nu"]) == (1, 1)
    ref = ExportedController(k)
    assert isinstance(ref.step(1.0), float) and ref.run(np.ones(5)).shape == (5,)


def test_mimo_bad_input_names_both_sides(mimo_designs):
    d = mimo_designs["1x3"]
    k = ExportedController(export_controller(d, "json"))
    with pytest.raises(ValueError, match=r"3 readings .* got 2 values"):
        k.step([1.0, 2.0])
    with pytest.raises(ValueError, match=r"shape \(N, 3\).* got shape \(10, 2\)"):
        k.run(np.zeros((10, 2)))
    with pytest.raises(ValueError, match=r"u_max must be one limit or 2 .* got 3"):
        ExportedController(export_controller(mimo_designs["2x2"], "json"), u_max=[1, 2, 3])
    with pytest.raises(ValueError, match=r"u_max\[1\] must be > 0"):
        ExportedController(export_controller(mimo_designs["2x2"], "json"), u_max=[1, 0])
    text = json.loads(export_controller(d, "json"))
    with pytest.raises(ValueError, match=r'"ny" = 2 does not match its D, which is 1 × 3'):
        ExportedController(text | {"ny": 2})
    # a design whose plant is not the one its controller was built for
    bad = copy.copy(d)
    object.__setattr__(bad, "model", mimo_designs["2x2"].model)
    with pytest.raises(ValueError, match=r"plant .* 2 outputs and 2 inputs .* reads 3 outputs"):
        export_controller(bad, "c")
    with pytest.raises(ValueError, match='realization="companion" is for SISO'):
        rounding_effect(d, realization="companion")


@needs_gcc
def test_a_per_actuator_limit_list_of_the_wrong_length_does_not_compile(mimo_designs, tmp_path):
    (tmp_path / "c.c").write_text(export_controller(mimo_designs["2x2"], "c"))
    flags = [f for f in hil.GCC_FLAGS if f != "-shared"]
    for values, ok in (("{1.0, 2.0}", True), ("{1.0}", False), ("{1.0, 2.0, 3.0}", False)):
        done = subprocess.run(
            [GCC, *flags, "-fsyntax-only", f"-DCVIB_U_MAX_EACH={values}", "c.c"],
            cwd=tmp_path, capture_output=True, text=True,
        )  # fmt: skip
        assert (done.returncode == 0) is ok, done.stderr


def test_the_export_refuses_an_unsafe_mimo_loop():
    # designed without delay, checked with one sample: both actuators' loops are fragile
    d = two_by_two()
    late = cvib._lti.with_input_delay(d.model, 1)
    # independently: loop at a time, the second input's sensitivity S_i[1, 1] with the
    # first loop closed, from the frequency responses; a margin for all inputs at once
    # is at most the margin of one loop at a time
    f = np.linspace(0.0, 250.0, 4001)
    P = _lti.frequency_response(late, f)
    K = -_lti.frequency_response(d.controller, f)  # u = K y
    S_i = np.linalg.inv(np.eye(2) - K @ P)
    alpha_1 = 1.0 / np.max(np.abs(S_i[:, 1, 1] - 0.5))
    assert alpha_1 < cvib.export.MIN_DISK_MARGIN
    with pytest.raises(ValueError, match="disk margin at the 2 actuator inputs"):
        export_controller(d, "c")
    assert "step_n" in export_controller(d, "c", delay_samples=0)  # as it was designed
    # a higher gain: the late loop is unstable, by its closed-loop poles
    hot = two_by_two(q=10.0)
    radius = float(np.max(np.abs(control.feedback(late, hot.controller).poles())))
    assert radius > 1.0
    with pytest.raises(ValueError, match=rf"unstable \(closed-loop radius {radius:.4f}\)"):
        export_controller(hot, "json")
    with pytest.warns(UserWarning, match="exported anyway"):
        export_controller(hot, "json", check=False)


def test_the_mimo_rounding_check(mimo_designs):
    d = mimo_designs["1x3"]
    r = rounding_effect(d, n_points=501)
    assert r.stable and r.max_change_db < 1e-3
    assert r.sensitivity.shape == (501, 3, 3) and r.sensitivity_input.shape == (501,)
    # independently: one actuator, so at its input the loop is SISO, S_i = 1 / (1 - K P)
    P = _lti.frequency_response(d.loop_plant(), r.f_hz)[:, :, 0]  # N × 3
    K = -_lti.frequency_response(d.controller, r.f_hz)[:, 0, :]  # N × 3
    s_i = 1.0 / (1.0 - np.sum(K * P, axis=1))
    np.testing.assert_allclose(r.sensitivity_input, s_i, rtol=1e-8)
    assert r.peak_input == pytest.approx(np.max(np.abs(s_i)), rel=1e-8)
    # S_o = I + P K S_i (push-through) and its largest singular value
    s_o = np.eye(3) + P[:, :, None] * K[:, None, :] * s_i[:, None, None]
    np.testing.assert_allclose(r.sensitivity, s_o, rtol=1e-8, atol=1e-8)
    assert r.peak == pytest.approx(np.max(np.linalg.norm(s_o, ord=2, axis=(1, 2))), rel=1e-8)
    # the float64 and rounded loops' radii agree with python-control's closed loop
    rho = np.max(np.abs(control.feedback(d.loop_plant(), d.controller).poles()))
    assert r.closed_loop_radius == pytest.approx(rho, rel=1e-9)
    r22 = rounding_effect(mimo_designs["2x2"], n_points=201)
    assert r22.sensitivity_input.shape == (201, 2, 2) and r22.max_change_db < 1e-3
    # float16 moves the principal gains by more than float32 does
    assert rounding_effect(d, n_points=501, dtype="float16").max_change_db > r.max_change_db


def test_the_mimo_export_does_not_depend_on_the_plants_state_basis(mimo_designs):
    d = mimo_designs["1x3"]
    P = d.model
    T = np.random.default_rng(4).standard_normal((P.nstates, P.nstates)) + 3 * np.eye(4)
    Ti = np.linalg.inv(T)
    moved = control.ss(Ti @ P.A @ T, Ti @ P.B, P.C @ T, P.D, P.dt)
    d2 = cvib.design(
        moved, T.T @ d.Q[:4, :4] @ T, d.R, Ti @ d.QN[:4, :4] @ Ti.T, d.RN,
        delay_samples=1, washout_hz=1.0,
    )  # fmt: skip
    y = readings(d, seed=5)
    u1 = ExportedController(export_controller(d, "json")).run(y)
    u2 = ExportedController(export_controller(d2, "json")).run(y)
    assert np.max(np.abs(u1 - u2)) <= 1e-8 * np.max(np.abs(u1))
