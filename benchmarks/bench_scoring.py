"""The candidates' score in modal coordinates against the regressors (issue 19).

The automatic order scores every candidate by the held-back fit of its output-error
``B, D`` (``cvib.subspace._order._score_output_error``). Two ways compute the same fit:

- *regressors*: the output-error regressors themselves, ``N · l`` rows of ``n (m + 1)``
  columns, then their Gram matrix;
- *modal*: ``u`` filtered by the model's ``n`` first-order modes (``N`` rows of
  ``n (m + 1)`` complex columns) and the Gram matrix assembled from the products ``(C̃ᴴC̃) ⊙
  (gᴴg)`` (``cvib.subspace._order._score_output_error_modal``).

The modal way saves a factor of about the number of outputs ``l`` on the Gram matrix and
does no ``n × n`` recursion, but works in complex arithmetic. This script measures both on
a modal model (12 modes, 5–95 Hz, ζ = 1–2 %, white-noise inputs, 20 dB) for inputs ×
outputs from 1 × 1 to 2 × 8, candidate orders 4, 12 and 24 and windows (head + tail) of
2 500 and 20 000 samples: wall time of one score, best of 5, one BLAS thread; and the
largest difference of the two fits (percentage points). ``cvib.subspace.MODAL_MIN_OUTPUTS``
is the number of outputs from which the modal way is faster in the median over the shapes
(for that number of outputs and every larger one).

``python benchmarks/bench_scoring.py`` from the top level; results in
``results_scoring.json``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from _modal import modal_system, simulate  # noqa: E402
from _timing import best  # noqa: E402

from cvib.subspace import _order  # noqa: E402

SHAPES = [(1, 1), (1, 2), (2, 2), (1, 3), (1, 4), (2, 4), (2, 8)]
ORDERS = [4, 12, 24]
WINDOWS = [2500, 20000]


def regressors_score(A, C, u, y, head, tail):
    modal = _order.MODAL_MIN_OUTPUTS
    _order.MODAL_MIN_OUTPUTS = 10**9  # the regressors' path
    try:
        return _order._score_output_error(A, C, u, y, head, tail, [False, True])
    finally:
        _order.MODAL_MIN_OUTPUTS = modal


def main() -> None:
    rng = np.random.default_rng(0)
    rows = []
    with threadpool_limits(1, "blas"):
        for m, l in SHAPES:  # noqa: E741
            A, B, C, D = modal_system(
                np.linspace(5, 95, 12), np.linspace(0.01, 0.02, 12), m, l, 1 / 250, rng
            )
            for n_window in WINDOWS:
                u = rng.standard_normal((n_window, m))
                y = simulate(A, B, C, D, u)
                y = y + 0.1 * y.std(axis=0) * rng.standard_normal(y.shape)
                head, tail = slice(0, n_window // 2), slice(n_window // 2, n_window)
                for n in ORDERS:
                    An, Cn = A[:n, :n], C[:, :n]
                    args = (An, Cn, u, y, head, tail)
                    t_reg, f_reg = best(lambda args=args: regressors_score(*args), 5)
                    t_mod, f_mod = best(
                        lambda args=args: _order._score_output_error_modal(*args, [False, True]),
                        5,
                    )
                    diff = max(abs(f_reg[k] - f_mod[k]) for k in f_reg)
                    rows.append(
                        dict(
                            inputs=m,
                            outputs=l,
                            window=n_window,
                            order=n,
                            regressors_ms=1e3 * t_reg,
                            modal_ms=1e3 * t_mod,
                            speedup=t_reg / t_mod,
                            fit_difference_pp=diff,
                        )
                    )
                    print(json.dumps(rows[-1]))
    speedups: dict[int, list[float]] = {}
    for r in rows:
        speedups.setdefault(r["outputs"], []).append(r["speedup"])
    median = {l: float(np.median(v)) for l, v in sorted(speedups.items())}  # noqa: E741
    crossover = min(
        (l for l in median if all(median[k] > 1.0 for k in median if k >= l)),  # noqa: E741
        default=None,
    )
    out = {
        "rows": rows,
        "median_speedup_by_outputs": median,
        "modal_faster_in_the_median_from_outputs": crossover,
        "MODAL_MIN_OUTPUTS": _order.MODAL_MIN_OUTPUTS,
        "largest_fit_difference_pp": max(r["fit_difference_pp"] for r in rows),
    }
    print(json.dumps({k: v for k, v in out.items() if k != "rows"}, indent=1))
    (HERE / "results_scoring.json").write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
