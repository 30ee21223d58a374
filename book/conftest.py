"""A timing record of nbval's run of the chapters, for the book's status page.

The book is built from the outputs that nbval has just checked (``execute_notebooks: "off"``
in ``_config.yml``), so the execution times the status page shows are nbval's: each
notebook's cells (kernel start included), summed. Written to ``book/_generated/``
(not committed) at the end of a pytest run that ran at least one notebook (a run of some notebooks
updates their rows and keeps the other rows).
"""

import json
import platform
import time
from collections import defaultdict
from pathlib import Path

_RECORD = Path(__file__).parent / "_generated" / "nbval_times.json"
_times: dict[str, float] = defaultdict(float)
_cells: dict[str, int] = defaultdict(int)
_failed: set[str] = set()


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
    if not _times:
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
