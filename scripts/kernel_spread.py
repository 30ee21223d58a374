"""Measure how much a stored study's numbers move with the BLAS kernels alone (same code).

The tolerances of ``tests/test_studies.py`` for ill-conditioned rows (``ILL_SPREAD``) are the
largest relative spread of each column over three OpenBLAS kernel sets of one machine,
``OPENBLAS_CORETYPE=Haswell``, ``Prescott`` and ``Sandybridge`` (``--coretypes`` to change
them; ``cvib.book.studies.blas_kernels`` names the kernels a process runs). This
script reruns the chosen rows of a stored study under each (one subprocess per kernel set,
one BLAS thread) and prints, per numeric column, the largest relative spread (rounded up to
two digits; values below 1e-12, the nulls, and non-finite ones left out). Run it again
after a change of the code, with the same rows, before a study is regenerated: a code
change is never part of the spread.

Run from the repository's top level, e.g. seeds 0–19 of the chain study at 500 and 1000 Hz::

    OPENBLAS_NUM_THREADS=1 python scripts/kernel_spread.py chain \\
        --where fs=500 --where fs=1000 --seeds 20
"""

from __future__ import annotations

import argparse
import math
import os
import pickle
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: The kernel sets of tests/test_studies.py (OPENBLAS_CORETYPE; every one runs on x86-64)
CORETYPES = ("Haswell", "Prescott", "Sandybridge")


def _rows(name: str, wheres: list[str], n_seeds: int) -> list[tuple[dict, int]]:
    """(setting, seed) of the stored rows: every setting matching one ``key=value``."""
    sys.path.insert(0, str(ROOT / "scripts"))
    import make_studies

    _, make, _, _ = make_studies.STUDIES[name]
    out = []
    for setting, seeds in make():
        for w in wheres:
            key, value = w.split("=", 1)
            if key in setting and float(setting[key]) == float(value):
                out += [(setting, s) for s in seeds[:n_seeds]]
                break
    if not out:
        raise SystemExit(f"no setting of {name!r} matches {wheres}")
    return out


def _worker(name: str, rows_path: str, out_path: str) -> None:
    sys.path.insert(0, str(ROOT / "scripts"))
    import warnings

    import make_studies

    from cvib import sweeps

    func, _, seed_keys, _ = make_studies.STUDIES[name]
    rows = pickle.loads(Path(rows_path).read_bytes())
    values = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for setting, seed in rows:
            frame = sweeps.sweep(
                func, [setting], seeds=[seed], progress=False, seed_keys=seed_keys
            )
            values.append(frame.iloc[0].to_dict())
    Path(out_path).write_bytes(pickle.dumps(values))


def _round_up(x: float) -> float:
    e = math.floor(math.log10(x))
    return math.ceil(x / 10**e * 10) / 10 * 10**e


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("study")
    parser.add_argument("--where", action="append", default=[], help="key=value of settings")
    parser.add_argument("--seeds", type=int, default=20, help="first seeds of each setting")
    parser.add_argument("--coretypes", default=",".join(CORETYPES), help="comma-separated")
    parser.add_argument("--worker", nargs=2, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        _worker(args.study, *args.worker)
        return
    rows = _rows(args.study, args.where, args.seeds)
    runs = []
    with tempfile.TemporaryDirectory() as tmp:
        rows_path = Path(tmp) / "rows.pkl"
        rows_path.write_bytes(pickle.dumps(rows))
        cores = args.coretypes.split(",")
        for core in cores:
            env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "PYTHONPATH": str(ROOT)}
            env["OPENBLAS_CORETYPE"] = core
            out = Path(tmp) / f"{core}.pkl"
            cmd = [sys.executable, __file__, args.study, "--worker", str(rows_path), str(out)]
            subprocess.run(cmd, env=env, check=True)
            runs.append(pickle.loads(out.read_bytes()))
    print(f"{len(rows)} rows, OPENBLAS_CORETYPE = {cores}")
    for col in runs[0][0]:
        spread, n = 0.0, 0
        for i in range(len(rows)):
            vals = [r[i][col] for r in runs]
            if not all(isinstance(v, float) for v in vals):
                break
            if not all(math.isfinite(v) and abs(v) >= 1e-12 for v in vals):
                continue
            n += 1
            spread = max(spread, max(abs(v - vals[0]) / abs(vals[0]) for v in vals))
        else:
            if n and spread > 0:
                print(f'    "{col}": {_round_up(spread):.2g},  # {spread:.3e} over {n} rows')


if __name__ == "__main__":
    main()
