"""The course map's measured times: reading time and run time of every chapter.

Writes the tables of ``book/course.md`` between its two markers
(``<!-- course-times: start -->`` and ``<!-- course-times: end -->``), from

- **reading time:** the words of a chapter's prose (its markdown: text, captions, tables,
  exercise statements; not code, not maths, not directive options), at 200 words per
  minute, rounded up to the minute. The words of the worked solutions are counted apart, so
  a course that hands them out later sees both;
- **run time:** the seconds that nbval took to execute the chapter from a fresh kernel, as
  recorded by ``book/conftest.py`` in ``book/_generated/nbval_times.json`` on the last
  ``pytest`` run (only a run that passed counts). Without a record (``--times`` missing),
  the run times already on the page are kept, so the reading times can be refreshed on any
  machine.

Usage::

    python scripts/reading_times.py            # rewrite the tables in book/course.md
    python scripts/reading_times.py --check    # exit 1 if the reading times are out of date
    python scripts/reading_times.py --times PATH/nbval_times.json

``tests/test_course.py`` runs the ``--check`` comparison: after editing a chapter's
markdown, run this script and commit the page.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BOOK = ROOT / "book"
PAGE = BOOK / "course.md"
TIMES = BOOK / "_generated" / "nbval_times.json"
WORDS_PER_MINUTE = 200
START = "<!-- course-times: start -->"
END = "<!-- course-times: end -->"

#: The 10-week syllabus: (week, topic, the book's files read that week). Chapter numbers
#: are the book's (continuous across the numbered parts); appendices are unnumbered.
SYLLABUS: tuple[tuple[int, str, tuple[str, ...]], ...] = (
    (1, "The whole method on one mode", ("intro.md", "00_one_mode.ipynb")),
    (2, "Structures and piezo transducers; sampling", ("01_beam_model.ipynb",)),
    (
        3,
        "Subspace identification",
        ("02_identification_theory.ipynb", "theory_subspace.ipynb"),
    ),
    (4, "Experiment design: excitations and rates", ("03_identification_experiment.ipynb",)),
    (
        5,
        "Model validation: FRF, order, horizon, accuracy",
        ("03b_model_checks.ipynb", "08_subspace_accuracy.ipynb"),
    ),
    (
        6,
        "LQG design: LQR, Kalman filter, weights",
        ("04_lqg_control.ipynb", "theory_lqr_kalman.ipynb"),
    ),
    (
        7,
        "The closed loop: sensitivity, Bode's integral",
        ("04b_closed_loop.ipynb", "05_replication_report.md"),
    ),
    (
        8,
        "Disturbance models and implementation",
        ("06_disturbance_model.ipynb", "06b_implementation.ipynb", "06c_loop_as_it_runs.ipynb"),
    ),
    (
        9,
        "Uncertainty and robustness",
        ("07_uncertainty.ipynb", "07b_predicting_robustness.ipynb"),
    ),
    (
        10,
        "Project: your own structure, step by step",
        (
            "05b_own_structure.ipynb",
            "05c_many_sensors.ipynb",
            "rig1_plan_the_experiment.ipynb",
            "rig2_the_actuated_channel.ipynb",
            "rig3_offsets_and_drift.ipynb",
            "rig4_validate_and_decide.ipynb",
            "rig5_design_for_the_disturbance.ipynb",
            "rig6_export_and_test.ipynb",
            "rig7_commission.ipynb",
        ),
    ),
)

# Chapter numbers as the book shows them (multitoc numbering over the numbered parts)
NUMBERED = (
    "00_one_mode",
    "01_beam_model",
    "02_identification_theory",
    "03_identification_experiment",
    "03b_model_checks",
    "04_lqg_control",
    "04b_closed_loop",
    "05_replication_report",
    "05b_own_structure",
    "06_disturbance_model",
    "06b_implementation",
    "06c_loop_as_it_runs",
    "07_uncertainty",
    "07b_predicting_robustness",
    "08_subspace_accuracy",
    # On your own rig: the lab walkthrough
    "rig1_plan_the_experiment",
    "rig2_the_actuated_channel",
    "rig3_offsets_and_drift",
    "rig4_validate_and_decide",
    "rig5_design_for_the_disturbance",
    "rig6_export_and_test",
    "rig7_commission",
)
# Pages that are numbered sections of a chapter (``sections:`` under it in _toc.yml): the
# chapter's stem and the page's place among its section pages. Sphinx numbers such a page
# after the chapter's own sections: chapter 9 with 12 sections makes its first page 9.13.
SECTIONS = {"05c_many_sensors": ("05b_own_structure", 1)}

_SOLUTION = re.compile(
    r"^(?P<f>`{3,}):?\{solution-start\}.*?^(?P=f)\{solution-end\}[^\n]*\n(?P=f)[ \t]*$"
    r"|^(?P<g>`{3,}):?\{solution\}.*?^(?P=g)[ \t]*$",
    re.MULTILINE | re.DOTALL,
)
_FENCE = re.compile(r"^\s*(?P<f>`{3,}|~{3,}|:{3,})\s*(?P<rest>.*)$")
#: directives whose body is code (or a file's text), not prose
_CODE_DIRECTIVES = ("code-cell", "code-block", "code", "literalinclude", "eval-rst")
#: directives whose argument is prose the page shows (a title, a caption); the others' is a
#: name, a label or a path
_TITLED = ("exercise", "exercise-start", "admonition", "list-table", "table", "topic", "sidebar")
_OPTION = re.compile(r"^\s*:[\w-]+:[^\n]*$", re.MULTILINE)
_DISPLAY_MATH = re.compile(r"\$\$.*?\$\$(?:\s*\([\w-]+\))?", re.DOTALL)
_INLINE_MATH = re.compile(r"(?<![\\$])\$[^$\n]+?\$")
_ROLE = re.compile(r"\{(?P<role>[\w:-]+)\}`(?P<body>[^`]*)`")
_INLINE_CODE = re.compile(r"`[^`\n]+`")
_HTML = re.compile(r"<!--.*?-->|<[^>\n]+>", re.DOTALL)
_FRONT_MATTER = re.compile(r"\A---\n.*?\n---\n", re.DOTALL)
_WORD = re.compile(r"[^\W\d_]+(?:['’-][^\W\d_]+)*|\d+(?:[.,]\d+)*")


def _role(match: re.Match[str]) -> str:
    """A role as the reader sees it, in words: a glued number, a term, a reference."""
    role, body = match.group("role"), match.group("body")
    if role.startswith("cite:t"):
        return "Author"  # {cite:t} prints the authors' names; {cite:p} a bracketed label
    if role.startswith("cite"):
        return ""
    if role in ("term", "ref", "doc") and "<" in body:
        return body.split("<", 1)[0]  # the link's own text
    if role in ("term",):
        return body
    if role in ("numref",):
        return "Table 1"  # "Fig. 3.2", "Table 4.1": two words
    if role.startswith("glue") or role in ("eq", "ref", "doc"):
        return "1"  # one number or one title-like word
    return ""  # {func}, {class}, {mod}, ...: code


def _without_code(text: str) -> str:
    """The text without code blocks and without the fence lines of directives.

    A fence line that opens a directive (```` ```{name} ````) is dropped and its body kept
    (captions, exercise statements and tables are prose), unless the directive holds code
    (:data:`_CODE_DIRECTIVES`); a bare fence closes the innermost open directive of the
    same fence, or else opens a code block, which is dropped up to its closing fence.
    """
    kept: list[str] = []
    directives: list[str] = []  # the fences of the open directives, innermost last
    code_fence: str | None = None
    for line in text.splitlines():
        match = _FENCE.match(line)
        if code_fence is not None:
            if match and match["f"] == code_fence and not match["rest"]:
                code_fence = None
            continue
        if not match:
            kept.append(line)
            continue
        fence, rest = match["f"], match["rest"]
        name = re.match(r"\{([\w:-]+)\}", rest)
        if name and name.group(1) not in _CODE_DIRECTIVES:
            directives.append(fence)
            if name.group(1) in _TITLED:
                kept.append(rest[name.end() :])  # the title or caption the page shows
        elif not rest and directives and directives[-1] == fence:
            directives.pop()
        else:
            code_fence = fence  # a code block, or a directive whose body is code
    return "\n".join(kept)


def prose_words(markdown: str) -> int:
    """The words a reader reads in MyST markdown: no code, maths, options or markup.

    Examples
    --------
    >>> prose_words("Two words.\\n\\n```python\\nx = 1 + 2\\n```\\n$a + b$ {cite:p}`ljung`")
    2
    >>> prose_words("```{glue:figure} fig-a\\n:name: fig-a\\n\\nA caption of five words.\\n```")
    5
    """
    text = _FRONT_MATTER.sub("", markdown)
    text = _without_code(text)
    text = _OPTION.sub("", text)
    text = _DISPLAY_MATH.sub("", text)
    text = _INLINE_MATH.sub("", text)
    text = _ROLE.sub(_role, text)
    text = _INLINE_CODE.sub("", text)
    text = _HTML.sub("", text)
    return len(_WORD.findall(text))


def split_solutions(markdown: str) -> tuple[str, str]:
    """(the text without the worked solutions, the solutions' text)."""
    solutions = "\n\n".join(m.group(0) for m in _SOLUTION.finditer(markdown))
    return _SOLUTION.sub("", markdown), solutions


def markdown_of(path: Path) -> str:
    """A page's markdown: a notebook's markdown cells in order (code cells left out, the
    cells of a solution that spans several kept in order), or a MyST file's text."""
    if path.suffix == ".ipynb":
        cells = json.loads(path.read_text(encoding="utf-8"))["cells"]
        return "\n\n".join("".join(c["source"]) for c in cells if c["cell_type"] == "markdown")
    return path.read_text(encoding="utf-8")


def _own_sections(stem: str) -> int:
    """How many sections (``##`` headings) a chapter's notebook has in its markdown."""
    cells = json.loads((BOOK / f"{stem}.ipynb").read_text(encoding="utf-8"))["cells"]
    text = "\n".join("".join(c["source"]) for c in cells if c["cell_type"] == "markdown")
    inside, count = False, 0
    for line in text.splitlines():
        if line.lstrip().startswith(("```", "~~~")):
            inside = not inside
        elif not inside and line.startswith("## "):
            count += 1
    return count


@dataclass(frozen=True)
class Chapter:
    """One page of the syllabus: its words and minutes, and its nbval run time (s)."""

    file: str
    title: str
    words: int
    solution_words: int
    run_s: float | None

    @property
    def number(self) -> str | None:
        """The page's number in the book ("9", or "9.1" for a section), None if unnumbered."""
        stem = Path(self.file).stem
        if stem in SECTIONS:
            chapter, place = SECTIONS[stem]
            return f"{NUMBERED.index(chapter) + 1}.{_own_sections(chapter) + place}"
        return str(NUMBERED.index(stem) + 1) if stem in NUMBERED else None

    @property
    def label(self) -> str:
        """The number of a chapter, a link to an unnumbered page (by its title)."""
        return self.number if self.number else f"{{doc}}`{Path(self.file).stem}`"

    @property
    def reading_min(self) -> int:
        return math.ceil(self.words / WORDS_PER_MINUTE)

    @property
    def solutions_min(self) -> int:
        return math.ceil(self.solution_words / WORDS_PER_MINUTE)


def _title(markdown: str, file: str) -> str:
    match = re.search(r"^# (.+)$", markdown, re.MULTILINE)
    return match.group(1).strip() if match else file


def measure(file: str, run_s: float | None, book: Path = BOOK) -> Chapter:
    """The chapter's words (without and within its solutions) and the given run time."""
    markdown = markdown_of(book / file)
    text, solutions = split_solutions(markdown)
    return Chapter(file, _title(markdown, file), prose_words(text), prose_words(solutions), run_s)


def run_times_from_record(path: Path) -> tuple[dict[str, float], str]:
    """Each notebook's nbval time (s) of a passed run, and a line saying which run."""
    record = json.loads(path.read_text(encoding="utf-8"))
    rows = [row for row in record["notebooks"] if row.get("result") == "passed"]
    finished = max((row["finished_utc"] for row in rows), default="—")
    return (
        {row["notebook"]: round(float(row["seconds"]), 1) for row in rows},
        f"nbval's runs recorded up to {finished}, Python {record['python']}",
    )


def run_times_from_page(page: str) -> tuple[dict[str, float], str]:
    """The run times and their source line already on the page (to keep them)."""
    files = {Path(f).stem: f for _, _, week in SYLLABUS for f in week}
    times = {}
    row = re.compile(
        r"^\* - (?:\d+\. )?\{doc\}`(?P<stem>[\w.]+)`\n(?:  - .*\n){3}  - (?P<run>\S+)$", re.M
    )
    for match in row.finditer(page):
        if match.group("run") != "—":
            times[files[match.group("stem")]] = float(match.group("run"))
    source = re.search(r"^Run times: (?P<s>.+?)\.$", page, re.MULTILINE)
    return times, source.group("s") if source else "not recorded"


def _row(*cells: object) -> str:
    first, *rest = (str(c) for c in cells)
    return "\n".join([f"* - {first}", *(f"  - {c}" for c in rest)])


def render(chapters: dict[str, Chapter], source: str) -> str:
    """The generated block: the weeks, then the chapters, with what each number is."""

    def run(ch: Chapter) -> str:
        return "—" if ch.run_s is None else f"{ch.run_s:.1f}"

    weeks = [
        "```{list-table} The ten weeks: each week's pages, their reading time (prose at "
        f"{WORDS_PER_MINUTE} words a minute, without the worked solutions) and the time "
        "nbval took to run them.",
        ":header-rows: 1",
        ":name: tab-course-weeks",
        "",
        _row("week", "topic", "chapters", "reading (min)", "solutions (min)", "run (s)"),
    ]
    for week, topic, files in SYLLABUS:
        pages = [chapters[f] for f in files]
        labels = ", ".join(p.label for p in pages)
        runs = [p.run_s for p in pages if p.file.endswith(".ipynb")]
        weeks.append(
            _row(
                week,
                topic,
                labels,
                sum(p.reading_min for p in pages),
                sum(p.solutions_min for p in pages),
                "—" if None in runs or not runs else f"{sum(runs):.0f}",
            )
        )
    weeks.append("```")
    table = [
        "```{list-table} Every page of the syllabus: prose words (text, captions, tables and "
        "exercise statements; no code, no maths), reading time, the worked solutions' "
        "reading time, and nbval's run time from a fresh kernel (— : not a notebook, or no "
        "passed run recorded).",
        ":header-rows: 1",
        ":name: tab-course-chapters",
        "",
        _row("chapter", "words", "reading (min)", "solutions (min)", "run (s)"),
    ]
    for _, _, files in SYLLABUS:
        for f in files:
            ch = chapters[f]
            number = f"{ch.number}. " if ch.number else ""
            table.append(
                "\n".join(
                    [
                        f"* - {number}{{doc}}`{Path(f).stem}`",
                        f"  - {ch.words}",
                        f"  - {ch.reading_min}",
                        f"  - {ch.solutions_min}",
                        f"  - {run(ch)}",
                    ]
                )
            )
    table.append("```")
    total_read = sum(c.reading_min for c in chapters.values())
    total_sol = sum(c.solutions_min for c in chapters.values())
    runs = [c.run_s for c in chapters.values() if c.run_s is not None]
    missing = sum(c.file.endswith(".ipynb") and c.run_s is None for c in chapters.values())
    summary = (
        f"In all: {total_read} minutes of reading, {total_sol} more for the worked "
        f"solutions, and {sum(runs) / 60:.1f} minutes of running the {len(runs)} notebooks "
        "with a recorded run"
        + (
            f" ({missing} without one: run `pytest book/` and this script again)."
            if missing
            else "."
        )
    )
    return "\n".join(
        [
            START,
            "<!-- written by scripts/reading_times.py: do not edit by hand -->",
            "",
            *weeks,
            "",
            *table,
            "",
            summary,
            "",
            f"Run times: {source}.",
            END,
        ]
    )


def generated(page: str, times: Path | None) -> str:
    """The page with its block regenerated (run times from `times`, else from the page)."""
    if START not in page or END not in page:
        raise ValueError(f"{PAGE.name} has no {START} … {END} block")
    if times is not None and times.is_file():
        run_s, source = run_times_from_record(times)
    else:
        run_s, source = run_times_from_page(page)
    files = [f for _, _, week in SYLLABUS for f in week]
    chapters = {f: measure(f, run_s.get(f) if f.endswith(".ipynb") else None) for f in files}
    head, rest = page.split(START, 1)
    tail = rest.split(END, 1)[1]
    return head + render(chapters, source) + tail


# ------------------------------------------------------------ pictures against words
#: At most this many words of prose per figure on a chapter page (issue "a picture where
#: words are long"): prose outside code cells, folded blocks and worked solutions.
WORDS_PER_FIGURE = 700
_DIRECTIVE_OPEN = re.compile(r"^\s*(?P<f>`{3,}|:{3,})\s*\{(?P<name>[\w:-]+)\}")
_FIGURE_MARKUP = re.compile(r"^\s*(?:`{3,}|:{3,})\{(?:glue:figure|figure)\}|!\[[^\]]*\]\(", re.M)
#: tags of a code cell whose outputs the reader does not see unfolded
_UNSEEN = {"remove-output", "remove-cell", "hide-output", "hide-cell"}


def unfolded(markdown: str) -> str:
    """The markdown without its folded blocks (a directive with ``:class: dropdown``, or a
    ``{dropdown}``/``{toggle}``): what a reader sees without a click."""
    lines, kept, i = markdown.splitlines(), [], 0
    while i < len(lines):
        match = _DIRECTIVE_OPEN.match(lines[i])
        if match:
            j = i + 1
            while j < len(lines) and re.match(r"^\s*:[\w-]+:", lines[j]):
                j += 1
            options = "\n".join(lines[i + 1 : j])
            if match["name"] in ("dropdown", "toggle") or re.search(r":class:.*dropdown", options):
                fence, depth, k = match["f"], 0, i + 1
                while k < len(lines):  # to the fence that closes this directive
                    inner = re.match(r"^\s*(`{3,}|:{3,})\s*(.*)$", lines[k])
                    if inner and inner.group(1) == fence:
                        if not inner.group(2):
                            if depth == 0:
                                break
                            depth -= 1
                        elif inner.group(2).startswith("{"):
                            depth += 1
                    k += 1
                i = k + 1
                continue
        kept.append(lines[i])
        i += 1
    return "\n".join(kept)


def words_and_figures(path: Path) -> tuple[int, int]:
    """A notebook page's unfolded prose words (no code, no folded blocks, no solutions) and
    its figures: the images its visible code cells show, and the ``{figure}``,
    ``{glue:figure}`` and ``![…](…)`` of its unfolded markdown.

    Examples
    --------
    >>> words, figures = words_and_figures(BOOK / "00_one_mode.ipynb")
    >>> figures >= 1 and words / figures <= WORDS_PER_FIGURE
    True
    """
    cells = json.loads(path.read_text(encoding="utf-8"))["cells"]
    markdown = "\n\n".join("".join(c["source"]) for c in cells if c["cell_type"] == "markdown")
    text = unfolded(split_solutions(markdown)[0])
    figures = len(_FIGURE_MARKUP.findall(text))
    for cell in cells:
        if cell["cell_type"] != "code" or _UNSEEN & set(cell.get("metadata", {}).get("tags", [])):
            continue
        for output in cell.get("outputs", []):
            data = output.get("data", {})
            figures += "image/png" in data or "image/svg+xml" in data
    return prose_words(text), figures


def figures_table(book: Path = BOOK) -> list[tuple[str, int, int]]:
    """(page, words, figures) for every chapter notebook of the book (numbered pages)."""
    rows = []
    for stem in NUMBERED:
        path = book / f"{stem}.ipynb"
        if path.is_file():
            rows.append((stem, *words_and_figures(path)))
    for stem in SECTIONS:
        rows.append((stem, *words_and_figures(book / f"{stem}.ipynb")))
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--times", type=Path, default=TIMES, help="nbval's timing record")
    parser.add_argument("--check", action="store_true", help="compare, write nothing")
    parser.add_argument(
        "--figures", action="store_true", help="print each chapter's words per figure"
    )
    args = parser.parse_args(argv)
    if args.figures:
        for stem, words, figures in figures_table():
            ratio = words / figures if figures else float("inf")
            flag = "" if ratio <= WORDS_PER_FIGURE else f"  > {WORDS_PER_FIGURE}"
            print(f"{stem:32s} {words:6d} words {figures:3d} figures {ratio:6.0f}{flag}")
        return 0
    page = PAGE.read_text(encoding="utf-8")
    if args.check:
        fresh = generated(page, None)  # the page's own run times: only the reading is checked
        if fresh != page:
            print(f"{PAGE} is out of date: run python scripts/reading_times.py", file=sys.stderr)
            return 1
        return 0
    PAGE.write_text(generated(page, args.times), encoding="utf-8")
    print(f"wrote {PAGE.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
