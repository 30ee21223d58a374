"""The data that ship with cvib: measured records, the book's stored studies and benchmarks.

Everything here is package data, found with ``importlib.resources``, so a chapter of the
book (or a script of yours) copied to any folder finds it: no path relative to a checkout.

- ``external/``: measured records copied unchanged from public archives, each folder with
  its ``README.md`` (source, units, checksum) and ``LICENSE``: the DaISy robot arm, CD-player
  arm and flexible structure, and SLICOT's IB01 examples. :data:`RECORDS` names their files.
- ``generated/``: the book's precomputed Monte Carlo studies (``<name>.csv`` with its
  ``<name>.json`` sidecar: the command, seeds, versions and machine that made it;
  ``scripts/make_studies.py`` remakes them). Read one with :func:`load_study`.
- ``benchmarks/``: the benchmark results a chapter quotes (``results_<name>.json``, written
  by the scripts in the repository's ``benchmarks/``). Read one with :func:`load_benchmark`.

Examples
--------
>>> import cvib
>>> from cvib import datasets
>>> record = cvib.load_record(
...     datasets.path("robot-arm"), u="robot_arm_dat[0]", y="robot_arm_dat[1]", dt=1.0
... )
>>> record.y.shape
(1024, 1)
>>> table, meta = datasets.load_study("chain_study")
>>> meta["run_function"]
'cvib.book.studies.identify_design_run'
"""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path
from typing import Any

__all__ = ["RECORDS", "folder", "load_benchmark", "load_study", "path", "studies"]

#: The measured records: a short name -> (folder in ``external/``, file in it).
RECORDS: dict[str, tuple[str, str]] = {
    "robot-arm": ("daisy-robot-arm", "robot_arm_dat.mat"),
    "cd-player-arm": ("daisy-cd-player-arm", "CD_player_arm_dat.mat"),
    "flexible-structure": ("daisy-flexible-structure", "flexible_structure_dat.mat"),
}


def _root() -> Path:
    return Path(str(resources.files(__name__)))


def folder(kind: str = "external") -> Path:
    """The folder of one kind of shipped data.

    Parameters
    ----------
    kind : {"external", "generated", "benchmarks"}
        The measured records, the stored studies or the benchmark results.

    Examples
    --------
    >>> from cvib import datasets
    >>> (datasets.folder("external") / "slicot-ib01" / "IB01AD.dat").is_file()
    True
    """
    kinds = ("external", "generated", "benchmarks")
    if kind not in kinds:
        raise ValueError(f"kind must be one of {kinds}, got {kind!r}")
    return _root() / kind


def path(name: str) -> Path:
    """The file of a measured record, for :func:`cvib.load_record`.

    Parameters
    ----------
    name : str
        A key of :data:`RECORDS`: ``"robot-arm"``, ``"cd-player-arm"`` or
        ``"flexible-structure"``.

    Examples
    --------
    >>> from cvib import datasets
    >>> datasets.path("flexible-structure").name
    'flexible_structure_dat.mat'
    """
    if name not in RECORDS:
        raise ValueError(f"name must be one of {sorted(RECORDS)}, got {name!r}")
    directory, file = RECORDS[name]
    return folder("external") / directory / file


def studies() -> list[str]:
    """The names of the stored studies, for :func:`load_study`.

    Examples
    --------
    >>> from cvib import datasets
    >>> "chain_study" in datasets.studies()
    True
    """
    return sorted(p.stem for p in folder("generated").glob("*.csv"))


def load_study(name: str) -> tuple[Any, dict[str, Any]]:
    """A stored study: its table (a :class:`pandas.DataFrame`) and its sidecar (a dict).

    The CSV is read as written (floats at full precision; an empty cell is NaN, the text
    ``"NA"`` stays text).

    Parameters
    ----------
    name : str
        One of :func:`studies`, e.g. ``"chain_study"``.

    Examples
    --------
    >>> from cvib import datasets
    >>> table, meta = datasets.load_study("subspace_accuracy")
    >>> len(table) > 0 and "seed_keys" in meta
    True
    """
    import pandas as pd

    if name not in studies():
        raise ValueError(f"name must be one of {studies()}, got {name!r}")
    base = folder("generated") / name
    table = pd.read_csv(base.with_suffix(".csv"), keep_default_na=False, na_values=[""])
    return table, json.loads(base.with_suffix(".json").read_text(encoding="utf-8"))


def load_benchmark(name: str) -> dict[str, Any]:
    """A stored benchmark result, ``benchmarks/results_<name>.json``, as a dict.

    Parameters
    ----------
    name : str
        The result's name: ``"dask"``, ``"peers"``, ``"n4sid_threads1"`` or
        ``"n4sid_threads2"``.

    Examples
    --------
    >>> from cvib import datasets
    >>> "date_utc" in datasets.load_benchmark("peers")
    True
    """
    file = folder("benchmarks") / f"results_{name}.json"
    if not file.is_file():
        known = sorted(p.stem.removeprefix("results_") for p in file.parent.glob("*.json"))
        raise ValueError(f"name must be one of {known}, got {name!r}")
    return json.loads(file.read_text(encoding="utf-8"))
