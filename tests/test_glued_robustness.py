"""No page prints |S|, a margin, a band or a suppression of a loop that does not settle.

cvib's loop functions return NaN for such a loop (:mod:`cvib.loop`); these tests read the
outputs stored in the executed notebooks (what the book renders) and check that

- no glued value and no printed output shows a NaN as if it were a number (a NaN that reaches
  a page is an unstable loop's figure printed by ``f"{x:.2f}"``: the page must say
  "unstable" instead);
- every glued robustness figure of a loop other than a design on its own model comes with
  that loop's glued closed-loop radius, and is a number only if the radius is below 1.

The detectors are tested on synthetic notebooks first, so that the checks can fail.
"""

from __future__ import annotations

import ast
import math
import re
from pathlib import Path

import nbformat
import numpy as np
import pytest

BOOK = Path(__file__).resolve().parents[1] / "book"
NOTEBOOKS = sorted(BOOK.glob("*.ipynb"))
GLUE_TEXT = "application/papermill.record/text/plain"

#: Glued robustness figures of loops that are not a design on its own model (the true
#: beam, a delayed loop), each with the glued name of that loop's closed-loop radius.
#: A page that glues one of these figures must glue the radius too; a figure glued as a
#: number needs a radius below 1.
LOOP_FIGURES: dict[str, dict[str, str]] = {
    "04b_closed_loop": {
        "pct35_true": "rho_true",
        "amp35_true": "rho_true",
        "amp50_true": "rho_true",
        "edge_true": "rho_true",
    },
    "06_disturbance_model": {
        name: "dm_true_rho"
        for name in (
            "dm_true_pct35",
            "dm_true_peak",
            "dm_true_gm",
            "dm_true_sgr_lo",
            "dm_true_sgr_hi",
            "dm_true_alpha",
            "dm_true_dpm",
        )
    },
    # the own-structure chapter's controller with one sample of computation delay
    "05b_own_structure": {"late_speak": "late_rho"},
    # the walkthrough's designs on the rig's true beam (one sample of delay)
    "rig5_design_for_the_disturbance": {
        "r5_real_s35_rec": "r5_rho_rec",
        "r5_nolimit_k": "r5_rho_nolimit",
        "r5_nolimit_k0": "r5_rho_nolimit",
        "r5_z1_first": "r5_rho_first",
        "r5_z2_first": "r5_rho_first",
        "r5_z1_second": "r5_rho_second",
        "r5_z2_second": "r5_rho_second",
    },
}

#: A NaN printed where a number belongs: "nan", "-nan", "NaN" as a word (pandas' HTML too).
_NAN = re.compile(r"(?<![\w.])[-−+]?nan(?![\w])", re.IGNORECASE)


def glued(nb) -> dict[str, str]:
    """Name -> text of every value glued with ``myst_nb.glue`` (figures left out)."""
    out = {}
    for cell in nb.cells:
        for o in cell.get("outputs", []) if cell.cell_type == "code" else []:
            name = o.get("metadata", {}).get("scrapbook", {}).get("name")
            data = o.get("data", {})
            if name and GLUE_TEXT in data and not any("image" in k for k in data):
                text = data[GLUE_TEXT]
                try:
                    value = ast.literal_eval(text)
                except (ValueError, SyntaxError):
                    value = text
                out[name] = str(value)
    return out


def printed(nb) -> list[str]:
    """Every line the stored outputs print (streams, text, HTML, markdown; not the glue)."""
    lines = []
    for cell in nb.cells:
        for o in cell.get("outputs", []) if cell.cell_type == "code" else []:
            if "scrapbook" in o.get("metadata", {}):
                continue  # a glued value: see glued()
            if o.output_type == "stream":
                lines += o.text.splitlines()
            for mime, v in o.get("data", {}).items():
                if mime.startswith("text/"):
                    lines += str(v).splitlines()
    return lines


def nan_numbers(nb) -> list[str]:
    """Glued values and printed lines that show a NaN as a number."""
    bad = [f"glue {k} = {v!r}" for k, v in glued(nb).items() if _NAN.search(v)]
    return bad + [line.strip()[:160] for line in printed(nb) if _NAN.search(line)]


def _number(text: str) -> float | None:
    try:
        return float(text.replace("−", "-"))
    except ValueError:
        return None


def unflagged(nb, figures: dict[str, str]) -> list[str]:
    """Loop figures glued without their loop's radius, or as numbers of an unstable loop."""
    values = glued(nb)
    bad = []
    for figure, radius in figures.items():
        if figure not in values:
            continue  # no such figure on the page: nothing to flag
        if radius not in values or _number(values[radius]) is None:
            bad.append(f"{figure} = {values[figure]!r} without its loop's radius {radius!r}")
            continue
        x = _number(values[figure])
        if x is not None and math.isfinite(x) and _number(values[radius]) >= 1.0:
            bad.append(f"{figure} = {values[figure]!r} of an unstable loop ({radius} ≥ 1)")
    return bad


def _notebook(glues: dict[str, str], prints: str = "") -> nbformat.NotebookNode:
    outputs = [
        nbformat.v4.new_output(
            "display_data",
            data={GLUE_TEXT: repr(v)},
            metadata={"scrapbook": {"name": k, "mime_prefix": "application/papermill.record/"}},
        )
        for k, v in glues.items()
    ]
    if prints:
        outputs.append(nbformat.v4.new_output("stream", name="stdout", text=prints))
    nb = nbformat.v4.new_notebook()
    nb.cells.append(nbformat.v4.new_code_cell("", outputs=outputs))
    return nb


# ----------------------------------------------------------- the detectors can fail
def test_the_detectors_flag_synthetic_bad_pages():
    assert nan_numbers(_notebook({"peak": "nan"})) == ["glue peak = 'nan'"]
    assert nan_numbers(_notebook({}, "peak |S| nan at 3 Hz\n")) == ["peak |S| nan at 3 Hz"]
    assert nan_numbers(_notebook({"t": "NaN"}, "<td>NaN</td>\n")) == [
        "glue t = 'NaN'",
        "<td>NaN</td>",
    ]
    # words that contain the letters are not numbers
    assert nan_numbers(_notebook({"who": "Nankai", "u": "nano"}, "finance\n")) == []
    assert nan_numbers(_notebook({"peak": "2.26", "d": "—"})) == []
    figures = {"late_speak": "late_rho"}
    assert unflagged(_notebook({"late_speak": "2.26"}), figures) == [
        "late_speak = '2.26' without its loop's radius 'late_rho'"
    ]
    assert unflagged(_notebook({"late_speak": "2.26", "late_rho": "1.0078"}), figures) == [
        "late_speak = '2.26' of an unstable loop (late_rho ≥ 1)"
    ]
    assert unflagged(_notebook({"late_speak": "2.26", "late_rho": "0.9954"}), figures) == []
    assert unflagged(_notebook({"late_speak": "—", "late_rho": "1.0078"}), figures) == []
    assert unflagged(_notebook({"late_rho": "1.0078"}), figures) == []


def test_every_registered_notebook_exists():
    names = {p.stem for p in NOTEBOOKS}
    assert set(LOOP_FIGURES) <= names


# ----------------------------------------------------------- the book's stored outputs
@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_no_page_prints_a_nan_as_a_number(path):
    bad = nan_numbers(nbformat.read(path, 4))
    assert not bad, (
        f"{path.name} shows NaN figures (a loop that does not settle?): {bad[:5]}; "
        "say the loop is unstable (its closed-loop radius) instead of printing its figures"
    )


@pytest.mark.parametrize("stem", sorted(LOOP_FIGURES))
def test_glued_robustness_figures_come_with_their_loops_stability(stem):
    bad = unflagged(nbformat.read(BOOK / f"{stem}.ipynb", 4), LOOP_FIGURES[stem])
    assert not bad, (
        f"{stem}: {bad}; glue the loop's closed-loop radius, and for a radius >= 1 no "
        "|S|, margin, band or suppression (cvib.loop gives NaN there)"
    )


# ----------------------------------------------------------- the NaN rule behind them
def test_the_book_figure_of_a_diverging_run_has_no_steady_amplitude():
    import matplotlib

    matplotlib.use("Agg")
    import control
    import matplotlib.pyplot as plt

    import cvib
    import cvib.book
    from cvib import loop, lqg
    from cvib.book import plots

    m = cvib.book.paper.published_model(0.005)
    d = lqg.design(m, *lqg.output_weighting(m, 0.1, 1e8), estimator="predictor")
    twice = control.ss(m.A, 2 * m.B, m.C, 2 * m.D, 0.005)
    run = loop.suppression(d, 35.0, 20.0, plant=twice, disturbance="input")
    assert not run.stable and np.isnan(run.percent)
    fig = plots.disturbance_response(run)
    labels = [line.get_label() for line in fig.axes[0].lines]
    assert f"closed loop (LQG), unstable: radius {run.spectral_radius:.5g}" in labels
    # the open loop's ±amplitude only: no level drawn for the diverging closed loop
    levels = {round(abs(line.get_ydata()[0]), 9) for line in fig.axes[0].lines[2:]}
    assert levels == {round(run.open_amplitude, 9)}
    plt.close(fig)
