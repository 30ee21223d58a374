"""cvib.n4sid's defaults on public measured records of mechanical systems.

Data: ``cvib/datasets/external/daisy-robot-arm`` (flexible robot arm, SISO, periodic sine
sweep, 1024 samples), ``cvib/datasets/external/daisy-cd-player-arm`` (CD player arm, 2 inputs,
2 outputs, highly coloured inputs, 2048 samples) and ``cvib/datasets/external/daisy-flexible-
structure`` (steel subframe, 2 shakers with white-noise forces, 28 accelerometers, 8523 samples
at 1024 Hz), all from DaISy via SLICOT (BSD-3-Clause; see their README). Each record is split
in time: the first part identifies, the rest validates (the model simulated from the validation
input alone, initial state fitted, ``IdentifiedModel.fit_percent``).

Thresholds (the defaults' validation fits found, and the margin kept):

| record | split | found | threshold |
| --- | --- | --- | --- |
| robot arm | 600 / 424 | 97.3 % | 90 % |
| CD player arm | 1200 / 848 | 71.8 %, 83.3 % | 65 % each output |
| steel subframe, defaults (22) | 6000 / 2523 | 35.1 % worst, 56.6 % median | 30 %, 50 % |
| steel subframe, order 28 | 6000 / 2523 | 90.4 % worst of 28 | 85 % each |

On the steel subframe ``cvib.stabilization`` finds 14 modes from 62 to 467 Hz (ζ 0.1 to
0.7 %, MPC ≥ 0.987, 9 to 26 orders each); the defaults stop at order 22, which leaves out
the modes at 62, 155 and 215 Hz, and the residual test fails on every sensor (the errors
are coloured): the per-output table and its message say so, sensor by sensor. Order 28 is
two states per mode of the diagram.

The paper's eq. (8) options (N4SID weighting, state regression, D = 0, 10 block rows) give
an unstable model on both records; the warning must name the likely cause and the fix.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.io
import scipy.stats

import cvib
from cvib import datasets

DATA = datasets.folder("external")
EQ8 = {"weighting": "n4sid", "estimator": "states", "feedthrough": False, "horizon": 10}


def robot_arm():
    data = scipy.io.loadmat(DATA / "daisy-robot-arm" / "robot_arm_dat.mat")["robot_arm_dat"]
    u, y = data[:, 0], data[:, 1]
    return (u[:600], y[:600]), (u[600:], y[600:])


def cd_player_arm():
    data = scipy.io.loadmat(DATA / "daisy-cd-player-arm" / "CD_player_arm_dat.mat")
    data = data["CD_player_arm_dat"]
    data = data - data.mean(axis=0)
    u, y = data[:, :2], data[:, 2:]
    return (u[:1200], y[:1200]), (u[1200:], y[1200:])


def test_files_are_the_published_ones():
    (u, _), (uv, _) = robot_arm()
    assert u.shape == (600,) and uv.shape == (424,)
    assert abs(np.mean(np.r_[u, uv])) < 1e-9  # DaISy's record has zero mean already
    (u, _), (_, yv) = cd_player_arm()
    assert u.shape == (1200, 2) and yv.shape == (848, 2)
    (u, y), (uv, yv) = flexible_structure()
    assert u.shape == (6000, 2) and y.shape == (6000, 28) and len(uv) + len(u) == 8523


def flexible_structure():
    path = DATA / "daisy-flexible-structure" / "flexible_structure_dat.mat"
    data = scipy.io.loadmat(path)["flexible_structure_dat"]
    data = data - data.mean(axis=0)
    u, y = data[:, :2], data[:, 2:]
    return (u[:6000], y[:6000]), (u[6000:], y[6000:])


FLEX_DT = 1 / 1024  # s (slidemo4.m)


@pytest.fixture(scope="module")
def robot_fit():
    (u, y), _ = robot_arm()
    return cvib.n4sid(u, y, dt=1.0)


@pytest.fixture(scope="module")
def cd_fit():
    (u, y), _ = cd_player_arm()
    return cvib.n4sid(u, y, dt=1.0)


def test_robot_arm_defaults_give_a_stable_model_that_validates(robot_fit):
    _, (uv, yv) = robot_arm()
    assert np.max(np.abs(robot_fit.poles)) < 1.0
    assert robot_fit.fit_percent(uv, yv) >= 90.0
    table = robot_fit.order_selection
    chosen = table[table["chosen"]]
    assert len(chosen) == 1 and int(chosen["order"].iloc[0]) == robot_fit.order
    assert bool(chosen["stable"].iloc[0])
    # the feedthrough was decided from the data: the arm's acceleration output has one
    assert bool(chosen["chosen, D free"].iloc[0]) and robot_fit.model.D[0, 0] != 0


def test_cd_player_arm_defaults_give_a_stable_mimo_model_that_validates(cd_fit):
    _, (uv, yv) = cd_player_arm()
    assert cd_fit.model.ninputs == 2 and cd_fit.model.noutputs == 2
    assert cd_fit.estimator == "output-error"  # the MIMO output-error B, D
    assert np.max(np.abs(cd_fit.poles)) < 1.0
    assert np.all(cd_fit.fit_percent(uv, yv) >= 65.0)


@pytest.mark.parametrize("record", [robot_arm, cd_player_arm])
def test_eq8_options_fail_and_the_warning_names_cause_and_fix(record):
    (u, y), (uv, yv) = record()
    order = 4 if np.ndim(u) == 1 else 8
    cause = r"unstable.*band-limited input.*estimator=\"output-error\""
    with pytest.warns(UserWarning, match=cause):
        eq8 = cvib.n4sid(u, y, order, dt=1.0, **EQ8)
    assert np.max(np.abs(eq8.poles)) > 1.0
    # the same order with the defaults is fine
    fixed = cvib.n4sid(u, y, order, dt=1.0)
    assert np.max(np.abs(fixed.poles)) < 1.0
    assert np.all(fixed.fit_percent(uv, yv) >= 65.0)


@pytest.fixture(scope="module")
def flex_fit():
    (u, y), _ = flexible_structure()
    return cvib.n4sid(u, y, dt=FLEX_DT)


@pytest.fixture(scope="module")
def flex_diagram():
    (u, y), _ = flexible_structure()
    return cvib.stabilization(u, y, dt=FLEX_DT)


@pytest.mark.slow
def test_steel_subframe_defaults_give_a_stable_model_that_validates_on_every_sensor(flex_fit):
    _, (uv, yv) = flexible_structure()
    assert flex_fit.model.ninputs == 2 and flex_fit.model.noutputs == 28
    assert np.max(np.abs(flex_fit.poles)) < 1.0
    fits = flex_fit.fit_percent(uv, yv)
    assert fits.shape == (28,)
    assert np.all(fits >= 30.0) and np.median(fits) >= 50.0


@pytest.mark.slow
def test_steel_subframe_diagram_finds_sharp_real_modes_and_their_order_validates(flex_diagram):
    modes = flex_diagram.modes
    f, zeta = modes["frequency_hz"].to_numpy(), modes["damping"].to_numpy()
    assert len(modes) >= 12
    assert np.all((f > 50.0) & (f < 500.0))  # below Nyquist (512 Hz)
    assert np.all((zeta > 0.0) & (zeta < 0.02))  # a lightly damped steel frame
    assert np.all(modes["mpc"] >= 0.95)  # 28 sensors in phase: real (normal) modes
    assert np.all(modes["n_orders"] >= 3)
    assert np.all(np.diff(f) / f[:-1] > 0.02)  # one row per mode, no doubles
    # two states per mode: that order validates on every sensor
    (u, y), (uv, yv) = flexible_structure()
    fit = cvib.n4sid(u, y, 2 * len(modes), dt=FLEX_DT)
    assert np.all(fit.fit_percent(uv, yv) >= 85.0)


@pytest.mark.slow
def test_steel_subframe_residual_table_reads_sensor_by_sensor(flex_fit):
    _, (uv, yv) = flexible_structure()
    r = cvib.residual_test(flex_fit, uv, yv)
    table = r.outputs
    assert len(table) == 28 and table["output"].tolist() == list(range(28))
    level = 1 - (1 - r.confidence) / 28
    assert table.attrs["confidence_per_output"] == pytest.approx(level)
    assert np.allclose(table["whiteness_threshold"], scipy.stats.chi2.ppf(level, 25))
    assert np.all(table["passed"] == (table["white"] & table["independent"]))
    assert np.all(table["constant_run"] == 0) and np.all(table["clipped"] == 0)
    assert np.all(table["explained"] > 0.8)
    # the message names exactly the sensors that fail each test
    for column, what in (("white", "not white"), ("independent", "not independent")):
        failing = table.loc[~table[column], "output"].tolist()
        if len(failing) == 28:
            assert f"all 28 outputs {what}" in r.message
        elif failing:
            named = f"{', '.join(map(str, failing[:-1]))} and {failing[-1]}"
            assert named + f" {what}" in r.message or f"output {failing[0]} {what}" in r.message
    if not r.passed:
        assert "Next: " in r.message
    # a sensor that drops out is named as such
    dead = yv.copy()
    dead[800:1300, 5] = 0.0
    r = cvib.residual_test(flex_fit, uv, dead)
    assert r.outputs["constant_run"].iloc[5] == 500
    assert "output 5 holds one value over a stretch" in r.message
