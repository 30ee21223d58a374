"""The mystery rig (cvib.sim.mystery): seeds reproduce, seeds differ, every draw is in range,
and the truth it reports is the truth of the rig it builds."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from cvib.analysis import frequency_response
from cvib.sim import mystery
from cvib.sim.mystery import RANGES, mystery_rig, mystery_truth
from cvib.sim.rig import VOLTAGE_LIMIT_V

SEEDS = range(40)


def test_the_same_seed_gives_the_same_rig_and_truth():
    a, b = mystery_rig(11), mystery_rig(11)
    assert a.rig == b.rig  # every setting of the frozen Rig, the beam's dimensions included
    assert np.array_equal(a.disturbance(500), b.disturbance(500))
    assert mystery_truth(11) == mystery_truth(11)
    # and the same record from the same experiment seed
    u = np.sin(np.arange(400) / 7.0)
    assert np.array_equal(a.rig.run(u, rng=3).y, b.rig.run(u, rng=3).y)


def test_different_seeds_give_different_rigs():
    truths = [mystery_truth(s) for s in SEEDS]
    for name in RANGES:
        values = {t.drawn[name] for t in truths}
        assert len(values) == len(truths), name  # no two seeds draw the same value
    f1 = [t.natural_frequencies_hz[0] for t in truths]
    assert len(set(np.round(f1, 6))) == len(truths)


@pytest.mark.parametrize("seed", SEEDS)
def test_every_draw_lies_in_its_range(seed):
    truth = mystery_truth(seed)
    assert list(truth.drawn) == list(RANGES)  # drawn in the stated order, nothing else
    for name, r in RANGES.items():
        assert r.low <= truth.drawn[name] <= r.high, (name, truth.drawn[name])
    table = truth.table()
    assert ((table.low <= table.value) & (table.value <= table.high)).all()


def test_the_draws_fill_their_ranges():
    # uniform draws: over 200 seeds each range is reached to within 5 % of its width at
    # both ends (a draw confined to part of its range, or a wrong range, fails); the chance
    # that 200 uniform draws all miss one end's 5 % is 0.95**200 < 4e-5 per end
    truths = [mystery_truth(s) for s in range(200)]
    for name, r in RANGES.items():
        v = np.array([t.drawn[name] for t in truths])
        width = r.high - r.low
        assert v.min() < r.low + 0.05 * width and v.max() > r.high - 0.05 * width, name


def test_the_truth_is_the_rig_it_describes():
    seed = 4
    bench, truth = mystery_rig(seed), mystery_truth(seed)
    beam = bench.rig.beam
    d = truth.drawn
    assert beam.length_total == d["length_total"] and beam.thickness == d["thickness"]
    assert beam.width == d["width"] and beam.clamped_length == mystery.CLAMPED_LENGTH
    assert beam.exciter.position == d["exciter_position"]
    assert math.isclose(beam.control.position, beam.exciter.end + d["control_gap"], rel_tol=1e-15)
    assert beam.damping_ratios == (d["damping_1"], d["damping_2"]) == truth.damping_ratios
    assert bench.rig.noise_std_um == d["noise_std_um"] == truth.noise_std_um
    assert bench.rig.voltage_limit_v == VOLTAGE_LIMIT_V == truth.voltage_limit_v
    assert np.allclose(beam.natural_frequencies(2), truth.natural_frequencies_hz, rtol=1e-12)
    f1 = truth.natural_frequencies_hz[0]
    assert math.isclose(truth.disturbance_hz, d["disturbance_ratio"] * f1, rel_tol=1e-12)
    # the open-loop amplitude at the sensor: the steady state of the exact sampled chain,
    # read off a noise-free run (20 s: the transient of a 0.5-2 % mode has died out)
    n = int(20 * bench.rig.fs)
    quiet = dataclasses.replace(bench.rig, noise_std_um=0.0)
    y = quiet.simulate(bench.disturbance(n))[n // 2 :]
    # a sinusoid's amplitude from its RMS; rtol 1e-3: the last 10 s are ~300 periods, the
    # decayed transient and the partial period bias the RMS by far less
    assert math.isclose(math.sqrt(2) * y.std(), truth.disturbance_amplitude_um, rel_tol=1e-3)
    exciter = abs(complex(frequency_response(bench.rig.plant()[0, 0], [truth.disturbance_hz])[0]))
    assert math.isclose(truth.disturbance_command_v * exciter, d["disturbance_amplitude_um"])
    # the delivered noise is the per-sample noise over the square root of the average's length
    assert math.isclose(truth.noise_std_delivered_um, truth.noise_std_um / math.sqrt(265))


@pytest.mark.parametrize("seed", range(0, 40, 3))
def test_the_physics_stays_sensible(seed):
    truth = mystery_truth(seed)
    f1, f2 = truth.natural_frequencies_hz
    # the module's stated bands for the frequencies, and both modes below Nyquist at 500 Hz
    assert 25.0 < f1 < 39.0 and 160.0 < f2 < 240.0 < truth.fs / 2 + 10
    assert 1.05 * f1 <= truth.disturbance_hz <= 1.6 * f1
    # the disturbance's command stays within the DAQ's ±10 V
    assert 0.0 < truth.disturbance_command_v < 10.0


def test_within_compares_relative_to_the_truth():
    truth = mystery_truth(0)
    f1 = truth.natural_frequencies_hz[0]
    assert truth.within("f1", f1 * 1.019, rtol=0.02)
    assert not truth.within("f1", f1 * 1.021, rtol=0.02)
    assert truth.within("disturbance_hz", truth.disturbance_hz, rtol=1e-12)
    with pytest.raises(ValueError, match="name must be one of"):
        truth.within("f3", 1.0, rtol=0.1)
    with pytest.raises(ValueError, match="rtol"):
        truth.within("f1", f1, rtol=0.0)


def test_the_disturbance_is_a_sinusoid_at_the_hidden_frequency():
    bench, truth = mystery_rig(9), mystery_truth(9)
    d = bench.disturbance(5000)
    spectrum = np.abs(np.fft.rfft(d * np.hanning(d.size), n=2**18))
    f = np.fft.rfftfreq(2**18, 1 / bench.rig.fs)
    assert abs(f[np.argmax(spectrum)] - truth.disturbance_hz) < 0.01  # a 0.002 Hz bin
    assert math.isclose(np.abs(d).max(), truth.disturbance_command_v, rel_tol=1e-3)
    assert "_disturbance" not in repr(bench)  # the answer is not printed with the rig


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match="seed must be >= 0"):
        mystery_rig(-1)
    with pytest.raises(TypeError, match="seed must be an integer"):
        mystery_truth(1.5)
    with pytest.raises(ValueError, match="fs must be above twice the disturbance"):
        mystery_rig(0, fs=60.0)
    with pytest.raises(ValueError, match="n_modes"):
        mystery_rig(0, n_modes=0)
    with pytest.raises(ValueError, match="n_samples"):
        mystery_rig(0).disturbance(0)
