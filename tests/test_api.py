"""The shape of cvib's API: what a module defines is in its ``__all__``, no core module is
longer than a reader can hold (1,200 lines), and no two public classes share a name.

Read from the source with :mod:`ast` (nothing is imported): autodoc and
``tests/test_docstrings.py`` see exactly the names in ``__all__``, so a public function left
out of it silently drops out of the API reference and of the docstring check. Each check is
a small function of source text, and is first shown to flag a synthetic bad case.
"""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "cvib"
#: Every module of cvib, subpackages and private modules included.
MODULES = sorted(PACKAGE.rglob("*.py"))
#: The core a user with measured data reads: cvib/*.py and the subspace package's steps.
CORE = sorted([*PACKAGE.glob("*.py"), *(PACKAGE / "subspace").glob("*.py")])
MAX_LINES = 1200


def _name(path: Path) -> str:
    return path.relative_to(ROOT).as_posix()


def left_out_of_all(source: str) -> list[str]:
    """Public top-level functions and classes that ``source`` defines but leaves out of its
    ``__all__`` (every one of them, if it has no ``__all__``); imported names do not count."""
    tree = ast.parse(source)
    exported: set[str] = set()
    for node in tree.body:
        targets = node.targets if isinstance(node, ast.Assign) else [getattr(node, "target", None)]
        if isinstance(node, ast.Assign | ast.AnnAssign | ast.AugAssign) and any(
            isinstance(t, ast.Name) and t.id == "__all__" for t in targets
        ):
            # a literal list or tuple of strings (ast.literal_eval raises on anything else)
            exported |= set(ast.literal_eval(node.value))
    defined = [
        node.name
        for node in tree.body
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef)
        and not node.name.startswith("_")
    ]
    return [name for name in defined if name not in exported]


def public_classes(source: str) -> list[str]:
    """The public top-level classes that ``source`` defines."""
    return [
        node.name
        for node in ast.parse(source).body
        if isinstance(node, ast.ClassDef) and not node.name.startswith("_")
    ]


def shared_class_names(sources: dict[str, str]) -> dict[str, list[str]]:
    """Public class names defined in more than one of ``sources`` (module name -> source)."""
    where = defaultdict(list)
    for module, source in sources.items():
        for name in public_classes(source):
            where[name].append(module)
    return {name: modules for name, modules in where.items() if len(modules) > 1}


def too_long(sources: dict[str, str], limit: int = MAX_LINES) -> dict[str, int]:
    """The modules of ``sources`` longer than ``limit`` lines, with their lengths."""
    lengths = {module: len(source.splitlines()) for module, source in sources.items()}
    return {module: n for module, n in lengths.items() if n > limit}


# ----------------------------------------------------------- the detectors can fail
def test_the_detectors_flag_a_synthetic_bad_case():
    source = (
        "from math import sqrt\n"
        "import os\n"
        "__all__ = ['Shown', 'shown']\n"
        "class Shown: pass\n"
        "def shown(): pass\n"
        "def hidden(): pass\n"
        "class Hidden: pass\n"
        "async def waited(): pass\n"
        "def _private(): pass\n"
        "class _Private: pass\n"
    )
    assert left_out_of_all(source) == ["hidden", "Hidden", "waited"]
    assert left_out_of_all("def f(): pass\n") == ["f"]  # no __all__ at all
    assert (
        left_out_of_all("__all__ = ['f']\n__all__ += ['g']\ndef f(): pass\ndef g(): pass\n") == []
    )
    with pytest.raises(ValueError):  # an __all__ the check cannot read fails loudly
        left_out_of_all("__all__ = names()\ndef f(): pass\n")
    assert shared_class_names(
        {"a": "class Record: pass\nclass _Helper: pass\n", "b": "class Record: pass\n"}
    ) == {"Record": ["a", "b"]}
    assert shared_class_names({"a": "class _Helper: pass\n", "b": "class _Helper: pass\n"}) == {}
    assert too_long({"long": "x = 1\n" * (MAX_LINES + 1), "short": "x = 1\n" * MAX_LINES}) == {
        "long": MAX_LINES + 1
    }


def test_the_scan_reaches_every_layer():
    names = {_name(p) for p in MODULES}
    assert {
        "cvib/__init__.py",
        "cvib/records.py",
        "cvib/sim/rig.py",
        "cvib/book/paper.py",
    } <= names
    core = {_name(p) for p in CORE}
    assert "cvib/lqg.py" in core and "cvib/sim/rig.py" not in core


# ------------------------------------------------------------------------ the API
@pytest.mark.parametrize("path", MODULES, ids=_name)
def test_every_public_function_and_class_is_in_all(path):
    missing = left_out_of_all(path.read_text(encoding="utf-8"))
    assert not missing, (
        f"{_name(path)} defines {missing} but leaves them out of __all__: add them (the API "
        "reference and tests/test_docstrings.py see only __all__) or give them a leading _"
    )


def test_no_core_module_is_longer_than_1200_lines():
    long = too_long({_name(p): p.read_text(encoding="utf-8") for p in CORE})
    assert not long, (
        f"core modules over {MAX_LINES} lines: {long}; a core module is one step a reader can "
        "name and read in an hour (see DESIGN.md): split it into a package of its steps"
    )


def test_no_two_public_classes_share_a_name():
    shared = shared_class_names({_name(p): p.read_text(encoding="utf-8") for p in MODULES})
    assert not shared, f"public classes defined under one name in several modules: {shared}"
