"""cvib.analysis: invariants against closed forms, sample-time inference, the H1 estimator."""

import dataclasses

import control
import numpy as np
import pytest
import scipy.signal
from hypothesis import given, settings
from hypothesis import strategies as st

import cvib
import cvib.book
from cvib.analysis import (
    compare_models,
    frequency_response,
    h1_estimate,
    hinf_norm,
    infer_sample_time,
    modal_table,
    mode_mac,
    pole_frequencies,
)
from cvib.subspace import output_error_bd


def oscillator(f_hz, zeta, gain=1.0):
    """Continuous k·wn²/(s² + 2ζ wn s + wn²): DC gain k, resonance near f_hz."""
    wn = 2 * np.pi * f_hz
    return control.ss(control.tf([gain * wn**2], [1, 2 * zeta * wn, wn**2]))


def random_similarity(sys, seed=0):
    rng = np.random.default_rng(seed)
    T = rng.standard_normal((sys.nstates, sys.nstates)) + 3 * np.eye(sys.nstates)
    Ti = np.linalg.inv(T)
    return control.ss(Ti @ sys.A @ T, Ti @ sys.B, sys.C @ T, sys.D, sys.dt)


def test_pole_frequencies_continuous_and_discrete_closed_form():
    wn, zeta, dt = 2 * np.pi * 30.0, 0.02, 0.005
    s = -zeta * wn + 1j * wn * np.sqrt(1 - zeta**2)
    f, z = pole_frequencies([s])
    assert f[0] == pytest.approx(30.0) and z[0] == pytest.approx(zeta)
    f, z = pole_frequencies([np.exp(s * dt)], dt)
    assert f[0] == pytest.approx(30.0) and z[0] == pytest.approx(zeta)


def test_pole_frequencies_origin_and_zero_pole():
    f, z = pole_frequencies([0.0])
    assert f[0] == 0 and z[0] == 1
    f, z = pole_frequencies([0.0], dt=0.001)
    assert np.isinf(f[0]) and z[0] == 1


def test_modal_table_of_zoh_oscillator():
    sysd = control.c2d(oscillator(33.0, 0.013), 0.005)
    table = modal_table(sysd)
    assert len(table) == 1
    assert table.loc[0, "frequency_hz"] == pytest.approx(33.0)
    assert table.loc[0, "damping"] == pytest.approx(0.013)
    assert table.loc[0, "angle_deg"] == pytest.approx(
        np.degrees(2 * np.pi * 33.0 * 0.005 * np.sqrt(1 - 0.013**2))
    )


def test_infer_sample_time_finds_the_discretisation_step():
    truth = control.c2d(oscillator(30.0, 0.01) * control.tf([1], [1 / 500, 1]), 0.002)
    res = infer_sample_time(truth.A, 30.0, [0.001, 0.002, 0.005])
    assert res.dt == 0.002
    row = res.table.set_index("dt_s").loc[0.002]
    assert row["frequency_hz"] == pytest.approx(30.0)
    # f·dt is fixed by the pole angle: the other candidates scale as 1/dt.
    f = res.table.set_index("dt_s")["frequency_hz"]
    assert f[0.001] == pytest.approx(60.0) and f[0.005] == pytest.approx(12.0)
    assert np.allclose(res.table["damping"], 0.01)


def test_infer_sample_time_on_the_published_matrix():
    A = cvib.book.paper.published_matrices()["A"]
    res = infer_sample_time(A, 32.8, [0.001, 0.002, 0.005])
    assert res.dt == 0.005
    assert abs(res.pole) == pytest.approx(0.98666, abs=1e-4)
    assert np.degrees(np.angle(res.pole)) == pytest.approx(59.9, abs=0.1)


@pytest.mark.parametrize(
    ("args", "error", "match"),
    [
        ((np.eye(2), 30.0, [0.001]), ValueError, "no complex pole pair"),
        ((np.ones((2, 3)), 30.0, [0.001]), ValueError, "square"),
        ((np.eye(2), -1.0, [0.001]), ValueError, "target_hz"),
        ((np.eye(2), 30.0, []), ValueError, "candidates"),
    ],
)
def test_infer_sample_time_errors(args, error, match):
    with pytest.raises(error, match=match):
        infer_sample_time(*args)


def test_frequency_response_matches_closed_form():
    sys = oscillator(30.0, 0.05, gain=2.0)
    f = np.array([0.0, 30.0, 100.0])
    wn, w = 2 * np.pi * 30.0, 2 * np.pi * f
    expected = 2.0 * wn**2 / (wn**2 - w**2 + 2j * 0.05 * wn * w)
    np.testing.assert_allclose(frequency_response(sys, f), expected, rtol=1e-10)


def test_frequency_response_discrete_and_nyquist_check():
    sysd = control.ss(control.tf([0.5], [1, -0.5], 0.01))
    f = np.array([0.0, 25.0, 50.0])
    z = np.exp(2j * np.pi * f * 0.01)
    np.testing.assert_allclose(frequency_response(sysd, f), 0.5 / (z - 0.5), rtol=1e-12)
    with pytest.raises(ValueError, match="Nyquist"):
        frequency_response(sysd, [60.0])


def test_hinf_norm_of_lightly_damped_oscillator():
    zeta = 0.01
    norm = hinf_norm(oscillator(30.0, zeta))
    assert norm.value == pytest.approx(1 / (2 * zeta * np.sqrt(1 - zeta**2)), rel=1e-6)
    assert norm.peak_hz == pytest.approx(30.0 * np.sqrt(1 - 2 * zeta**2), rel=1e-5)
    with pytest.raises(dataclasses.FrozenInstanceError):
        norm.value = 0.0


def test_hinf_norm_discrete_first_order_low_pass_and_unstable():
    norm = hinf_norm(control.ss(control.tf([0.2], [1, -0.8], 0.001)))
    assert norm.value == pytest.approx(1.0) and norm.peak_hz == pytest.approx(0.0, abs=1e-6)
    with pytest.raises(ValueError, match="stable"):
        hinf_norm(control.ss(control.tf([1], [1, -1.1], 0.001)))


def test_compare_models_is_similarity_invariant():
    sysd = control.c2d(oscillator(32.8, 0.013) * oscillator(195.0, 0.02), 0.001)
    other = random_similarity(sysd, seed=4)
    assert not np.allclose(other.A, sysd.A)
    cmp = compare_models(other, sysd)
    # the same model: the FRF error is rounding, amplified by the similarity's condition
    # number and by the lightly damped resonances (measured 1e-10 to 2.4e-9 over seeds and
    # BLAS kernel sets); a genuinely different model gives 1e-6 and more
    assert cmp.relative_error < 1e-8
    np.testing.assert_allclose(cmp.modes["frequency_hz_a"], [32.8, 195.0], rtol=1e-9)
    np.testing.assert_allclose(cmp.modes["frequency_hz_a"], cmp.modes["frequency_hz_b"])
    np.testing.assert_allclose(cmp.modes["damping_a"], [0.013, 0.02], rtol=1e-6)
    assert cmp.dc_gain_a == pytest.approx(1.0) and cmp.dc_gain_b == pytest.approx(1.0)
    assert cmp.hinf_a == pytest.approx(cmp.hinf_b, rel=1e-8)
    np.testing.assert_allclose(
        np.sort_complex(cmp.zeros_a), np.sort_complex(cmp.zeros_b), rtol=1e-6
    )
    summary = cmp.summary()
    assert summary.loc["mode 1 frequency (Hz)", "a"] == pytest.approx(32.8)


def test_compare_models_mixes_continuous_and_discrete_and_unequal_orders():
    cont = oscillator(32.8, 0.013) * oscillator(195.0, 0.02)
    disc = control.c2d(oscillator(32.8, 0.013), 0.005)
    cmp = compare_models(disc, cont)
    assert len(cmp.modes) == 2
    assert np.isnan(cmp.modes.loc[1, "frequency_hz_a"])
    assert cmp.f_hz[-1] == pytest.approx(100.0)  # the discrete model's Nyquist frequency


def test_compare_models_rejects_mimo():
    mimo = control.ss(np.eye(2) * 0.5, np.eye(2), np.eye(2), np.zeros((2, 2)), 0.01)
    with pytest.raises(ValueError, match="single-input"):
        compare_models(mimo, mimo)


def test_unspecified_sample_time_is_refused_everywhere():
    # dt=True used to be taken as 1 s by frequency_response and give a TypeError in hinf_norm
    sys = control.ss([[0.5]], [[1.0]], [[1.0]], 0, True)
    for call in (
        lambda: frequency_response(sys, [1.0]),
        lambda: hinf_norm(sys),
        lambda: modal_table(sys),
        lambda: compare_models(sys, sys),
    ):
        with pytest.raises(ValueError, match=r"has an unspecified sample time \(dt=True\)"):
            call()


def test_frequency_response_of_a_mimo_system_has_shape_k_p_m():
    sys = control.ss(np.diag([0.5, 0.2]), np.eye(2), np.ones((3, 2)), 0, 0.01)
    H = frequency_response(sys, [0.0, 10.0])
    assert H.shape == (2, 3, 2)
    np.testing.assert_allclose(H[0], np.ones((3, 2)) / [1 - 0.5, 1 - 0.2])


def test_h1_estimate_recovers_a_filter_and_coherence_one_without_noise():
    rng = np.random.default_rng(1)
    fs = 1000.0
    u = rng.standard_normal(2**15)
    b, a = scipy.signal.butter(2, 100.0, fs=fs)
    y = scipy.signal.lfilter(b, a, u)
    est = h1_estimate(u, y, dt=1 / fs, nperseg=1024)
    _, h = scipy.signal.freqz(b, a, worN=est.f_hz, fs=fs)
    band = est.f_hz < 300
    np.testing.assert_allclose(est.response[band], h[band], atol=0.02)
    assert np.min(est.coherence[band]) > 0.99
    assert est.f_hz[0] == pytest.approx(fs / 1024)
    assert est.n_segments == 63


def test_h1_estimate_is_unbiased_under_output_noise_and_coherence_drops():
    rng = np.random.default_rng(2)
    u = rng.standard_normal(2**16)
    y = 2.0 * u + 2.0 * rng.standard_normal(u.size)  # SNR 1: coherence 0.5
    est = h1_estimate(u, y, dt=0.01, nperseg=256)
    assert np.mean(est.response.real) == pytest.approx(2.0, abs=0.02)
    assert np.mean(est.coherence) == pytest.approx(0.5, abs=0.03)


def _old_h1(u, y, *, dt, nperseg, window="hann", overlap=0.5, detrend="constant"):
    """h1_estimate before cvib._spectra (a copy): SciPy's csd, welch and coherence."""
    det = False if detrend == "none" else detrend
    kw = {
        "fs": 1 / dt,
        "window": window,
        "nperseg": nperseg,
        "noverlap": round(overlap * nperseg),
        "detrend": det,
    }
    f, s_uy = scipy.signal.csd(u, y, **kw)
    _, s_uu = scipy.signal.welch(u, **kw)
    _, coh = scipy.signal.coherence(u, y, **kw)
    if det:
        f, s_uy, s_uu, coh = f[1:], s_uy[1:], s_uu[1:], coh[1:]
    return f, s_uy / s_uu, coh


@pytest.mark.parametrize(
    "options",
    [
        {"nperseg": 512},
        {"nperseg": 300, "overlap": 0.25, "detrend": "linear"},
        {"nperseg": 1001, "window": ("tukey", 0.3), "detrend": "none"},
    ],
)
def test_h1_estimate_with_a_given_nperseg_is_what_it_was(options):
    rng = np.random.default_rng(4)
    u = rng.standard_normal(12000) + 0.3
    y = scipy.signal.lfilter([0.1, 0.4], [1.0, -1.6, 0.9], u) + 0.5 * rng.standard_normal(u.size)
    est = h1_estimate(u, y, dt=0.002, **options)
    f, h, coh = _old_h1(u, y, dt=0.002, **options)
    # the same FFTs and sums, in another order: rounding, far below 1e-12 relative
    np.testing.assert_allclose(est.f_hz, f, rtol=1e-15)
    np.testing.assert_allclose(est.response, h, rtol=1e-12)
    np.testing.assert_allclose(est.coherence, coh, rtol=1e-12)


def test_h1_estimate_default_segments_are_the_floor_rule():
    # 3000 samples: log2(3000 / 8) = 8.55; the rule floors it, 256 samples (it used to round
    # it, 512), and averages 2 · 3000 // 256 - 1 = 22 segments, within the documented 15 to 30
    rng = np.random.default_rng(5)
    u, noise = rng.standard_normal(3000), rng.standard_normal(3000)
    est = h1_estimate(u, 2.0 * u + noise, dt=0.01)
    assert (est.nperseg, est.n_segments) == (256, 22)
    _, h, _ = _old_h1(u, 2.0 * u + noise, dt=0.01, nperseg=256)
    np.testing.assert_allclose(est.response, h, rtol=1e-12)
    for n in (64, 100, 511, 4095, 70000):
        est = h1_estimate(rng.standard_normal(n), rng.standard_normal(n), dt=1.0)
        assert est.nperseg == 2 ** int(np.log2(n / 8))
        assert 15 <= est.n_segments <= 30


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"y": np.zeros(50)}, ValueError, "same length"),
        ({"dt": 0.0}, ValueError, "dt must be > 0"),
        ({"dt": "0.1"}, TypeError, "dt must be a real number"),
        ({"nperseg": 1000}, ValueError, "nperseg"),
        ({"overlap": 1.0}, ValueError, "overlap"),
        ({"detrend": "quadratic"}, ValueError, "detrend"),
    ],
)
def test_h1_estimate_errors(kwargs, error, match):
    rng = np.random.default_rng(0)
    args = {"u": rng.standard_normal(64), "y": rng.standard_normal(64), "dt": 0.1}
    args.update(kwargs)
    with pytest.raises(error, match=match):
        h1_estimate(**args)


# --------------------------------------------------------------------------------------
# H1 with several inputs and outputs
# --------------------------------------------------------------------------------------
FS_MIMO = 1000.0


def _resonator(f0, zeta):
    """A discrete second-order resonance at f0 Hz (damping zeta), unit DC gain."""
    w = 2 * np.pi * f0 / FS_MIMO
    r = np.exp(-zeta * w)
    a = [1.0, -2 * r * np.cos(w * np.sqrt(1 - zeta**2)), r * r]
    return [sum(a)], a


#: A known 2 × 2 system: G[o, s] = (b, a), two resonances and an FIR cross path.
G_MIMO = {
    (0, 0): _resonator(50.0, 0.05),
    (0, 1): ([0.5, 0.2], [1.0]),
    (1, 0): _resonator(120.0, 0.08),
    (1, 1): _resonator(50.0, 0.05),
}


def _mimo_record(rng, n, noise):
    u = rng.standard_normal((n, 2))  # two independent shakers
    y = np.zeros((n, 2))
    for (o, s), (b, a) in G_MIMO.items():
        y[:, o] += scipy.signal.lfilter(b, a, u[:, s])
    return u, y + noise * rng.standard_normal(y.shape)


def _true_response(f_hz):
    return {
        key: scipy.signal.freqz(b, a, worN=f_hz, fs=FS_MIMO)[1] for key, (b, a) in G_MIMO.items()
    }


def test_h1_estimate_recovers_both_columns_of_a_two_by_two_system_within_its_std():
    u, y = _mimo_record(np.random.default_rng(21), 2**18, noise=0.1)
    est = h1_estimate(u, y, dt=1 / FS_MIMO, nperseg=4096)
    assert est.response.shape == est.response_std.shape == est.coherence.shape == (2048, 2, 2)
    assert est.multiple_coherence.shape == (2048, 2)
    truth = _true_response(est.f_hz)
    z = np.stack(
        [
            np.abs(est.response[:, o, s] - h) / est.response_std[:, o, s]
            for (o, s), h in truth.items()
        ]
    )
    # complex Gaussian error: |e|² / σ² is Exp(1), P(|e| > 4.5 σ) = exp(-20) per bin, so
    # no bin of the 8192 exceeds it; its mean is 1 (the std is right) to a few per cent
    # (leakage bias, 0.01 noise-free against σ = 0.009, is inside)
    assert np.max(z) < 4.5
    assert np.mean(z**2) == pytest.approx(1.0, abs=0.12)
    assert np.all((est.multiple_coherence >= 0) & (est.multiple_coherence <= 1))
    assert np.all((est.coherence >= 0) & (est.coherence <= 1))


def test_h1_estimate_multiple_coherence_is_one_without_noise_and_bounds_the_ordinary():
    u, y = _mimo_record(np.random.default_rng(22), 2**18, noise=0.0)
    est = h1_estimate(u, y, dt=1 / FS_MIMO, nperseg=4096)
    # noise-free: only leakage is unexplained, 0.3 % of the power at worst (observed)
    assert np.min(est.multiple_coherence) > 0.99
    assert np.max(est.multiple_coherence) <= 1.0
    # all inputs explain at least what any one does; two share each output here, so one
    # alone explains only part of it
    assert np.all(est.coherence <= est.multiple_coherence[:, :, None] + 1e-12)
    assert np.median(est.coherence[:, 0, 0]) < 0.9
    for (o, s), h in _true_response(est.f_hz).items():
        # leakage (1.4 % at the 50 Hz peak) is unexplained power, so response_std covers it
        # (|e| / σ is 3.3 at most over three seeds)
        assert np.max(np.abs(est.response[:, o, s] - h) / est.response_std[:, o, s]) < 4.5


def test_h1_estimate_siso_std_is_the_scatter_and_columns_match_the_1d_call():
    rng = np.random.default_rng(23)
    u = rng.standard_normal(2**16)
    b, a = _resonator(80.0, 0.1)
    y = scipy.signal.lfilter(b, a, u) + 0.3 * rng.standard_normal(u.size)
    est = h1_estimate(u, y, dt=1 / FS_MIMO, nperseg=1024)
    _, h = scipy.signal.freqz(b, a, worN=est.f_hz, fs=FS_MIMO)
    assert np.mean((np.abs(est.response - h) / est.response_std) ** 2) == pytest.approx(
        1.0, abs=0.15
    )
    assert est.multiple_coherence is est.coherence
    cols = h1_estimate(u[:, None], y[:, None], dt=1 / FS_MIMO, nperseg=1024)
    assert cols.response.shape == (512, 1, 1) and cols.multiple_coherence.shape == (512, 1)
    np.testing.assert_allclose(cols.response[:, 0, 0], est.response, rtol=1e-12)
    np.testing.assert_allclose(cols.multiple_coherence[:, 0], est.coherence, rtol=1e-10)
    np.testing.assert_allclose(cols.response_std[:, 0, 0], est.response_std, rtol=1e-8)


def test_h1_estimate_flags_correlated_and_identical_inputs_by_name():
    rng = np.random.default_rng(24)
    u, y = _mimo_record(rng, 2**14, noise=0.1)
    u3 = np.column_stack([u, rng.standard_normal(len(u))])
    u3[:, 2] = u3[:, 0] + 0.05 * rng.standard_normal(len(u))  # the third copies the first
    with pytest.warns(UserWarning, match=r"inputs u\[:, 0\] and u\[:, 2\] are correlated"):
        h1_estimate(u3, y, dt=1 / FS_MIMO)
    with pytest.raises(ValueError, match=r"inputs u\[:, 0\] and u\[:, 1\] are linearly dep"):
        h1_estimate(np.column_stack([u[:, 0], u[:, 0]]), y, dt=1 / FS_MIMO)
    with pytest.raises(ValueError, match=r"inputs u\[:, 1\] are linearly dependent or silent"):
        h1_estimate(np.column_stack([u[:, 0], np.zeros(len(u))]), y, dt=1 / FS_MIMO)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # independent inputs: no warning
        h1_estimate(u, y, dt=1 / FS_MIMO)


def test_h1_estimate_warns_for_a_dead_sensor_by_column():
    u, y = _mimo_record(np.random.default_rng(25), 2**14, noise=0.1)
    dead = np.column_stack([y, np.zeros(len(y))])
    dead[3000:6000, 1] = 0.0  # sensor 1 drops out for 3000 samples
    with pytest.warns(UserWarning) as seen:
        est = h1_estimate(u, dead, dt=1 / FS_MIMO, nperseg=1024)
    messages = [str(w.message) for w in seen]
    assert any(
        m.startswith("y[:, 1] is constant in 4 Welch segments of 31 (samples 3072 to 5631)")
        for m in messages
    )
    assert any(m.startswith("y[:, 2] is constant over the whole record") for m in messages)
    assert not any("y[:, 0]" in m for m in messages)
    np.testing.assert_array_equal(est.multiple_coherence[:, 2], 0.0)
    with pytest.warns(UserWarning, match="^y is constant over the whole record"):
        h1_estimate(u[:, 0], np.zeros(len(u)), dt=1 / FS_MIMO)


def test_h1_estimate_mismatched_lengths_name_both_shapes():
    u, y = _mimo_record(np.random.default_rng(26), 1000, noise=0.1)
    with pytest.raises(ValueError, match=r"u of shape \(1000, 2\) and y of shape \(990, 2\)"):
        h1_estimate(u, y[:990], dt=1 / FS_MIMO)
    with pytest.raises(ValueError, match=r"^u must have 1 or 2 dimensions"):
        h1_estimate(u[:, :, None], y, dt=1 / FS_MIMO)


def test_output_error_bd_recovers_b_d_and_ignores_x0_with_band_limited_input():
    true = control.c2d(oscillator(32.8, 0.013) * oscillator(205.0, 0.01), 0.001)
    true = control.ss(true.A, true.B, true.C, [[0.3]], 0.001)
    wrong = control.ss(true.A, 100 * np.ones((4, 1)), true.C, 0, 0.001)
    t = np.arange(5000) * 0.001
    u = scipy.signal.chirp(t, 0.0, t[-1], 100.0)  # band-limited: not PE of high order
    y = control.forced_response(true, U=u, X0=[1e-3, 0, 0, 0]).outputs
    fixed = output_error_bd(wrong, u, y, feedthrough=True)
    np.testing.assert_allclose(fixed.A, true.A)
    np.testing.assert_allclose(
        frequency_response(fixed, [10.0, 33.0, 150.0]),
        frequency_response(true, [10.0, 33.0, 150.0]),
        rtol=1e-6,
    )
    assert fixed.D[0, 0] == pytest.approx(0.3, rel=1e-6)
    no_d = output_error_bd(wrong, u, y)
    assert no_d.D[0, 0] == 0


def test_output_error_bd_errors():
    cont = oscillator(30.0, 0.1)
    with pytest.raises(ValueError, match="discrete"):
        output_error_bd(cont, np.ones(10), np.ones(10))
    disc = control.c2d(cont, 0.01)
    with pytest.raises(ValueError, match="same length"):
        output_error_bd(disc, np.ones(10), np.ones(11))


# --------------------------------------------------------------------------------------
# property (hypothesis): what does not depend on the state basis does not
# --------------------------------------------------------------------------------------
@st.composite
def systems_in_two_bases(draw):
    """A random stable discrete SISO system (modes up to |z| = 0.99) and a random basis T."""
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    n_pairs = draw(st.integers(1, 3))
    radius = rng.uniform(0.3, 0.99, n_pairs)
    angle = rng.uniform(0.05, 3.0, n_pairs)
    poles = np.concatenate([radius * np.exp(1j * angle), radius * np.exp(-1j * angle)])
    den = np.real(np.poly(poles))
    num = rng.standard_normal(2 * n_pairs + 1)
    sys = control.ss(control.tf(num, den, 0.001))
    # condition number of T up to about 10³: the comparison stays at rounding level
    Q1, _ = np.linalg.qr(rng.standard_normal((sys.nstates, sys.nstates)))
    Q2, _ = np.linalg.qr(rng.standard_normal((sys.nstates, sys.nstates)))
    T = Q1 @ np.diag(10.0 ** rng.uniform(-1.5, 1.5, sys.nstates)) @ Q2
    return sys, control.similarity_transform(sys, T)


@settings(max_examples=30, deadline=None, database=None, derandomize=True)
@given(systems_in_two_bases())
def test_property_invariants_do_not_depend_on_the_state_basis(pair):
    a, b = pair
    f_hz = np.linspace(0.0, 500.0, 301)
    ga, gb = frequency_response(a, f_hz), frequency_response(b, f_hz)
    assert np.max(np.abs(ga - gb)) <= 1e-8 * np.max(np.abs(ga))
    norm_a, norm_b = hinf_norm(a), hinf_norm(b)
    assert norm_b.value == pytest.approx(norm_a.value, rel=1e-7)
    assert norm_b.peak_hz == pytest.approx(norm_a.peak_hz, rel=1e-4, abs=1e-3)
    ta, tb = modal_table(a), modal_table(b)
    np.testing.assert_allclose(tb["frequency_hz"], ta["frequency_hz"], rtol=1e-7)
    np.testing.assert_allclose(tb["damping"], ta["damping"], rtol=1e-6, atol=1e-9)
    assert compare_models(a, b).relative_error < 1e-8


def _modal_system(freqs, zetas, gains, C):
    wn = 2 * np.pi * np.asarray(freqs)
    n = 2 * len(wn)
    A = np.zeros((n, n))
    B = np.zeros((n, 1))
    for k, (w, z, g) in enumerate(zip(wn, zetas, gains, strict=True)):
        A[2 * k : 2 * k + 2, 2 * k : 2 * k + 2] = [[0, 1], [-w * w, -2 * z * w]]
        B[2 * k + 1, 0] = g
    return control.ss(A, B, np.asarray(C, dtype=float), 0)


def test_modal_table_shapes_and_contributions_of_a_modal_model():
    # two modes at two outputs: shapes [1, 0.5] and [1, -2] (displacement states)
    C = [[1.0, 0, 1.0, 0], [0.5, 0, -2.0, 0]]
    sys = _modal_system([5.0, 12.0], [0.02, 0.02], [1.0, 1.0], C)
    table = modal_table(sys)
    np.testing.assert_allclose(table["frequency_hz"], [5.0, 12.0], rtol=1e-3)
    np.testing.assert_allclose(table["shape_0"], [1.0, -0.5], atol=1e-9)  # scaled to max 1
    np.testing.assert_allclose(table["shape_1"], [0.5, 1.0], atol=1e-9)
    assert table["contribution"].sum() == pytest.approx(1.0)
    # impulse-response energy of g/(s² + 2ζωs + ω²) is g²/(4ζω³), times |shape|²
    wn = 2 * np.pi * np.array([5.0, 12.0])
    energy = np.array([1.25, 5.0]) / (4 * 0.02 * wn**3)
    np.testing.assert_allclose(table["contribution"], energy / energy.sum(), rtol=1e-6)
    # discretising keeps the shares
    td = modal_table(sys.sample(0.002))
    np.testing.assert_allclose(td["contribution"], table["contribution"], rtol=0.05)


def test_modal_table_leaves_out_real_poles_unless_asked_and_then_flags_them():
    modes = _modal_system([5.0, 12.0], [0.02, 0.02], [1.0, 1.0], [[1.0, 0, 1.0, 0]])
    drift = control.ss([[-0.5]], [[1.0]], [[2.0]], 0)  # a slow real pole, 0.08 Hz
    for sys in (control.parallel(modes, drift), control.parallel(modes, drift).sample(0.002)):
        table = modal_table(sys)
        np.testing.assert_allclose(table["frequency_hz"], [5.0, 12.0], rtol=1e-3)
        assert "real" not in table.columns
        full = modal_table(sys, include_real=True)
        assert full["real"].tolist() == [True, False, False]  # sorted by frequency
        assert full["frequency_hz"].iloc[0] == pytest.approx(0.5 / (2 * np.pi), rel=1e-9)
        assert full["damping"].iloc[0] == pytest.approx(1.0)
        # a row's share does not depend on include_real: shares of all stable poles
        np.testing.assert_allclose(
            full.loc[~full["real"], "contribution"].to_numpy(), table["contribution"], rtol=1e-12
        )
        assert full["contribution"].sum() == pytest.approx(1.0)
        assert table["contribution"].sum() < 1.0
    with pytest.raises(TypeError, match=r"^include_real must be True or False"):
        modal_table(modes, include_real="yes")


def test_modal_contribution_is_zero_for_an_unexcited_mode():
    sys = _modal_system([5.0, 12.0], [0.02, 0.02], [1.0, 0.0], [[1.0, 0, 1.0, 0]])
    table = modal_table(sys)
    assert table["contribution"].iloc[1] == pytest.approx(0.0, abs=1e-12)


def test_mode_mac_pairs_the_same_modes_of_two_models():
    C1 = [[1.0, 0, 1.0, 0], [0.5, 0, -2.0, 0]]
    C2 = [[1.0, 0, 1.1, 0], [0.52, 0, -2.1, 0]]
    a = _modal_system([5.0, 12.0], [0.02, 0.02], [1.0, 1.0], C1)
    b = _modal_system([5.05, 12.1], [0.03, 0.02], [1.0, 1.0], C2)
    mac = mode_mac(a, b)
    assert mac.shape == (2, 2)
    assert np.all(np.diag(mac) > 0.99) and np.all(mac.to_numpy()[[0, 1], [1, 0]] < 0.01)
    assert list(mac.columns) == [5.05, 12.1]
    with pytest.raises(ValueError, match="same outputs"):
        mode_mac(a, _modal_system([5.0], [0.02], [1.0], [[1.0, 0]]))
