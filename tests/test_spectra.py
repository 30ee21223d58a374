"""cvib._spectra: the Welch cross-spectra, the multi-input H1 and the resonance search.

Checked against SciPy's estimators pair by pair, against a known FIR system, and against
copies of the formulas the three estimators of cvib used before they shared this one.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

from cvib import _spectra
from cvib._spectra import (
    INPUT_BAND_DB,
    RESONANCE_COHERENCE,
    RESONANCE_PROMINENCE_DB,
    cross_spectra,
    default_nperseg,
    h1_matrix,
    resonance_peaks_hz,
)
from cvib.records import Record


def _resonator(f_hz: float, zeta: float, fs: float) -> tuple[np.ndarray, np.ndarray]:
    """A lightly damped mode wn² / (s² + 2 ζ wn s + wn²), by the bilinear transform."""
    wn = 2 * np.pi * f_hz
    return scipy.signal.bilinear([wn**2], [1.0, 2 * zeta * wn, wn**2], fs=fs)


def _beam_record(seed: int, n: int, fs: float, noise: float, m: int = 1):
    """A seeded record of a two-mode 'beam' (m inputs, two outputs), output noise ``noise``."""
    rng = np.random.default_rng(seed)
    u = rng.standard_normal((n, m))
    modes = [_resonator(f, 0.02, fs) for f in (0.033 * fs, 0.2 * fs)]
    y = np.zeros((n, 2))
    for s in range(m):
        for o in range(2):
            for k, (b, a) in enumerate(modes):
                y[:, o] += (1.0 + o + s) / (1 + 3 * k) * scipy.signal.lfilter(b, a, u[:, s])
    return u, y + noise * rng.standard_normal(y.shape) * y.std(axis=0)


# ---------------------------------------------------------------------------------------
# The segment rule
# ---------------------------------------------------------------------------------------
def test_default_nperseg_is_the_floor_rule_the_resonance_search_always_used():
    # records._resonances and subspace.slowest_resonance: min(n, max(64, 2**int(log2(n/8))));
    # integers against integers, so equality is the check
    n = np.arange(64, 2**17)
    old = np.minimum(n, np.maximum(64, 2 ** np.log2(n / 8).astype(int)))
    new = np.array([default_nperseg(int(k), minimum=64) for k in n])
    np.testing.assert_array_equal(new, old)
    for k in range(4, 40):  # powers of two and their neighbours, far beyond any record
        for v in (2**k - 1, 2**k, 2**k + 1):
            assert default_nperseg(v, minimum=64) == min(v, max(64, 2 ** int(np.log2(v / 8))))


def test_default_nperseg_differs_from_the_old_h1_rule_only_where_round_is_not_floor():
    for n in range(8, 20000):
        old = int(min(n, 2 ** max(3, round(np.log2(n / 8)))))
        if np.log2(n / 8) % 1 >= 0.5 and old > 8:  # rounded up, and above the 8-sample floor
            assert default_nperseg(n) == old // 2, n
        else:
            assert default_nperseg(n) == old, n


@pytest.mark.parametrize("minimum", [8, 64])
def test_segment_count_is_what_the_docstring_says(minimum):
    # "15 to 30 segments, floor(2 N / nperseg) - 1, once N >= 8 · minimum"
    counts = set()
    for n in range(8 * minimum, 40 * minimum):
        nperseg = default_nperseg(n, minimum=minimum)
        count = 1 + (n - nperseg) // (nperseg // 2)
        assert count == 2 * n // nperseg - 1
        counts.add(count)
    assert counts == set(range(15, 31))
    x = np.random.default_rng(0).standard_normal(40 * minimum)
    for n in (8 * minimum, 12 * minimum, 16 * minimum - 1, 23 * minimum + 5):
        spec = cross_spectra(x[:n], x[:n], dt=1.0, nperseg=default_nperseg(n, minimum=minimum))
        assert spec.n_segments == 2 * n // spec.nperseg - 1
        assert 15 <= spec.n_segments <= 30
    assert cross_spectra(x[:40], x[:40], dt=1.0).n_segments == 1 + (40 - 8) // 4  # fewer below


# ---------------------------------------------------------------------------------------
# The cross-spectra against scipy.signal.csd, pair by pair
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "options",
    [
        {},
        {"nperseg": 300, "overlap": 0.3, "detrend": "linear"},
        {"nperseg": 257, "window": ("tukey", 0.25), "detrend": "none"},
        {"nperseg": 128, "window": "boxcar", "overlap": 0.0},
    ],
)
def test_cross_spectra_match_scipy_csd_per_pair(options):
    rng = np.random.default_rng(3)
    n, dt = 5000, 0.002
    u = rng.standard_normal((n, 2)) + np.array([0.5, -1.0])
    u[:, 1] += 0.6 * u[:, 0]  # correlated inputs: S_uu has off-diagonal terms
    y = scipy.signal.lfilter([0.2, 0.5, 0.1], [1.0, -0.7], u @ rng.standard_normal((2, 3)), axis=0)
    spec = cross_spectra(u, y, dt=dt, **options)
    nperseg = spec.nperseg
    kw = {
        "fs": 1 / dt,
        "nperseg": nperseg,
        "noverlap": round(options.get("overlap", 0.5) * nperseg),
        "window": options.get("window", "hann"),
        "detrend": {"none": False}.get(options.get("detrend"), options.get("detrend", "constant")),
    }

    # the same FFTs and sums of a few dozen products, in another order: rounding far below
    # 1e-12 relative; a bin that is zero to rounding (the boxcar's detrended DC bin) has no
    # relative accuracy, hence the absolute floor at 1e-12 of the spectrum's largest value
    def same(new, old):
        np.testing.assert_allclose(new, old, rtol=1e-12, atol=1e-12 * np.max(np.abs(old)))

    for a in range(2):
        for b in range(2):
            f, s = scipy.signal.csd(u[:, b], u[:, a], **kw)
            same(spec.s_uu[:, a, b], s)
        for o in range(3):
            _, s = scipy.signal.csd(u[:, a], y[:, o], **kw)
            same(spec.s_yu[:, o, a], s)
    for o in range(3):
        _, s = scipy.signal.welch(y[:, o], **kw)
        same(spec.s_yy[:, o], s)
    np.testing.assert_allclose(spec.f_hz, f, rtol=1e-15)
    assert spec.s_uu.shape == (len(f), 2, 2) and spec.s_yu.shape == (len(f), 3, 2)
    assert spec.n_segments == 1 + (n - nperseg) // (nperseg - kw["noverlap"])


def test_cross_spectra_takes_a_window_as_samples():
    x = np.random.default_rng(4).standard_normal(1024)
    win = scipy.signal.get_window(("kaiser", 6.0), 128)
    a = cross_spectra(x, x, dt=1.0, nperseg=128, window=win)
    b = cross_spectra(x, x, dt=1.0, nperseg=128, window=("kaiser", 6.0))
    np.testing.assert_allclose(a.s_yy, b.s_yy, rtol=1e-14)


# ---------------------------------------------------------------------------------------
# The multi-input H1
# ---------------------------------------------------------------------------------------
FIR = {  # output o from input s: short FIR filters
    (0, 0): [1.0, 0.5, 0.25],
    (0, 1): [0.0, -0.8, 0.3],
    (1, 0): [0.2, 0.0, 0.0, 0.6],
    (1, 1): [1.5, -0.4],
}


def _fir_record(rng, n: int, noise: float = 0.0):
    u = rng.standard_normal((n, 2))
    u[:, 1] += 0.5 * u[:, 0]  # correlated inputs: only the matrix form separates them
    y = np.zeros((n, 2))
    for (o, s), b in FIR.items():
        y[:, o] += scipy.signal.lfilter(b, [1.0], u[:, s])
    return u, y + noise * rng.standard_normal(y.shape)


def test_h1_matrix_recovers_a_two_input_two_output_fir_system():
    u, y = _fir_record(np.random.default_rng(5), 2**16)
    est = h1_matrix(u, y, dt=1.0, nperseg=512, detrend="none")  # zero-mean inputs
    for (o, s), b in FIR.items():
        _, h = scipy.signal.freqz(b, [1.0], worN=est.f_hz, fs=1.0)
        # no noise, only leakage: a response of 4 taps seen through 512-sample Hann segments
        # is biased by about taps / nperseg of |H| <= 1.8 at most (1e-2); 2e-3 is observed
        np.testing.assert_allclose(est.response[:, o, s], h, atol=5e-3)
    assert np.min(est.coherence) > 0.999  # the inputs explain every output


def test_h1_matrix_coherence_is_the_explained_share_of_output_power():
    u, y = _fir_record(np.random.default_rng(6), 2**17, noise=1.0)
    est = h1_matrix(u, y, dt=1.0, nperseg=256)
    for (o, s), b in FIR.items():
        _, h = scipy.signal.freqz(b, [1.0], worN=est.f_hz, fs=1.0)
        # output noise does not bias H1; its scatter over 1023 segments is a few per cent
        assert np.median(np.abs(est.response[:, o, s] - h)) < 0.05
    # the noise-free output's spectrum, from the model, against unit white noise
    s_uu = np.array([[1.0, 0.5], [0.5, 1.25]])
    for o in range(2):
        h = np.stack(
            [scipy.signal.freqz(FIR[o, s], [1.0], worN=est.f_hz, fs=1.0)[1] for s in range(2)],
            axis=1,
        )
        signal = np.einsum("fa,ab,fb->f", h, s_uu, h.conj()).real
        expected = signal / (signal + 1.0)
        assert np.median(np.abs(est.coherence[:, o] - expected)) < 0.02


def test_h1_matrix_with_one_input_is_h1_estimate():
    from cvib.analysis import h1_estimate

    rng = np.random.default_rng(7)
    u = rng.standard_normal(6000)
    y = scipy.signal.lfilter([0.3, 0.2], [1.0, -0.9], u) + 0.1 * rng.standard_normal(6000)
    est = h1_matrix(u, y, dt=0.01, nperseg=512)
    ref = h1_estimate(u, y, dt=0.01, nperseg=512)
    np.testing.assert_allclose(est.f_hz, ref.f_hz, rtol=1e-15)
    np.testing.assert_allclose(est.response[:, 0, 0], ref.response, rtol=1e-12)
    np.testing.assert_allclose(est.coherence[:, 0], ref.coherence, rtol=1e-12)


def test_h1_matrix_warns_when_the_inputs_are_nearly_dependent():
    rng = np.random.default_rng(8)
    u = rng.standard_normal((4096, 1)) @ [[1.0, 1.0]] + [0.0, 1e-6] * rng.standard_normal(
        (4096, 2)
    )
    with pytest.warns(UserWarning, match="ill-conditioned"):
        h1_matrix(u, u[:, :1], dt=1.0)


# ---------------------------------------------------------------------------------------
# Errors name the argument
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"u": np.zeros((64, 2, 2))}, ValueError, "^u must have"),
        ({"u": np.zeros(4)}, ValueError, "^u must have at least 8 samples"),
        ({"u": np.zeros((64, 0))}, ValueError, "^u must have at least one channel"),
        ({"y": np.zeros(50)}, ValueError, "same length"),
        ({"y": [np.nan] * 64}, ValueError, "^y must be finite"),
        ({"y": "abc"}, TypeError, "^y must be array-like"),
        ({"dt": 0.0}, ValueError, "^dt must be > 0"),
        ({"nperseg": 1000}, ValueError, "^nperseg must be <="),
        ({"nperseg": 4}, ValueError, "^nperseg must be >= 8"),
        ({"nperseg": 16.0}, TypeError, "^nperseg must be an integer"),
        ({"overlap": 1.0}, ValueError, "^overlap must lie"),
        ({"overlap": 0.97, "nperseg": 8}, ValueError, "^overlap 0.97 shares all"),
        ({"overlap": "half"}, TypeError, "^overlap must be a real number"),
        ({"detrend": "quadratic"}, ValueError, "^detrend must be one of"),
        ({"window": "no-such-window"}, ValueError, "^window 'no-such-window'"),
        ({"window": 3}, TypeError, "^window must be"),
        ({"window": np.ones(7), "nperseg": 8}, ValueError, "^window must hold nperseg = 8"),
    ],
)
def test_cross_spectra_errors_name_the_argument(kwargs, error, match):
    rng = np.random.default_rng(0)
    args = {"u": rng.standard_normal(64), "y": rng.standard_normal(64), "dt": 0.1}
    args.update(kwargs)
    with pytest.raises(error, match=match):
        cross_spectra(**args)


def test_h1_matrix_errors_name_u():
    rng = np.random.default_rng(9)
    u = rng.standard_normal((64, 3))
    with pytest.raises(ValueError, match=r"^u has 3 inputs but only 1 segment"):
        h1_matrix(u, u[:, :1], dt=1.0, nperseg=64)
    dependent = np.column_stack([u[:, 0], 2.0 * u[:, 0]])
    with pytest.raises(ValueError, match=r"^u has no power in some direction"):
        h1_matrix(dependent, u[:, :1], dt=1.0, nperseg=16)
    with pytest.raises(TypeError, match=r"^n_samples must be an integer"):
        default_nperseg(100.0)


# ---------------------------------------------------------------------------------------
# The resonance search against the formulas it replaces
# ---------------------------------------------------------------------------------------
def _old_records_resonances(u, y, dt):
    """records._resonances before cvib._spectra (a copy, to compare the bins)."""
    n = u.shape[0]
    nperseg = min(n, max(64, 2 ** int(np.log2(n / 8))))
    kw = {"fs": 1.0 / dt, "nperseg": nperseg}
    f, s_uu = scipy.signal.welch(u, axis=0, **kw)
    _, s_yy = scipy.signal.welch(y, axis=0, **kw)
    gain = np.zeros(len(f))
    coherence = np.zeros(len(f))
    for s in range(u.shape[1]):
        if np.ptp(u[:, s]) == 0:
            continue
        for o in range(y.shape[1]):
            _, s_uy = scipy.signal.csd(u[:, s], y[:, o], **kw)
            with np.errstate(divide="ignore", invalid="ignore"):
                gain += np.where(s_uu[:, s] > 0, np.abs(s_uy / s_uu[:, s]) ** 2, 0.0)
                pair = np.abs(s_uy) ** 2 / (s_uu[:, s] * s_yy[:, o])
            coherence = np.maximum(coherence, np.nan_to_num(pair))
    power = s_uu.sum(axis=1)
    if not power.max() > 0 or not gain.max() > 0:
        return []
    band = (power >= power.max() * 10 ** (-INPUT_BAND_DB / 10)) & (f > 0) & (gain > 0)
    db = 10 * np.log10(np.maximum(gain, gain.max() * 1e-30))
    db[0] = db[1]
    peaks, _ = scipy.signal.find_peaks(db, prominence=RESONANCE_PROMINENCE_DB)
    near = np.maximum(coherence, np.maximum(np.roll(coherence, 1), np.roll(coherence, -1)))
    return [float(f[p]) for p in peaks if band[p] and near[p] >= RESONANCE_COHERENCE]


def _old_slowest_resonance(u2, y2, dt):
    """subspace.slowest_resonance before cvib._spectra (a copy)."""
    n_samples = len(u2)
    nperseg = min(n_samples, max(64, 2 ** int(np.log2(n_samples / 8))))
    kw = {"fs": 1.0 / dt, "nperseg": nperseg}
    f, s_uu = scipy.signal.welch(u2, axis=0, **kw)
    _, s_uy = scipy.signal.csd(u2.T[:, None, :], y2.T[None, :, :], **kw)
    s_in = s_uu.T[:, None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        gain = np.where(s_in > 0, np.abs(s_uy / s_in) ** 2, 0.0).sum(axis=(0, 1))
    power = s_uu.sum(axis=1)
    band = power >= power.max() * 10 ** (-INPUT_BAND_DB / 10) if power.max() > 0 else power > 0
    band &= (f > 0) & (gain > 0)
    if not np.any(band):
        return None
    db = 10 * np.log10(np.maximum(gain, np.max(gain) * 1e-30))
    db[0] = db[1]
    peaks, _ = scipy.signal.find_peaks(db, prominence=RESONANCE_PROMINENCE_DB)
    peaks = peaks[band[peaks]]
    return float(f[peaks[0]]) if peaks.size else None


RECORDS = [  # seed, samples, fs (Hz), output noise (share of the output's std), inputs
    (11, 20000, 1000.0, 0.05, 1),
    (12, 3000, 500.0, 0.5, 2),
    (13, 700, 1.0, 0.3, 1),
    (14, 100000, 1000.0, 1.0, 2),
]


@pytest.mark.parametrize(("seed", "n", "fs", "noise", "m"), RECORDS)
def test_resonances_are_the_same_bins_as_before(seed, n, fs, noise, m):
    u, y = _beam_record(seed, n, fs, noise, m)
    dt = 1.0 / fs
    new = Record.from_arrays(u, y, dt=dt).resonances_hz()
    old = _old_records_resonances(u, y, dt)
    # both are bin frequencies k / (nperseg dt): the same bins, so the same floats
    assert new == old
    assert new  # the records show their modes: the comparison is not between empty lists
    slowest = resonance_peaks_hz(u, y, dt=dt)
    assert (slowest[0] if slowest else None) == _old_slowest_resonance(u, y, dt)


def test_resonance_search_leaves_constant_inputs_out():
    u, y = _beam_record(15, 8000, 1000.0, 0.05)
    with_dead = np.column_stack([u, np.full(len(u), 0.1)])  # rounding residue once detrended
    assert resonance_peaks_hz(with_dead, y, dt=0.001) == resonance_peaks_hz(u, y, dt=0.001)
    coherent = resonance_peaks_hz(with_dead, y, dt=0.001, min_coherence=RESONANCE_COHERENCE)
    assert coherent == _old_records_resonances(with_dead, y, 0.001)
    assert coherent == Record.from_arrays(u, y, dt=0.001).resonances_hz()


def test_resonance_search_needs_64_samples_and_coherence():
    u, y = _beam_record(16, 4000, 1000.0, 0.05)
    assert resonance_peaks_hz(u[:63], y[:63], dt=0.001) == []
    assert resonance_peaks_hz(u[:64], y[:64], dt=0.001) == _old_records_resonances(
        u[:64], y[:64], 0.001
    )
    u, y = _beam_record(16, 4000, 1000.0, 1.0)  # noise as strong as the response
    coherent = resonance_peaks_hz(u, y, dt=0.001, min_coherence=RESONANCE_COHERENCE)
    assert coherent == _old_records_resonances(u, y, 0.001)
    every = resonance_peaks_hz(u, y, dt=0.001)
    assert set(coherent) < set(every)  # the coherence test removes the noise's peaks
    assert resonance_peaks_hz(u, y, dt=0.001, min_coherence=1.0 + 1e-9) == []


def test_constants_are_defined_once():
    import cvib.records

    for name in ("RESONANCE_PROMINENCE_DB", "INPUT_BAND_DB", "RESONANCE_COHERENCE"):
        assert getattr(cvib.records, name) is getattr(_spectra, name)
