"""Time, peak memory and pole error of subspace identification: cvib vs nfoursid vs SIPPY.

Case: a SISO 4th-order discrete system (two modes, poles 0.97∠±0.25 rad and 0.85∠±1.1 rad),
white-noise input, white output noise at 20 dB SNR, order 4 given, 20 block rows, no
feedthrough, N = 10⁴, 10⁵, 10⁶ samples (seed 0). Each (tool, N) runs in its own subprocess
with an 8 GiB address-space limit (so a tool that tries to allocate an N×N matrix fails with
MemoryError instead of swapping the machine), a time limit and the same number of BLAS
threads (``--threads``, default 1: on a shared 2-core machine OpenBLAS's threads slow small
problems down by up to 10×).

- time: wall clock of the identification call, best of 3 for runs under 2 s, else 1 run;
- peak memory: tracemalloc peak during a separate call (every NumPy buffer is traced);
- pole error: max |p̂ − p| over the 4 poles, matched by linear assignment.

Run from the repository's top level: ``python benchmarks/bench_n4sid.py`` (add ``--quick`` to
stop at 10⁵). Peers: ``pip install -r benchmarks/requirements.txt``.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
import tracemalloc

import numpy as np
import scipy.optimize
import scipy.signal

from cvib import datasets

HORIZON = 20
ORDER = 4
TIME_LIMIT_S = 400
MEMORY_LIMIT_B = 8 * 1024**3
TOOLS = ("cvib", "nfoursid", "sippy-unipi")


def true_system():
    poles = []
    for r, th in ((0.97, 0.25), (0.85, 1.1)):
        poles += [r * np.exp(1j * th), r * np.exp(-1j * th)]
    den = np.real(np.poly(poles))
    num = np.array([0.0, 0.5, -0.2, 0.3, 0.1])
    return num, den, np.array(poles)


def make_data(n_samples: int, seed: int = 0):
    num, den, _ = true_system()
    rng = np.random.default_rng(seed)
    u = rng.standard_normal(n_samples)
    y0 = scipy.signal.lfilter(num, den, u)
    y = y0 + 0.1 * np.std(y0) * rng.standard_normal(n_samples)  # 20 dB SNR
    return u, y


def identify(tool: str, u: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Return the identified A matrix."""
    if tool == "cvib":
        import cvib

        fit = cvib.n4sid(
            u,
            y,
            ORDER,
            dt=1.0,
            horizon=HORIZON,
            weighting="n4sid",
            estimator="states",
            feedthrough=False,
        )  # the paper's eq. (8), as in the published table (not the new defaults)
        return np.asarray(fit.model.A)
    if tool == "nfoursid":
        import pandas as pd
        from nfoursid.nfoursid import NFourSID

        peer = NFourSID(
            pd.DataFrame({"u": u, "y": y}),
            output_columns=["y"],
            input_columns=["u"],
            num_block_rows=HORIZON,
        )
        peer.subspace_identification()
        return peer.system_identification(rank=ORDER)[0].a
    if tool == "sippy-unipi":
        from sippy_unipi import OLSims_methods

        A = OLSims_methods.OLSims(y[None, :], u[None, :], HORIZON, "N4SID", 0.1, np.nan, ORDER)[0]
        return np.asarray(A)
    raise ValueError(tool)


def pole_error(A: np.ndarray) -> float:
    _, _, poles = true_system()
    est = np.linalg.eigvals(A)
    cost = np.abs(est[:, None] - poles[None, :])
    rows, cols = scipy.optimize.linear_sum_assignment(cost)
    return float(np.max(cost[rows, cols]))


def worker(tool: str, path: str) -> None:
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT_B, MEMORY_LIMIT_B))
    data = np.load(path)
    u, y = data["u"], data["y"]
    out: dict[str, object] = {"tool": tool, "n": len(u)}
    try:
        identify(tool, u[:2000], y[:2000])  # warm-up: imports, BLAS threads
        times = []
        while True:
            t0 = time.perf_counter()
            A = identify(tool, u, y)
            times.append(time.perf_counter() - t0)
            if len(times) == 3 or sum(times) > 2.0:
                break
        tracemalloc.start()
        identify(tool, u, y)
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        out |= {"time_s": min(times), "peak_mb": peak / 1e6, "pole_error": pole_error(A)}
    except MemoryError:
        out["failed"] = "MemoryError (needs more than 8 GiB)"
    except Exception as exc:  # report, don't hide, a peer's failure
        out["failed"] = f"{type(exc).__name__}: {exc}"[:120]
    print(json.dumps(out))


def accuracy() -> None:
    """Pole error is a random variable: compare its RMS over seeds, not one draw."""
    print("| N | tool | seeds | RMS pole error | max pole error |")
    print("| ---: | --- | ---: | ---: | ---: |")
    for n in (10**4, 10**5):
        for tool in TOOLS:
            seeds = range(5) if tool == "nfoursid" else range(10)
            if tool == "nfoursid" and n > 10**4:
                continue  # needs an N×N matrix
            errs = [pole_error(identify(tool, *make_data(n, seed))) for seed in seeds]
            print(
                f"| {n:.0e} | {tool} | {len(errs)} | {np.sqrt(np.mean(np.square(errs))):.2e} | "
                f"{np.max(errs):.2e} |",
                flush=True,
            )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="stop at 1e5 samples")
    parser.add_argument(
        "--accuracy",
        action="store_true",
        help="instead: RMS pole error over 10 seeds at 1e4 and 1e5 (cvib, sippy-unipi; "
        "nfoursid at 1e4 over 5 seeds)",
    )
    parser.add_argument(
        "--threads", type=int, default=1, help="BLAS threads for every tool (default 1)"
    )
    parser.add_argument("--worker", nargs=2, metavar=("TOOL", "NPZ"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        worker(*args.worker)
        return
    if args.accuracy:
        accuracy()
        return
    sizes = (10**4, 10**5) if args.quick else (10**4, 10**5, 10**6)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in sizes:
            u, y = make_data(n)
            path = os.path.join(tmp, f"data_{n}.npz")
            np.savez(path, u=u, y=y)
            for tool in TOOLS:
                try:
                    proc = subprocess.run(
                        [sys.executable, __file__, "--worker", tool, path],
                        capture_output=True,
                        text=True,
                        timeout=TIME_LIMIT_S,
                        env=os.environ
                        | {
                            "OPENBLAS_NUM_THREADS": str(args.threads),
                            "OMP_NUM_THREADS": str(args.threads),
                            "MKL_NUM_THREADS": str(args.threads),
                        },
                    )
                    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("{")]
                    if lines:
                        res = json.loads(lines[-1])
                    else:
                        tail = proc.stderr.strip().splitlines()[-1:] or ["no output"]
                        res = {"tool": tool, "n": n, "failed": f"exit {proc.returncode}: {tail}"}
                except subprocess.TimeoutExpired:
                    res = {"tool": tool, "n": n, "failed": f"timeout > {TIME_LIMIT_S} s"}
                rows.append(res)
                print(json.dumps(res), flush=True)
    print()
    print("| N | tool | time (s) | peak memory (MB) | pole error |")
    print("| ---: | --- | ---: | ---: | ---: |")
    for r in rows:
        if "failed" in r:
            print(f"| {r['n']:.0e} | {r['tool']} | — | — | failed: {r['failed']} |")
        else:
            print(
                f"| {r['n']:.0e} | {r['tool']} | {r['time_s']:.3g} | {r['peak_mb']:.3g} | "
                f"{r['pole_error']:.2e} |"
            )
    out = datasets.folder("benchmarks") / f"results_n4sid_threads{args.threads}.json"
    out.write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()
