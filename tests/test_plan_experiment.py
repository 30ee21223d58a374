"""cvib.signals.plan_experiment: an identification experiment from a first short record.

On the virtual rig (the paper's beam: 32.8 Hz with ζ = 1.3 %, 205 Hz with ζ = 1 %, behind
the sensor's moving average) a first record of 1 s of PRBS must give a plan that finds the
modes, samples fast enough, resolves the half-power band, stays within u_max, and that,
followed, identifies the first mode.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from cvib import h1_estimate, modal_table, n4sid, signals
from cvib.records import MIN_SAMPLES_PER_PERIOD, Record
from cvib.sim import rig

F1, ZETA1 = 32.787, 0.013  # the rig's first mode (cvib.sim.beam's defaults)


@pytest.fixture(scope="module")
def first_record():
    u = signals.prbs(1.0, 1000.0, amplitude=0.1, rng=1)
    return rig.Rig(1000.0).run(u, rng=1)


@pytest.fixture(scope="module")
def plan(first_record):
    return signals.plan_experiment(first_record, u_max=1.0, band_hz=(0.0, 100.0))


def test_the_true_mode_is_what_the_test_assumes():
    beam = rig.Rig(1000.0).beam
    assert beam.natural_frequencies(1)[0] == pytest.approx(F1, rel=1e-3)
    assert beam.damping_ratios[0] == pytest.approx(ZETA1)


def test_the_plan_finds_both_modes_and_their_damping(first_record):
    full = signals.plan_experiment(first_record, u_max=1.0)
    assert len(full.modes_hz) == 2, full.modes_hz
    assert full.modes_hz[0] == pytest.approx(F1, rel=0.01)
    assert full.modes_hz[1] == pytest.approx(205.5, rel=0.02)
    assert full.damping[0] == pytest.approx(ZETA1, rel=0.15)
    assert all(full.of_interest)
    # enough samples per period of the highest mode of interest, and no mode aliases
    assert full.fs >= MIN_SAMPLES_PER_PERIOD * full.modes_hz[1]
    assert full.band_hz[1] < full.fs / 2


def test_the_band_of_interest_selects_the_first_mode(plan):
    assert plan.of_interest == (True, False)
    assert plan.band_hz[1] >= 1.25 * F1 * 0.99
    # the 205 Hz mode seen in the first record stays below fs / 2, with margin
    assert plan.fs / 2 > 1.2 * plan.modes_hz[1]


def test_the_record_resolves_the_half_power_band(plan):
    # five lines in 2 ζ f of the true mode (ζ estimated within 15 %)
    df = plan.fs / plan.nperseg
    assert df <= 2 * ZETA1 * F1 / signals.LINES_PER_BANDWIDTH * 1.15
    assert plan.n_averages >= signals.MIN_AVERAGES
    assert plan.n_samples >= plan.settle + plan.nperseg * (plan.n_averages + 1) / 2
    assert plan.error <= 0.05 + 1e-12


def test_the_amplitude_respects_u_max_and_the_snr(first_record, plan):
    assert 0 < plan.amplitude <= 1.0
    assert min(plan.snr_db) >= 20.0 - 0.01
    with pytest.warns(UserWarning, match="u_max = 0.001 caps the amplitude"):
        low = signals.plan_experiment(first_record, u_max=0.001, band_hz=(0.0, 100.0))
    assert low.amplitude == 0.001
    assert min(low.snr_db) < 20.0
    assert low.duration > plan.duration  # more averages make up for the lost SNR
    assert any("u_max" in w for w in low.warnings)


def test_every_choice_has_a_reason_with_its_numbers(plan):
    assert set(plan.reasons) == {"modes", "band", "kind", "amplitude", "fs", "duration"}
    assert f"{plan.fs:.4g} Hz" in plan.reasons["fs"]
    assert "2ζf" in plan.reasons["duration"]
    text = str(plan)
    assert "amplitude" in text and "duration" in text
    assert repr(plan).startswith("ExperimentPlan(")
    assert list(plan.table().columns) == ["choice", "value", "reason"]


@pytest.mark.parametrize("kind", ["chirp", "prbs", "noise"])
def test_the_excitation_follows_the_plan(first_record, kind):
    forced = signals.plan_experiment(first_record, u_max=1.0, band_hz=(0, 100), kind=kind)
    assert forced.kind == kind
    x = forced.excitation(rng=0)
    assert x.shape == (forced.n_samples,)
    assert np.abs(x).max() <= forced.amplitude * (1 + 1e-12)
    assert np.abs(x).max() >= 0.9 * forced.amplitude


def test_following_the_plan_identifies_the_first_mode(plan):
    bench = rig.Rig(plan.fs)
    rec = bench.run(plan.excitation(rng=2), rng=3)
    fit = n4sid(rec.u, rec.y, order=2, dt=rec.dt, horizon=plan.horizon)
    mode = modal_table(fit.model).iloc[0]
    assert mode["frequency_hz"] == pytest.approx(F1, rel=0.005)
    assert mode["damping"] == pytest.approx(ZETA1, rel=0.1)
    # the planned H1 puts its peak within one line of the mode (inside the excited band)
    est = plan.h1(rec)
    assert est.nperseg == plan.nperseg
    band = (est.f_hz >= plan.band_hz[0]) & (est.f_hz <= plan.band_hz[1])
    peak = est.f_hz[band][np.argmax(np.abs(est.response[band]))]
    assert abs(peak - F1) <= plan.fs / plan.nperseg


def test_a_too_short_first_record_asks_for_a_longer_or_stronger_one():
    u = signals.prbs(0.1, 1000.0, amplitude=0.1, rng=1)
    rec = rig.Rig(1000.0).run(u, rng=1)
    with pytest.warns(UserWarning, match="longer or stronger first record"):
        empty = signals.plan_experiment(rec)
    assert empty.kind == "" and np.isnan(empty.fs)
    with pytest.raises(ValueError, match="no experiment"):
        empty.excitation()


def test_a_band_without_modes_warns(first_record):
    with pytest.warns(UserWarning, match="band_hz"):
        empty = signals.plan_experiment(first_record, band_hz=(300.0, 400.0))
    assert empty.kind == "" and len(empty.modes_hz) == 2


def test_fs_max_caps_the_rate(first_record):
    with pytest.warns(UserWarning, match="fs_max = 500"):
        capped = signals.plan_experiment(first_record, fs_max=500.0)
    assert capped.fs == 500.0 and capped.band_hz[1] < 250.0


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"u_max": -1.0}, "u_max"),
        ({"u_max": np.nan}, "u_max"),
        ({"band_hz": (100.0, 10.0)}, "band_hz"),
        ({"band_hz": (1.0, 2.0, 3.0)}, "band_hz"),
        ({"band_hz": (-1.0, 10.0)}, "band_hz"),
        ({"error": 2.0}, "error"),
        ({"snr_db": 0.0}, "snr_db"),
        ({"samples_per_period": 1.0}, "samples_per_period"),
        ({"fs_max": 0.0}, "fs_max"),
        ({"kind": "sine"}, "kind"),
    ],
)
def test_bad_arguments_raise_naming_them(first_record, kwargs, name):
    with pytest.raises(ValueError, match=name):
        signals.plan_experiment(first_record, **kwargs)


def test_a_record_with_two_inputs_raises():
    rng = np.random.default_rng(0)
    two = Record.from_arrays(rng.standard_normal((500, 2)), rng.standard_normal(500), dt=0.01)
    with pytest.raises(ValueError, match="first_record must have one input"):
        signals.plan_experiment(two)
    with pytest.raises(TypeError, match="first_record"):
        signals.plan_experiment(np.zeros(10))


def test_a_synthetic_mode_gets_the_resolution_its_damping_needs():
    import control

    for zeta in (0.005, 0.02):
        wn = 2 * np.pi * 40.0
        mode = control.ss(control.tf([wn**2], [1, 2 * zeta * wn, wn**2])).sample(0.002)
        u = signals.prbs(4.0, 500.0, amplitude=1.0, rng=0)
        y = control.forced_response(mode, U=u).outputs
        y = y + 0.001 * np.random.default_rng(1).standard_normal(u.size)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            plan = signals.plan_experiment(Record.from_arrays(u, y, dt=0.002))
        assert plan.modes_hz[0] == pytest.approx(40.0, rel=0.01)
        df = plan.fs / plan.nperseg
        assert df <= 2 * zeta * 40.0 / signals.LINES_PER_BANDWIDTH * 1.2, (zeta, df)
        assert df >= 2 * zeta * 40.0 / signals.LINES_PER_BANDWIDTH * 0.5, (zeta, df)


def _half_power_zeta(f, h, near_hz):
    """Damping ratio of the peak nearest `near_hz` by the half-power method."""
    g2 = np.abs(h) ** 2
    window = np.abs(f - near_hz) < 0.3 * near_hz
    k = np.flatnonzero(window)[np.argmax(g2[window])]
    half = g2[k] / 2
    lo = k - np.argmax(g2[k::-1] < half)
    hi = k + np.argmax(g2[k:] < half)
    f_a = np.interp(half, [g2[lo], g2[lo + 1]], [f[lo], f[lo + 1]])
    f_b = np.interp(half, [g2[hi], g2[hi - 1]], [f[hi], f[hi - 1]])
    return (f_b - f_a) / (2 * f[k])


@pytest.mark.parametrize("kind", ["chirp", "prbs"])
def test_the_planned_h1_resolves_the_damping(first_record, kind):
    plan = signals.plan_experiment(first_record, u_max=1.0, kind=kind)
    rec = rig.Rig(plan.fs).run(plan.excitation(rng=0), rng=2)
    est = plan.h1(rec)
    assert _half_power_zeta(est.f_hz, est.response, F1) == pytest.approx(ZETA1, rel=0.1)
    # the same record with one line in the half-power band overestimates it
    short = h1_estimate(
        rec.u[plan.settle :],
        rec.y[plan.settle :],
        dt=rec.dt,
        nperseg=plan.nperseg // signals.LINES_PER_BANDWIDTH,
    )
    assert _half_power_zeta(short.f_hz, short.response, F1) > 1.2 * ZETA1
