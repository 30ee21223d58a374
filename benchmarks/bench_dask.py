"""Trials per second of an identification sweep: in this process, and on a Dask cluster.

Run from the repository's top level::

    python benchmarks/bench_dask.py            # a LocalCluster of 1, then 2 worker processes
    python benchmarks/bench_dask.py --scheduler tcp://scheduler:8786   # a real cluster

It runs the same :func:`cvib.sweeps.sweep` of :func:`cvib.book.protocol.identification_metrics`
(``--trials`` runs of the paper's protocol: white noise at ``--fs`` Hz, ``--duration`` s to
identify, half of it to validate) with ``n_jobs=1`` in this process, on loky's two processes
(``n_jobs=2``), then with ``backend="dask"`` on a ``LocalCluster`` of 1 and of 2 worker
processes (one thread each; every worker imports cvib and runs a warm-up sweep before the
clock starts), plus a sweep of ``--empty-tasks`` runs that do no work (the dispatch
overhead). It checks that every DataFrame equals the in-process one, and prints and writes
(``--out``, JSON) the rates, best of ``--repeat`` sweeps, with the machine's load average
before and after. With ``--scheduler`` the Dask rows run on that cluster instead.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
import warnings
from datetime import UTC, datetime
from pathlib import Path

import dask
import distributed
import pandas as pd

from cvib import datasets
from cvib.book import protocol
from cvib.sweeps import sweep


def settings(args: argparse.Namespace) -> list[dict]:
    """``--trials`` distinct protocol runs (distinct durations, so every seed differs)."""
    base = {"signal": "noise", "fs": args.fs, "validation_duration": args.duration / 2}
    return [{**base, "duration": args.duration + 0.01 * k} for k in range(args.trials)]


def nothing(k: int, rng) -> dict:
    """A task that does no work: its rate is the backend's dispatch overhead."""
    return {"u": float(rng.uniform())}


def best_rate(run, n_trials: int, repeat: int) -> tuple[float, pd.DataFrame]:
    """Best trials per second over ``repeat`` calls of ``run()`` and the last DataFrame."""
    best, frame = 0.0, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        frame = run()
        best = max(best, n_trials / (time.perf_counter() - t0))
    return best, frame


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=24)
    parser.add_argument("--fs", type=float, default=500.0)
    parser.add_argument("--duration", type=float, default=8.0)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--empty-tasks", type=int, default=200)
    parser.add_argument("--scheduler", default=None, help="address of a running scheduler")
    parser.add_argument("--out", default=str(datasets.folder("benchmarks") / "results_dask.json"))
    args = parser.parse_args()
    warnings.simplefilter("ignore")  # aliasing notes of the rig travel in the frame

    runs = settings(args)
    load_before = round(os.getloadavg()[0], 1)

    def call(**kw):
        return sweep(protocol.identification_metrics, runs, [0], progress=False, **kw)

    reference = call()  # warm-up in this process
    rate, frame = best_rate(call, len(runs), args.repeat)
    pd.testing.assert_frame_equal(frame, reference)
    rows = [{"where": "this process (n_jobs=1)", "workers": 0, "trials_per_s": rate}]
    print(f"in process: {rate:.2f} trials/s")
    call(n_jobs=2)  # warm-up of loky's worker processes
    rate, frame = best_rate(lambda: call(n_jobs=2), len(runs), args.repeat)
    pd.testing.assert_frame_equal(frame, reference)
    rows.append({"where": "loky (n_jobs=2)", "workers": 2, "trials_per_s": rate})
    print(f"loky, 2 processes: {rate:.2f} trials/s")
    empty = [{"k": k} for k in range(args.empty_tasks)]

    targets = [(args.scheduler, None)] if args.scheduler else [(None, n) for n in args.workers]
    for address, n in targets:
        cluster = None
        if address is None:
            cluster = distributed.LocalCluster(
                n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None
            )
            address = cluster
        with distributed.Client(address) as client:
            n_workers = len(client.scheduler_info()["workers"])
            call(backend="dask")  # warm-up: every worker imports cvib
            rate, frame = best_rate(lambda: call(backend="dask"), len(runs), args.repeat)
            pd.testing.assert_frame_equal(frame, reference)  # same numbers, seeds and all
            overhead, _ = best_rate(
                lambda: sweep(nothing, empty, [0], progress=False, backend="dask"),
                len(empty),
                args.repeat,
            )
        if cluster is not None:
            cluster.close()
        where = "LocalCluster" if args.scheduler is None else f"scheduler {args.scheduler}"
        rows.append(
            {
                "where": where,
                "workers": n_workers,
                "trials_per_s": rate,
                "empty_tasks_per_s": overhead,
            }
        )
        print(f"dask, {n_workers} worker(s): {rate:.2f} trials/s, {overhead:.0f} empty tasks/s")

    result = {
        "date": datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "command": " ".join(["python", *sys.argv]),
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, {platform.system()}",
        "python": platform.python_version(),
        "dask": dask.__version__,
        "distributed": distributed.__version__,
        "load_average_1min_before": load_before,
        "load_average_1min_after": round(os.getloadavg()[0], 1),
        "trial": {
            "signal": "noise",
            "fs_hz": args.fs,
            "duration_s": args.duration,
            "validation_s": args.duration / 2,
        },
        "trials_per_sweep": len(runs),
        "repeat": args.repeat,
        "rows": rows,
    }
    Path(args.out).write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
