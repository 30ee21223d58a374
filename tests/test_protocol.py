"""cvib.book.protocol: the paper's identification protocol (excitations, one trial, its scores)."""

import warnings

import numpy as np
import pytest

from cvib import n4sid
from cvib.book import paper
from cvib.book.protocol import (
    ESTIMATORS,
    excitation_signal,
    first_mode_hz,
    identification_metrics,
    identification_records,
    identification_trial,
    identify_records,
    nearest_mode,
)
from cvib.sim.beam import CantileverBeam

KW = {"excitation": "prbs", "fs": 200.0, "duration": 8.0, "validation_duration": 4.0}


def quiet_trial(**kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the 205 Hz mode aliases at 200 Hz (rig warning)
        return identification_trial(**kwargs)


def test_first_mode_is_the_papers_claim():
    assert first_mode_hz() == paper.claims()["first_natural_frequency"]
    assert isinstance(first_mode_hz(), float)


def test_excitation_kinds_have_the_common_rms():
    for kind, extra in (("noise", {}), ("prbs", {}), ("chirp", {"f0": 0.0, "f1": 50.0})):
        u = excitation_signal(kind, 20.0, 1000.0, rms=0.5, rng=3, **extra)
        assert u.shape == (20000,)
        assert np.sqrt(np.mean(u**2)) == pytest.approx(0.5, rel=0.02)
    with pytest.raises(ValueError, match="a chirp needs its band: pass f0 and f1"):
        excitation_signal("chirp", 1.0, 100.0)
    with pytest.raises(ValueError, match=r"kind must be one of \('noise', 'prbs', 'chirp'\)"):
        excitation_signal("sine", 1.0, 100.0)
    with pytest.raises(ValueError, match="rms must be > 0"):
        excitation_signal("noise", 1.0, 100.0, rms=-1.0)


def test_identification_trial_recovers_the_first_mode_and_is_seeded():
    trial = quiet_trial(rng=5, **KW)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        again = identification_metrics(rng=5, **KW)
        other = identification_metrics(rng=6, **KW)
    m = trial.metrics()
    beam = CantileverBeam()
    assert m["f1_hz"] == pytest.approx(beam.natural_frequencies(1)[0], rel=1e-3)
    assert m["zeta1"] == pytest.approx(beam.damping_ratios[0], rel=0.05)
    assert m["fit_percent"] > 95
    assert m["horizon"] == int(np.ceil(2.5 * 200.0 / first_mode_hz()))
    assert m == again  # the same seed gives the very same run
    assert m["rmse_um"] != other["rmse_um"]  # another seed, other data
    # The validation record is fresh, and the scores are those of the simulation error.
    assert not np.array_equal(trial.validation.u, trial.identification.u[: len(trial.y_sim)])
    assert m["rmse_um"] == pytest.approx(np.sqrt(np.mean(trial.error**2)), rel=1e-12)
    assert m["rmse_um"] < 0.1 * m["y_rms_um"]


@pytest.mark.parametrize("estimator", ESTIMATORS)
def test_estimator_is_the_one_switch_and_labels_what_was_done(estimator):
    trial = quiet_trial(rng=2, estimator=estimator, **KW)
    rec = trial.identification
    direct = n4sid(
        rec.u,
        rec.y,
        4,
        dt=rec.dt,
        horizon=trial.identified.horizon,
        weighting="moesp",
        estimator=estimator,
    )
    for name in ("A", "B", "C", "D"):
        np.testing.assert_allclose(
            getattr(trial.identified.model, name), getattr(direct.model, name), rtol=1e-10
        )


def test_default_estimator_is_output_error():
    default = quiet_trial(rng=2, **KW)
    oe = quiet_trial(rng=2, estimator="output-error", **KW)
    shift = quiet_trial(rng=2, estimator="shift", **KW)
    np.testing.assert_array_equal(default.identified.model.B, oe.identified.model.B)
    np.testing.assert_array_equal(default.identified.model.A, shift.identified.model.A)
    assert not np.allclose(default.identified.model.B, shift.identified.model.B, rtol=1e-6)


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"fs": "200"}, TypeError, "fs must be a real number, got str"),
        ({"fs": 0.0}, ValueError, "fs must be > 0, got 0"),
        ({"estimator": "magic"}, ValueError, r"estimator must be one of \('output-error'"),
        ({"excitation": "sine"}, ValueError, r"excitation must be one of \('noise', 'prbs'"),
        ({"order": 0}, ValueError, "order must be >= 1, got 0"),
        ({"rig_options": [1]}, TypeError, "rig_options must be a mapping"),
        ({"bd": "n4sid"}, TypeError, "unexpected keyword argument 'bd'"),
    ],
)
def test_identification_trial_validates_arguments(kwargs, error, match):
    with pytest.raises(error, match=match):
        identification_trial(rng=0, **{**KW, **kwargs})


def test_the_seed_is_checked_by_name():
    with pytest.raises(TypeError, match=r"rng must be a numpy\.random\.Generator or an int seed"):
        identification_records(**{**KW, "rng": "seven"})


def test_records_then_identify_is_the_trial():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        records = identification_records(rng=4, **KW)
        trial = identification_trial(rng=4, order=2, estimator="shift", **KW)
        again = identify_records(*records, order=2, estimator="shift")
    assert again.metrics() == trial.metrics()
    np.testing.assert_array_equal(again.identification.y, trial.identification.y)
    np.testing.assert_array_equal(again.validation.u, trial.validation.u)


def test_identify_records_validates_its_records():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ident, valid = identification_records(rng=0, **KW)
        other, _ = identification_records(rng=0, **{**KW, "fs": 250.0})
    with pytest.raises(TypeError, match=r"^validation must be a cvib.sim.rig.RigRecord, got nd"):
        identify_records(ident, valid.y)
    with pytest.raises(ValueError, match=r"^identification and validation must share a sample"):
        identify_records(other, valid)
    with pytest.raises(ValueError, match=r"^order must be >= 1, got 0"):
        identify_records(ident, valid, order=0)


def test_nearest_mode_picks_the_pair_nearest_the_frequency():
    dt = 1e-3
    modes = {32.8: 0.01, 195.0: 0.02}
    s = [2 * np.pi * f * (-z + 1j * np.sqrt(1 - z**2)) for f, z in modes.items()]
    poles = np.exp(np.array([*s, *np.conj(s), -50.0]) * dt)  # two pairs and a real pole
    for f_pick, (f, z) in ((10.0, (32.8, 0.01)), (150.0, (195.0, 0.02))):
        got = nearest_mode(poles, dt, f_pick)
        assert got == pytest.approx((f, z), rel=1e-9)
    assert all(np.isnan(nearest_mode(np.array([0.9, 0.5]), dt, 32.8)))
    with pytest.raises(ValueError, match="dt must be > 0"):
        nearest_mode(poles, 0.0, 32.8)


def test_a_sweep_keeps_one_horizon_column():
    """The horizon is returned when the protocol chose it, and not when it was given."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        chosen = identification_metrics(rng=1, **KW)
        given = identification_metrics(rng=1, horizon=20, **KW)
    assert chosen["horizon"] == 16 and "horizon" not in given
    assert given["rmse_um"] != chosen["rmse_um"]  # another horizon, another model
