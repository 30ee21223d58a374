"""Markers of cvib's tests, their distribution over pytest-xdist's workers, and a guard
against testing a stale build of the book.

Markers (registered in ``pyproject.toml``):

- ``slow``: on the test itself (``@pytest.mark.slow``) when it takes over 5 s; every
  notebook in ``book/`` is ``slow`` too (``book/conftest.py``);
- ``browser``: drives headless Chromium (the built book, JupyterLab, the static explorers),
  given here to every test of :data:`BROWSER_FILES`;
- ``cluster``: starts a Dask cluster of local worker processes (:data:`CLUSTER_FILES`).

The quick loop while working on cvib is ``pytest -m "not browser and not slow"``; plain
``pytest`` runs everything, on every core (``-n auto`` in ``pyproject.toml``; ``-n0`` runs in
this one process). A test over 5 s that is not marked ``slow`` is named at the end of the
run (measure it again with ``-n0`` on a quiet machine before marking it). Every test also
has a time limit (``timeout`` in ``pyproject.toml``, pytest-timeout).

Under pytest-xdist (:func:`pytest_xdist_make_scheduler`) a test file, or a notebook, is one
work unit that runs on one worker, in order: nbval runs a notebook's cells in one kernel,
and a file's module-scoped fixtures (a browser, a JupyterLab server, a Dask cluster) start
once. The exceptions are ``tests/test_exercises.py`` (each chapter without its solutions)
and ``tests/test_browser.py`` (each page of the built book, one browser per worker), whose
tests are independent: each is a unit of its own. The long units (a kernel, a browser or a
server each) are handed out first, so that the run does not end with one worker busy and
the others idle.

``tests/test_browser.py`` reads the HTML that ``jupyter-book build book/`` left in
``book/_build/html``. Where any source of the book (a chapter, a page, the configuration,
cvib's docstrings for the API reference) is newer than that HTML, the build is stale: its
tests are skipped with the reason, or fail with ``CVIB_REQUIRE_BUILD=1`` (``.ci/run``).
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# this file holds no doctests; collecting it as a module clashes with book/conftest.py
collect_ignore = ["conftest.py"]
_STALE = pytest.StashKey[str | None]()

BROWSER_FILES = {"test_browser.py", "test_jupyterlab.py", "test_static_explorers.py"}
CLUSTER_FILES = {"test_dask.py"}
#: A test that takes longer than this (s) is marked ``slow``.
SLOW_S = 5.0
#: Files whose tests are independent of each other, under pytest-xdist one work unit each.
SPLIT = ("tests/test_exercises.py::", "tests/test_browser.py::")
#: Work units of tens of seconds each, handed out to the workers first (see the module's doc).
LONG_FIRST = (
    "tests/test_exercises.py::",
    "tests/test_jupyterlab.py",
    "tests/test_static_explorers.py",
    "tests/test_browser.py",
    "book/",
)

BOOK = ROOT / "book"
BUILD = Path(os.environ.get("CVIB_BOOK_HTML", BOOK / "_build" / "html"))  # as test_browser


def _book_sources() -> list[Path]:
    """What the built book is made from: configuration, pages, chapters, cvib's code."""
    fixed = [ROOT / "_config.yml", ROOT / "_toc.yml", BOOK / "references.bib"]
    chapters = [*BOOK.glob("*.ipynb"), *BOOK.glob("*.md"), *BOOK.glob("labs/*")]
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
    stale = None
    for item in items:
        path = Path(str(item.fspath))
        if path.parent != ROOT / "tests":
            continue
        if path.name in BROWSER_FILES:
            item.add_marker(pytest.mark.browser)
        if path.name in CLUSTER_FILES:
            item.add_marker(pytest.mark.cluster)
        if path.name == "test_browser.py":
            stale = _stale_build() if stale is None else stale
            item.stash[_STALE] = stale


def pytest_runtest_setup(item):
    stale = item.stash.get(_STALE, None)
    if stale:
        if os.environ.get("CVIB_REQUIRE_BUILD") == "1":
            pytest.fail(f"{stale} (CVIB_REQUIRE_BUILD=1)")
        pytest.skip(stale)


_unmarked_slow: list[tuple[float, str]] = []


def pytest_runtest_logreport(report):
    # (the quick loop leaves the browser tests out anyway)
    marked = "slow" in report.keywords or "browser" in report.keywords
    if report.when == "call" and report.duration > SLOW_S and not marked:
        _unmarked_slow.append((report.duration, report.nodeid))


def pytest_terminal_summary(terminalreporter):
    if _unmarked_slow:
        title = f"tests over {SLOW_S:g} s not marked slow (on this machine, in this run)"
        terminalreporter.section(title)
        for duration, nodeid in sorted(_unmarked_slow, reverse=True):
            terminalreporter.write_line(f"{duration:6.1f} s  {nodeid}  (@pytest.mark.slow?)")


def _cpus() -> int:
    """The CPUs this process may run on (its affinity: taskset, a container's cpuset), at
    most a cgroup v2 CPU quota (``docker --cpus``)."""
    n = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    try:
        quota, period = Path("/sys/fs/cgroup/cpu.max").read_text().split()
        if quota != "max":
            n = min(n or 1, -(-int(quota) // int(period)))
    except (OSError, ValueError):
        pass
    return max(n or 1, 1)


@pytest.hookimpl(optionalhook=True)  # hooks of pytest-xdist: absent with -p no:xdist
def pytest_xdist_auto_num_workers(config):
    """``-n auto``: one worker per CPU this process may use (:func:`_cpus`), not
    pytest-xdist's count of the machine's physical cores (1 on a 2-vCPU machine with two
    threads per core, the host's on a container with a CPU quota);
    ``PYTEST_XDIST_AUTO_NUM_WORKERS`` still decides where it is set."""
    if os.environ.get("PYTEST_XDIST_AUTO_NUM_WORKERS"):
        return None
    return _cpus()


@pytest.hookimpl(optionalhook=True)
def pytest_xdist_make_scheduler(config, log):
    """One work unit per test file and per notebook, one per test of :data:`SPLIT`, the
    long ones first (see the module's doc)."""
    if config.getvalue("dist") != "loadfile":
        return None  # another --dist: xdist's own scheduler
    from xdist.scheduler import LoadFileScheduling

    class Scheduling(LoadFileScheduling):
        def _split_scope(self, nodeid: str) -> str:
            if nodeid.startswith(SPLIT):
                return nodeid
            return super()._split_scope(nodeid)

        def _assign_work_unit(self, node) -> None:
            long = [unit for unit in self.workqueue if unit.startswith(LONG_FIRST)]
            for unit in reversed(long):
                self.workqueue.move_to_end(unit, last=False)
            super()._assign_work_unit(node)

    return Scheduling(config, log)
