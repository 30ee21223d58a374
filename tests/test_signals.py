"""cvib.signals: lengths, levels, spectra and instantaneous frequency against closed forms."""

import numpy as np
import pytest
import scipy.signal

from cvib import signals


@pytest.mark.parametrize("func", ["white_noise", "prbs", "chirp", "sine"])
def test_length_is_round_duration_times_fs(func):
    kwargs = {"chirp": {"f0_hz": 0.0, "f1_hz": 10.0}, "sine": {"frequency_hz": 5.0}}.get(func, {})
    x = getattr(signals, func)(1.2345, 1000.0, **kwargs)
    assert x.shape == (1234,)
    assert x.dtype == float


def test_time_vector():
    np.testing.assert_array_equal(signals.time_vector(5, 4.0), [0.0, 0.25, 0.5, 0.75, 1.0])


def test_white_noise_is_seeded_and_has_its_std():
    a = signals.white_noise(100.0, 1000.0, std=0.3, rng=5)
    b = signals.white_noise(100.0, 1000.0, std=0.3, rng=np.random.default_rng(5))
    np.testing.assert_array_equal(a, b)
    assert abs(a.std() - 0.3) < 0.3 * 0.01  # 1e5 samples: std error ≈ 0.2 %
    assert abs(a.mean()) < 0.3 * 0.02


@pytest.mark.parametrize("func", ["white_noise", "prbs"])
def test_seeds_go_through_one_checker(func):
    # the same int seed and the Generator it makes give the same sequence
    make = getattr(signals, func)
    np.testing.assert_array_equal(
        make(0.5, 1000.0, rng=7), make(0.5, 1000.0, rng=np.random.default_rng(7))
    )
    with pytest.raises(TypeError, match=r"^rng must be a numpy\.random\.Generator or an int seed"):
        make(0.5, 1000.0, rng=1.5)
    with pytest.raises(ValueError, match=r"^rng must be a non-negative int seed, got -1"):
        make(0.5, 1000.0, rng=-1)


def _windows(p, width):
    """The distinct runs of ``width`` consecutive chips in ``p``."""
    return {tuple(p[k : k + width]) for k in range(p.size - width + 1)}


def test_prbs_levels_and_default_order_does_not_repeat():
    p = signals.prbs(2.0, 1000.0, amplitude=0.7, rng=3)
    assert set(np.unique(p)) == {-0.7, 0.7}
    # Default order 11 (period 2047 chips covers the 2000 samples): a maximum-length sequence
    # shows each 11-chip state once per period, so within the record no run of 11 repeats
    # and no shift of the record matches itself.
    assert len(_windows(p, 11)) == p.size - 10
    assert not any(np.array_equal(p[lag:], p[:-lag]) for lag in range(1, p.size - 11))
    # The same check does see a repetition: order 10 (period 1023) does repeat in 2000 chips.
    with pytest.warns(UserWarning, match="period 1023 chips"):
        short = signals.prbs(2.0, 1000.0, amplitude=0.7, order=10, rng=3)
    assert np.array_equal(short[1023:], short[: 2000 - 1023])
    assert len(_windows(short, 11)) < short.size - 10


@pytest.mark.parametrize("order", [5, 8, 10])
def test_prbs_one_period_has_a_flat_spectrum(order):
    period = 2**order - 1
    p = signals.prbs(period / 100.0, 100.0, amplitude=2.0, order=order, rng=1)
    assert p.size == period
    mag2 = np.abs(np.fft.fft(p)) ** 2
    # MLS of ±A: |X_0|² = A², |X_k|² = A² (N + 1) for every k ≠ 0
    np.testing.assert_allclose(mag2[0], 4.0, rtol=1e-9)
    np.testing.assert_allclose(mag2[1:], 4.0 * (period + 1), rtol=1e-9)


def test_prbs_clock_period_holds_chips_and_shapes_the_band_by_a_sinc():
    order, hold = 7, 4
    period = 2**order - 1
    fs = 400.0
    p = signals.prbs(hold * period / fs, fs, order=order, clock_period=hold / fs, rng=2)
    chips = p.reshape(period, hold)
    assert np.all(chips == chips[:, :1])  # held for exactly `hold` samples
    mag2 = np.abs(np.fft.fft(p)) ** 2
    k = np.arange(1, hold * period)
    k = k[k % period != 0]  # the zeros of the hold's spectrum
    f = k / (hold * period)  # cycles per sample
    hold_gain = np.abs(np.sin(np.pi * f * hold) / np.sin(np.pi * f)) ** 2
    np.testing.assert_allclose(mag2[k] / hold_gain, period + 1, rtol=1e-8)


@pytest.mark.parametrize("func", ["white_noise", "prbs"])
def test_rng_none_means_fresh_entropy_everywhere(func):
    # order 32 for the PRBS: two fresh phases of a 2**32 - 1 chip sequence coincide with
    # probability 2**-32, so this cannot fail by chance in practice
    make = getattr(signals, func)
    kw = {"order": 32} if func == "prbs" else {}
    assert not np.array_equal(make(0.5, 1000.0, **kw), make(0.5, 1000.0, rng=None, **kw))


def test_prbs_seeds_change_the_phase_and_seed_3_is_the_old_all_ones_state():
    assert not np.array_equal(signals.prbs(0.5, 1000.0, rng=1), signals.prbs(0.5, 1000.0, rng=2))
    # what rng=None gave before it meant fresh entropy: scipy's default all-ones register
    bits, _ = scipy.signal.max_len_seq(3, length=7)
    np.testing.assert_array_equal(signals.prbs(0.007, 1000.0, order=3, rng=3), 2.0 * bits - 1)


def test_prbs_warns_when_it_repeats():
    with pytest.warns(UserWarning, match="repeats"):
        signals.prbs(1.0, 1000.0, order=4)


@pytest.mark.parametrize(("f0", "f1"), [(0.0, 100.0), (0.0, 300.0), (50.0, 10.0)])
def test_chirp_instantaneous_frequency_spans_f0_to_f1(f0, f1):
    fs, T = 5000.0, 4.0
    x = signals.chirp(T, fs, f0_hz=f0, f1_hz=f1, amplitude=1.5)
    assert x[0] == 0.0
    assert np.max(np.abs(x)) <= 1.5
    # upward zero crossings, linearly interpolated: one period between neighbours
    t = signals.time_vector(x.size, fs)
    i = np.flatnonzero((x[:-1] < 0) & (x[1:] >= 0))
    tc = t[i] + (t[i + 1] - t[i]) * (-x[i]) / (x[i + 1] - x[i])
    f_measured = 1.0 / np.diff(tc)
    t_mid = 0.5 * (tc[1:] + tc[:-1])
    expected = f0 + (f1 - f0) * t_mid / T
    np.testing.assert_allclose(f_measured, expected, rtol=1e-3, atol=0.05)
    # the measurements cover the sweep from (near) its start to within two periods of its end
    assert t_mid[0] < 0.3 * T
    assert t_mid[-1] > T - 2.0 / f1


def test_chirp_phase_formula():
    x = signals.chirp(1.0, 1000.0, f0_hz=2.0, f1_hz=12.0)
    t = np.arange(1000) / 1000.0
    np.testing.assert_allclose(x, np.sin(2 * np.pi * (2 * t + 5 * t**2)), atol=1e-12)


def test_sine_values():
    x = signals.sine(1.0, 100.0, frequency_hz=3.0, amplitude=2.0, phase=0.5)
    t = np.arange(100) / 100.0
    np.testing.assert_allclose(x, 2 * np.sin(2 * np.pi * 3 * t + 0.5), atol=1e-12)


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: signals.white_noise(-1.0, 100.0), r"^duration must be > 0, got -1"),
        (lambda: signals.white_noise(1.0, 0.0), r"^fs must be > 0, got 0"),
        (lambda: signals.white_noise(1.0, 100.0, std=-1.0), r"^std must be >= 0, got -1"),
        (lambda: signals.white_noise(1.0, float("nan")), r"^fs must be finite, got nan"),
        (
            lambda: signals.prbs(1.0, 100.0, clock_period=0.001),
            r"^clock_period must be at least one sample \(1 / fs = 0.01 s\), got 0.001 s",
        ),
        (lambda: signals.prbs(1.0, 100.0, order=40), r"^order must be <= 32, got 40"),
        (lambda: signals.prbs(1.0, 100.0, amplitude=0.0), r"^amplitude must be > 0, got 0"),
        (
            lambda: signals.chirp(1.0, 100.0, f0_hz=-1.0, f1_hz=10.0),
            r"^f0_hz must be >= 0, got -1",
        ),
        (
            lambda: signals.chirp(1.0, 100.0, f0_hz=0.0, f1_hz=float("inf")),
            r"^f1_hz must be finite, got inf",
        ),
        (
            lambda: signals.sine(1.0, 100.0, frequency_hz=float("nan")),
            r"^frequency_hz must be finite, got nan",
        ),
        (
            lambda: signals.white_noise(0.001, 100.0),
            r"^duration \* fs must give at least one sample, got duration=0.001 s, fs=100 Hz",
        ),
    ],
)
def test_bad_arguments_name_the_argument(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_aliasing_warnings():
    with pytest.warns(UserWarning, match="Nyquist"):
        signals.chirp(1.0, 100.0, f0_hz=0.0, f1_hz=60.0)
    with pytest.warns(UserWarning, match="Nyquist"):
        signals.sine(1.0, 100.0, frequency_hz=50.0)
