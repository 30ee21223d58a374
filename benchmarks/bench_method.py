"""Crossover of ``method="qr"`` and ``method="correlation"`` (issue 19, ``method="auto"``).

Times the Hankel factor alone (``cvib.subspace._data._hankel_factor``, the only step the method
changes) for white-noise records of ``N`` samples, ``d = m + l`` channels (``m = 1`` input
up to ``d = 4``, else 2) and ``i`` block rows; CPU time of this process, one BLAS thread,
best of 3. Prints each shape's times, the cost model's prediction and the ratio; results in
``results_method.json``. Run from the top level: ``python benchmarks/bench_method.py``.
"""

from __future__ import annotations

import json
from functools import partial
from pathlib import Path

import numpy as np
from _timing import best
from threadpoolctl import threadpool_limits

from cvib.subspace import _data

HERE = Path(__file__).resolve().parent
SHAPES = [
    (n, d, i)
    for n in (2_000, 6_000, 20_000, 100_000)
    for d in (2, 4, 10, 20)
    for i in (10, 20, 40, 80)
    if n - 4 * i >= 2 * i * d * 2 and n * (2 * i * d) ** 2 <= 2e10  # columns; QR <= ~20 s
]


def main() -> None:
    rng = np.random.default_rng(0)
    rows = []
    with threadpool_limits(1, "blas"):
        for n, d, i in SHAPES:
            m = 1 if d <= 4 else 2
            u = rng.standard_normal((n, m))
            y = rng.standard_normal((n, d - m))
            t_qr, _ = best(partial(_data._hankel_factor, u, y, i, "qr"), clock="cpu")
            t_corr, _ = best(partial(_data._hankel_factor, u, y, i, "correlation"), clock="cpu")
            auto = _data._auto_method(n, m, d - m, i)
            rows.append(dict(n=n, d=d, i=i, qr_s=t_qr, correlation_s=t_corr, auto=auto))
            print(
                f"N={n:>7} d={d:>2} i={i:>3}  qr {t_qr:8.4f} s  corr {t_corr:8.4f} s  "
                f"qr/corr {t_qr / t_corr:6.2f}  auto: {auto}",
                flush=True,
            )
    (HERE / "results_method.json").write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()
