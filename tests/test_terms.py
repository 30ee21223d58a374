"""Every glossary term is linked to the glossary, or defined in bold or italics, where the
book first uses it (in the order of the table of contents)."""

from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
BOOK = ROOT / "book"
#: pages that are reference material, not reading: a term there is not a first use
REFERENCE = ("glossary", "notation", "references", "changelog", "status")
_ROLE = re.compile(r"\{(?P<role>[\w:-]+)\}`(?P<body>[^`]*)`")
LINK_OPEN, LINK_CLOSE = "\x01", "\x02"


def _reading_times():
    spec = importlib.util.spec_from_file_location(
        "cvib_terms_rt", ROOT / "scripts" / "reading_times.py"
    )
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


rt = _reading_times()


def glossary_terms() -> list[str]:
    text = (BOOK / "glossary.md").read_text(encoding="utf-8")
    block = text.split("```{glossary}", 1)[1].split("\n```", 1)[0]
    return [line.strip() for line in block.splitlines() if line and not line[0].isspace()]


def reading_order() -> list[str]:
    toc = yaml.safe_load((ROOT / "_toc.yml").read_text(encoding="utf-8"))
    files = [toc["root"]]
    for part in toc["parts"]:
        for chapter in part["chapters"]:
            files += [chapter["file"], *(s["file"] for s in chapter.get("sections", []))]
    return [f for f in files if not f.startswith("api") and f not in REFERENCE]


def _prose(page: str) -> str:
    """A page's prose with each {term} link marked, other roles, code and maths blanked."""
    path = BOOK / f"{page}.ipynb"
    path = path if path.is_file() else BOOK / f"{page}.md"
    text = rt._without_code(rt.markdown_of(path))
    text = rt._DISPLAY_MATH.sub(" ", text)
    text = rt._INLINE_MATH.sub(" ", text)
    text = _ROLE.sub(
        lambda m: LINK_OPEN + m["body"].split("<")[0] + LINK_CLOSE if m["role"] == "term" else " ",
        text,
    )
    return rt._OPTION.sub("", rt._INLINE_CODE.sub(" ", text))


def first_uses() -> list[tuple[str, str, bool, str]]:
    """(term, page, linked or defined, context) of each term's first use."""
    pages = [(page, _prose(page)) for page in reading_order()]
    found = []
    for term in glossary_terms():
        pattern = re.compile(r"(?<![\w-])" + re.escape(term) + r"(?![\w-])", re.IGNORECASE)
        for page, text in pages:
            match = pattern.search(text)
            if match:
                before = text[: match.start()]
                linked = before.rfind(LINK_OPEN) > before.rfind(LINK_CLOSE)
                defined = before.endswith(("*", "("))
                context = text[max(0, match.start() - 50) : match.end() + 30]
                found.append((term, page, linked or defined, " ".join(context.split())))
                break
    return found


def test_the_glossary_is_read():
    terms = glossary_terms()
    assert len(terms) > 40 and "Kalman filter" in terms and "aliasing" in terms


def test_every_term_is_linked_or_defined_at_first_use():
    bare = [f"{t!r} on {page}: …{ctx}…" for t, page, ok, ctx in first_uses() if not ok]
    assert not bare, "link these first uses with {term}`…` (or define them in bold): " + "; ".join(
        bare
    )
