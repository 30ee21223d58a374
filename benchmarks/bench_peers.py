"""Damping accuracy, time and memory on the two-mode beam: cvib against sippy-unipi and nfoursid.

Case (DESIGN.md's "physical anchors"): :func:`cvib.book.studies.two_mode_beam` at 1 kHz (32.8 and
195 Hz, ζ = 1 %), white unit input, white output noise at 20 dB SNR, order 4 given, no
feedthrough; 10, 20 and 40 block rows; N = 10⁵ samples (nfoursid, whose memory grows as N²,
at N = 10⁴, with cvib and sippy-unipi repeated there for a like-for-like row). Seeds 0–4, the
same records for every tool (:func:`cvib.book.studies.two_mode_record`).

For each (tool, method, N, block rows): mean and RMS over seeds of the relative errors of
the first mode's damping ratio and frequency (%), the median time of one identification
(s) and the tracemalloc peak of one call (MB, NumPy buffers included). 1 BLAS thread.

Run from the repository's top level (peers: ``pip install -r benchmarks/requirements.txt``)::

    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_peers.py

It writes ``cvib/datasets/benchmarks/results_peers.json`` (date, machine, versions,
rows), which chapter 8 of the book reads; the book never reruns it.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import time
import tracemalloc
import warnings
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

import cvib
import cvib.book.studies
from cvib import datasets
from cvib.book import studies
from cvib.book.protocol import nearest_mode

HERE = Path(__file__).resolve().parent
FS = 1000.0
SNR_DB = 20.0
ORDER = 4
HORIZONS = (10, 20, 40)
SEEDS = range(5)


#: (tool, method label, callable(u, y, horizon) -> A)
def _cvib(weighting, estimator, default_horizon=False):
    def run(u, y, horizon):
        opts = {"weighting": weighting, "estimator": estimator, "feedthrough": False}
        if not default_horizon:
            opts["horizon"] = horizon
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            return np.asarray(cvib.n4sid(u, y, ORDER, dt=1.0 / FS, **opts).model.A)

    return run


def _sippy(method):
    def run(u, y, horizon):
        from sippy_unipi import OLSims_methods

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            out = OLSims_methods.OLSims(
                y[None, :], u[None, :], horizon, method, 0.1, np.nan, ORDER
            )
        return np.asarray(out[0])

    return run


def _nfoursid(u, y, horizon):
    import pandas as pd
    from nfoursid.nfoursid import NFourSID

    peer = NFourSID(
        pd.DataFrame({"u": u, "y": y}),
        output_columns=["y"],
        input_columns=["u"],
        num_block_rows=horizon,
    )
    peer.subspace_identification()
    return np.asarray(peer.system_identification(rank=ORDER)[0].a)


TOOLS = [
    ("cvib", "N4SID, states (eq. 8)", _cvib("n4sid", "states")),
    ("cvib", "MOESP, shift", _cvib("moesp", "shift")),
    ("cvib", "CVA, shift", _cvib("cva", "shift")),
    ("sippy-unipi", "N4SID", _sippy("N4SID")),
    ("sippy-unipi", "MOESP", _sippy("MOESP")),
    ("sippy-unipi", "CVA", _sippy("CVA")),
    ("nfoursid", "PO-MOESP", _nfoursid),
]


def first_mode_errors(A):
    f1 = studies.two_mode_hz()[0]
    f, z = nearest_mode(np.linalg.eigvals(A), 1.0 / FS, f1)
    return 100.0 * (f / f1 - 1.0), 100.0 * (z / studies.TWO_MODE_ZETA - 1.0)


def bench(tool, label, func, n, horizon):
    errs, times = [], []
    for seed in SEEDS:
        u, y = studies.two_mode_record(n, SNR_DB, rng=seed, fs=FS)
        t0 = time.perf_counter()
        A = func(u, y, horizon)
        times.append(time.perf_counter() - t0)
        errs.append(first_mode_errors(A))
    u, y = studies.two_mode_record(n, SNR_DB, rng=0, fs=FS)
    tracemalloc.start()
    func(u, y, horizon)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    e = np.array(errs)
    return {
        "tool": tool,
        "method": label,
        "n_samples": n,
        "block_rows": horizon,
        "seeds": len(e),
        "zeta1_err_mean_pct": float(np.mean(e[:, 1])),
        "zeta1_err_rms_pct": float(np.sqrt(np.mean(e[:, 1] ** 2))),
        "f1_err_rms_pct": float(np.sqrt(np.mean(e[:, 0] ** 2))),
        "time_s": float(np.median(times)),
        "peak_mb": peak / 1e6,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(datasets.folder("benchmarks") / "results_peers.json"))
    args = parser.parse_args()
    import control
    import nfoursid
    import scipy

    rows = []
    t_start = time.perf_counter()
    for n in (100_000, 10_000):
        for horizon in HORIZONS:
            for tool, label, func in TOOLS:
                if tool == "nfoursid" and n > 10_000:
                    rows.append(
                        {
                            "tool": tool,
                            "method": label,
                            "n_samples": n,
                            "block_rows": horizon,
                            "failed": "not run: needs an N×N matrix (80 GB at N = 10⁵, "
                            "MemoryError in bench_n4sid.py)",
                        }
                    )
                    continue
                row = bench(tool, label, func, n, horizon)
                rows.append(row)
                print(json.dumps(row), flush=True)
        # cvib's default horizon (whatever cvib.n4sid chooses from the data)
        row = bench("cvib", "N4SID, states, default horizon", _cvib("n4sid", "states", True), n, 0)
        u, y = studies.two_mode_record(n, SNR_DB, rng=0, fs=FS)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            row["block_rows"] = int(
                cvib.n4sid(
                    u,
                    y,
                    ORDER,
                    dt=1.0 / FS,
                    weighting="n4sid",
                    estimator="states",
                    feedthrough=False,
                ).horizon
            )
        rows.append(row)
        print(json.dumps(row), flush=True)
    from importlib.metadata import version

    result = {
        "benchmark": "benchmarks/bench_peers.py",
        "command": "OPENBLAS_NUM_THREADS=1 python benchmarks/bench_peers.py",
        "case": f"two-mode beam {studies.two_mode_hz()} Hz, zeta {studies.TWO_MODE_ZETA}, "
        f"fs {FS:g} Hz, {SNR_DB:g} dB, white input, order {ORDER}, seeds {list(SEEDS)}",
        "date_utc": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M"),
        "machine": f"{platform.machine()}, {os.cpu_count()} cores shared with other jobs, "
        f"{platform.system()}, 1 BLAS thread",
        "elapsed_s": round(time.perf_counter() - t_start, 1),
        "versions": {
            "python": platform.python_version(),
            "cvib": cvib.__version__,
            "numpy": np.__version__,
            "scipy": scipy.__version__,
            "control": control.__version__,
            "sippy-unipi": version("sippy-unipi"),
            "nfoursid": getattr(nfoursid, "__version__", version("nfoursid")),
        },
        "rows": rows,
    }
    Path(args.out).write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()
