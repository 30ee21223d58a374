"""Tests for cvib.book.report: the verdict rules at and around their thresholds, and tables."""

import math

import numpy as np
import pandas as pd
import pytest

from cvib.book import report


def test_verdict_bands_at_their_edges():
    assert report.verdict(102.0, 100.0, rel_tol=0.02) == "reproduced"
    assert report.verdict(97.9, 100.0, rel_tol=0.02) == "not reproduced"
    assert report.verdict(105.0, 100.0, rel_tol=0.02, partly_tol=0.05) == "partly"
    assert report.verdict(105.1, 100.0, rel_tol=0.02, partly_tol=0.05) == "not reproduced"
    assert report.verdict(-105.0, -100.0, rel_tol=0.06) == "reproduced"


def test_verdict_checks_its_arguments():
    with pytest.raises(ValueError, match="partly_tol"):
        report.verdict(1.0, 1.0, rel_tol=0.1, partly_tol=0.05)
    with pytest.raises(ValueError, match="paper must be non-zero"):
        report.verdict(1.0, 0.0, rel_tol=0.1)
    with pytest.raises(ValueError, match="rel_tol"):
        report.verdict(1.0, 1.0, rel_tol=-0.1)
    with pytest.raises(ValueError, match="ours must be finite"):
        report.verdict(float("nan"), 1.0, rel_tol=0.1)
    with pytest.raises(ValueError, match="expect"):
        report.verdict(1.0, 1.0, rel_tol=0.1, expect="fine")


def test_a_flipped_verdict_raises():
    assert report.verdict(32.79, 32.8, rel_tol=0.01, expect="reproduced") == "reproduced"
    with pytest.raises(report.VerdictChanged, match="the text says 'reproduced'"):
        report.verdict(34.0, 32.8, rel_tol=0.01, expect="reproduced")
    assert issubclass(report.VerdictChanged, AssertionError)


def test_trend_direction_and_size():
    assert report.trend(math.log(2.2), math.log(2.3), rel_tol=0.1) == "reproduced"
    assert report.trend(math.log(1.2), math.log(2.3), rel_tol=0.1) == "partly"
    assert report.trend(math.log(0.8), math.log(2.3), rel_tol=0.1) == "not reproduced"
    assert report.trend(0.0, 1.0, rel_tol=0.1) == "not reproduced"


def test_ranking():
    paper = [14.3, 33.6, 29.3]  # chirp best, then PRBS, then noise
    assert report.ranking([1.0, 3.0, 2.0], paper) == "reproduced"
    assert report.ranking([1.0, 2.0, 3.0], paper) == "partly"
    assert report.ranking([2.0, 3.0, 1.0], paper) == "not reproduced"
    assert report.ranking([0.97, 0.90], [0.9, 0.8], smaller_is_better=False) == "reproduced"
    with pytest.raises(ValueError, match="same length"):
        report.ranking([1.0, 2.0], [1.0, 2.0, 3.0])


def test_claim_and_consistency():
    assert report.claim(True) == "reproduced"
    assert report.claim(np.bool_(False), partly=True) == "partly"
    assert report.claim(False) == "not reproduced"
    with pytest.raises(TypeError, match="holds must be a bool"):
        report.claim(1)
    assert report.consistency(6.6, 32.8, rel_tol=0.05) == "contradiction"
    assert report.consistency(32.9, 32.8, rel_tol=0.05) == "reproduced"


@pytest.mark.parametrize(
    ("value", "text"),
    [
        (1.26e11, "1.26 × 10¹¹"),
        (12345.0, "12300"),
        (9.999e4, "100000"),
        (1e5, "1 × 10⁵"),
        (2.5e-4, "2.5 × 10⁻⁴"),
        (9.9996e10, "1 × 10¹¹"),
        (-3.14159, "−3.14"),
        (0.0, "0"),
        (float("nan"), "—"),
        (None, "—"),
        ("text", "text"),
        (True, "yes"),
    ],
)
def test_fmt(value, text):
    assert report.fmt(value) == text


def test_table_drops_the_index_formats_numbers_and_explains_missing_values():
    frame = pd.DataFrame(
        {"E (Pa)": [1.26e11, np.nan], "source": ["paper", "none"]},
        index=pd.Index(["C11", "C12"], name="symbol"),
    )
    with pytest.raises(ValueError, match="missing="):
        report.table(frame, caption="Table 1.", label="tab-1")
    t = report.table(frame, caption="Table 1.", label="tab-1", missing="not given")
    assert t.header == ("symbol", "E (Pa)", "source")
    assert t.rows == (("C11", "1.26 × 10¹¹", "paper"), ("C12", "—", "none"))
    assert t.align == ("left", "right", "left")
    md = t._repr_markdown_()
    assert md.startswith(":::{table} Table 1.\n:name: tab-1\n")
    assert "| C12 | — | none |" in md
    assert "— = not given" in md
    assert "<caption>Table 1.</caption>" in t._repr_html_()
    assert repr(t) == "<Table tab-1: 2 rows × 3 columns>"


def test_table_formats_and_checks():
    frame = pd.DataFrame({"f (Hz)": [32.789, 205.47], "a|b": [1, 2]})
    t = report.table(frame, caption="c", label="l", formats={"f (Hz)": ".1f"})
    assert [r[0] for r in t.rows] == ["32.8", "205.5"]
    assert "a\\|b" in t.to_markdown()
    with pytest.raises(ValueError, match="not in frame"):
        report.table(frame, caption="c", label="l", formats={"g": ".1f"})
    with pytest.raises(ValueError, match="caption"):
        report.table(frame, caption="two\nlines", label="l")
    with pytest.raises(TypeError, match="DataFrame"):
        report.table([[1]], caption="c", label="l")


def test_consistent_by_construction_at_its_edge():
    assert report.by_construction(1.28, 1.30, rel_tol=0.02) == "consistent by construction"
    assert report.by_construction(1.25, 1.30, rel_tol=0.02) == "not reproduced"
    word = report.by_construction(38.5, 38.7, rel_tol=0.01, expect="consistent by construction")
    assert word == "consistent by construction"
    with pytest.raises(report.VerdictChanged, match="consistent by construction"):
        report.by_construction(40.0, 38.7, rel_tol=0.01, expect="consistent by construction")
    assert "consistent by construction" in report.VERDICTS


def test_feasible_keeps_the_count():
    assert report.feasible(1, 120) == "feasible: 1 of 120 designs"
    assert report.feasible(3, 7, unit="chains", expect="feasible") == "feasible: 3 of 7 chains"
    assert report.feasible(0, 120) == "not reproduced"
    with pytest.raises(report.VerdictChanged, match="0 of 120 designs"):
        report.feasible(0, 120, expect="feasible")
    with pytest.raises(ValueError, match="n_meeting must be at most n_designs"):
        report.feasible(5, 4)
    with pytest.raises(TypeError, match="n_designs must be an integer"):
        report.feasible(1, 4.0)


def test_source_shows_a_helpers_code_folded():
    from cvib.book import protocol

    shown = report.source(protocol.identification_trial)
    page = shown._repr_html_()
    assert page.startswith('<details class="cvib-source">') and page.endswith("</details>")
    assert "protocol.identification_trial" in page and "n4sid" in shown.code
    assert repr(shown).startswith("The code of protocol.identification_trial (what to adapt")
    with pytest.raises(ValueError, match="function must be"):
        report.source("identification_trial")
