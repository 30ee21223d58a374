"""The peers' damping error traced to one estimator: cvib.book.ac_estimators.estimate_ac
beside the peers.

Case: :func:`cvib.book.studies.two_mode_record` (the two-mode beam at 1 kHz, 32.8 and 195 Hz,
ζ = 1 %, white unit input, 20 dB), N = 10⁴ samples, seeds 0–4, order 4, 10, 20 and 40 block
rows: the records of ``bench_peers.py``. On each record, the first mode's damping error (%)
of

- cvib's three estimators of ``A`` (:func:`cvib.book.ac_estimators.estimate_ac`: ``"gamma-shift"``,
  ``"two-windows"``, ``"shifted-states"``, and ``"shifted-states"`` with ``feedthrough=True``);
- sippy-unipi 1.0.1 ``OLSims`` (N4SID weighting) and nfoursid 1.0.2 (PO-MOESP), run live;
- ``nfoursid_windows`` below: the shifted-states estimator as nfoursid applies it, written
  out in NumPy (the window-to-state map on every window of ``i`` samples of the record, the
  basis from the SVD over those windows, ``D`` fitted), to show what its remaining
  difference from sippy-unipi is.

Run from the repository's top level (peers: ``pip install -r benchmarks/requirements.txt``)::

    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_estimators.py

It writes ``benchmarks/results_estimators.json`` (per record and the largest differences).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import time
import warnings
from importlib.metadata import version
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np
import pandas as pd

from cvib.book import studies
from cvib.book.ac_estimators import AC_ESTIMATORS, estimate_ac
from cvib.book.protocol import nearest_mode

HERE = Path(__file__).resolve().parent
FS = 1000.0
N_SAMPLES = 10_000
ORDER = 4
HORIZONS = (10, 20, 40)
SEEDS = range(5)


def zeta_error(A: np.ndarray) -> float:
    f1 = studies.two_mode_hz()[0]
    return float(100 * (nearest_mode(np.linalg.eigvals(A), 1 / FS, f1)[1] / 0.01 - 1))


def sippy_a(u, y, i):
    from sippy_unipi import OLSims_methods

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return OLSims_methods.OLSims(y[None, :], u[None, :], i, "N4SID", 0.1, np.nan, ORDER)[0]


def nfoursid_a(u, y, i):
    from nfoursid.nfoursid import NFourSID

    peer = NFourSID(
        pd.DataFrame({"u": u, "y": y}),
        output_columns=["y"],
        input_columns=["u"],
        num_block_rows=i,
    )
    peer.subspace_identification()
    return np.asarray(peer.system_identification(rank=ORDER)[0].a)


def nfoursid_windows(u, y, i):
    """Shifted states on all N − i + 1 windows, basis from their SVD, D fitted (SISO)."""
    win_u = np.lib.stride_tricks.sliding_window_view(u, i).T  # (i, N - i + 1)
    win_y = np.lib.stride_tricks.sliding_window_view(y, i).T
    j = len(u) - 2 * i + 1
    Up, Uf, Yp, Yf = win_u[:, :j], win_u[:, i : i + j], win_y[:, :j], win_y[:, i : i + j]
    Wp = np.vstack([Up, Yp])
    theta = np.linalg.lstsq(np.vstack([Wp, Uf]).T, Yf.T, rcond=None)[0].T[:, : 2 * i]
    _, s, Vt = np.linalg.svd(theta @ np.vstack([win_u, win_y]), full_matrices=False)
    x = (np.sqrt(s[:ORDER])[:, None] * Vt[:ORDER])[:, :-1]
    lhs = np.vstack([x[:, 1:], y[i:-1][None]])
    rhs = np.vstack([x[:, :-1], u[i:-1][None]])
    return np.linalg.lstsq(rhs.T, lhs.T, rcond=None)[0].T[:ORDER, :ORDER]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(HERE / "results_estimators.json"))
    args = parser.parse_args()
    t0 = time.perf_counter()
    rows = []
    for seed in SEEDS:
        u, y = studies.two_mode_record(N_SAMPLES, 20.0, rng=seed, fs=FS)
        for i in HORIZONS:
            row = {"seed": seed, "block_rows": i}
            for e in AC_ESTIMATORS:
                row[f"cvib {e}"] = zeta_error(estimate_ac(u, y, ORDER, horizon=i, estimator=e).A)
            est = estimate_ac(u, y, ORDER, horizon=i, estimator="shifted-states", feedthrough=True)
            row["cvib shifted-states, D fitted"] = zeta_error(est.A)
            row["sippy-unipi N4SID"] = zeta_error(sippy_a(u, y, i))
            row["nfoursid PO-MOESP"] = zeta_error(nfoursid_a(u, y, i))
            row["nfoursid_windows (NumPy)"] = zeta_error(nfoursid_windows(u, y, i))
            rows.append(row)
            print(json.dumps(row), flush=True)
    frame = pd.DataFrame(rows)

    def largest(a, b):
        return float((frame[a] - frame[b]).abs().max())

    summary = frame.groupby("block_rows").agg(lambda v: float(np.sqrt(np.mean(v**2))))
    result = {
        "benchmark": "benchmarks/bench_estimators.py",
        "command": "OPENBLAS_NUM_THREADS=1 python benchmarks/bench_estimators.py",
        "date_utc": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M"),
        "machine": f"{platform.machine()}, {os.cpu_count()} cores shared with other jobs",
        "elapsed_s": round(time.perf_counter() - t0, 1),
        "versions": {p: version(p) for p in ("numpy", "scipy", "sippy-unipi", "nfoursid")},
        "largest_difference_pct_points": {
            "cvib shifted-states vs sippy-unipi": largest(
                "cvib shifted-states", "sippy-unipi N4SID"
            ),
            "cvib shifted-states with D vs without": largest(
                "cvib shifted-states", "cvib shifted-states, D fitted"
            ),
            "nfoursid_windows vs nfoursid": largest(
                "nfoursid_windows (NumPy)", "nfoursid PO-MOESP"
            ),
            "cvib shifted-states vs nfoursid": largest("cvib shifted-states", "nfoursid PO-MOESP"),
        },
        "rms_pct_by_block_rows": summary.drop(columns="seed").to_dict(orient="index"),
        "rows": rows,
    }
    Path(args.out).write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps(result["largest_difference_pct_points"], indent=1))


if __name__ == "__main__":
    main()
