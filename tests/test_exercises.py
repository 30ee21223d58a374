"""Every chapter runs top to bottom with every exercise's solution removed.

An exercise should be attemptable from what the page shows: its set-up may use what the
chapter defined before it, never what an earlier solution defined. For each notebook of the
book, the cells from a ``{solution-start}`` markdown cell to its ``{solution-end}`` cell
(both included; a cell that ends one solution and starts the next goes too) and every
autograder check (a code cell tagged ``autograder``) are dropped, and
the rest is executed with nbclient in a fresh kernel, in the book's folder (where nbval runs
the chapters), from a copy in ``tmp_path``. Slow: it executes the whole book once more.
"""

import os
import re
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

ROOT = Path(__file__).resolve().parents[1]
BOOK = ROOT / "book"
CHAPTERS = sorted(p.name for p in BOOK.glob("*.ipynb"))
MARKER = re.compile(r"\{solution-(start|end)\}")


def without_solutions(nb: nbformat.NotebookNode) -> nbformat.NotebookNode:
    """A copy of ``nb`` without the cells of its exercises' solutions."""
    kept, inside = [], False
    for cell in nb.cells:
        if "autograder" in cell.get("metadata", {}).get("tags", []):
            continue  # a check reads what the solution defined: it goes with the solution
        markers = MARKER.findall(cell.source) if cell.cell_type == "markdown" else []
        if not inside and not markers:
            kept.append(cell)
        if markers:
            inside = markers[-1] == "start"
    out = nbformat.from_dict(dict(nb))
    out.cells = kept
    return out


def test_the_solutions_are_found():
    nb = nbformat.read(BOOK / "00_one_mode.ipynb", as_version=4)
    stripped = without_solutions(nb)
    sources = "".join(c.source for c in stripped.cells)
    assert "{solution" not in sources
    assert "{exercise} The scalar Riccati equation" not in sources  # shares a cell
    assert "{exercise-start} The horizon at 2 kHz" not in sources  # ditto
    assert "FS_FAST = 2000.0" in sources  # an exercise's set-up stays
    assert "solve_discrete_are" not in sources  # a solution's code goes
    assert len(stripped.cells) < len(nb.cells)


@pytest.mark.slow
@pytest.mark.parametrize("chapter", CHAPTERS)
def test_chapter_runs_without_its_solutions(chapter, tmp_path, monkeypatch):
    nb = without_solutions(nbformat.read(BOOK / chapter, as_version=4))
    copy = tmp_path / chapter
    nbformat.write(nb, copy)
    path = os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))
    monkeypatch.setenv("PYTHONPATH", path)  # the kernel imports this checkout's cvib
    client = NotebookClient(
        nbformat.read(copy, as_version=4),
        timeout=900,
        kernel_name="python3",
        resources={"metadata": {"path": str(BOOK)}},
    )
    client.execute()  # raises CellExecutionError, naming the cell, on the first error
