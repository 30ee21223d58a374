"""Sphinx helpers for the book's API reference (book/api/*.md), loaded as a local extension.

- Module docstrings: numpydoc leaves them as raw reStructuredText, so their numpydoc
  section headings ("Examples" underlined by dashes) would become page sections with
  clashing labels; they are turned into rubrics, as numpydoc does for functions.
- ``|x|`` in docstrings means an absolute value, never a reStructuredText substitution:
  it is escaped.
- Cross-references to cvib names that the code re-exports or refers to relatively
  (``cvib.n4sid`` for ``cvib.subspace.n4sid``, ``CantileverBeam.state_space`` inside
  ``cvib.rig``) are resolved to where the object is documented. A reference to a cvib
  object that exists but is not public (a private helper, a constant outside ``__all__``)
  is shown as plain code; a reference to a name that does not exist still fails the build.
"""

from __future__ import annotations

import importlib
import re

_SECTION = re.compile(r"^[A-Z][A-Za-z ]+$")
_ABS = re.compile(r"(?<![`\\\w|])\|([^|`\s][^|`]*?)\|(?![`\w|])")


def _module_sections_to_rubrics(app, what, name, obj, options, lines):
    out = []
    i = 0
    while i < len(lines):
        line = lines[i]
        nxt = lines[i + 1] if i + 1 < len(lines) else ""
        if (
            what == "module"
            and _SECTION.match(line.strip())
            and nxt.strip()
            and set(nxt.strip()) == {"-"}
            and len(nxt.strip()) == len(line.strip())
        ):
            out += [f".. rubric:: {line.strip()}", ""]
            i += 2
            continue
        out.append(line)
        i += 1
    in_literal = False
    for k, line in enumerate(out):
        if line.rstrip().endswith("::") or line.lstrip().startswith(">>>"):
            in_literal = True
            continue
        if in_literal and line and not line.startswith((" ", "\t")):
            in_literal = False
        if not in_literal:
            out[k] = _ABS.sub(r"\\|\1\\|", line)
    lines[:] = out


def _find(path: str):
    """The object at dotted ``path`` (importing modules as needed), or None."""
    parts = path.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        try:
            for attr in parts[cut:]:
                obj = getattr(obj, attr)
        except AttributeError:
            return None
        return obj
    return None


def _resolve_cvib(app, env, node, contnode):
    if node.get("refdomain") != "py":
        return None
    target = node["reftarget"].lstrip("~.")
    module = node.get("py:module") or ""
    candidates = [target]
    if module:
        candidates.insert(0, f"{module}.{target}")
    for path in candidates:
        if not path.startswith("cvib"):
            continue
        obj = _find(path)
        if obj is None:
            continue
        owner = getattr(obj, "__module__", None)
        qual = getattr(obj, "__qualname__", None)
        tries = []
        if owner and qual and not isinstance(obj, type(importlib)):
            tries.append(f"{owner}.{qual}")
        if isinstance(obj, type(importlib)):
            tries.append(obj.__name__)
        # a method or attribute reached through a re-exported class
        parent_path, _, leaf = path.rpartition(".")
        parent = _find(parent_path)
        if isinstance(parent, type):
            tries.append(f"{parent.__module__}.{parent.__qualname__}.{leaf}")
        domain = env.get_domain("py")
        for real in tries:
            for reftype in (node["reftype"], "obj"):
                ref = domain.resolve_xref(
                    env, node["refdoc"], app.builder, reftype, real, node, contnode
                )
                if ref is not None:
                    return ref
        return contnode  # exists in cvib, but not public: plain code, no link
    return None


def setup(app):
    app.connect("autodoc-process-docstring", _module_sections_to_rubrics, priority=400)
    app.connect("missing-reference", _resolve_cvib)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
