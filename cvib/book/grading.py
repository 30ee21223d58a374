"""The student edition's two tools: strip the solutions, and grade a student's notebook.

A chapter's exercises follow one convention (``CONTRIBUTING.md``): the statement is a
markdown cell of its own (``{exercise}`` with a ``:label:``, or a gated
``{exercise-start}`` … ``{exercise-end}``); the worked solution runs from the
cell holding ``{solution-start} label`` to the one holding ``{solution-end}``
(a one-cell ``{solution} label`` block is a solution too); right after it comes the
exercise's *autograder check*, a code cell tagged ``autograder`` (and ``remove-cell``, so that
the rendered book hides it) whose first line is ``# autograder: <label>`` and whose
``assert`` statements test the names the statement asks the student to define.

- :func:`strip_solutions` makes the student's notebook: no solution, no check, every
  statement kept.
- :func:`answer_key` reads the checks of the instructor's notebook (one per exercise), each
  with the cell it must run before (:class:`Check`).
- :func:`grade` inserts the checks into a student's notebook at the same places, executes it
  (a student's error does not stop it, a failing check does not stop the others) and returns
  a :class:`GradeReport`: one row per exercise, passed or the check's message.

From a shell: ``python -m cvib.book.grading STUDENT.ipynb --key INSTRUCTOR.ipynb`` prints
the table and exits with 0 if every exercise passes, 1 otherwise.

The other half, that every check passes on the instructor's own solutions, is what nbval
checks when it runs a chapter: the checks execute in place, right after their solutions.

Examples
--------
>>> import nbformat
>>> from cvib.book.grading import strip_solutions
>>> v4 = nbformat.v4
>>> nb = v4.new_notebook(cells=[
...     v4.new_markdown_cell("```{exercise} Double\\n:label: ex-double\\n\\n"
...                          "*Autograded:* define `twice` (2 × 21).\\n```"),
...     v4.new_markdown_cell("```{solution-start} ex-double\\n:class: dropdown\\n```"),
...     v4.new_code_cell("twice = 2 * 21"),
...     v4.new_markdown_cell("```{solution-end}\\n```"),
...     v4.new_code_cell("# autograder: ex-double\\nassert twice == 42, 'twice'",
...                      metadata={"tags": ["autograder", "remove-cell"]}),
...     v4.new_markdown_cell("## Next section"),
... ])
>>> [c.source.splitlines()[0] for c in strip_solutions(nb).cells]
['```{exercise} Double', '## Next section']
>>> key = answer_key(nb)
>>> key[0].label, key[0].anchor_id == nb.cells[5].id, key[0].statement_id == nb.cells[0].id
('ex-double', True, True)
"""

from __future__ import annotations

import argparse
import copy
import html
import json
import re
import sys
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import nbformat

if TYPE_CHECKING:
    import pandas as pd

__all__ = [
    "Check",
    "GradeReport",
    "answer_key",
    "exercise_labels",
    "grade",
    "strip_solution_text",
    "strip_solutions",
]

#: The tag of an autograder check cell.
TAG = "autograder"
#: The MIME type under which a wrapped check displays its result.
RESULT_MIME = "application/x-cvib-autograder+json"

# a directive's opening line: ```{name} or :::{name} (MyST's colon fence), indented or not
_OPEN = r"^[ \t]*(?:`{3,}|:{3,})\{%s\}"
_SOL_START = re.compile(_OPEN % "solution-start", re.M)
_SOL_END = re.compile(_OPEN % "solution-end", re.M)
_SOL_BLOCK = re.compile(_OPEN % "solution" + r"(?:[ \t]|$)", re.M)
_EXERCISE = re.compile(
    _OPEN % r"exercise(?:-start)?" + r"[^\n]*\n((?:[ \t]*:[\w-]+:[^\n]*\n?)*)", re.M
)
_EXERCISE_END = re.compile(_OPEN % "exercise-end", re.M)
_LABEL = re.compile(r":label:[ \t]*(\S+)")
_CHECK_HEAD = re.compile(r"#[ \t]*autograder:[ \t]*(\S+)[ \t]*$")
_FENCE = re.compile(r"^[ \t]*(`{3,}|:{3,})(.*)$")


@dataclass(frozen=True)
class Check:
    """One exercise's autograder check, read from the instructor's notebook.

    Parameters
    ----------
    label : str
        The exercise's label (``ex-…``), from the check's first line.
    source : str
        The check cell's code (plain ``assert`` statements).
    anchor_id : str or None
        The id of the cell the check runs before: the first cell after it in the
        instructor's notebook that is neither in a solution nor a check (so it is in the
        student's notebook too); None if the check is at the end.
    statement_id : str
        The id of the cell holding the exercise's statement (its ``:label:``).
    """

    label: str
    source: str
    anchor_id: str | None
    statement_id: str


@dataclass(frozen=True, eq=False)
class GradeReport:
    """What :func:`grade` found: one row per exercise, and the student's errors.

    Parameters
    ----------
    table : pandas.DataFrame
        One row per exercise, in the key's order: ``exercise`` (label), ``passed`` (bool)
        and ``message`` (the failing check's exception type and message; empty if passed).
    errors : list of tuple of (int, str)
        The student's cells that raised: their index in the student's notebook (from 0)
        and the exception's name.
    warnings : list of str
        Checks placed elsewhere than before their anchor cell (it was deleted), by label.
    notebook : nbformat.NotebookNode
        The executed notebook, checks included (``metadata.autograder`` marks them).
    """

    table: pd.DataFrame
    errors: list[tuple[int, str]] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    notebook: nbformat.NotebookNode | None = field(default=None, repr=False, compare=False)

    @property
    def score(self) -> tuple[int, int]:
        """``(passed, total)``: the exercises whose check passed, and all of them."""
        return int(self.table["passed"].sum()), len(self.table)

    @property
    def passed(self) -> bool:
        """Whether every exercise passed (an empty key passes)."""
        return bool(self.table["passed"].all())

    def _lines(self) -> list[str]:
        passed, total = self.score
        lines = [f"score: {passed} of {total} exercises passed"]
        if len(self.table):
            lines.append(self.table.to_string(index=False))
        for index, name in self.errors:
            lines.append(f"cell {index} of the student's notebook raised {name}")
        lines.extend(f"warning: {w}" for w in self.warnings)
        return lines

    def __repr__(self) -> str:
        return "\n".join(self._lines())

    def _repr_html_(self) -> str:
        passed, total = self.score
        parts = [f"<p><strong>Score: {passed} of {total} exercises passed</strong></p>"]
        if len(self.table):
            parts.append(self.table.to_html(index=False, escape=True))
        items = [f"cell {i} raised {html.escape(n)}" for i, n in self.errors]
        items += [f"warning: {html.escape(w)}" for w in self.warnings]
        if items:
            parts.append("<ul>" + "".join(f"<li>{s}</li>" for s in items) + "</ul>")
        return "\n".join(parts)


def _is_check(cell: nbformat.NotebookNode) -> bool:
    return cell.cell_type == "code" and TAG in cell.get("metadata", {}).get("tags", [])


def _solution_cells(nb: nbformat.NotebookNode) -> list[bool]:
    """For each cell, whether it belongs to a gated solution region."""
    inside, flags = False, []
    for cell in nb.cells:
        events: list[tuple[int, str]] = []
        if cell.cell_type == "markdown":
            events = sorted(
                [(m.start(), "start") for m in _SOL_START.finditer(cell.source)]
                + [(m.start(), "end") for m in _SOL_END.finditer(cell.source)]
            )
        flags.append(inside or bool(events))
        if events:
            inside = events[-1][1] == "start"
    return flags


def _fence_end(lines: list[str], start: int) -> int:
    """The index of the line closing the directive opened at ``lines[start]``."""
    opened = _FENCE.match(lines[start])
    assert opened is not None
    char, size = opened.group(1)[0], len(opened.group(1))
    inner: list[tuple[str, int]] = []  # nested fences, innermost last
    for i in range(start + 1, len(lines)):
        m = _FENCE.match(lines[i])
        if not m:
            continue
        run, info = m.group(1), m.group(2).strip()
        if inner and run[0] == inner[-1][0] and len(run) >= inner[-1][1] and not info:
            inner.pop()
        elif not inner and run[0] == char and len(run) >= size and not info:
            return i
        elif info or len(run) < size or run[0] != char:
            inner.append((run[0], len(run)))
    return len(lines) - 1  # unclosed: to the end, as MyST reads it


def strip_solution_text(text: str) -> str:
    """Markdown (a page, a cell) without its solution directives.

    A ``{solution}`` block goes, nested fences and all; a gated region goes from
    its ``{solution-start}`` line to the closing fence of its
    ``{solution-end}``. The exercises and everything else stay.

    Parameters
    ----------
    text : str
        MyST markdown.

    Returns
    -------
    str
        The same text without the solutions (blank lines around them are kept).

    Examples
    --------
    >>> page = "Q:\\n```{exercise}\\n:label: ex-a\\nWhy?\\n```\\n```{solution} ex-a\\n"
    >>> page += "Because.\\n```python\\nx = 1\\n```\\n```\\nEnd.\\n"
    >>> print(strip_solution_text(page))
    Q:
    ```{exercise}
    :label: ex-a
    Why?
    ```
    End.
    <BLANKLINE>
    """
    lines = text.splitlines(keepends=True)
    kept, i, gated = [], 0, False
    while i < len(lines):
        line = lines[i]
        if _SOL_BLOCK.match(line) or _SOL_START.match(line):
            gated = gated or bool(_SOL_START.match(line))
            i = _fence_end(lines, i) + 1
            continue
        if _SOL_END.match(line):
            gated = False
            i = _fence_end(lines, i) + 1
            continue
        if not gated:
            kept.append(line)
        i += 1
    return "".join(kept)


def strip_solutions(nb: nbformat.NotebookNode) -> nbformat.NotebookNode:
    """A copy of a notebook without its solutions and autograder checks (the student's).

    Dropped: every cell from one holding ``{solution-start}`` to the one holding
    ``{solution-end}`` (both included; a cell that ends one solution and starts the
    next goes too), every code cell tagged ``autograder``, and every ``{solution}``
    block of a markdown cell (the cell goes if nothing else is left in it). Every other
    cell, the exercise statements included, is kept unchanged with its id.

    Parameters
    ----------
    nb : nbformat.NotebookNode
        The instructor's notebook (nbformat 4); it is not changed.

    Returns
    -------
    nbformat.NotebookNode
        The student's notebook.

    Examples
    --------
    >>> import nbformat
    >>> v4 = nbformat.v4
    >>> nb = v4.new_notebook(cells=[
    ...     v4.new_markdown_cell("```{exercise}\\n:label: ex-a\\nWhat is 6 × 7?\\n```"),
    ...     v4.new_markdown_cell("```{solution} ex-a\\n42\\n```"),
    ...     v4.new_code_cell("x = 1"),
    ... ])
    >>> [c.cell_type for c in strip_solutions(nb).cells]
    ['markdown', 'code']
    """
    kept = []
    for cell, in_solution in zip(nb.cells, _solution_cells(nb), strict=True):
        if in_solution or _is_check(cell):
            continue
        if cell.cell_type == "markdown" and _SOL_BLOCK.search(cell.source):
            source = strip_solution_text(cell.source)
            if not source.strip():
                continue
            cell = copy.deepcopy(cell)
            cell.source = source
        kept.append(cell)
    out = copy.deepcopy(nb)
    out.cells = [copy.deepcopy(c) for c in kept]
    return out


def _exercises(nb: nbformat.NotebookNode) -> dict[str, int]:
    """Each exercise label of a notebook and the index of the cell holding its statement."""
    found: dict[str, int] = {}
    for index, cell in enumerate(nb.cells):
        if cell.cell_type != "markdown":
            continue
        for m in _EXERCISE.finditer(cell.source):
            label = _LABEL.search(m.group(1) or "")
            if label:
                found.setdefault(label.group(1), index)
    return found


def exercise_labels(nb: str | Path | nbformat.NotebookNode) -> list[str]:
    """The labels of a notebook's exercises, in the notebook's order.

    Parameters
    ----------
    nb : str, pathlib.Path or nbformat.NotebookNode
        A notebook (the instructor's or the student's).

    Returns
    -------
    list of str
        The ``:label:`` of every ``{exercise}`` and ``{exercise-start}``.

    Examples
    --------
    >>> import nbformat
    >>> cell = nbformat.v4.new_markdown_cell("```{exercise} Why?\\n:label: ex-why\\n```")
    >>> exercise_labels(nbformat.v4.new_notebook(cells=[cell]))
    ['ex-why']
    """
    return list(_exercises(_read(nb)))


def _read(nb: str | Path | nbformat.NotebookNode) -> nbformat.NotebookNode:
    if isinstance(nb, nbformat.NotebookNode):
        return nb
    return nbformat.read(str(nb), as_version=4)


def answer_key(nb: str | Path | nbformat.NotebookNode) -> list[Check]:
    """The autograder checks of an instructor's notebook, one per exercise.

    Parameters
    ----------
    nb : str, pathlib.Path or nbformat.NotebookNode
        The instructor's notebook (with its solutions and checks).

    Returns
    -------
    list of Check
        In the notebook's order.

    Raises
    ------
    ValueError
        If a check cell's first line is not ``# autograder: <label>``, a label has two
        checks, a check names no exercise label of the notebook, or an exercise has no
        check; the message names every such label.

    Examples
    --------
    >>> import nbformat
    >>> v4 = nbformat.v4
    >>> nb = v4.new_notebook(cells=[v4.new_markdown_cell("```{exercise}\\n:label: ex-a\\n```")])
    >>> answer_key(nb)
    Traceback (most recent call last):
    ...
    ValueError: the notebook's autograder checks ... exercises without a check: ex-a
    """
    nb = _read(nb)
    exercises = _exercises(nb)
    solution = _solution_cells(nb)
    checks: list[Check] = []
    problems: list[str] = []
    seen: dict[str, int] = {}
    for index, cell in enumerate(nb.cells):
        if not _is_check(cell):
            continue
        first = cell.source.lstrip("\n").split("\n", 1)[0]
        head = _CHECK_HEAD.match(first)
        if not head:
            problems.append(
                f"cell {index} is tagged {TAG!r} but its first line is {first!r}, "
                "expected '# autograder: <exercise-label>'"
            )
            continue
        label = head.group(1)
        seen[label] = seen.get(label, 0) + 1
        anchor = next(
            (
                c.get("id")
                for c, sol in zip(nb.cells[index + 1 :], solution[index + 1 :], strict=True)
                if not sol and not _is_check(c)
            ),
            None,
        )
        if label in exercises:
            statement = nb.cells[exercises[label]].get("id")
            checks.append(Check(label, cell.source, anchor, statement))
    twice = [label for label, n in seen.items() if n > 1]
    unknown = [label for label in seen if label not in exercises]
    missing = [label for label in exercises if label not in seen]
    if twice:
        problems.append("labels with more than one check: " + ", ".join(twice))
    if unknown:
        problems.append("checks naming no exercise of the notebook: " + ", ".join(unknown))
    if missing:
        problems.append("exercises without a check: " + ", ".join(missing))
    if problems:
        raise ValueError(
            "the notebook's autograder checks do not match its exercises: " + "; ".join(problems)
        )
    return checks


def _wrapped(check: Check) -> str:
    """The code of a check that records its result and never raises."""
    return f"""\
# autograder (inserted by cvib.book.grading): {check.label}
def _cvib_grade(_cvib_source, _cvib_label):
    import IPython.display
    _cvib_globals = globals()
    try:
        exec(compile(_cvib_source, "<autograder " + _cvib_label + ">", "exec"), _cvib_globals)
        _cvib_result = {{"label": _cvib_label, "passed": True, "message": ""}}
    except BaseException as _cvib_error:
        _cvib_result = {{
            "label": _cvib_label,
            "passed": False,
            "message": type(_cvib_error).__name__ + ": " + str(_cvib_error),
        }}
    for _cvib_name in [n for n in _cvib_globals if n.startswith("_ag_")]:
        del _cvib_globals[_cvib_name]
    IPython.display.display({{{RESULT_MIME!r}: _cvib_result}}, raw=True)


_cvib_grade({check.source!r}, {check.label!r})
del _cvib_grade
"""


def _fallback(
    cells: list[nbformat.NotebookNode], statement_id: str, known: set[str]
) -> int | None:
    """Where a check goes when its anchor is gone: after its statement (after the
    ``{exercise-end}`` of a gated one) and the student's own cells that follow it (ids that
    the instructor's notebook does not have), or None if the statement is gone too."""
    ids = [c.get("id") for c in cells]
    if statement_id not in ids:
        return None
    index = ids.index(statement_id)
    if _EXERCISE.search(cells[index].source) and "exercise-start" in cells[index].source:
        for j in range(index, len(cells)):
            if cells[j].cell_type == "markdown" and _EXERCISE_END.search(cells[j].source):
                index = j
                break
    index += 1
    while index < len(cells) and cells[index].get("id") not in known:
        if "autograder" in cells[index].get("metadata", {}):
            break  # another exercise's check, inserted already
        index += 1
    return index


def grade(
    student: str | Path | nbformat.NotebookNode,
    key: str | Path | nbformat.NotebookNode | Sequence[Check],
    *,
    timeout: float = 900,
    workdir: str | Path | None = None,
) -> GradeReport:
    """Grade a student's notebook with the autograder checks of the instructor's.

    Each check of the key is inserted into a copy of the student's notebook before the cell
    it precedes in the instructor's notebook (matched by cell id). If the student deleted
    that cell, the check goes after the exercise's statement and the student's own cells
    that follow it, and if the statement is gone too, at the end; a warning names the
    exercise. The notebook is then executed in a fresh kernel
    with every error allowed: a student's cell that raises is recorded and the run goes on,
    and each check records its own result (passed, or its exception's type and message)
    without stopping the next.

    Parameters
    ----------
    student : str, pathlib.Path or nbformat.NotebookNode
        The student's notebook (not changed).
    key : str, pathlib.Path, nbformat.NotebookNode or sequence of Check
        The instructor's notebook (read with :func:`answer_key`), or its checks.
    timeout : float, optional
        The longest one cell may run, in seconds; a cell that runs longer is interrupted
        (a check interrupted so fails).
    workdir : str or pathlib.Path, optional
        The folder the notebook runs in. Default: the key notebook's folder (where a
        chapter's data paths work), else the student's, else the current folder.

    Returns
    -------
    GradeReport
        One row per check of the key, and the student's errors.

    Raises
    ------
    ValueError
        If the key's checks do not match its exercises (see :func:`answer_key`), or
        ``timeout`` is not positive.

    Examples
    --------
    An exercise asks for ``twice``; the student's answer is wrong (this starts a kernel):

    >>> import nbformat
    >>> v4 = nbformat.v4
    >>> key = v4.new_notebook(cells=[
    ...     v4.new_markdown_cell("```{exercise}\\n:label: ex-2\\nDefine `twice`.\\n```"),
    ...     v4.new_code_cell("# autograder: ex-2\\nassert twice == 42, f'twice = {twice}'",
    ...                      metadata={"tags": ["autograder"]}),
    ... ])
    >>> student = strip_solutions(key)
    >>> student.cells.append(v4.new_code_cell("twice = 40"))
    >>> report = grade(student, key)
    >>> report.score
    (0, 1)
    >>> report.table.loc[0, "message"]
    'AssertionError: twice = 40'
    """
    from nbclient import NotebookClient
    from nbclient.exceptions import CellTimeoutError, DeadKernelError

    if not timeout > 0:
        raise ValueError(f"timeout must be a positive number of seconds, got {timeout!r}")
    if workdir is None:
        source = key if isinstance(key, str | Path) else student
        workdir = Path(source).resolve().parent if isinstance(source, str | Path) else Path.cwd()
    if isinstance(key, Sequence) and not isinstance(key, str):
        checks = list(key)
        known = {c.statement_id for c in checks} | {c.anchor_id for c in checks if c.anchor_id}
    else:
        instructor = _read(key)
        checks = answer_key(instructor)
        known = {c.get("id") for c in instructor.cells}
    nb = copy.deepcopy(_read(student))
    for index, cell in enumerate(nb.cells):
        cell.setdefault("metadata", {})["cvib_student_index"] = index

    notes: list[str] = []
    cells = list(nb.cells)
    for check in checks:
        ids = [c.get("id") for c in cells]
        where: int | None
        if check.anchor_id is None:
            where = len(cells)
        elif check.anchor_id in ids:
            where = ids.index(check.anchor_id)
        else:
            where = _fallback(cells, check.statement_id, known)
            place = "after the exercise's statement"
            if where is None:
                where, place = len(cells), "at the end of the notebook (no statement found)"
            notes.append(
                f"{check.label}: the cell its check runs before ({check.anchor_id}) is gone; "
                f"the check runs {place}"
            )
            warnings.warn(notes[-1], stacklevel=2)
        inserted = nbformat.v4.new_code_cell(_wrapped(check))
        inserted.metadata["autograder"] = check.label
        cells.insert(where, inserted)
    nb.cells = cells

    client = NotebookClient(
        nb,
        timeout=timeout,
        interrupt_on_timeout=True,
        allow_errors=True,
        kernel_name="python3",
        resources={"metadata": {"path": str(workdir)}},
    )
    stopped = ""
    try:
        client.execute()
    except (DeadKernelError, CellTimeoutError, RuntimeError) as error:
        stopped = f"not run: the notebook stopped ({type(error).__name__}: {error})"

    results: dict[str, dict[str, Any]] = {}
    errors: list[tuple[int, str]] = []
    for cell in nb.cells:
        if cell.cell_type != "code":
            continue
        if "autograder" in cell.metadata:
            for out in cell.get("outputs", []):
                data = out.get("data", {})
                if RESULT_MIME in data:
                    value = data[RESULT_MIME]
                    results[cell.metadata["autograder"]] = (
                        json.loads(value) if isinstance(value, str) else dict(value)
                    )
            continue
        for out in cell.get("outputs", []):
            if out.get("output_type") == "error":
                errors.append((cell.metadata["cvib_student_index"], out.get("ename", "")))
                break
    for cell in nb.cells:
        cell.metadata.pop("cvib_student_index", None)

    import pandas as pd

    rows = []
    for check in checks:
        result = results.get(check.label)
        if result is None:
            rows.append((check.label, False, stopped or "not run: the check gave no result"))
        else:
            rows.append((check.label, bool(result["passed"]), str(result["message"])))
    table = pd.DataFrame(rows, columns=["exercise", "passed", "message"])
    table["passed"] = table["passed"].astype(bool)
    return GradeReport(table=table, errors=errors, warnings=notes, notebook=nb)


def _main(argv: Sequence[str] | None = None) -> int:
    """The command line: grade ``STUDENT`` against ``--key``, print the table.

    Parameters
    ----------
    argv : sequence of str, optional
        The arguments (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        0 if every exercise passed, 1 otherwise.
    """
    parser = argparse.ArgumentParser(
        prog="python -m cvib.book.grading",
        description="Grade a student's notebook with the autograder checks of the "
        "instructor's notebook.",
    )
    parser.add_argument("student", type=Path, help="the student's notebook (.ipynb)")
    parser.add_argument("--key", type=Path, required=True, help="the instructor's notebook")
    parser.add_argument("--timeout", type=float, default=900, help="seconds per cell")
    parser.add_argument("--workdir", type=Path, default=None, help="folder to run in")
    args = parser.parse_args(argv)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the report lists them
        report = grade(args.student, args.key, timeout=args.timeout, workdir=args.workdir)
    print(report)
    return 0 if report.passed else 1


if __name__ == "__main__":
    sys.exit(_main())
