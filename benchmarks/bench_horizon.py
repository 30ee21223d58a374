"""The default horizon rule on many outputs and on the measured records (issue 19).

The default horizon spans ``HORIZON_PERIODS`` (2.5) periods of the slowest resonance the
data show (``cvib.subspace.default_horizon``), tuned on SISO records. Here the all-defaults
call ``n4sid(u, y, dt=dt, horizon=h)`` (automatic order and feedthrough) is scored on
independent validation data for ``h`` spanning 1, 1.5, 2.5, 4 and 6 periods (bounded by
the record as the default is: at most ``n_samples / (20 (m + l))`` block rows) and for
``2.5 / l`` periods (a rule that divides by the outputs), on: the 12-mode, 2-input,
8-output structure of bench_mimo.py, the robot arm (SISO) and the CD player arm (2 × 2) of
bench_measured.py. Score: mean validation simulation fit over the outputs (%).

``python benchmarks/bench_horizon.py`` from the top level; results in
``results_horizon.json``.
"""

from __future__ import annotations

import json
import sys
import warnings
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import bench_measured  # noqa: E402
import bench_mimo  # noqa: E402

import cvib  # noqa: E402
from cvib.subspace import _order  # noqa: E402

PERIODS = (1.0, 1.5, 2.5, 4.0, 6.0)


def cases():
    rng = np.random.default_rng(0)
    A, B, C, D = bench_mimo.modal_system(
        bench_mimo.FREQS, bench_mimo.ZETAS, 2, 8, 1 / bench_mimo.FS, rng
    )
    u, y = bench_mimo.record(A, B, C, D, rng)
    uv, yv = bench_mimo.record(A, B, C, D, rng)
    yield "12-mode MIMO (2 × 8)", u, y, uv, yv, 1 / bench_mimo.FS
    for name, (loader, _) in bench_measured.RECORDS.items():
        u, y, uv, yv = loader()
        yield name, u, y, uv, yv, 1.0


def main() -> None:
    warnings.simplefilter("ignore")
    out = {}
    for name, u, y, uv, yv, dt in cases():
        n_samples, m, l = len(u), u.shape[1], y.shape[1]  # noqa: E741
        f = _order.slowest_resonance(u, y, dt=dt)
        bound = min(
            _order.MAX_HORIZON,
            n_samples // (_order.HORIZON_SAMPLES_PER_ROW * (m + l)),
            _order._longest_horizon(n_samples, m, l),
        )
        default = cvib.n4sid(u, y, dt=dt)
        rows = {}
        grid = [(f"{p:g} periods", p) for p in PERIODS] + [
            (f"2.5/l = {2.5 / l:g} periods", 2.5 / l)
        ]
        for label, p in grid:
            h = _order.suggest_horizon(f, dt, periods=p) if f else _order.MIN_HORIZON
            h = max(2, min(h, bound))
            fit = cvib.n4sid(u, y, dt=dt, horizon=h)
            rows[label] = dict(
                horizon=h, order=fit.order, val_fit=float(np.mean(fit.fit_percent(uv, yv)))
            )
            print(
                f"{name:22s} {label:22s} horizon {h:3d} order {fit.order:3d} "
                f"fit {rows[label]['val_fit']:6.2f} %",
                flush=True,
            )
        out[name] = dict(
            slowest_resonance=f,
            bound=bound,
            default_horizon=default.horizon,
            default_order=default.order,
            default_val_fit=float(np.mean(default.fit_percent(uv, yv))),
            grid=rows,
        )
        print(
            f"{name:22s} default: horizon {default.horizon} order {default.order} fit "
            f"{out[name]['default_val_fit']:.2f} %",
            flush=True,
        )
    (HERE / "results_horizon.json").write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
