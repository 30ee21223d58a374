"""BLAS threads and cvib.n4sid: the default environment against one thread, idle and busy.

``cvib.n4sid`` limits OpenBLAS to one thread while it runs (``threadpoolctl``), because its
kernels (QR, SVD and products of a few hundred rows) lose by threading, most of all on a
busy machine. This script measures what a user gets without knowing about it:

- environments: the default (no ``OPENBLAS_NUM_THREADS``: OpenBLAS starts one thread per
  core) and ``OPENBLAS_NUM_THREADS=1``;
- load: idle, and with both cores busy (two background processes spinning a Python loop,
  started and stopped by this script);
- calls: ``n4sid`` as shipped, and the same function without the thread limit
  (``cvib.subspace.n4sid.__wrapped__``), to show what the limit buys;
- identification: N = 10⁵ samples of the 4th-order case of ``bench_n4sid.py`` (order 4, 20
  block rows, the paper's eq. (8) options), and the defaults (order, horizon and feedthrough
  from the data) on the same record.

Each (environment, load) runs in a fresh subprocess; time is the median of 7 calls after a
warm-up (and the minimum is reported too). The machine is shared: the load average at the
start of each run is recorded. Run from the top level: ``python benchmarks/bench_threads.py``
(``--repeat`` to change the 7).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_n4sid import make_data  # the same record as bench_n4sid.py

N_SAMPLES = 100_000
EQ8 = {"horizon": 20, "weighting": "n4sid", "estimator": "states", "feedthrough": False}
BUSY = "while True:\n    pass\n"


def worker(repeat: int) -> None:
    import threadpoolctl

    import cvib

    u, y = make_data(N_SAMPLES)
    calls = {
        "eq8, limited (as shipped)": lambda: cvib.n4sid(u, y, 4, dt=1.0, **EQ8),
        "eq8, no limit": lambda: cvib.subspace.n4sid.__wrapped__(u, y, 4, dt=1.0, **EQ8),
        "defaults, limited (as shipped)": lambda: cvib.n4sid(u, y, dt=1.0),
        "defaults, no limit": lambda: cvib.subspace.n4sid.__wrapped__(u, y, dt=1.0),
    }
    blas = [i["num_threads"] for i in threadpoolctl.threadpool_info() if i["user_api"] == "blas"]
    out = {"blas_threads": blas, "load_average": os.getloadavg()[0], "times_ms": {}}
    for name, call in calls.items():
        call()  # warm-up
        times = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            call()
            times.append(1e3 * (time.perf_counter() - t0))
        out["times_ms"][name] = {"median": float(np.median(times)), "min": float(min(times))}
    print(json.dumps(out))


def run(env_threads: str | None, busy: bool, repeat: int) -> dict:
    env = dict(os.environ)
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        env.pop(var, None)
    if env_threads is not None:
        env["OPENBLAS_NUM_THREADS"] = env_threads
    spinners = []
    if busy:
        spinners = [subprocess.Popen([sys.executable, "-c", BUSY]) for _ in range(os.cpu_count())]
        time.sleep(1.0)
    try:
        done = subprocess.run(
            [sys.executable, __file__, "--worker", "--repeat", str(repeat)],
            env=env,
            capture_output=True,
            text=True,
            check=True,
        )
    finally:
        for p in spinners:  # only the processes started above, by their handle
            p.kill()
            p.wait()
    result = json.loads(done.stdout.strip().splitlines()[-1])
    result |= {"env": env_threads or "default", "busy": busy}
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--repeat", type=int, default=7)
    args = parser.parse_args()
    if args.worker:
        worker(args.repeat)
        return
    results = [run(env, busy, args.repeat) for busy in (False, True) for env in (None, "1")]
    print(f"N = {N_SAMPLES}, {os.cpu_count()} cores; median (min) of {args.repeat} calls, ms")
    for r in results:
        load = "busy" if r["busy"] else "idle"
        print(
            f"\n{r['env']:>7} env, {load} (load average {r['load_average']:.1f}, "
            f"BLAS threads at start {r['blas_threads']})"
        )
        for name, t in r["times_ms"].items():
            print(f"  {name:32s} {t['median']:8.1f} ({t['min']:.1f})")
    out = Path(__file__).with_name("results_threads.json")
    out.write_text(json.dumps(results, indent=1) + "\n")
    print(f"\nwritten {out.name}")


if __name__ == "__main__":
    main()
