"""An explicit order with many outputs (issue 28): the horizon and the cost against the defaults.

``n4sid(u, y, n)`` took its horizon's lower bound as ``2 · n`` block rows *each*, where the
automatic order allows orders up to ``horizon · l / 2`` (``2 · n`` block rows *in all*);
with many outputs an explicit order got a horizon several times the defaults' one. The
rule is now ``max(10, ⌈2 · n / l⌉)`` (:func:`cvib.subspace.default_horizon`). This script
times, in one process (CPU, one BLAS thread, best of 2), on modal structures (``_modal.py``:
12 modes, 5–95 Hz, ζ = 1–2 %, 250 Hz, 10 % output noise):

- ``n4sid(u, y, dt=dt)`` with all defaults (its order and horizon);
- ``n4sid(u, y, n, dt=dt)`` at the defaults' order and at n = 42 ("after");
- the same with ``horizon=`` the old rule's value ("before": ``max(10, 2 · n)`` bounded as
  the default is, by the record).

``python benchmarks/bench_explicit_order.py``; results in ``results_explicit_order.json``.
"""

from __future__ import annotations

import json
import sys
import warnings
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from _modal import modal_system  # noqa: E402
from _timing import best  # noqa: E402

import cvib  # noqa: E402
from cvib._lti import state_trajectory  # noqa: E402
from cvib.subspace._order import _longest_horizon  # noqa: E402

FS = 250.0
CASES = ((2, 8, 6000), (1, 24, 20000))  # inputs, outputs, samples


def old_horizon(fit_defaults, n, n_samples, m, l):  # noqa: E741
    """The horizon the old rule gave order ``n``: at least ``2 n`` block rows each."""
    return min(max(fit_defaults.horizon, 2 * n), _longest_horizon(n_samples, m, l))


def main() -> None:
    rng = np.random.default_rng(0)
    out = {}
    with threadpool_limits(1), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for m, l, n_samples in CASES:  # noqa: E741
            A, B, C, _ = modal_system(
                np.linspace(5, 95, 12), np.linspace(0.01, 0.02, 12), m, l, 1 / FS, rng
            )
            u = rng.standard_normal((n_samples, m))
            y0 = state_trajectory(A, B, u, None) @ C.T
            y = y0 + 0.1 * y0.std(axis=0) * rng.standard_normal(y0.shape)
            t_def, auto = best(lambda u=u, y=y: cvib.n4sid(u, y, dt=1 / FS), 2, clock="cpu")
            row = {
                "defaults_s": t_def,
                "defaults_order": auto.order,
                "defaults_horizon": auto.horizon,
            }
            for n in (auto.order, 42):
                i_old = old_horizon(auto, n, n_samples, m, l)
                t_new, new = best(
                    lambda u=u, y=y, n=n: cvib.n4sid(u, y, n, dt=1 / FS), 2, clock="cpu"
                )
                t_old, old = best(
                    lambda u=u, y=y, n=n, i=i_old: cvib.n4sid(u, y, n, dt=1 / FS, horizon=i),
                    2,
                    clock="cpu",
                )
                row[f"order_{n}"] = {
                    "before_horizon": old.horizon,
                    "before_s": t_old,
                    "after_horizon": new.horizon,
                    "after_s": t_new,
                }
            key = f"{m} x {l}, N = {n_samples}"
            out[key] = row
            print(key, json.dumps(row))
    path = HERE / "results_explicit_order.json"
    path.write_text(json.dumps(out, indent=2) + "\n")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
