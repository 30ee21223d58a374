"""The API reference appendix (book/api/**.md) covers every public module of every layer."""

import importlib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "cvib"


def _split_module(init: Path) -> bool:
    """A package whose modules are all private is one module read as its steps
    (``cvib/subspace/``): its ``__init__`` is the public module."""
    return init.parent != PACKAGE and all(p.name.startswith("_") for p in init.parent.glob("*.py"))


#: Every public module, subpackages included, as its path below cvib/ (``sim/rig``).
PUBLIC = sorted(
    {
        p.relative_to(PACKAGE).with_suffix("").as_posix()
        for p in PACKAGE.rglob("*.py")
        if not any(part.startswith("_") for part in p.relative_to(PACKAGE).parts)
    }
    | {
        p.parent.relative_to(PACKAGE).as_posix()
        for p in PACKAGE.rglob("__init__.py")
        if _split_module(p)
    }
)


def test_the_scan_reaches_the_subpackages():
    assert {"subspace", "sim/rig", "book/paper", "book/views"} <= set(PUBLIC)


@pytest.mark.parametrize("path", PUBLIC)
def test_every_public_module_has_an_api_page(path):
    name = "cvib." + path.replace("/", ".")
    page = ROOT / "book" / "api" / f"{path}.md"
    assert page.exists(), f"{name} has no API page: add book/api/{path}.md and a toc entry"
    text = page.read_text()
    assert f".. automodule:: {name}\n" in text and ":members:" in text
    assert f"file: api/{path}\n" in (ROOT / "_toc.yml").read_text(), f"api/{path} not in _toc.yml"
    assert f"<api/{path}>" in (ROOT / "book" / "api.md").read_text()
    module = importlib.import_module(name)
    # autodoc documents exactly the names in __all__, so every module must have one
    assert isinstance(getattr(module, "__all__", None), list | tuple), f"{name}.__all__"
    missing = [n for n in module.__all__ if not hasattr(module, n)]
    assert not missing, f"{name}.__all__ names what it does not define: {missing}"


def test_no_page_is_left_without_a_module():
    pages = {
        p.relative_to(ROOT / "book" / "api").with_suffix("").as_posix()
        for p in (ROOT / "book" / "api").rglob("*.md")
    }
    assert pages == set(PUBLIC)


@pytest.mark.parametrize(
    "module, constant",
    [
        ("cvib.book.paper", "CITATION"),
        ("cvib.book.paper", "DOI"),
        ("cvib.book.studies", "HAND_W"),
        ("cvib.book.studies", "TWO_MODE_ZETA"),
    ],
)
def test_public_constants_carry_a_doc_comment(module, constant):
    # autodoc shows a module constant's ``#:`` comment; a constant without one is listed bare
    source = (ROOT / (module.replace(".", "/") + ".py")).read_text().splitlines()
    line = next(i for i, s in enumerate(source) if s.startswith(f"{constant} = "))
    assert source[line - 1].startswith("#:"), f"{module}.{constant} has no #: doc comment"
