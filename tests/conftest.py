"""Markers of cvib's tests, and a guard against testing a stale build of the book.

Markers (registered in ``pyproject.toml``), given here by file and by test so that the test
modules stay free of bookkeeping:

- ``browser``: drives headless Chromium (the built book, JupyterLab, the static explorers);
- ``cluster``: starts a Dask cluster of local worker processes (also ``slow``);
- ``slow``: takes several seconds (:data:`SLOW`; every notebook in ``book/`` is ``slow``
  too, see ``book/conftest.py``).

The quick loop while working on cvib is ``pytest -m "not browser and not slow"``; plain
``pytest`` runs everything. Every test also has a time limit (``timeout`` in
``pyproject.toml``, pytest-timeout).

``tests/test_browser.py`` reads the HTML that ``jupyter-book build book/`` left in
``book/_build/html``. Where any source of the book (a chapter, a page, the configuration,
cvib's docstrings for the API reference) is newer than that HTML, the build is stale: its
tests are skipped with the reason, or fail with ``CVIB_REQUIRE_BUILD=1`` (``.ci/run``).
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# this file holds no doctests; collecting it as a module clashes with book/conftest.py
collect_ignore = ["conftest.py"]
_STALE = pytest.StashKey[str | None]()

BROWSER_FILES = {"test_browser.py", "test_jupyterlab.py", "test_static_explorers.py"}
CLUSTER_FILES = {"test_dask.py"}
#: Tests that take several seconds even on an idle machine (file, test name).
SLOW = {
    ("test_layers.py", "test_importing_the_core_imports_neither_sim_nor_book"),
    ("test_lqg.py", "test_lqg_figures_build"),
    ("test_studies.py", "test_accuracy_run_error_shrinks_with_snr"),
    ("test_studies.py", "test_stored_rows_are_reproduced"),
    ("test_studies.py", "test_two_mode_record_has_the_requested_snr"),
    ("test_subspace.py", "test_defaults_give_a_stable_model_that_validates"),
    ("test_subspace.py", "test_error_falls_like_one_over_sqrt_n"),
    ("test_subspace.py", "test_automatic_order_goes_beyond_12_states_when_the_fit_still_improves"),
    ("test_subspace.py", "test_default_horizon_grows_when_the_order_needs_it"),
    ("test_sweeps.py", "test_sweep_in_processes_equals_sequential"),
    ("test_validation.py", "test_the_bootstrap_spread_is_the_identifications_spread"),
    ("test_widgets.py", "test_identification_static_explorer_has_every_excitation_and_rate"),
}

BOOK = ROOT / "book"
BUILD = Path(os.environ.get("CVIB_BOOK_HTML", BOOK / "_build" / "html"))  # as test_browser


def _book_sources() -> list[Path]:
    """What the built book is made from: configuration, pages, chapters, cvib's code."""
    fixed = [ROOT / "_config.yml", ROOT / "_toc.yml", BOOK / "references.bib"]
    chapters = [*BOOK.glob("*.ipynb"), *BOOK.glob("*.md")]
    extras = [p for d in ("_static", "_ext") for p in (BOOK / d).rglob("*") if p.is_file()]
    return [*fixed, *chapters, *extras, *(ROOT / "cvib").rglob("*.py")]


def _stale_build() -> str | None:
    """Why ``book/_build/html`` is older than the book's sources, or None."""
    pages = list(BUILD.glob("*.html"))
    if not pages:
        return None  # no build at all: tests/test_browser.py says so itself
    built = max(p.stat().st_mtime for p in pages)
    newer = [p for p in _book_sources() if p.exists() and p.stat().st_mtime > built]
    if not newer:
        return None
    names = ", ".join(str(p.relative_to(ROOT)) for p in newer[:3])
    more = f" and {len(newer) - 3} more" if len(newer) > 3 else ""
    return (
        f"the built book in {BUILD} is older than {names}{more}: "
        "run `jupyter-book build book/` first"
    )


@pytest.hookimpl(tryfirst=True)  # before -m and -k deselect anything
def pytest_collection_modifyitems(config, items):
    modules = {}
    stale = None
    for item in items:
        path = Path(str(item.fspath))
        if path.parent != ROOT / "tests":
            continue
        modules.setdefault(path.name, getattr(item, "module", None))
        name = getattr(item, "originalname", item.name)
        if path.name in BROWSER_FILES:
            item.add_marker(pytest.mark.browser)
        if path.name in CLUSTER_FILES:
            item.add_marker(pytest.mark.cluster)
            item.add_marker(pytest.mark.slow)
        if (path.name, name) in SLOW:
            item.add_marker(pytest.mark.slow)
        if path.name == "test_browser.py":
            stale = _stale_build() if stale is None else stale
            item.stash[_STALE] = stale
    # a renamed test would silently lose its mark
    missing = sorted(f"{f}::{t}" for f, t in SLOW if modules.get(f) and not hasattr(modules[f], t))
    if missing:
        warnings.warn(
            f"tests/conftest.py marks as slow tests that do not exist: {missing}",
            pytest.PytestWarning,
            stacklevel=1,
        )


def pytest_runtest_setup(item):
    stale = item.stash.get(_STALE, None)
    if stale:
        if os.environ.get("CVIB_REQUIRE_BUILD") == "1":
            pytest.fail(f"{stale} (CVIB_REQUIRE_BUILD=1)")
        pytest.skip(stale)
