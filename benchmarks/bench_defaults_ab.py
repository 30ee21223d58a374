"""Issue 19's cost targets, two versions of cvib measured in alternation.

CPU times on this 2-core machine move by up to ~1.5× from minute to minute even when it is
otherwise idle (a shared virtual machine), so "before" and "after" are measured in turns:
``--repeat`` rounds, each running every case once for ``--before`` and once for
``--after``, each case in a fresh subprocess with one BLAS thread (CPU time of the process,
best of 3 calls; 2 at N = 10⁶ and for the MIMO defaults). Reported per version: the median
and the range over the rounds.

Cases (the targets of issue 19):

- ``siso_1e5``: ``n4sid(u, y, dt=0.005)`` (all defaults) over ``n4sid(u, y, 4, dt=0.005,
  horizon=20, feedthrough=False)`` at N = 10⁵ (the data of ``bench_n4sid.py``; target
  ≤ 3×);
- ``siso_1e6``: ``n4sid(u, y, 4, dt=0.005, horizon=20)`` at N = 10⁶ (target ≤ 0.5 s; and
  its peak memory);

the two SISO cases are ``bench_scale.py``'s, run by its child;
- ``mimo``: the 12-mode, 2 × 8 case of ``bench_mimo.py``: the defaults over one explicit
  call at the order and horizon they chose with ``feedthrough=False`` (target ≤ 3×), and
  the order, horizon and validation fit (which must not move).

``python benchmarks/bench_defaults_ab.py --before DIR --after DIR [--repeat K]`` (``DIR``: a
checkout's top level, e.g. ``git archive`` of a commit); results in
``results_defaults_ab.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import bench_scale  # noqa: E402

# the MIMO case; the SISO cases are bench_scale.py's, run by its own child
MIMO_CHILD = r"""
import json, sys, warnings
import numpy as np
sys.path.insert(0, {bench!r})
from functools import partial
from _timing import best
import cvib
warnings.simplefilter("ignore")
best = partial(best, clock="cpu")  # CPU time of this process, as bench_scale.py's child

from bench_mimo import FREQS, FS, N_IN, N_OUT, ZETAS, modal_system, record, val_fit
rng = np.random.default_rng(0)
A, B, C, D = modal_system(FREQS, ZETAS, N_IN, N_OUT, 1 / FS, rng)
u, y = record(A, B, C, D, rng)
uv, yv = record(A, B, C, D, rng)
td, fit = best(lambda: cvib.n4sid(u, y, dt=1 / FS), 2)
te, _ = best(
    lambda: cvib.n4sid(u, y, fit.order, dt=1 / FS, horizon=fit.horizon, feedthrough=False), 3
)
out = dict(defaults_s=td, explicit_s=te, ratio=td / te, order=fit.order,
           horizon=fit.horizon, validation_fit=val_fit(fit, uv, yv), cvib=cvib.__file__)
print(json.dumps(out))
"""

CASES = ("siso_1e5", "siso_1e6", "mimo")


def run(case: str, code: Path) -> dict:
    if case != "mimo":
        return bench_scale.run(case, code)
    env = dict(
        os.environ,
        PYTHONPATH=str(code),
        OPENBLAS_NUM_THREADS="1",
        OMP_NUM_THREADS="1",
        MKL_NUM_THREADS="1",
    )
    src = MIMO_CHILD.format(bench=str(HERE))
    # run in `code` (``python -c`` puts the working directory first on sys.path)
    res = subprocess.run(
        [sys.executable, "-c", src], env=env, capture_output=True, text=True, check=True, cwd=code
    )
    out = json.loads(res.stdout.strip().splitlines()[-1])
    where = Path(out.pop("cvib")).resolve()
    if code not in where.parents:
        raise RuntimeError(f"the child imported cvib from {where}, not from {code}")
    return out


def summary(runs: list[dict]) -> dict:
    out = {}
    for key in runs[0]:
        values = [r[key] for r in runs]
        if all(isinstance(v, float) for v in values):
            out[key] = dict(median=statistics.median(values), low=min(values), high=max(values))
        else:
            out[key] = sorted(set(values))
    return out


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--before", type=Path, required=True)
    parser.add_argument("--after", type=Path, default=HERE.parent)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--out", type=Path, default=HERE / "results_defaults_ab.json")
    args = parser.parse_args()
    versions = {"before": args.before.resolve(), "after": args.after.resolve()}
    runs: dict[str, dict[str, list]] = {v: {c: [] for c in CASES} for v in versions}
    for k in range(args.repeat):
        for case in CASES:
            for name, code in versions.items():
                runs[name][case].append(run(case, code))
                print(k, case, name, json.dumps(runs[name][case][-1]), flush=True)
    result = {
        "repeat": args.repeat,
        "summary": {v: {c: summary(runs[v][c]) for c in CASES} for v in versions},
        "runs": runs,
    }
    print(json.dumps(result["summary"], indent=1))
    args.out.write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()
