"""cvib.book.diagrams: the drawings say what their arguments say."""

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import pytest

from cvib.book import diagrams
from cvib.sim import rig


def _texts(fig):
    return " | ".join(t.get_text() for t in fig.axes[0].texts)


def test_implemented_loop_writes_its_settings():
    fig = diagrams.implemented_loop(
        fs_hz=500.0,
        anti_alias_hz=120.0,
        anti_alias_order=4,
        delay_samples=2,
        voltage_limit_v=150.0,
    )
    text = _texts(fig)
    plt.close(fig)
    assert "500 Hz" in text and "120 Hz" in text and "Butterworth 4" in text
    assert "z^{-2}" in text and "4 ms" in text  # two samples at 500 Hz
    assert "±150 V" in text and f"×{rig.AMPLIFIER_GAIN:g}" in text


def test_implemented_loop_without_filter_delay_or_limit():
    fig = diagrams.implemented_loop(anti_alias_hz=None, delay_samples=0, voltage_limit_v=None)
    text = _texts(fig)
    plt.close(fig)
    assert "no anti-alias" in text and "no delay" in text and "no limit" in text
    assert "Butterworth" not in text and "z^{" not in text


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"fs_hz": 0.0}, "fs_hz"),
        ({"anti_alias_hz": -5.0}, "anti_alias_hz"),
        ({"delay_samples": -1}, "delay_samples"),
    ],
)
def test_implemented_loop_rejects_bad_input(kwargs, name):
    with pytest.raises(ValueError, match=name):
        diagrams.implemented_loop(**kwargs)
