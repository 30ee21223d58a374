"""The API reference appendix (book/api/*.md) covers every public module of cvib."""

import importlib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PUBLIC = sorted(p.stem for p in (ROOT / "cvib").glob("*.py") if not p.stem.startswith("_"))


@pytest.mark.parametrize("name", PUBLIC)
def test_every_public_module_has_an_api_page(name):
    page = ROOT / "book" / "api" / f"{name}.md"
    assert page.exists(), f"cvib.{name} has no API page: add book/api/{name}.md and a toc entry"
    text = page.read_text()
    assert f".. automodule:: cvib.{name}" in text and ":members:" in text
    assert f"api/{name}" in (ROOT / "_toc.yml").read_text(), f"api/{name} not in _toc.yml"
    assert f"<api/{name}>" in (ROOT / "book" / "api.md").read_text()
    module = importlib.import_module(f"cvib.{name}")
    # autodoc documents exactly the names in __all__, so every module must have one
    assert isinstance(getattr(module, "__all__", None), list | tuple), f"cvib.{name}.__all__"
    missing = [n for n in module.__all__ if not hasattr(module, n)]
    assert not missing, f"cvib.{name}.__all__ names what it does not define: {missing}"
