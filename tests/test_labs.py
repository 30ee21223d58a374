"""Every lab sheet (book/labs/lab*.ipynb) runs end to end, its instructor's check included, on
two seeds other than the one its stored outputs were made with.

The seed is injected papermill-style: the first code cell (tagged ``parameters``) starts with
``SEED = ...``, and that line is replaced before the sheet is executed with nbclient in a fresh
kernel, from a copy in ``tmp_path``. nbval checks the stored outputs on the stored seed; this
checks that a student's other seed gives a sheet whose checks pass.
"""

import os
import re
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

ROOT = Path(__file__).resolve().parents[1]
LABS = ROOT / "book" / "labs"
SHEETS = sorted(p.name for p in LABS.glob("lab*.ipynb"))
#: Seeds the sheets are run on here (the stored outputs use SEED = 1).
SEEDS = (2, 3)
SEED_LINE = re.compile(r"^SEED = \d+", re.MULTILINE)


def with_seed(nb: nbformat.NotebookNode, seed: int) -> nbformat.NotebookNode:
    """A copy of ``nb`` whose parameters cell sets ``SEED = seed``."""
    out = nbformat.from_dict(dict(nb))
    first = next(c for c in out.cells if c.cell_type == "code")
    assert "parameters" in first.metadata.get("tags", []), "first code cell: parameters"
    assert len(SEED_LINE.findall(first.source)) == 1, "one SEED = ... line"
    first.source = SEED_LINE.sub(f"SEED = {seed}", first.source)
    return out


def test_there_are_five_sheets_with_a_check():
    assert len(SHEETS) == 5
    for name in SHEETS:
        nb = nbformat.read(LABS / name, as_version=4)
        text = "\n".join(c.source for c in nb.cells)
        for heading in ("## Objectives", "## Deliverables", "## Rubric", "**Time:**"):
            assert heading in text, (name, heading)
        last = [c for c in nb.cells if c.cell_type == "code"][-1].source
        assert "mystery_truth(SEED)" in last and "assert " in last, name
        # the seed replaced is the seed used
        assert with_seed(nb, 7).cells[1].source.startswith("SEED = 7")


def test_a_failed_check_fails_the_sheet(tmp_path):
    # the harness sees an assertion of a sheet: a check that cannot hold must fail the run
    nb = nbformat.read(LABS / SHEETS[0], as_version=4)
    nb = with_seed(nb, 2)
    nb.cells = [nb.cells[1], nbformat.v4.new_code_cell("assert SEED == 3, 'wrong seed'")]
    client = NotebookClient(nb, timeout=120, kernel_name="python3")
    with pytest.raises(Exception, match="wrong seed"):
        client.execute()


@pytest.mark.slow
@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("sheet", SHEETS)
def test_sheet_runs_on_another_seed(sheet, seed, tmp_path, monkeypatch):
    nb = with_seed(nbformat.read(LABS / sheet, as_version=4), seed)
    path = os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))
    monkeypatch.setenv("PYTHONPATH", path)  # the kernel imports this checkout's cvib
    client = NotebookClient(
        nb, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}
    )
    client.execute()  # raises CellExecutionError, naming the cell, on the first error
