"""Every chapter runs without its solutions, and its autograder fails on what is left.

An exercise should be attemptable from what the page shows: its set-up may use what the
chapter defined before it, never what an earlier solution defined. Each notebook of the book
is stripped as the student edition strips it (:func:`cvib.book.grading.strip_solutions`: the
solution regions and the autograder checks go, every statement stays) and graded with its
own checks (:func:`cvib.book.grading.grade`, a fresh kernel in a temporary folder outside
the checkout, as a chapter copied anywhere runs: its data come from :mod:`cvib.datasets`): no cell
of the stripped notebook may raise, and every check must fail, since the names it tests are
defined by the solution only. Slow: it executes the whole book once more.

The other half, that every check passes on the instructor's solutions, is nbval's run of the
chapters (the checks execute in place, right after their solutions).
"""

import os
import re
from pathlib import Path

import nbformat
import pytest

from cvib.book.grading import answer_key, exercise_labels, grade, strip_solutions

ROOT = Path(__file__).resolve().parents[1]
BOOK = ROOT / "book"
NOTEBOOKS = sorted(p.relative_to(BOOK).as_posix() for p in BOOK.rglob("*.ipynb"))
NOTEBOOKS = [n for n in NOTEBOOKS if not n.startswith("_build/")]


def test_the_solutions_are_found():
    nb = nbformat.read(BOOK / "00_one_mode.ipynb", as_version=4)
    stripped = strip_solutions(nb)
    sources = "".join(c.source for c in stripped.cells)
    assert "{solution" not in sources
    assert "{exercise} The scalar Riccati equation" in sources  # a statement of its own
    assert "{exercise-start} The horizon at 2 kHz" in sources  # ditto
    assert "# autograder:" not in sources  # the grader's checks go
    assert "FS_FAST = 2000.0" in sources  # an exercise's set-up stays
    assert "k_gain = p / (1 + p)" not in sources  # a solution's code goes
    assert len(stripped.cells) < len(nb.cells)


@pytest.mark.slow
@pytest.mark.parametrize("chapter", NOTEBOOKS)
def test_chapter_runs_without_its_solutions(chapter, monkeypatch, tmp_path):
    nb = nbformat.read(BOOK / chapter, as_version=4)
    labels = exercise_labels(nb)
    if not labels:
        pytest.skip(f"{chapter} has no exercises")
    try:
        key, unchecked = answer_key(nb), None
    except ValueError as error:
        key, unchecked = [], str(error)  # still run it without its solutions
    stripped = strip_solutions(nb)
    assert exercise_labels(stripped) == labels, "a statement did not survive the strip"

    path = os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))
    monkeypatch.setenv("PYTHONPATH", path)  # the kernel imports this checkout's cvib
    assert ROOT not in tmp_path.parents, "the copy must run outside the checkout"
    report = grade(stripped, key, workdir=tmp_path)  # a copied chapter: no book folder
    assert not report.warnings, report.warnings
    assert not report.errors, (
        f"{chapter} without its solutions: cells that raised (index in the stripped "
        f"notebook, exception): {report.errors}"
    )
    passing = report.table.loc[report.table["passed"], "exercise"].tolist()
    assert not passing, (
        f"{chapter}: checks that pass without their solution (they must fail): {passing}"
    )
    assert unchecked is None, f"{chapter}: {unchecked} (see CONTRIBUTING, 'Exercises')"


_SOLUTION_OF = re.compile(r"^[ \t]*(?:`{3,}|:{3,})\{solution(?:-start)?\}[ \t]+(\S+)", re.M)
_SOLUTION_END = re.compile(r"^[ \t]*(?:`{3,}|:{3,})\{solution-end\}", re.M)


def _solution_ends(nb) -> dict[str, int]:
    """Each solution's exercise label and the index of the cell that ends it (the
    ``{solution-end}`` of a gated one, the cell of a one-cell ``{solution}`` block)."""
    ends, open_label = {}, None
    for index, cell in enumerate(nb.cells):
        if cell.cell_type != "markdown":
            continue
        if open_label is not None and _SOLUTION_END.search(cell.source):
            ends[open_label], open_label = index, None
        for m in _SOLUTION_OF.finditer(cell.source):
            if "{solution-start}" in m.group(0):
                open_label = m.group(1)
            else:
                ends[m.group(1)] = index
    return ends


@pytest.mark.parametrize("chapter", NOTEBOOKS)
def test_every_exercise_has_one_check_right_after_its_solution(chapter):
    nb = nbformat.read(BOOK / chapter, as_version=4)
    labels = exercise_labels(nb)
    if not labels:
        pytest.skip(f"{chapter} has no exercises")
    checks = {}
    for index, cell in enumerate(nb.cells):
        tags = cell.get("metadata", {}).get("tags", [])
        if cell.cell_type == "code" and "autograder" in tags:
            head = cell.source.split("\n", 1)[0]
            checks.setdefault(head.removeprefix("# autograder:").strip(), []).append(index)
            assert "remove-cell" in tags, f"{chapter}: the check in cell {index} is not hidden"
    ends = _solution_ends(nb)
    problems = []
    for label in labels:
        found = checks.get(label, [])
        if len(found) != 1:
            problems.append(f"{label}: {len(found)} checks (expected exactly one)")
        elif label not in ends:
            problems.append(f"{label}: no solution")
        elif found[0] != ends[label] + 1:
            problems.append(
                f"{label}: the check is cell {found[0]}, not right after its solution's end "
                f"(cell {ends[label]})"
            )
    assert not problems, f"{chapter} (see CONTRIBUTING, 'Exercises'):\n  " + "\n  ".join(problems)
