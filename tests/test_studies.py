"""Tests of cvib.book.studies and of the precomputed studies in data/generated/."""

from __future__ import annotations

import dataclasses
import inspect
import json
import math
import warnings
from pathlib import Path

import control
import numpy as np
import pandas as pd
import pytest

import cvib
from cvib import loop, lqg, signals, sweeps
from cvib.analysis import frequency_response
from cvib.book import studies
from cvib.sim import rig

GENERATED = Path(__file__).resolve().parent.parent / "data" / "generated"
HAS_NOISE_FIT = "noise" in inspect.signature(lqg.design).parameters
HAS_DISTURBANCE = "disturbance_hz" in inspect.signature(lqg.design).parameters


# ----------------------------------------------------------------------------- two-mode beam
def test_two_mode_beam_poles_are_the_stated_modes():
    sysd = studies.two_mode_beam(1000.0)
    dt = 1e-3
    expected = []
    for f in studies.TWO_MODE_HZ:
        w = 2 * np.pi * f
        z = studies.TWO_MODE_ZETA
        s = -z * w + 1j * w * math.sqrt(1 - z**2)
        expected += [np.exp(s * dt), np.exp(np.conj(s) * dt)]
    got = np.sort_complex(np.linalg.eigvals(sysd.A))
    np.testing.assert_allclose(got, np.sort_complex(expected), rtol=1e-12)


def test_two_mode_beam_static_gain():
    # G(0) = Σ ω₁² / ω_k² = 1 + (32.8 / 195)²
    sysd = studies.two_mode_beam(1000.0)
    g0 = float(np.real(np.asarray(sysd(1.0)).ravel()[0]))
    assert g0 == pytest.approx(1 + (32.8 / 195.0) ** 2, rel=1e-9)


def test_two_mode_beam_rejects_mode_above_nyquist():
    with pytest.raises(ValueError, match="frequencies_hz"):
        studies.two_mode_beam(300.0)


def test_two_mode_record_has_the_requested_snr():
    u, y = studies.two_mode_record(200_000, 10.0, rng=3)
    sysd = studies.two_mode_beam(1000.0)
    y0 = np.asarray(control.forced_response(sysd, U=u).outputs).ravel()
    snr = 10 * np.log10(np.var(y0) / np.var(y - y0))
    assert snr == pytest.approx(10.0, abs=0.05)
    assert np.std(u) == pytest.approx(1.0, abs=0.01)


def test_accuracy_run_is_accurate_on_long_clean_records():
    row = studies.accuracy_run(200_000, 40.0, 20, rng=0)
    assert abs(row["f1_err_pct"]) < 0.01
    assert abs(row["zeta1_err_pct"]) < 1.0
    assert row["horizon_used"] == 20


def test_accuracy_run_error_shrinks_with_snr():
    def rms(snr):
        e = [studies.accuracy_run(20_000, snr, 20, rng=s)["zeta1_err_pct"] for s in range(5)]
        return float(np.sqrt(np.mean(np.square(e))))

    assert rms(40.0) < rms(0.0) / 5


def test_accuracy_run_rejects_bad_horizon():
    with pytest.raises(ValueError, match="horizon"):
        studies.accuracy_run(5_000, 20.0, 1, rng=0)


# ------------------------------------------------------------------------------- the chain
def test_true_first_mode_is_the_beams():
    f1, z1 = studies.true_first_mode()
    assert f1 == pytest.approx(32.79, abs=0.05)
    assert z1 == pytest.approx(0.013)


def test_identify_design_run_hand_weights_on_a_clean_record():
    row = studies.identify_design_run(200.0, 30.0, 1.0, rng=0, variants=("lqg-hand",))
    # the rig's default noise: the identified first mode is the beam's to 0.1 %
    assert abs(row["f1_err_pct"]) < 0.1 and abs(row["zeta1_err_pct"]) < 1.0
    assert row["horizon"] == 16  # 2.5 periods of 32.8 Hz at 200 Hz
    assert not row["lqg-hand:unstable"] and row["lqg-hand:rho"] < 1
    # chapter 4's design on the true beam suppresses 35 Hz by about 70 %
    assert 0.2 < row["lqg-hand:s35"] < 0.4
    assert 38.0 < row["lqg-hand:edge_hz"] < 45.0
    assert row["lqg-hand:error"] == ""


def test_identify_design_run_suppression_matches_a_time_simulation():
    """|S(35 Hz)| on the true beam equals the steady amplitude ratio of a simulated run."""
    row = studies.identify_design_run(200.0, 30.0, 1.0, rng=0, variants=("lqg-hand",))
    # the same chain by hand (same seed: same record), then a time simulation of the loop
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        u = signals.chirp(30.0, 200.0, f0=0.0, f1=100.0, amplitude=np.sqrt(2.0))
        rec = rig.Rig(200.0, noise_std_um=1.0).run(u, rng=0)
        true = rig.Rig(200.0).plant()
        fit = cvib.n4sid(
            rec.u,
            rec.y,
            4,
            dt=0.005,
            horizon=16,
            weighting="moesp",
            estimator="output-error",
            feedthrough=False,
        )
    dsg = lqg.design(fit.model, *lqg.output_weighting(fit.model, 0.1, 0.1))
    run = loop.suppression(dsg, 35.0, 20.0, plant=true[0, 1], disturbance=true[0, 0])
    assert run.ratio == pytest.approx(row["lqg-hand:s35"], rel=1e-3)


def test_identify_design_run_rejects_bad_arguments():
    with pytest.raises(ValueError, match="fs"):
        studies.identify_design_run(-1.0, 10.0, 1.0, rng=0)
    with pytest.raises(ValueError, match="variants"):
        studies.identify_design_run(200.0, 10.0, 1.0, rng=0, variants=("lqr",))
    with pytest.raises(ValueError, match="noise_std_um"):
        studies.identify_design_run(200.0, 10.0, -1.0, rng=0)


@pytest.mark.skipif(not HAS_NOISE_FIT, reason="lqg.design(noise=fit) not there yet (issue 9)")
def test_identify_design_run_with_the_identified_noise_model():
    row = studies.identify_design_run(200.0, 30.0, 1.0, rng=0, variants=("lqg-fit",))
    assert row["lqg-fit:error"] == ""
    assert math.isfinite(row["lqg-fit:rho"])


@pytest.mark.skipif(not HAS_DISTURBANCE, reason="lqg.design(disturbance_hz=) not there yet")
def test_identify_design_run_disturbance_model_suppresses_35hz():
    row = studies.identify_design_run(200.0, 30.0, 1.0, rng=0, variants=("dm-hand",))
    assert row["dm-hand:error"] == ""
    if not row["dm-hand:unstable"]:
        assert row["dm-hand:s35"] < 0.05  # an internal model nulls its frequency


def test_oscillatory_part_keeps_the_complex_pairs_in_any_basis():
    rng = np.random.default_rng(3)
    u = rng.standard_normal(4000)
    osc = control.ss([[0.9, 0.3], [-0.3, 0.9]], [[1.0], [0.0]], [[1.0, 0.0]], 0, 0.01)
    drift = control.ss([[0.5]], [[1.0]], [[1.0]], 0, 0.01)
    y = control.forced_response(control.parallel(osc, drift), U=u).outputs
    y = y + 0.05 * rng.standard_normal(len(u))
    fit = cvib.n4sid(u, y, 3, dt=0.01, horizon=10, feedthrough=False)
    red = studies.oscillatory_part(fit)
    assert red.order == 2 and red.K.shape == (2, 1) and red.Q.shape == (2, 2)
    np.testing.assert_allclose(
        np.sort_complex(np.linalg.eigvals(red.model.A)),
        np.sort_complex(fit.poles[np.abs(fit.poles.imag) > 1e-9]),
        rtol=1e-10,
    )
    T = np.array([[1.0, 0.4, 0.0], [0.2, 1.5, -0.3], [0.0, 0.1, 0.8]])
    Ti = np.linalg.inv(T)
    m = fit.model
    other = dataclasses.replace(
        fit,
        model=control.ss(T @ m.A @ Ti, T @ m.B, m.C @ Ti, m.D, m.dt),
        K=T @ fit.K,
        Q=T @ fit.Q @ T.T,
        S=T @ fit.S,
    )
    red2 = studies.oscillatory_part(other)
    f = np.linspace(0.0, 49.0, 50)
    np.testing.assert_allclose(
        frequency_response(red2.model, f), frequency_response(red.model, f), rtol=1e-8
    )
    d1 = lqg.design(red.model, red.model.C.T @ red.model.C, 1.0, noise=red)
    d2 = lqg.design(red2.model, red2.model.C.T @ red2.model.C, 1.0, noise=red2)
    np.testing.assert_allclose(
        frequency_response(d2.controller, f), frequency_response(d1.controller, f), rtol=1e-8
    )


def test_robust_model_falls_back_to_a_stable_identification():
    rng = np.random.default_rng(0)
    u = rng.standard_normal(3000)
    osc = control.ss([[0.9, 0.3], [-0.3, 0.9]], [[1.0], [0.0]], [[1.0, 0.0]], 0, 0.01)
    y = control.forced_response(osc, U=u).outputs + 0.01 * rng.standard_normal(3000)
    red = studies.robust_model(u, y, None, dt=0.01, horizon=10, feedthrough=False)
    assert red.order == 2 and np.max(np.abs(red.poles)) < 1
    with pytest.raises(ValueError, match="no complex pole pair"):
        studies.oscillatory_part(cvib.n4sid(u, u, 1, dt=0.01, horizon=5, feedthrough=False))


def test_identify_design_run_robust_procedure():
    row = studies.identify_design_run(200.0, 15.0, 300.0, rng=3, variants=("dm-robust",))
    assert row["dm-robust:error"] == ""
    assert not row["dm-robust:unstable"] and row["dm-robust:s35"] < 1e-6
    assert 0 < row["dm-robust:alpha_model"] <= 2


def test_long_form_and_summarize():
    frame = sweeps.sweep(
        studies.identify_design_run,
        [{"fs": 200.0, "duration": 10.0, "noise_std_um": 1.0, "variants": ("lqg-hand",)}],
        seeds=[0, 1],
        progress=False,
    )
    long = studies.long_form(frame)
    assert len(long) == 2 and set(long.design) == {"lqg"} and set(long.noise) == {"hand"}
    np.testing.assert_allclose(long.suppression_pct, 100 * (1 - long.s35))
    s = studies.summarize([1.0, 2.0, 3.0, np.nan])
    assert s["q50"] == 2.0 and s["n_undefined"] == 1
    with pytest.raises(ValueError, match="variant"):
        studies.long_form(pd.DataFrame({"a": [1]}))


# ------------------------------------------------------- stored studies: rerun and compare
def _stored(stem):
    path = GENERATED / f"{stem}.csv"
    meta = json.loads((GENERATED / f"{stem}.json").read_text())
    frame = pd.read_csv(path, keep_default_na=False, na_values=[""])
    return frame, meta


def _rerun(func, frame, meta, index):
    row = frame.iloc[index]
    keys = list(meta["settings"][0]["setting"])
    setting = {k: row[k].item() if hasattr(row[k], "item") else row[k] for k in keys}
    seed_keys = meta["seed_keys"]
    again = sweeps.sweep(
        func, [setting], seeds=[int(row["seed"])], progress=False, seed_keys=seed_keys
    )
    again["warnings"] = again["warnings"].map(" | ".join)
    return row, again.iloc[0]


def _assert_same(stored, fresh):
    for col, value in fresh.items():
        old = stored[col]
        if isinstance(value, float) and math.isnan(value):
            assert isinstance(old, float) and math.isnan(old), col
        elif isinstance(value, str):
            assert ("" if pd.isna(old) else old) == value, col
        else:
            assert old == value, (col, old, value)  # exact: same seed, same numbers


@pytest.mark.parametrize(
    "stem, func, rows",
    [
        ("subspace_accuracy", studies.accuracy_run, [0, 1, 200, 400]),
        ("subspace_horizon", studies.accuracy_run, [0, 100]),
        ("rig_horizon", studies.rig_accuracy_run, [0, 25]),
        ("chain_study", studies.identify_design_run, [0, 450, 550, 950]),
    ],
)
def test_stored_rows_are_reproduced_exactly(stem, func, rows):
    frame, meta = _stored(stem)
    assert meta["rows"] == len(frame)
    for i in rows:
        stored, fresh = _rerun(func, frame, meta, i)
        _assert_same(stored, fresh)


def test_chain_study_has_at_least_1000_chains():
    frame, meta = _stored("chain_study")
    assert len(frame) >= 1000
    assert "seed" in meta["seeding"] and meta["command"].startswith("OPENBLAS")
