"""Every public function, method and dataclass of cvib documents each of its parameters.

Modelled on python-control's docstring test: a parameter that is not named in the
numpydoc ``Parameters`` (or, for dataclasses, ``Parameters``/``Attributes``) section fails.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import pkgutil
import re
from pathlib import Path

import pytest

import cvib

ROOT = Path(__file__).resolve().parents[1]


def _public_modules():
    """Every public module of cvib, the subpackages' too (``cvib.sim.rig``)."""
    yield cvib
    for info in pkgutil.walk_packages(cvib.__path__, prefix="cvib."):
        if not any(part.startswith("_") for part in info.name.split(".")):
            yield importlib.import_module(info.name)


def test_the_scan_reaches_every_layer():
    names = {m.__name__ for m in _public_modules()}
    assert {"cvib.subspace", "cvib.sim", "cvib.sim.rig", "cvib.book.paper"} <= names
    on_disk = {
        ".".join(p.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")
        for p in (ROOT / "cvib").rglob("*.py")
        if not any(part.startswith("_") for part in p.relative_to(ROOT / "cvib").parts[:-1])
        and not (p.stem.startswith("_") and p.stem != "__init__")
    }
    assert names == on_disk


def _public_objects():
    for module in _public_modules():
        for name in getattr(module, "__all__", []):
            obj = getattr(module, name)
            if inspect.isfunction(obj) or inspect.isclass(obj):
                if getattr(obj, "__module__", None) != module.__name__:
                    continue  # re-exported from elsewhere; checked where it is defined
                yield f"{module.__name__}.{name}", obj
                if inspect.isclass(obj):
                    for meth_name, meth in vars(obj).items():
                        if meth_name.startswith("_"):
                            continue
                        if isinstance(meth, (staticmethod, classmethod)):
                            meth = meth.__func__
                        if inspect.isfunction(meth):
                            yield f"{module.__name__}.{name}.{meth_name}", meth


OBJECTS = dict(_public_objects())


def _documented(doc: str, param: str) -> bool:
    # numpydoc: "name : type", "name, other : type", "*args", "**kwargs"
    pattern = rf"^\s*(?:[\w*]+\s*,\s*)*\**{re.escape(param)}\b(?:\s*,\s*[\w*]+)*\s*(?::|$)"
    return re.search(pattern, doc, flags=re.MULTILINE) is not None


def _parameters(obj) -> list[str]:
    if inspect.isclass(obj):
        if dataclasses.is_dataclass(obj):
            return [f.name for f in dataclasses.fields(obj) if f.init and f.repr]
        return []
    sig = inspect.signature(obj)
    return [
        p.name
        for p in sig.parameters.values()
        if p.name not in ("self", "cls") and not p.name.startswith("_")
    ]


def test_there_is_something_to_check():
    assert "cvib.book.paper.published_model" in OBJECTS


@pytest.mark.parametrize("qualname", sorted(OBJECTS))
def test_public_object_is_documented(qualname):
    obj = OBJECTS[qualname]
    doc = inspect.getdoc(obj) or ""
    assert doc.strip(), f"{qualname} has no docstring"
    params = _parameters(obj)
    # A one-line summary is enough for a function whose parameters speak for themselves
    # only when it has none; otherwise each must be named.
    missing = [p for p in params if not _documented(doc, p)]
    assert not missing, f"{qualname}: parameters not documented: {missing}"


# ---------------------------------------------------------------------------------------
# Examples: every public function of a public module shows how it is called, and the
# examples run (pyproject.toml: ``--doctest-modules`` over cvib/).
# ---------------------------------------------------------------------------------------


def _public_functions():
    for module in _public_modules():
        for name in getattr(module, "__all__", []):
            obj = getattr(module, name)
            if inspect.isfunction(obj) and obj.__module__ == module.__name__:
                yield f"{module.__name__}.{name}", obj


FUNCTIONS = dict(_public_functions())


def _has_examples(doc: str) -> bool:
    return re.search(r"^Examples\n-{8}\n(?:.*\n)*?\s*>>> ", doc + "\n", flags=re.M) is not None


def test_examples_finder_sees_both_cases():
    assert _has_examples(inspect.getdoc(cvib.sweeps.grid))
    assert not _has_examples("Summary.\n\nExamples\n--------\nNone given.\n")
    assert not _has_examples("Summary.\n\n>>> 1 + 1\n2\n")  # a bare doctest is no section


@pytest.mark.parametrize("qualname", sorted(FUNCTIONS))
def test_public_function_has_an_examples_section(qualname):
    doc = inspect.getdoc(FUNCTIONS[qualname]) or ""
    assert _has_examples(doc), f"{qualname} has no numpydoc Examples section with a >>> line"


def test_the_package_has_at_least_20_examples():
    import doctest

    finder = doctest.DocTestFinder()
    examples = 0
    for module in _public_modules():
        for test in finder.find(module):
            examples += len(test.examples)
    assert examples >= 20, f"only {examples} docstring examples in cvib"
