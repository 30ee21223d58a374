"""nbval's comparison of the chapters without figure bytes, and a timing record of its run.

Figure bytes are not compared: a PNG differs in a few pixels from one CPU (or BLAS kernel) to
another while every number behind it agrees to the digits that the book shows. nbval drops
``image/png`` and ``image/jpeg`` from its comparison but not the images that myst-nb's
``glue`` stores (``application/papermill.record/image/png``); :func:`pytest_itemcollected`
widens nbval's own ``skip_compare`` list to every image MIME type, in the reference outputs
and in the fresh ones alike. What a figure shows is checked through its data instead: the
numbers behind it are glued (and compared as text) or asserted in the cell that draws it, and
``tests/test_browser.py`` checks that the built book renders every image. Images embedded in
glued HTML (the static explorers' frames) are replaced by a placeholder by
``tests/nbval_sanitize.cfg``.

The timing record is for the book's status page.

The book is built from the outputs that nbval has just checked (``execute_notebooks: "off"``
in ``_config.yml``), so the execution times the status page shows are nbval's: each
notebook's cells (kernel start included), summed. Written to ``book/_generated/``
(not committed) at the end of a pytest run that ran at least one notebook (a run of some notebooks
updates their rows and keeps the other rows); under pytest-xdist by the controller, which
receives every worker's reports, each cell's time measured on its worker.
"""

import json
import platform
import time
from collections import defaultdict
from pathlib import Path

import pytest

_RECORD = Path(__file__).parent / "_generated" / "nbval_times.json"
_times: dict[str, float] = defaultdict(float)
_cells: dict[str, int] = defaultdict(int)
_failed: set[str] = set()


def _is_image(mime: str) -> bool:
    """Whether an output's MIME type is an image (plain or stored by myst-nb's glue)."""
    return mime.startswith("image/") or "/image/" in mime


class _SkipImages(tuple):
    """nbval's ``skip_compare`` keys, plus every image MIME type."""

    def __contains__(self, key: object) -> bool:
        return tuple.__contains__(self, key) or (isinstance(key, str) and _is_image(key))


def pytest_itemcollected(item):
    """Leave images out of nbval's comparison of a notebook cell (see the module's doc);
    mark every cell ``slow`` (a notebook's cells run in one kernel, in order)."""
    if str(item.fspath).endswith(".ipynb"):
        item.add_marker(pytest.mark.slow)
    notebook = item.parent
    skip = getattr(notebook, "skip_compare", None)
    if skip is not None and not isinstance(skip, _SkipImages):
        notebook.skip_compare = _SkipImages(skip)


def pytest_runtest_logreport(report):
    path = report.nodeid.partition("::")[0]
    if not path.endswith(".ipynb"):
        return
    name = Path(path).name
    _times[name] += report.duration
    if report.when == "call":
        _cells[name] += 1
    if report.failed:
        _failed.add(name)


def pytest_sessionfinish(session, exitstatus):
    # under pytest-xdist the controller sees every worker's reports: it alone writes
    if not _times or hasattr(session.config, "workerinput"):
        return
    _RECORD.parent.mkdir(exist_ok=True)
    # a run of some notebooks updates their rows and keeps the others' last times
    previous = {}
    if _RECORD.exists():
        try:
            previous = {r["notebook"]: r for r in json.loads(_RECORD.read_text())["notebooks"]}
        except (ValueError, KeyError, TypeError):
            previous = {}
    finished = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    for name in _times:
        previous[name] = {
            "notebook": name,
            "cells": _cells[name],
            "seconds": round(_times[name], 1),
            "result": "failed" if name in _failed else "passed",
            "finished_utc": finished,
        }
    record = {
        "python": platform.python_version(),
        "notebooks": [previous[name] for name in sorted(previous)],
    }
    _RECORD.write_text(json.dumps(record, indent=1) + "\n")
