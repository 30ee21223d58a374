"""Tests of cvib.book.studies and of the precomputed studies in cvib/datasets/generated/."""

from __future__ import annotations

import dataclasses
import json
import math
import re
import warnings

import control
import numpy as np
import pandas as pd
import pytest
import scipy
from scipy.signal import detrend

import cvib
from cvib import datasets, loop, lqg, signals, sweeps
from cvib.analysis import frequency_response
from cvib.book import studies
from cvib.sim import rig

GENERATED = datasets.folder("generated")


# ----------------------------------------------------------------------------- two-mode beam
def test_two_mode_beam_poles_are_the_stated_modes():
    sysd = studies.two_mode_beam(1000.0)
    dt = 1e-3
    expected = []
    for f in studies.two_mode_hz():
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
    assert "horizon" not in row  # a given horizon is the caller's own setting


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


@pytest.fixture(scope="module")
def hand_chain():
    """One chain with chapter 4's hand weights on a clean 30 s record at 200 Hz (seed 0)."""
    return studies.identify_design_run(200.0, 30.0, 1.0, rng=0, variants=("lqg-hand",))


def test_identify_design_run_hand_weights_on_a_clean_record(hand_chain):
    row = hand_chain
    # the rig's default noise: the identified first mode is the beam's to 0.1 %
    assert abs(row["f1_err_pct"]) < 0.1 and abs(row["zeta1_err_pct"]) < 1.0
    assert row["horizon"] == 16  # 2.5 periods of 32.8 Hz at 200 Hz
    assert not row["lqg-hand:unstable"] and row["lqg-hand:rho"] < 1
    # chapter 4's design on the true beam suppresses 35 Hz by about 70 %
    assert 0.2 < row["lqg-hand:s35"] < 0.4
    assert 38.0 < row["lqg-hand:edge_hz"] < 45.0
    assert row["lqg-hand:error"] == ""


def test_identify_design_run_suppression_matches_a_time_simulation(hand_chain):
    """|S(35 Hz)| on the true beam equals the steady amplitude ratio of a simulated run."""
    row = hand_chain
    # the same chain by hand (same seed: same record), then a time simulation of the loop
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        u = signals.chirp(30.0, 200.0, f0_hz=0.0, f1_hz=100.0, amplitude=np.sqrt(2.0))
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


def test_identify_design_run_with_the_identified_noise_model():
    row = studies.identify_design_run(200.0, 30.0, 1.0, rng=0, variants=("lqg-fit",))
    assert row["lqg-fit:error"] == ""
    assert math.isfinite(row["lqg-fit:rho"])


def test_identify_design_run_disturbance_model_nulls_35hz():
    row = studies.identify_design_run(200.0, 30.0, 1.0, rng=0, variants=("dm-hand", "dm-fit"))
    assert row["dm-hand:error"] == row["dm-fit:error"] == ""
    # on the model it was designed on, an internal model nulls its frequency (to rounding)
    assert row["dm-hand:s35_model"] < 1e-12 and row["dm-fit:s35_model"] < 1e-12
    # on the true beam the hand-picked W = w BBᵀ makes a fast disturbance estimator whose
    # gain around 35 Hz breaks the loop (chapter 7): unstable, and no steady |S| exists
    assert row["dm-hand:unstable"] and row["dm-hand:rho"] > 1.05
    assert math.isnan(row["dm-hand:s35"]) and math.isnan(row["dm-hand:edge_hz"])
    # the identified noise model gives a slow one: stable, and the null survives
    assert not row["dm-fit:unstable"] and row["dm-fit:rho"] < 0.99
    assert row["dm-fit:s35"] < 1e-12


def test_oscillatory_part_keeps_the_complex_pairs_in_any_basis():
    rng = np.random.default_rng(3)
    u = rng.standard_normal(4000)
    osc = control.ss([[0.9, 0.3], [-0.3, 0.9]], [[1.0], [0.0]], [[1.0, 0.0]], 0, 0.01)
    drift = control.ss([[0.5]], [[1.0]], [[1.0]], 0, 0.01)
    y = control.forced_response(control.parallel(osc, drift), U=u).outputs
    y = y + 0.05 * rng.standard_normal(len(u))
    fit = cvib.n4sid(u, y, 3, dt=0.01, horizon=10, feedthrough=False)
    red = studies.oscillatory_part(fit)
    assert red.order == 2 and red.L.shape == (2, 1) and red.QN.shape == (2, 2)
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
        L=T @ fit.L,
        QN=T @ fit.QN @ T.T,
        NN=T @ fit.NN,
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


def test_identify_design_run_on_the_control_channel():
    """The control patch's own channel: the same sensor noise, a model of the loop's plant."""
    setting = {"fs": 200.0, "duration": 30.0, "noise_std_um": 300.0}
    args = (3, 4, 16, "moesp", "output-error", (0.0, 100.0), 1.0)
    exc = studies._chain(*setting.values(), *args, identify_channel="exciter")
    ctl = studies._chain(*setting.values(), *args, identify_channel="control")
    bench = rig.Rig(200.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        # y = detrend(drift + response + noise), and detrending is linear
        noise_exc = exc.rec.y - detrend(bench.simulate(exc.rec.u))
        noise_ctl = ctl.rec.y - detrend(bench.simulate(np.zeros_like(ctl.rec.u), ctl.rec.u))
    # the same draws: equal to rounding (of responses some 10² µm)
    np.testing.assert_allclose(noise_ctl, noise_exc, rtol=0, atol=1e-9 * np.std(exc.rec.y))
    np.testing.assert_array_equal(ctl.rec.u, exc.rec.u)  # the same chirp, on the other patch
    f = np.linspace(5.0, 60.0, 56)
    true = frequency_response(ctl.true_ctrl, f)

    def misfit(chain):
        return float(np.max(np.abs(frequency_response(chain.fit.model, f) / true - 1)))

    assert misfit(ctl) < 0.1 < misfit(exc)  # the exciter's channel is another channel
    row = studies.identify_design_run(**setting, rng=3, identify_channel="control")
    assert row["dm-hand:error"] == "" and not row["dm-hand:unstable"]
    with pytest.raises(ValueError, match="identify_channel"):
        studies.identify_design_run(**setting, rng=3, identify_channel="sensor")


def test_long_form_outcome_is_per_variant():
    """A chain whose identification failed: "no model" only where the variant had none."""
    wide = pd.DataFrame(
        {
            "seed": [0, 1],
            "identified": [False, True],
            "lqg-fit:rho": [np.nan, 0.95],
            "lqg-fit:unstable": [True, False],
            "lqg-fit:s35": [np.nan, 0.5],
            "lqg-fit:error": ["no model: ValueError: unstable A", ""],
            "dm-robust:rho": [0.94, np.nan],
            "dm-robust:unstable": [False, True],
            "dm-robust:s35": [1e-15, np.nan],
            "dm-robust:error": ["", "no model: ValueError: no stable identification"],
            "dm-hand:rho": [np.nan, np.nan],
            "dm-hand:unstable": [True, True],
            "dm-hand:s35": [np.nan, np.nan],
            "dm-hand:error": ["no model: ValueError: unstable A", "ValueError: not stabilisable"],
        }
    )
    long = studies.long_form(wide).set_index(["seed", "design", "noise"]).outcome
    assert long.to_dict() == {
        (0, "lqg", "fit"): "no model",
        (1, "lqg", "fit"): "stable",
        (0, "dm", "hand"): "no model",
        (1, "dm", "hand"): "no design",
        (0, "dm", "robust"): "stable",
        (1, "dm", "robust"): "no model",
    }
    # the stored chain study: every chain the 4th-order identification failed in has a
    # dm-robust loop from the procedure's own fallback, counted by its outcome
    chain, _ = _stored("chain_study")
    failed = chain[~chain.identified.astype(bool)]
    out = studies.long_form(failed)
    assert len(failed) > 0
    assert (out[out.noise != "robust"].outcome == "no model").all()
    robust = out[out.noise == "robust"]
    assert (robust.outcome == np.where(robust.unstable, "unstable", "stable")).all()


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
# A stored row is re-verified by rerunning it from its setting and seed: the same record,
# the same identification, the same designs. With the BLAS kernels and package versions
# that made the file (its sidecar's ``blas_kernels`` and ``versions``), the rerun is
# bit-identical (one BLAS thread; in-process and loky workers give the same bits): every
# row is then compared to RTOL, whatever its conditioning, so that any change of the code
# that moves a stored number fails here until the study is regenerated. Under other
# kernels (another CPU, CI's second kernel set) only the rounding differs, and how much a
# quantity moves with the rounding is its conditioning. It was measured by rerunning
# sampled rows of each study under three kernel sets, with the same code:
#
# - Well conditioned: a white input to the two-mode beam (subspace_accuracy,
#   subspace_horizon) and the chain's chirp at 200 Hz, which sweeps the whole Nyquist band.
#   The identified f1 and ζ1 agreed to 1e-11 and every design number (ρ, |S|, band edge)
#   to 1e-13: compared to RTOL = 1e-9, flags, horizons and warning texts exactly.
# - Zero to rounding: |S(35 Hz)| of a design with a 35 Hz internal model (a null, 1e-18 to
#   3e-15, changing by 100 % from kernel to kernel): compared as "below NULL".
# - Ill conditioned: a chirp 0–100 Hz at 500 Hz or 1 kHz (the chain's higher rates, and all
#   of rig_horizon) is not persistently exciting of order 2·horizon: the numerical rank of
#   its Hankel matrix is itself uncertain (61 to 64 of 78 on the three kernels), and the
#   identified model moves with it. Under other kernels such a row is compared by what it
#   means, with tolerances of MARGIN times the largest spread measured over the kernels
#   (ILL_SPREAD, RIG_SPREAD below; a code change is not part of that spread); stable or
#   not on the beam is compared unless the spectral radius lies within that tolerance of 1
#   (too close to call), a band edge only where |S(35 Hz)| is clear of 1.
#   The spread is kept in view, not hidden: rig_horizon row 0 (horizon 10, eq. (8)) has no
#   first mode near 32.8 Hz at all, and the spurious pair that stands in for it lies
#   138.66, 144.69 and 140.02 % above it on the three kernels: that row is compared only
#   as "mode not found".
RTOL = 1e-9
NULL = 1e-12
MARGIN = 3.0
# chain_study at 500 and 1000 Hz: largest relative spread over rows of seeds 0–19 of both
# settings, rerun with one code (issue 27, after design_for_budget's bound on |S| was
# made to hold at the internal model's frequency; dm-robust:edge_hz 0.026 -> 0.032)
# under four kernel sets of one AMD EPYC: OPENBLAS_CORETYPE=Haswell (the kernels that made
# the stored files), Prescott, Sandybridge and SkylakeX (what OpenBLAS picks on that CPU),
# by scripts/kernel_spread.py (rounded up; nulls below NULL left out; at 200 Hz every
# column agreed to 1e-12). These identifications are determined only up to directions the
# chirp does not excite: α on the model (alpha_model) moves by up to half its value with
# the rounding alone, so under another kernel that comparison is weak by nature, and the
# bit-identical comparison on the file's own kernels is the check. After a change of the
# code, measure again (same command) before the study is regenerated:
#   python scripts/kernel_spread.py chain --where fs=500 --where fs=1000 --seeds 20 \
#       --coretypes Haswell,Prescott,Sandybridge,SkylakeX
ILL_SPREAD = {
    "f1_hz": 0.0015,
    "zeta1": 0.15,
    "lqg-hand:rho": 0.012,
    "lqg-hand:rho_late": 0.0093,
    "lqg-hand:s35": 0.056,
    "lqg-hand:edge_hz": 0.026,
    "lqg-hand:rho_moved": 0.012,
    "lqg-hand:s35_model": 0.054,
    "lqg-hand:alpha_model": 0.24,
    "lqg-fit:rho": 0.013,
    "lqg-fit:rho_late": 0.011,
    "lqg-fit:s35": 0.55,
    "lqg-fit:edge_hz": 0.13,
    "lqg-fit:rho_moved": 0.026,
    "lqg-fit:s35_model": 0.56,
    "lqg-fit:alpha_model": 0.48,
    "dm-hand:rho": 0.17,
    "dm-hand:rho_late": 0.088,
    "dm-hand:edge_hz": 0.0025,
    "dm-hand:rho_moved": 0.17,
    "dm-hand:alpha_model": 0.056,
    "dm-fit:rho": 0.0097,
    "dm-fit:rho_late": 0.021,
    "dm-fit:edge_hz": 0.039,
    "dm-fit:rho_moved": 0.036,
    "dm-fit:alpha_model": 0.21,
    "dm-robust:rho": 0.021,
    "dm-robust:rho_late": 0.013,
    "dm-robust:edge_hz": 0.032,
    "dm-robust:rho_moved": 0.024,
    "dm-robust:alpha_model": 0.32,
}
# implemented_chain_study at 500 and 1000 Hz, seeds 0–9, rerun with one code under
# OPENBLAS_CORETYPE=Haswell and Prescott (scripts/kernel_spread.py implemented --where
# fs=500 --where fs=1000 --seeds 10 --coretypes Haswell,Prescott), rounded up
IMPL_SPREAD = {"f1_hz": 0.00085, "zeta1": 0.042, "dm-robust:rho": 0.012}
# rig_horizon, rows whose first mode is found: largest spread of f1 (relative) and of the
# damping error (percentage points) over rows 25, 27, 63, 66, 105, 145 and 185; the longer
# the horizon, the larger (0.005 points at 10 block rows, 3.8 at 40); measured again with
# the code of issue 26 under the same three kernel sets: 1.6e-4 and 1.9 points, within
RIG_SPREAD = {"f1": 3e-4, "zeta1_err_pct": 4.0}
# rig_horizon: the first mode is found when its frequency error is below FOUND_PCT; every
# row measured is either below 0.2 % or above 19 %, on all three kernels
FOUND_PCT = 1.0


def _stored(stem):
    path = GENERATED / f"{stem}.csv"
    meta = json.loads((GENERATED / f"{stem}.json").read_text())
    frame = pd.read_csv(path, keep_default_na=False, na_values=[""])
    return frame, meta


def _same_build(meta) -> bool:
    """This process has the BLAS kernels and package versions that made the stored file."""
    recorded = meta.get("blas_kernels")
    versions = meta.get("versions", {})
    current = {"numpy": np.__version__, "scipy": scipy.__version__}
    current["control"] = control.__version__
    return (
        recorded is not None
        and recorded == studies.blas_kernels()
        and all(versions.get(k) == v for k, v in current.items())
    )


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


def _text(value) -> str:
    return "" if value is None or (isinstance(value, float) and math.isnan(value)) else value


def _kinds(text: str) -> str:
    """A warning text without its numbers: which warnings, not their last digits."""
    return re.sub(r"\d+(\.\d+)?(e[-+]?\d+)?", "#", _text(text))


class _Compare:
    """The differences of one rerun row from its stored row, collected for one assert."""

    def __init__(self, stored, fresh, *, same_build=False):
        self.stored, self.fresh, self.problems = stored, fresh, []
        self.same_build = same_build  # the file's own kernels: bit-identical expected

    def values(self, col):
        return float(self.stored[col]), float(self.fresh[col])

    def exact(self, col, key=lambda v: v):
        old, new = self.stored[col], self.fresh[col]
        if any(isinstance(v, str) or (isinstance(v, float) and math.isnan(v)) for v in (old, new)):
            old, new = _text(old), _text(new)
        if key(old) != key(new):
            self.problems.append(f"{col}: stored {old!r}, rerun {new!r}")

    def close(self, col, rtol, *, atol=0.0):
        old, new = self.values(col)
        if math.isnan(old) or math.isnan(new):
            if not (math.isnan(old) and math.isnan(new)):
                self.problems.append(f"{col}: stored {old!r}, rerun {new!r}")
        elif abs(new - old) > atol + rtol * abs(old):
            self.problems.append(f"{col}: stored {old!r}, rerun {new!r} (rtol {rtol:g})")

    def error_pct(self, col, rtol):
        """An error 100·(x/x_true − 1) %, compared through x itself to ``rtol``."""
        old, _ = self.values(col)
        self.close(col, 0.0, atol=rtol * abs(100.0 + old))

    def null_or_close(self, col, rtol):
        """A null (|S| of an internal model) as below NULL, anything else to ``rtol``."""
        old, new = self.values(col)
        if old < NULL or new < NULL:
            if not (old < NULL and new < NULL):
                self.problems.append(f"{col}: stored {old!r}, rerun {new!r} (null {NULL:g})")
        else:
            self.close(col, rtol)


def _compare_two_mode(c: _Compare):
    c.exact("horizon")  # the setting, or the horizon the run chose
    c.exact("warnings")
    c.error_pct("f1_err_pct", RTOL)
    c.error_pct("zeta1_err_pct", RTOL)


def _compare_rig(c: _Compare):
    # every row is ill conditioned (the rig's chirp 0–100 Hz at 1 kHz)
    c.exact("horizon")  # the setting, or the horizon the run chose
    if c.same_build:  # bit-identical on the file's own kernels: compared as well conditioned
        _compare_two_mode(c)
        return
    c.exact("warnings", key=_kinds)
    f1_old, f1_new = c.values("f1_err_pct")
    found_old, found_new = abs(f1_old) < FOUND_PCT, abs(f1_new) < FOUND_PCT
    if found_old != found_new:
        c.problems.append(f"first mode found: stored {f1_old!r} %, rerun {f1_new!r} %")
    elif found_old:  # the mode's numbers; a spurious pair's are not compared (see above)
        c.error_pct("f1_err_pct", MARGIN * RIG_SPREAD["f1"])
        c.close("zeta1_err_pct", 0.0, atol=MARGIN * RIG_SPREAD["zeta1_err_pct"])


def _compare_chain(c: _Compare):
    for col in ("identified", "horizon", *(f"{v}:error" for v in studies.VARIANTS)):
        c.exact(col)
    # the chirp sweeps 0–100 Hz: all of the Nyquist band at 200 Hz, and not persistently
    # exciting at 500 and 1000 Hz, as the identification itself warns
    ill = float(c.stored["fs"]) > 200.0
    assert ill == ("persistently exciting" in _text(c.stored["warnings"])), c.stored["fs"]
    if not ill or c.same_build:  # well conditioned, or bit-identical on the file's kernels
        c.exact("warnings")
        for col in ("f1_hz", "zeta1"):
            c.close(col, RTOL)
        for col in ("f1_err_pct", "zeta1_err_pct"):
            c.error_pct(col, RTOL)
        for v in studies.VARIANTS:
            c.exact(f"{v}:unstable")
            c.close(f"{v}:rho", RTOL)
            c.close(f"{v}:edge_hz", RTOL)
            c.close(f"{v}:alpha_model", RTOL)
            c.close(f"{v}:rho_moved", RTOL)
            c.close(f"{v}:rho_late", RTOL)
            c.null_or_close(f"{v}:s35", RTOL)
            c.null_or_close(f"{v}:s35_model", RTOL)
        return
    c.exact("warnings", key=_kinds)
    for col in ("f1_hz", "zeta1"):
        c.close(col, MARGIN * ILL_SPREAD[col])  # the errors in % follow from these
    for v in studies.VARIANTS:
        c.null_or_close(f"{v}:s35_model", MARGIN * ILL_SPREAD.get(f"{v}:s35_model", 0.0))
        c.close(f"{v}:alpha_model", MARGIN * ILL_SPREAD[f"{v}:alpha_model"])
        c.close(f"{v}:rho_moved", MARGIN * ILL_SPREAD[f"{v}:rho_moved"])
        c.close(f"{v}:rho_late", MARGIN * ILL_SPREAD[f"{v}:rho_late"])
        band = MARGIN * ILL_SPREAD[f"{v}:rho"]
        rho_old, rho_new = c.values(f"{v}:rho")
        c.close(f"{v}:rho", band)
        if abs(rho_old - 1.0) > band:  # else stable or not is too close to call
            c.exact(f"{v}:unstable")
        if max(rho_old, rho_new) >= 1.0:
            continue  # unstable on the beam: s35 and the band edge are undefined (NaN)
        s35_old, _ = c.values(f"{v}:s35")
        if s35_old < NULL:
            c.null_or_close(f"{v}:s35", 0.0)
            continue
        rtol = MARGIN * ILL_SPREAD.get(f"{v}:s35", 0.0)
        c.close(f"{v}:s35", rtol)  # the suppression at 35 Hz, to its conditioning
        if abs(s35_old - 1.0) > rtol * s35_old:  # a band edge exists only where |S| < 1
            c.close(f"{v}:edge_hz", MARGIN * ILL_SPREAD.get(f"{v}:edge_hz", 0.0))


def _compare_prediction(c: _Compare):
    # rerun only at 200 Hz (well conditioned, see above): the bootstrap members are
    # identifications of records like the chain's, and their disk margins and stability
    # are as well conditioned as the chain's own designs; n_models and the errors exactly
    assert float(c.stored["fs"]) == 200.0, "rows at 500 or 1000 Hz are ill conditioned"
    c.exact("identified")
    for v in studies.VARIANTS:
        c.exact(f"{v}:error")
        c.exact(f"{v}:n_models")
        c.exact(f"{v}:unstable_frac")
        for m in ("alpha_nominal", "alpha_min", "alpha_median"):
            c.close(f"{v}:{m}", RTOL)


def _compare_certificate(c: _Compare):
    # rerun only at 200 Hz, like the prediction (the same chains and bootstrap sets): set
    # sizes, verdicts and errors exactly; b, the ν-gaps and the radius to rounding (the
    # maxima are refined by a bounded search, deterministic for a given code)
    assert float(c.stored["fs"]) == 200.0, "rows at 500 or 1000 Hz are ill conditioned"
    c.exact("identified")
    for v in studies.VARIANTS:
        c.exact(f"{v}:error")
        if _text(c.stored[f"{v}:error"]):
            continue
        for col in ("cert_true", "unstable"):
            c.exact(f"{v}:{col}")
        for col in ("b", "gap_true", "gap_exciter", "rho", "gap_ctrl", "gap_records"):
            c.close(f"{v}:{col}", RTOL)
        for s in studies.CERTIFICATE_SETS:
            for col in ("n", "cert", "covers", "n_unstable"):
                c.exact(f"{v}:{s}_{col}")
            for col in ("gap_min", "gap_max"):
                c.close(f"{v}:{s}_{col}", RTOL)


def _compare_implemented(c: _Compare):
    """A row of the implemented chain study: the chain's columns for dm-robust, and its
    closed-loop run (``s35_run``, ``clipped_pct``) and washout."""
    for col in ("identified", "dm-robust:error"):
        c.exact(col)
    ill = float(c.stored["fs"]) > 200.0
    v = "dm-robust"
    if not ill or c.same_build:
        for col in ("f1_hz", "zeta1"):
            c.close(col, RTOL)
        c.exact(f"{v}:unstable")
        for col in ("rho", "edge_hz", "alpha_model", "rho_moved", "rho_late", "washout_hz"):
            c.close(f"{v}:{col}", RTOL)
        for col in ("s35", "s35_model", "s35_run", "clipped_pct"):
            c.null_or_close(f"{v}:{col}", 1e-6)  # a 6 s nonlinear run: rounding grows
        return
    # another kernel set on an ill-conditioned identification (as _compare_chain): the
    # loop's radius within the measured spread; the run's residual, mostly the sensor
    # noise fed back through a slightly different controller (it moves by up to 0.89 of
    # its value), is not compared
    for col in ("f1_hz", "zeta1"):
        c.close(col, MARGIN * IMPL_SPREAD[col])
    band = MARGIN * IMPL_SPREAD[f"{v}:rho"]
    rho_old, _ = c.values(f"{v}:rho")
    c.close(f"{v}:rho", band)
    if abs(rho_old - 1.0) > band:
        c.exact(f"{v}:unstable")


def _certificate_rows():
    """The first row of the first setting and of the fourth (200 Hz, a 15 s record)."""
    path = GENERATED / "certificate_study.csv"
    n = sum(1 for _ in path.open()) - 1 if path.exists() else 7
    return [0, 3 * n // 7]


def _locate(frame, where: dict, seed: int) -> int:
    """Position of the row with the setting values ``where`` and ``seed``."""
    keep = frame["seed"] == seed
    for key, value in where.items():
        keep &= frame[key] == value
    (found,) = np.flatnonzero(keep.to_numpy())
    return int(found)


#: chain rows re-verified: (setting values other than the baseline's, seed), one per kind
CHAIN_BASE = {"fs": 200.0, "duration": 60.0, "noise_std_um": 300.0}
CHAIN_ROWS = [
    (CHAIN_BASE, 0),
    ({**CHAIN_BASE, "fs": 500.0}, 50),
    ({**CHAIN_BASE, "fs": 1000.0}, 50),
    ({**CHAIN_BASE, "noise_std_um": 3000.0}, 50),
]


@pytest.mark.parametrize(
    "stem, func, compare, rows",
    [
        (
            "certificate_study",
            studies.certificate_run,
            _compare_certificate,
            _certificate_rows(),
        ),
        (
            "robustness_prediction",
            studies.robustness_prediction_run,
            _compare_prediction,
            [0, 70],
        ),
        ("subspace_accuracy", studies.accuracy_run, _compare_two_mode, [0, 1, 200, 400]),
        ("subspace_horizon", studies.accuracy_run, _compare_two_mode, [0, 100]),
        ("rig_horizon", studies.rig_accuracy_run, _compare_rig, [0, 25, 145]),
        ("chain_study", studies.identify_design_run, _compare_chain, CHAIN_ROWS),
        ("chain_control", studies.identify_design_run, _compare_chain, CHAIN_ROWS),
        (
            "implemented_chain_study",
            studies.implemented_chain_run,
            _compare_implemented,
            CHAIN_ROWS,
        ),
    ],
)
def test_stored_rows_are_reproduced(stem, func, compare, rows):
    frame, meta = _stored(stem)
    assert meta["rows"] == len(frame)
    same = _same_build(meta)
    problems = []
    for i in rows:
        i = i if isinstance(i, int) else _locate(frame, *i)
        stored, fresh = _rerun(func, frame, meta, i)
        assert set(fresh.index) <= set(stored.index), set(fresh.index) - set(stored.index)
        check = _Compare(stored, fresh, same_build=same)
        compare(check)
        problems += [f"row {i}: {p}" for p in check.problems]
    assert not problems, "\n".join(problems)


def test_stored_row_comparison_can_fail():
    """The comparison above catches a change beyond rounding, in each kind of row."""
    frame, meta = _stored("chain_study")
    checked = 0
    for where, seed in CHAIN_ROWS:
        # a fresh row of the stored setting and seed, as the stored one would be once
        # the file is regenerated (the check is of the comparison, not of the file)
        _, stored = _rerun(studies.identify_design_run, frame, meta, _locate(frame, where, seed))
        i = f"{where} seed {seed}"
        # a controller whose ρ lies clear of 1 by more than its tolerance: its verdict
        # "stable on the beam" is compared under any kernels
        clear = [
            v
            for v in studies.VARIANTS
            if abs(float(stored[f"{v}:rho"]) - 1.0) > MARGIN * ILL_SPREAD[f"{v}:rho"]
        ]
        if not clear:  # every loop of this row too close to 1 to flip under any kernels
            continue
        checked += 1
        for same_build in (False, True):
            bad = stored.copy()
            bad["f1_hz"] = stored["f1_hz"] * 1.01
            bad[f"{clear[0]}:unstable"] = not stored[f"{clear[0]}:unstable"]
            check = _Compare(stored, bad, same_build=same_build)
            _compare_chain(check)
            assert any(p.startswith("f1_hz") for p in check.problems), i
            assert any(p.startswith(f"{clear[0]}:unstable") for p in check.problems), i
            same = _Compare(stored, stored.copy(), same_build=same_build)
            _compare_chain(same)
            assert same.problems == [], same.problems
        # on the file's own kernels a change within the kernels' spread fails too (the
        # issue's stale row: α on the model 0.544 on rerun, 0.488 stored)
        nudged = stored.copy()
        nudged["dm-robust:alpha_model"] = stored["dm-robust:alpha_model"] * (1 + 1e-6)
        strict = _Compare(stored, nudged, same_build=True)
        _compare_chain(strict)
        assert [p.split(" ")[0] for p in strict.problems] == ["dm-robust:alpha_model:"]
    assert checked >= 2, "fewer than two rows with a controller clear of the stability edge"


@pytest.mark.parametrize("stem", ["chain_study", "chain_control", "implemented_chain_study"])
def test_chain_studies_bound_every_rate(stem):
    """≥ 299 chains per setting: 0 unstable loops then bound the rate by 1 % (95 %)."""
    frame, meta = _stored(stem)
    per_setting = frame.groupby(["fs", "duration", "noise_std_um"]).size()
    assert len(per_setting) == 7
    assert per_setting.min() >= sweeps.chains_needed(0.01) == 299, per_setting.to_dict()
    assert sweeps.rate_bound(0, int(per_setting.min())).at_most(0.01)
    assert "seed" in meta["seeding"] and meta["command"].startswith("OPENBLAS")
    # the kernels that made it, so that its rows can be re-verified bit for bit
    assert meta.get("blas_kernels"), "sidecar without blas_kernels: regenerate the study"


def test_chain_control_sees_the_chain_studys_noise():
    """Same settings and seeds, the same sensor noise; only the identified channel differs."""
    control_frame, meta = _stored("chain_control")
    chain, _ = _stored("chain_study")
    assert meta["seed_keys"] == ["fs", "duration", "noise_std_um"]
    assert set(control_frame["identify_channel"]) == {"control"}
    keys = ["fs", "duration", "noise_std_um", "seed"]
    both = control_frame.merge(chain, on=keys, how="left", validate="one_to_one", indicator=True)
    assert (both["_merge"] == "both").all()  # every control chain has its exciter chain


def test_robustness_prediction_sees_the_chain_studys_records():
    # the prediction's chains are the chain study's (same setting keys and seeds): its
    # disk margin on the design's own model is the chain's alpha_model. Both files were
    # made on one machine with the same code, so they agree to rounding in every row.
    pred, meta = _stored("robustness_prediction")
    chain, _ = _stored("chain_study")
    assert meta["seed_keys"] == ["fs", "duration", "noise_std_um"]
    keys = ["fs", "duration", "noise_std_um", "seed"]
    both = pred.merge(chain, on=keys, how="left", validate="one_to_one")
    assert len(both) == len(pred) == 7 * 20
    for v in studies.VARIANTS:
        a, b = both[f"{v}:alpha_nominal"].to_numpy(), both[f"{v}:alpha_model"].to_numpy()
        has = ~np.isnan(a)
        assert has.sum() >= 100, v
        np.testing.assert_allclose(a[has], b[has], rtol=RTOL, err_msg=v)
        # where the prediction has a figure, the set is not empty and within [0, 1]
        frac = both.loc[has, f"{v}:unstable_frac"]
        assert ((frac >= 0) & (frac <= 1)).all() and (both.loc[has, f"{v}:n_models"] > 0).all()
        lo, mid = both.loc[has, f"{v}:alpha_min"], both.loc[has, f"{v}:alpha_median"]
        assert (lo <= mid).all()


def test_certificate_study_is_the_predictions_chains():
    # the same settings and seed keys as the robustness prediction, with its set sizes
    cert, meta = _stored("certificate_study")
    _, pred_meta = _stored("robustness_prediction")
    assert meta["seed_keys"] == pred_meta["seed_keys"]
    strip = [{k: v for k, v in s["setting"].items() if k != "n_records"} for s in meta["settings"]]
    assert strip == [s["setting"] for s in pred_meta["settings"]]
    for v in studies.VARIANTS:
        ok = cert[f"{v}:error"].isna()
        assert (cert.loc[ok, f"{v}:boot_n"] <= cert.loc[ok, "n_models"]).all(), v
        # a certified set has every member stable under the loop (Vinnicombe's theorem)
        for s in studies.CERTIFICATE_SETS:
            certified = ok & cert[f"{v}:{s}_cert"].astype(bool)
            assert (cert.loc[certified, f"{v}:{s}_n_unstable"] == 0).all(), (v, s)
        # and a certificate whose set holds the truth holds on the beam
        truth = ok & cert[f"{v}:cert_true"].astype(bool)
        assert not cert.loc[truth, f"{v}:unstable"].astype(bool).any(), v


def test_the_implemented_study_states_its_implementation_and_procedure():
    frame, meta = _stored("implemented_chain_study")
    assert meta["delay_samples"] == 1 and meta["adc_bits"] == 16
    assert meta["voltage_limit_v"] == 200.0 and "order 2" in meta["anti_alias"]
    assert meta["procedures"]["dm-robust"].startswith("cvib.design_for_budget(")
    assert meta["implementation"] == json.loads(json.dumps(studies.IMPLEMENTATION))
    # the columns of the chain study for its controller, and the run's
    chain, _ = _stored("chain_study")
    shared = {c for c in chain.columns if c.split(":")[0] not in studies.VARIANTS[:4]}
    missing = shared - set(frame.columns) - {"horizon"}
    assert not missing, missing
    assert {"dm-robust:s35_run", "dm-robust:clipped_pct"} <= set(frame.columns)
