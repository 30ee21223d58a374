"""The course map (book/course.md): its measured tables are up to date with the chapters, every
chapter of the book is in the syllabus once, and the word count counts prose only."""

from __future__ import annotations

import importlib.util
import json
import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "reading_times.py"


def _load():
    spec = importlib.util.spec_from_file_location("cvib_reading_times_script", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclass looks its module up there
    spec.loader.exec_module(module)
    return module


rt = _load()


def test_the_page_is_up_to_date():
    """Reading times recomputed from the chapters as they are now (run times as on the page:
    they are measured by nbval and vary by machine). After editing a chapter's markdown, run
    `python scripts/reading_times.py`."""
    page = rt.PAGE.read_text(encoding="utf-8")
    assert rt.generated(page, None) == page, "run python scripts/reading_times.py"
    assert rt.main(["--check"]) == 0


def test_every_chapter_is_in_the_syllabus_once():
    toc = (ROOT / "_toc.yml").read_text(encoding="utf-8")
    files = [f for _, _, week in rt.SYLLABUS for f in week]
    assert len(files) == len(set(files))
    assert [w for w, _, _ in rt.SYLLABUS] == list(range(1, 11))
    # the numbered parts only (the Labs and the Appendices are not numbered)
    numbered = "".join(p for p in toc.split("  - caption: ") if "numbered: true" in p)
    chapters = re.findall(r"^      - file: (\S+)", numbered, re.MULTILINE)
    assert tuple(chapters) == rt.NUMBERED  # the book's chapter numbers
    sections = re.findall(r"^          - file: (\S+)", numbered, re.MULTILINE)
    assert set(sections) == set(rt.SECTIONS)  # and its numbered sections
    chapters += sections
    for stem in chapters:
        assert any(Path(f).stem == stem for f in files), stem
    for f in files:
        assert (rt.BOOK / f).is_file(), f
        assert f"file: {Path(f).stem}\n" in toc or Path(f).stem == "intro", f
    assert "file: course\n" in toc


def test_run_times_come_from_passed_nbval_runs(tmp_path):
    record = tmp_path / "nbval_times.json"
    record.write_text(
        json.dumps(
            {
                "python": "3.11.7",
                "notebooks": [
                    {
                        "notebook": "00_one_mode.ipynb",
                        "seconds": 12.34,
                        "result": "passed",
                        "finished_utc": "2026-12-25 01:06 UTC",
                    },
                    {
                        "notebook": "01_beam_model.ipynb",
                        "seconds": 99.0,
                        "result": "failed",
                        "finished_utc": "2026-12-25 02:06 UTC",
                    },
                ],
            }
        )
    )
    times, source = rt.run_times_from_record(record)
    assert times == {"00_one_mode.ipynb": 12.3}
    assert source == "nbval's runs recorded up to 2026-12-25 01:06 UTC, Python 3.11.7"
    page = rt.generated(rt.PAGE.read_text(encoding="utf-8"), record)
    assert rt.run_times_from_page(page) == (times, source)  # what the page keeps
    week1 = re.search(r"^\* - 1\n(?:  - .*\n){4}  - (\S+)$", page, re.MULTILINE).group(1)
    assert week1 == "12"  # intro (a page, no run) + chapter 1
    week2 = re.search(r"^\* - 2\n(?:  - .*\n){4}  - (\S+)$", page, re.MULTILINE).group(1)
    assert week2 == "—"  # chapter 2 has no passed run


@pytest.mark.parametrize(
    ("markdown", "words"),
    [
        ("One two three.", 3),
        ("Text.\n\n```python\nx = [1, 2, 3]\n```\n\nMore text.", 3),
        ("```\nplain code block\n```\nafter", 1),
        ("$$\na + b = c\n$$ (eq-x)\n\nand $x^2$ inline", 2),
        ("A {term}`Kalman filter` and a {term}`gain <LQR>` {cite:p}`ljung1999system`.", 6),
        ("It is {glue:text}`f1` Hz (`cvib.n4sid`, {func}`cvib.design`).", 4),
        ("```{glue:figure} fig-x\n:name: fig-x\n\nThe caption words.\n```", 3),
        ("````{exercise} Title here\n:label: ex-a\n\nDo it.\n\n```python\nx = 1\n```\n````", 4),
        ("```{list-table} A caption.\n:header-rows: 1\n\n* - cell\n```", 3),
        ("```{solution-start} ex-a\n:class: dropdown\n```\nprose", 1),
        ("```{code-cell} ipython3\nimport numpy as np\n```\nprose", 1),
        ("---\njupytext: {}\n---\n\n# Title", 1),
        ("<!-- a comment -->\n<b>bold</b>", 1),
    ],
)
def test_prose_words(markdown, words):
    assert rt.prose_words(markdown) == words


def test_solutions_are_counted_apart():
    markdown = (
        "```{exercise} Q\n:label: ex-q\n\nAsk one thing.\n```\n\n"
        "```{solution-start} ex-q\n:class: dropdown\n```\n\nThe answer is four words.\n\n"
        "```{solution-end}\n```\n\n"
        "````{solution} ex-r\n:class: dropdown\n\nAlso\n\n```python\nx = 1\n```\n````\n\nAfter."
    )
    text, solutions = rt.split_solutions(markdown)
    assert rt.prose_words(text) == 5  # "Q", "Ask one thing.", "After."
    assert rt.prose_words(solutions) == 6  # "The answer is four words.", "Also"
    chapter = rt.Chapter("x.ipynb", "x", 201, 0, None)
    assert (chapter.reading_min, chapter.solutions_min) == (2, 0)  # rounded up


def test_a_figure_for_every_700_words():
    """Every chapter page (the replication report is a MyST page of tables and is left out)
    shows at least one figure per `rt.WORDS_PER_FIGURE` words of unfolded prose."""
    rows = rt.figures_table()
    assert {stem for stem, _, _ in rows} == {
        stem for stem in (*rt.NUMBERED, *rt.SECTIONS) if (rt.BOOK / f"{stem}.ipynb").is_file()
    }
    heavy = [
        f"{stem}: {words} words, {figures} figures"
        for stem, words, figures in rows
        if words > rt.WORDS_PER_FIGURE * figures
    ]
    assert not heavy, f"more than {rt.WORDS_PER_FIGURE} words per figure: {heavy}"


def test_the_figure_count_sees_what_the_reader_sees():
    page = "\n".join(
        [
            "Some words here.",
            "```{dropdown} Folded",
            "Hidden words ![a](b.png) and more.",
            "```",
            "```{glue:figure} fig-x",
            ":name: fig-x",
            "",
            "A caption.",
            "```",
            ":::{note}",
            ":class: dropdown",
            "Also folded.",
            ":::",
        ]
    )
    text = rt.unfolded(page)
    assert "Hidden" not in text and "Also folded" not in text and "A caption." in text
    assert len(rt._FIGURE_MARKUP.findall(text)) == 1
