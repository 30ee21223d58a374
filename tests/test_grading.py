"""The autograder (cvib.book.grading) on a small synthetic chapter: three exercises, tiny code.

Each executed notebook is graded once (module-scoped fixtures: a kernel start is 1-2 s) and
read by several tests. The other half of the autograder's contract, that every check passes
on the instructor's own solutions in place, is what nbval checks when it runs a chapter;
:func:`test_a_chapter_graded_against_itself_passes` grades one chapter's instructor notebook
against itself through the grader.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import nbformat
import pytest

from cvib.book.grading import Check, answer_key, grade, strip_solutions
from cvib.book.grading import _main as main_cli

ROOT = Path(__file__).resolve().parents[1]
v4 = nbformat.v4


def _check(label: str, body: str) -> nbformat.NotebookNode:
    return v4.new_code_cell(
        f"# autograder: {label}\n{body}", metadata={"tags": ["autograder", "remove-cell"]}
    )


def _instructor() -> nbformat.NotebookNode:
    """A chapter: ex-a (one-cell statement), ex-b (gated statement with set-up code),
    ex-c (last, its check at the end of the notebook)."""
    md, code = v4.new_markdown_cell, v4.new_code_cell
    cells = [
        md("# A tiny chapter"),
        code("base = 21"),
        md(
            "```{exercise} Double it\n:label: ex-a\n\n"
            "*Autograded:* define `double` (2 × base).\n```"
        ),
        md("```{solution-start} ex-a\n:class: dropdown\n```"),
        code("double = 2 * base"),
        md("```{solution-end}\n```"),
        _check(
            "ex-a",
            "_ag_want = 2 * base\n"
            "assert double == _ag_want, f'double is {double}, expected {_ag_want}'\n"
            "del _ag_want",
        ),
        md("## Next section"),
        md("```{exercise-start} Add the offset\n:label: ex-b\n```"),
        code("offset = 1"),
        md("*Autograded:* define `total` (base + offset).\n```{exercise-end}\n```"),
        md("```{solution-start} ex-b\n:class: dropdown\n```"),
        code("total = base + offset"),
        md("```{solution-end}\n```"),
        _check("ex-b", "assert total == base + offset, f'total is {total}'"),
        code("after = base + 1"),
        md("```{exercise} Square it\n:label: ex-c\n\n*Autograded:* define `square`.\n```"),
        md("```{solution-start} ex-c\n:class: dropdown\n```"),
        code("square = base**2"),
        md("Because $21^2 = 441$.\n```{solution-end}\n```"),
        _check("ex-c", "assert abs(square - 441) < 1e-9, f'square is {square}'"),
    ]
    return v4.new_notebook(cells=cells)


INSTRUCTOR = _instructor()
STRIPPED = strip_solutions(INSTRUCTOR)
KEY = answer_key(INSTRUCTOR)


def _student(answers: dict[str, str], *, drop: tuple[str, ...] = ()) -> nbformat.NotebookNode:
    """The stripped chapter with the student's answer cells after each statement (after the
    ``exercise-end`` of a gated one) and the cells whose first line is in ``drop`` deleted."""
    nb = strip_solutions(INSTRUCTOR)
    cells = [c for c in nb.cells if c.source.split("\n")[0] not in drop]
    for label, answer in answers.items():
        statement = next(i for i, c in enumerate(cells) if f":label: {label}" in c.source)
        if "exercise-start" in cells[statement].source:
            statement = next(
                i for i, c in enumerate(cells) if i > statement and "exercise-end" in c.source
            )
        cells.insert(statement + 1, v4.new_code_cell(answer))
    nb.cells = cells
    return nb


@pytest.fixture(scope="module")
def correct():
    return grade(
        _student({"ex-a": "double = base + base", "ex-b": "total = 22", "ex-c": "square = 441.0"}),
        INSTRUCTOR,
        workdir=ROOT,
    )


@pytest.fixture(scope="module")
def wrong():
    return grade(
        _student({"ex-a": "double = 40", "ex-b": "total = 22", "ex-c": "square = 441"}),
        INSTRUCTOR,
        workdir=ROOT,
    )


@pytest.fixture(scope="module")
def messy(tmp_path_factory):
    """A student's cell raises before ex-a's answer, ex-b is unanswered, and the cell that
    ex-a's check runs before ("## Next section") is deleted."""
    nb = _student(
        {"ex-a": "1 / 0\n", "ex-c": "square = 21 * 21"},
        drop=("## Next section",),
    )
    nb.cells.insert(3, v4.new_code_cell("double = 42"))
    with pytest.warns(UserWarning, match="ex-a"):
        report = grade(nb, INSTRUCTOR, workdir=tmp_path_factory.mktemp("messy"))
    return nb, report


def _row(report, label):
    return report.table.set_index("exercise").loc[label]


def test_a_correct_answer_passes(correct):
    assert correct.score == (3, 3)
    assert correct.passed
    assert list(correct.table.columns) == ["exercise", "passed", "message"]
    assert list(correct.table["exercise"]) == ["ex-a", "ex-b", "ex-c"]
    assert (correct.table["message"] == "").all()
    assert correct.errors == [] and correct.warnings == []
    assert "score: 3 of 3" in repr(correct) and "3 of 3" in correct._repr_html_()


def test_a_check_leaves_no_name_behind():
    # the wrapper and the checks' _ag_ names are gone after each check
    probe = v4.new_code_cell("print(sorted(n for n in dir() if n.startswith(('_ag_', '_cvib'))))")
    nb = _student({"ex-a": "double = 42", "ex-b": "total = 22", "ex-c": "square = 441"})
    nb.cells.append(probe)
    executed = grade(nb, KEY, workdir=ROOT).notebook
    (cell,) = [c for c in executed.cells if c.source == probe.source]
    assert cell.outputs[0]["text"].strip() == "[]"


def test_a_wrong_answer_fails_with_the_assert_message(wrong):
    assert wrong.score == (2, 3)
    row = _row(wrong, "ex-a")
    assert not row["passed"]
    assert row["message"] == "AssertionError: double is 40, expected 42"
    assert _row(wrong, "ex-b")["passed"] and _row(wrong, "ex-c")["passed"]


def test_a_missing_answer_fails_with_a_name_error(messy):
    _, report = messy
    row = _row(report, "ex-b")
    assert not row["passed"]
    assert row["message"].startswith("NameError") and "total" in row["message"]


def test_a_raising_cell_does_not_stop_the_grading(messy):
    nb, report = messy
    index = next(i for i, c in enumerate(nb.cells) if c.source.startswith("1 / 0"))
    assert report.errors == [(index, "ZeroDivisionError")]
    assert f"cell {index} of the student's notebook raised ZeroDivisionError" in repr(report)
    assert _row(report, "ex-c")["passed"]  # graded after the error


def test_a_deleted_anchor_falls_back_after_the_statement(messy):
    _, report = messy
    assert len(report.warnings) == 1 and report.warnings[0].startswith("ex-a:")
    assert "after the exercise's statement" in report.warnings[0]
    # the check runs after the student's cells that follow the statement: it sees `double`
    assert _row(report, "ex-a")["passed"]
    assert report.score == (2, 3)


def test_the_stripped_notebook_fails_every_check():
    report = grade(STRIPPED, KEY, workdir=ROOT)
    assert report.score == (0, 3)
    assert report.table["message"].str.startswith("NameError").all()
    assert report.errors == []


def test_strip_solutions_keeps_every_statement_and_drops_the_rest():
    sources = [c.source for c in STRIPPED.cells]
    text = "\n".join(sources)
    for label in ("ex-a", "ex-b", "ex-c"):
        assert f":label: {label}" in text
    assert "offset = 1" in sources  # set-up code inside a gated statement stays
    assert "{solution" not in text and "autograder" not in text
    assert "double = 2 * base" not in sources and "Because" not in text
    kept = {c.id for c in STRIPPED.cells}
    assert kept < {c.id for c in INSTRUCTOR.cells}  # ids kept, nothing added
    assert len(STRIPPED.cells) == len(INSTRUCTOR.cells) - 12
    assert len(INSTRUCTOR.cells) == 21  # the instructor's notebook is unchanged


def test_strip_solutions_removes_one_cell_solution_blocks():
    nb = v4.new_notebook(
        cells=[
            v4.new_markdown_cell("```{exercise}\n:label: ex-x\nWhy?\n```"),
            v4.new_markdown_cell(
                "Before.\n\n````{solution} ex-x\n:class: dropdown\n\nBecause:\n"
                "```python\nx = 1\n```\n````\n\nAfter."
            ),
            v4.new_markdown_cell("```{solution} ex-x\nOnly a solution.\n```"),
        ]
    )
    stripped = strip_solutions(nb)
    assert [c.source for c in stripped.cells] == [nb.cells[0].source, "Before.\n\n\nAfter."]


def test_a_cell_that_ends_one_solution_and_starts_the_next_goes():
    md = v4.new_markdown_cell
    nb = v4.new_notebook(
        cells=[
            md("```{solution-start} ex-a\n```"),
            v4.new_code_cell("a = 1"),
            md("```{solution-end}\n```\n\n```{solution-start} ex-b\n```"),
            v4.new_code_cell("b = 1"),
            md("```{solution-end}\n```"),
            md("kept"),
        ]
    )
    assert [c.source for c in strip_solutions(nb).cells] == ["kept"]


def test_the_answer_key():
    ids = {c.source.split("\n")[0]: c.id for c in INSTRUCTOR.cells}
    assert [c.label for c in KEY] == ["ex-a", "ex-b", "ex-c"]
    assert KEY[0].anchor_id == ids["## Next section"]
    assert KEY[0].statement_id == ids["```{exercise} Double it"]
    assert KEY[1].anchor_id == ids["after = base + 1"]
    assert KEY[1].statement_id == ids["```{exercise-start} Add the offset"]
    assert KEY[2].anchor_id is None
    assert KEY[0].source.startswith("# autograder: ex-a\n")
    with pytest.raises(AttributeError):
        KEY[0].label = "other"  # frozen


def _without(nb, label):
    out = nbformat.from_dict(nb)
    out.cells = [c for c in nb.cells if c.source.split("\n")[0] != f"# autograder: {label}"]
    return out


@pytest.mark.parametrize(
    "change, message",
    [
        (
            lambda nb: nb.cells.insert(7, _check("ex-a", "assert True")),
            "more than one check: ex-a",
        ),
        (
            lambda nb: nb.cells.append(_check("ex-zz", "assert True")),
            "no exercise of the notebook: ex-zz",
        ),
        (lambda nb: setattr(nb, "cells", _without(nb, "ex-b").cells), "without a check: ex-b"),
        (lambda nb: nb.cells.append(_check("", "")), "first line is '# autograder: '"),
    ],
    ids=["two checks", "unknown label", "no check", "bad first line"],
)
def test_the_answer_key_rejects_a_mismatch(change, message):
    nb = _instructor()
    change(nb)
    with pytest.raises(ValueError, match=message):
        answer_key(nb)


def test_grade_rejects_a_bad_timeout():
    with pytest.raises(ValueError, match="timeout"):
        grade(STRIPPED, KEY, timeout=0)


def test_a_check_is_a_frozen_record():
    check = Check("ex-a", "assert x", None, "abc")
    assert check == Check("ex-a", "assert x", None, "abc")


@pytest.mark.slow  # two kernels and a fresh interpreter
def test_the_command_line_exit_status(tmp_path, capsys):
    """0 when every exercise passes (in this process), 1 otherwise (in a shell)."""
    nbformat.write(INSTRUCTOR, tmp_path / "key.ipynb")
    for name, answer in (("right", "double = 42"), ("wrong", "double = 41")):
        student = _student({"ex-a": answer, "ex-b": "total = 22", "ex-c": "square = 441"})
        nbformat.write(student, tmp_path / f"{name}.ipynb")
    assert main_cli([str(tmp_path / "right.ipynb"), "--key", str(tmp_path / "key.ipynb")]) == 0
    assert "score: 3 of 3" in capsys.readouterr().out
    path = os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))
    done = subprocess.run(
        [sys.executable, "-m", "cvib.book.grading", "wrong.ipynb", "--key", "key.ipynb"],
        cwd=tmp_path,
        env=dict(os.environ, PYTHONPATH=path),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 1, done.stdout + done.stderr
    assert "score: 2 of 3" in done.stdout
    assert "AssertionError: double is 41, expected 42" in done.stdout


@pytest.mark.slow
def test_a_chapter_graded_against_itself_passes(monkeypatch):
    """The instructor's notebook as the key and as the student: every check passes."""
    chapter = ROOT / "book" / "00_one_mode.ipynb"
    nb = nbformat.read(chapter, as_version=4)
    if not any("autograder" in c.metadata.get("tags", []) for c in nb.cells):
        pytest.skip(f"{chapter.name} has no autograder checks yet")
    path = os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))
    monkeypatch.setenv("PYTHONPATH", path)  # the kernel imports this checkout's cvib
    report = grade(nb, nb)
    assert report.passed, repr(report)
    assert report.errors == [], repr(report)
