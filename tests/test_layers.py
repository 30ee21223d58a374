"""cvib's three layers: imports point one way (core <- sim <- book), read from the source.

The core (``cvib/*.py``) must import neither :mod:`cvib.sim` nor :mod:`cvib.book`, and
:mod:`cvib.sim` must not import :mod:`cvib.book`; relative imports count, and so do imports
inside functions. The check reads every ``import`` statement of the source with ``ast``, so
a lazy import cannot hide.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "cvib"
LAYERS = {"core": 0, "sim": 1, "book": 2}


def _layer(module: str) -> str:
    """``"core"``, ``"sim"`` or ``"book"`` for a dotted module name inside cvib."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in ("sim", "book") else "core"


def _module_name(path: Path, package: Path = PACKAGE) -> str:
    rel = path.relative_to(package.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _imports(path: Path, package_dir: Path = PACKAGE) -> list[tuple[int, str]]:
    """Every cvib module that ``path`` imports, as ``(line, dotted name)``."""
    name = _module_name(path, package_dir)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names if a.name.startswith("cvib")]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] != "cvib":
                continue
            if node.module is None or target in ("cvib", "cvib.sim", "cvib.book"):
                # ``from . import x``: the names are modules of that package
                found += [(node.lineno, f"{target}.{a.name}") for a in node.names]
            else:
                found.append((node.lineno, target))
    return found


SOURCES = sorted(PACKAGE.rglob("*.py"))


def test_the_three_layers_exist():
    assert (PACKAGE / "sim" / "__init__.py").exists()
    assert (PACKAGE / "book" / "__init__.py").exists()
    assert {"beam.py", "rig.py"} <= {p.name for p in (PACKAGE / "sim").glob("*.py")}
    assert {"paper.py", "widgets.py", "views.py"} <= {
        p.name for p in (PACKAGE / "book").glob("*.py")
    }


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: _module_name(p))
def test_imports_point_one_way(path):
    here = _layer(_module_name(path))
    upward = [
        f"line {line}: {target}"
        for line, target in _imports(path)
        if LAYERS[_layer(target)] > LAYERS[here]
    ]
    assert not upward, f"{_module_name(path)} ({here}) imports a higher layer: {upward}"


def test_the_checker_sees_a_violation(tmp_path):
    # the checker itself can fail: a core module importing the rig lazily is caught
    probe = tmp_path / "cvib" / "probe.py"
    probe.parent.mkdir()
    probe.write_text("def f():\n    from .sim import rig\n    from .book.paper import claims\n")
    targets = [t for _, t in _imports(probe, probe.parent)]
    assert targets == ["cvib.sim.rig", "cvib.book.paper"]
    assert [_layer(t) for t in targets] == ["sim", "book"]


def test_importing_the_core_imports_neither_sim_nor_book():
    code = (
        "import sys, cvib; from cvib import n4sid, design; "
        "print(sorted(m for m in sys.modules if m.startswith(('cvib.sim', 'cvib.book'))))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_the_front_door():
    import cvib

    for name in (
        "n4sid",
        "IdentifiedModel",
        "design",
        "LQGDesign",
        "sensitivity",
        "margins",
        "h1_estimate",
        "modal_table",
    ):
        assert name in cvib.__all__ and callable(getattr(cvib, name))
