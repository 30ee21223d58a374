"""cvib.book.paper holds what the article prints, and nothing else."""

import control
import numpy as np
import pytest

import cvib
import cvib.book
from cvib.book import paper


def test_published_model_shape_and_sample_time():
    m = paper.published_model(0.005)
    assert isinstance(m, control.StateSpace)
    assert m.dt == 0.005
    assert (m.nstates, m.ninputs, m.noutputs) == (4, 1, 1)


@pytest.mark.parametrize(
    ("key", "index", "value"),
    [
        ("A", (0, 0), 0.4933),
        ("A", (0, 1), -0.8513),
        ("A", (1, 0), 0.8514),
        ("A", (2, 3), 0.3508),
        ("A", (3, 3), 0.8603),
        ("B", (0, 0), -0.0061),
        ("B", (2, 0), -0.0288),
        ("B", (3, 0), 0.0157),
        ("C", (0, 0), 313.457),
        ("C", (0, 1), -221.691),
        ("C", (0, 2), -53.6114),
        ("C", (0, 3), -4.8011),
        ("D", (0, 0), 0.0),
    ],
)
def test_published_matrix_entries(key, index, value):
    assert paper.published_matrices()[key][index] == value


def test_published_matrix_shapes_and_traces():
    m = paper.published_matrices()
    assert m["A"].shape == (4, 4) and m["B"].shape == (4, 1)
    assert m["C"].shape == (1, 4) and m["D"].shape == (1, 1)
    # Sums of the printed entries, as a guard against a typo anywhere in the file.
    assert np.trace(m["A"]) == pytest.approx(0.4933 + 0.5098 + 0.3828 + 0.8603)
    assert m["A"].sum() == pytest.approx(2.6675)
    assert m["B"].sum() == pytest.approx(-0.0226)


def test_table2_has_the_nine_rows():
    t = paper.table2()
    assert len(t) == 9
    assert list(t["fs_hz"]) == [1000, 500, 200, 1000, 500, 200, 1000, 1000, 1000]
    assert list(t["rmse"]) == [
        33.6493,
        6.2939,
        2.9043,
        29.2545,
        15.7613,
        2.6542,
        14.2563,
        30.4611,
        26.1471,
    ]
    assert list(t["signal"].unique()) == ["white Gaussian noise", "PRBS", "chirp"]
    chirps = t[t["signal"] == "chirp"]
    assert list(chirps["f1_hz"]) == [100, 200, 300]
    assert chirps["f0_hz"].eq(0).all()
    assert t.loc[t["signal"] != "chirp", "f0_hz"].isna().all()


def test_table1_piezo_constants():
    t = paper.table1().set_index("symbol")
    assert len(t) == 9
    assert t.loc["C11", "value"] == 12.6e10
    assert t.loc["C44", "value"] == 3.53e10
    assert t.loc["e31", "value"] == -6.5
    assert t.loc["e33", "value"] == 23.3
    assert t.loc["eps11", "value"] == 1.51e-8
    assert t.loc["e15", "unit"] == "C/m^2"


def test_geometry_as_stated():
    g = paper.geometry()
    assert g["beam"]["length_total"]["value"] == 250.0
    assert g["beam"]["clamped_length"]["value"] == 30.0
    assert g["beam"]["thickness"]["value"] == 2.0
    assert g["beam"]["width"]["value"] == 25.0
    assert g["sensor"]["distance_from_tip"]["value"] == 10.0
    assert g["amplifier_gain"]["value"] == 30.0
    assert g["moving_average_length"]["value"] == 265
    assert g["patch_dimensions"]["value"] is None  # the paper does not give it


def test_claims_and_units():
    c, u = paper.claims(), paper.claim_units()
    assert c["first_natural_frequency"] == 32.8 and u["first_natural_frequency"] == "Hz"
    assert c["second_natural_frequency"] == 195.0
    assert c["suppression_band_edge"] == 38.7
    assert c["disturbance_35hz_open_loop_amplitude"] == 20.0
    assert c["disturbance_35hz_closed_loop_amplitude"] == 1.0
    assert c["suppression_percentage_35hz"] == 95.0
    assert c["disturbance_50hz_closed_loop_amplitude"] == 40.0
    assert [c[f"fig9_max_difference_{k}"] for k in ("white_noise", "prbs", "chirp_0_100")] == [
        4.86,
        4.92,
        19.1,
    ]
    assert u["fig9_max_difference_prbs"] == "mm"
    assert c["moving_average_length"] == 265 and c["amplifier_gain"] == 30.0


@pytest.mark.parametrize("dt", [0, -0.001, float("nan"), float("inf")])
def test_published_model_rejects_bad_dt(dt):
    with pytest.raises(ValueError, match=r"^dt must be (> 0|finite), got"):
        paper.published_model(dt)


def test_published_model_rejects_non_number():
    with pytest.raises(TypeError, match=r"^dt must be a real number, got str"):
        paper.published_model("0.005")


# ---------------------------------------------------------------------------------------
# One source for the paper's numbers: the beam's and the rig's constants agree with it.
# ---------------------------------------------------------------------------------------

MM = 1e-3  # m per mm


def test_beam_geometry_defaults_are_the_papers():
    from cvib.sim.beam import CantileverBeam

    g, beam = paper.geometry(), CantileverBeam()
    for name in ("length_total", "clamped_length", "thickness", "width"):
        assert g["beam"][name]["unit"] == "mm"
        assert getattr(beam, name) == pytest.approx(g["beam"][name]["value"] * MM, rel=1e-15)
    assert g["sensor"]["distance_from_tip"]["unit"] == "mm"
    assert beam.sensor_from_tip == pytest.approx(
        g["sensor"]["distance_from_tip"]["value"] * MM, rel=1e-15
    )
    assert beam.free_length == pytest.approx(0.220, rel=1e-15)  # 250 − 30 mm vibrate


def test_beam_table1_is_the_papers_table1():
    from cvib.sim.beam import TABLE1, PiezoPatch

    t = paper.table1()
    assert TABLE1 == {str(s).lower(): float(v) for s, v in zip(t.symbol, t.value, strict=True)}
    patch = PiezoPatch(position=0.005)
    for symbol, value in TABLE1.items():
        assert getattr(patch, symbol) == value  # the patch's defaults are Table 1's
    units = dict(zip(t.symbol.str.lower(), t.unit, strict=True))
    assert units["c11"] == "N/m^2" and units["e31"] == "C/m^2" and units["eps11"] == "C/(V m)"


def test_rig_constants_are_the_papers():
    from cvib.sim import rig

    g, c = paper.geometry(), paper.claims()
    assert rig.AMPLIFIER_GAIN == g["amplifier_gain"]["value"] == c["amplifier_gain"]
    assert rig.MOVING_AVERAGE == g["moving_average_length"]["value"]
    assert rig.MOVING_AVERAGE == c["moving_average_length"]
    assert isinstance(rig.MOVING_AVERAGE, int) and isinstance(rig.AMPLIFIER_GAIN, float)
    assert paper.claim_units()["amplifier_gain"] == "V/V"
    # the defaults of the rig that takes them
    bench = rig.Rig(1000.0)
    assert bench.amplifier_gain == c["amplifier_gain"]
    assert bench.moving_average == c["moving_average_length"]
    rec = bench.run(np.zeros(50), rng=0)
    assert rec.settings["amplifier_gain"] == c["amplifier_gain"]
    assert rec.settings["moving_average"] == c["moving_average_length"]


def test_protocol_first_mode_is_the_papers():
    from cvib.book import protocol

    assert protocol.first_mode_hz() == paper.claims()["first_natural_frequency"]


def test_package_exports_paper():
    assert cvib.book.paper is paper
    assert paper.DOI in paper.CITATION
