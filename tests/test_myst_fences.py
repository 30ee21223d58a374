"""No directive of the book is shown as raw MyST because of its first line.

CommonMark forbids a backtick in the info string of a backtick fence: a line such as
```` ```{list-table} A title with {doc}`x` ```` is then no fence at all, and the page shows
the directive, its options and its rows as text (the notation page did, issue 29). A title
that needs a role goes into the prose before the directive (or the fence uses tildes).
"""

from __future__ import annotations

import re
from pathlib import Path

import nbformat
import pytest

ROOT = Path(__file__).resolve().parents[1]
BOOK = ROOT / "book"
FENCE = re.compile(r"^\s*(`{3,})\{[\w:-]+\}(.*)$")
PAGES = sorted(
    p for p in [*BOOK.glob("*.md"), *BOOK.glob("labs/*.md"), *BOOK.glob("*.ipynb"),
                *BOOK.glob("labs/*.ipynb")]
    if "_build" not in p.parts
)  # fmt: skip


def _markdown(path: Path) -> list[tuple[str, str]]:
    if path.suffix == ".md":
        return [("", path.read_text(encoding="utf-8"))]
    nb = nbformat.read(path, as_version=4)
    return [(f"cell {c.get('id', i)}: ", c.source) for i, c in enumerate(nb.cells)
            if c.cell_type == "markdown"]  # fmt: skip


def offending(text: str) -> list[str]:
    """The directive lines of ``text`` whose info string holds a backtick."""
    return [ln for ln in text.splitlines() if (m := FENCE.match(ln)) and "`" in m.group(2)]


def test_offending_finds_a_role_in_a_title():
    assert offending("```{list-table} Control, see {doc}`x`.\n:header-rows: 1\n```") != []
    assert offending("```{list-table} Control.\n:header-rows: 1\n```") == []
    assert offending("````{solution} ex-a\n```python\nx = 1\n```\n````") == []


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_no_directive_title_holds_a_backtick(page):
    bad = [where + ln[:80] for where, text in _markdown(page) for ln in offending(text)]
    assert not bad, f"{page.name}: a backtick ends the fence's info string: {bad}"
