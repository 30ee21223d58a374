"""The paper's published numbers, read from the package data in ``cvib/book/data/``.

The paper is *Linear System Identification and Vibration Control of End-Effector for
Industrial Robots*, Appl. Sci. 2020, 10(23), 8537, doi:10.3390/app10238537. Nothing in this
module is computed: it only reads what the article prints, with units, so that the book and
the tests compare against one typed-in copy.

Examples
--------
>>> from cvib.book import paper
>>> m = paper.published_model(0.005)
>>> m.dt, m.nstates
(0.005, 4)
>>> paper.claims()["first_natural_frequency"]
32.8
"""

from __future__ import annotations

import json
from importlib import resources
from typing import Any

import control
import numpy as np
import pandas as pd

from .._validate import check_positive

__all__ = [
    "CITATION",
    "DOI",
    "claim_units",
    "claims",
    "geometry",
    "published_matrices",
    "published_model",
    "table1",
    "table2",
]

#: The paper's DOI.
DOI = "10.3390/app10238537"
#: The paper's citation in one line: title, journal, volume, article number, year and DOI.
CITATION = (
    "Linear System Identification and Vibration Control of End-Effector for Industrial "
    "Robots. Applied Sciences 10(23):8537, 2020. doi:" + DOI
)


def _data(name: str):
    """The package-data file ``cvib/book/data/<name>``, read only when a function asks."""
    return resources.files("cvib.book").joinpath("data", name)


def _read_json(name: str) -> dict[str, Any]:
    return json.loads(_data(name).read_text(encoding="utf-8"))


def _read_csv(name: str) -> pd.DataFrame:
    with _data(name).open("r", encoding="utf-8") as handle:
        return pd.read_csv(handle)


def geometry() -> dict[str, Any]:
    """Beam, patch and sensor data as stated in §2 and §3.2, with units.

    Values the paper does not give are ``None``; each entry carries ``value`` and ``unit``
    (and where useful ``stated``, a summary of the paper's wording).

    Returns
    -------
    dict
        Nested ``{part: {quantity: {"value", "unit", ...}}}`` as in ``geometry.json``.

    Examples
    --------
    >>> g = geometry()
    >>> g["beam"]["length_total"]["value"], g["beam"]["length_total"]["unit"]
    (250.0, 'mm')
    >>> g["sensor"]["distance_from_tip"]["value"], g["patch_dimensions"]["value"]
    (10.0, None)
    """
    return _read_json("geometry.json")


def table1() -> pd.DataFrame:
    """Table 1: the piezo ceramic's constants, columns ``quantity, symbol, value, unit``.

    Returns
    -------
    pandas.DataFrame
        Nine rows: elastic constants in N/m^2, piezoelectric constants in C/m^2, the
        dielectric constant in C/(V m).

    Examples
    --------
    >>> t = table1()
    >>> t.loc[t.symbol == "e31", ["value", "unit"]].to_dict("records")
    [{'value': -6.5, 'unit': 'C/m^2'}]
    """
    return _read_csv("table1_piezo.csv")


def table2() -> pd.DataFrame:
    """Table 2: the 9 identification runs, columns ``signal, f0_hz, f1_hz, fs_hz, rmse``.

    ``f0_hz``/``f1_hz`` are the chirp band (NaN for noise and PRBS); the RMSE's unit is not
    stated in the paper.

    Returns
    -------
    pandas.DataFrame
        Nine rows in the paper's order.

    Examples
    --------
    >>> t = table2()
    >>> len(t), t.loc[0, "signal"], float(t.loc[0, "fs_hz"]), float(t.loc[0, "rmse"])
    (9, 'white Gaussian noise', 1000.0, 33.6493)
    """
    frame = _read_csv("table2_rmse.csv")
    frame["fs_hz"] = frame["fs_hz"].astype(float)
    return frame


def published_matrices() -> dict[str, np.ndarray]:
    """The final identified matrices of §3.2 as 2-D float arrays ``A, B, C, D``.

    Returns
    -------
    dict of numpy.ndarray
        ``A`` (4, 4), ``B`` (4, 1), ``C`` (1, 4), ``D`` (1, 1), as printed.

    Examples
    --------
    >>> m = published_matrices()
    >>> {k: v.shape for k, v in m.items()}
    {'A': (4, 4), 'B': (4, 1), 'C': (1, 4), 'D': (1, 1)}
    >>> m["B"].ravel().tolist()
    [-0.0061, -0.0034, -0.0288, 0.0157]
    """
    raw = _read_json("published_model.json")
    return {key: np.array(raw[key], dtype=float) for key in ("A", "B", "C", "D")}


def published_model(dt: float) -> control.StateSpace:
    """The paper's identified model as a discrete ``control.StateSpace`` with sample time ``dt``.

    Parameters
    ----------
    dt : float
        Sample time in s (> 0). The paper does not state it; the identification chapter
        shows that only one of its sample rates puts the light pole pair at 32.8 Hz.

    Returns
    -------
    control.StateSpace
        Four states, one input (exciter voltage), one output (sensor displacement).

    Examples
    --------
    >>> import numpy as np
    >>> sys = published_model(0.005)
    >>> sys.dt, sys.nstates, sys.ninputs, sys.noutputs
    (0.005, 4, 1, 1)
    >>> bool(np.all(np.abs(sys.poles()) < 1))  # a stable discrete model
    True
    """
    dt = check_positive("dt", dt)
    m = published_matrices()
    return control.ss(m["A"], m["B"], m["C"], m["D"], dt)


def claims() -> dict[str, Any]:
    """The paper's headline numbers, ``name -> value`` (units in :func:`claim_units`).

    Returns
    -------
    dict
        Floats, ints or ``[low, high]`` lists, as printed in the paper.

    Examples
    --------
    >>> c = claims()
    >>> c["suppression_percentage_35hz"], c["amplifier_gain"], c["moving_average_length"]
    (95.0, 30.0, 265)
    """
    return {
        key: entry["value"]
        for key, entry in _read_json("claims.json").items()
        if isinstance(entry, dict)
    }


def claim_units() -> dict[str, str]:
    """Units of :func:`claims`, ``name -> unit``.

    Returns
    -------
    dict of str

    Examples
    --------
    >>> u = claim_units()
    >>> u["first_natural_frequency"], u["suppression_band_edge"], u["fig9_max_difference_prbs"]
    ('Hz', 'Hz', 'mm')
    """
    return {
        key: entry["unit"]
        for key, entry in _read_json("claims.json").items()
        if isinstance(entry, dict)
    }
