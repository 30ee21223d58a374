"""Issue 19's scaling targets: cost of the defaults, output-error memory at N = 10⁶.

Cases (seed 0, one BLAS thread, each case in its own subprocess so that memory is measured
above a fresh import):

- ``siso_1e5``: the 4th-order SISO system of bench_n4sid.py, N = 10⁵, 20 dB: the
  all-defaults call ``n4sid(u, y, dt=0.005)`` against the explicit call
  ``n4sid(u, y, 4, dt=0.005, horizon=20, feedthrough=False)`` (CPU time of the process,
  best of 3 each);
- ``siso_1e6``: ``n4sid(u, y, 4, dt=0.005, horizon=20)`` at N = 10⁶: CPU time (best of 2
  after a warm-up) and the tracemalloc peak of a second call (every NumPy buffer allocated
  during the call, above what was held before it: the data, the import).

Run from the top level: ``python benchmarks/bench_scale.py [--code DIR] [--out FILE]``;
``--code`` points at another checkout's top level (to measure the code before a change).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent

CHILD = r"""
import json, sys
import numpy as np
sys.path.insert(0, {bench!r})
from functools import partial
from _timing import best
from bench_n4sid import make_data
import cvib
case = {case!r}
out = {{}}
# CPU time of this process (one BLAS thread): far less sensitive than the wall clock to the
# other jobs of a shared machine
best = partial(best, clock="cpu")
import warnings
warnings.simplefilter("ignore")
if case == "siso_1e5":
    u, y = make_data(100_000)
    te, _ = best(lambda: cvib.n4sid(u, y, 4, dt=0.005, horizon=20, feedthrough=False), 3)
    td, fit = best(lambda: cvib.n4sid(u, y, dt=0.005), 3)
    out = dict(explicit_s=te, defaults_s=td, ratio=td / te, order=fit.order,
               horizon=fit.horizon)
elif case == "siso_1e6":
    u, y = make_data(1_000_000)
    cvib.n4sid(u[:20000], y[:20000], 4, dt=0.005, horizon=20)  # warm up
    elapsed, _ = best(lambda: cvib.n4sid(u, y, 4, dt=0.005, horizon=20), 2)
    import tracemalloc
    tracemalloc.start()
    cvib.n4sid(u, y, 4, dt=0.005, horizon=20)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    out = dict(time_s=elapsed, peak_traced_mb=peak / 1e6)
print(json.dumps(out))
"""


def run(case: str, code: Path) -> dict:
    env = dict(
        os.environ,
        PYTHONPATH=str(code),
        OPENBLAS_NUM_THREADS="1",
        OMP_NUM_THREADS="1",
        MKL_NUM_THREADS="1",
    )
    src = CHILD.format(bench=str(HERE), case=case)
    res = subprocess.run(
        [sys.executable, "-c", src],
        env=env,
        capture_output=True,
        text=True,
        check=True,
        cwd=str(code),
    )
    return json.loads(res.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--code", type=Path, default=HERE.parent)
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--cases", default="siso_1e5,siso_1e6")
    args = parser.parse_args()
    results = {case: run(case, args.code.resolve()) for case in args.cases.split(",")}
    print(json.dumps(results, indent=1))
    if args.out:
        args.out.write_text(json.dumps(results, indent=1) + "\n")


if __name__ == "__main__":
    main()
