"""cvib.n4sid's defaults on public measured records of mechanical systems.

Data: ``data/external/daisy-robot-arm`` (flexible robot arm, SISO, periodic sine sweep, 1024
samples) and ``data/external/daisy-cd-player-arm`` (CD player arm, 2 inputs, 2 outputs,
highly coloured inputs, 2048 samples), both from DaISy via SLICOT (BSD-3-Clause; see their
README). Each record is split in time: the first part identifies, the rest validates (the
model simulated from the validation input alone, initial state fitted,
``IdentifiedModel.fit_percent``).

Thresholds (the defaults' validation fits found, and the margin kept):

| record | split | found | threshold |
| --- | --- | --- | --- |
| robot arm | 600 / 424 | 97.3 % | 90 % |
| CD player arm | 1200 / 848 | 71.8 %, 83.3 % | 65 % each output |

The paper's eq. (8) options (N4SID weighting, state regression, D = 0, 10 block rows) give
an unstable model on both records; the warning must name the likely cause and the fix.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.io

import cvib

DATA = Path(__file__).resolve().parent.parent / "data" / "external"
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
