"""Many-mode MIMO benchmark (issue 19): the defaults of ``cvib.n4sid`` on a structure.

A modal model (``_modal.py``) with 12 lightly damped modes (5–95 Hz, ζ = 1–2 %) in band,
2 inputs (white noise), 8 outputs, sampled at 250 Hz; 6 000 samples for identification and
an independent 6 000 for validation (other input and noise), 20 dB SNR per output. True
order 24. Reported:

- the validation fit (mean over the outputs, simulation with the initial state fitted) of
  the all-defaults call ``n4sid(u, y, dt=dt)`` against the best single order
  ``n4sid(u, y, n, dt=dt, horizon=<the defaults' horizon>, feedthrough=False)``,
  ``n = 2 … 40``;
- the chosen order against the true one;
- CPU times (one BLAS thread, best of 2): the defaults, one explicit call at the chosen
  order and at the true order, and nfoursid at the true order with the same horizon
  (``NFourSID(...).subspace_identification`` + ``system_identification``), in the same run.

``python benchmarks/bench_mimo.py`` from the top level; results in ``results_mimo.json``.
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
from _modal import modal_system, simulate  # noqa: E402
from _timing import best  # noqa: E402

import cvib  # noqa: E402

FS = 250.0
FREQS = np.linspace(5.0, 95.0, 12)
ZETAS = np.linspace(0.01, 0.02, 12)
N_IN, N_OUT, N_SAMPLES = 2, 8, 6000


def record(A, B, C, D, rng):
    u = rng.standard_normal((N_SAMPLES, N_IN))
    y0 = simulate(A, B, C, D, u)
    return u, y0 + 0.1 * y0.std(axis=0) * rng.standard_normal(y0.shape)


def cpu(f, k=2):
    """CPU time of this process, best of ``k`` (``main`` uses ``best`` for an order)."""
    return best(f, k, clock="cpu")


def val_fit(fit, uv, yv):
    return float(np.mean(fit.fit_percent(uv, yv)))


def nfoursid_time(u, y, n, i):
    import pandas as pd
    from nfoursid.nfoursid import NFourSID

    df = pd.DataFrame(
        np.hstack([u, y]), columns=[f"u{k}" for k in range(N_IN)] + [f"y{k}" for k in range(N_OUT)]
    )

    def run():
        model = NFourSID(
            df,
            output_columns=[f"y{k}" for k in range(N_OUT)],
            input_columns=[f"u{k}" for k in range(N_IN)],
            num_block_rows=i,
        )
        model.subspace_identification()
        ss, _ = model.system_identification(rank=n)
        return ss

    return cpu(run)


def main() -> None:
    rng = np.random.default_rng(0)
    A, B, C, D = modal_system(FREQS, ZETAS, N_IN, N_OUT, 1 / FS, rng)
    u, y = record(A, B, C, D, rng)
    uv, yv = record(A, B, C, D, rng)
    warnings.simplefilter("ignore")
    out = {"true_order": 2 * len(FREQS)}
    with threadpool_limits(1, "blas"):
        t_def, fit = cpu(lambda: cvib.n4sid(u, y, dt=1 / FS))
        i = fit.horizon
        out.update(
            defaults_s=t_def,
            order=fit.order,
            horizon=i,
            defaults_val_fit=val_fit(fit, uv, yv),
            candidates_top=int(fit.order_selection["order"].max()),
        )
        fits = {}
        for n in range(2, 41, 2):
            fits[n] = val_fit(cvib.n4sid(u, y, n, dt=1 / FS, horizon=i, feedthrough=False), uv, yv)
        best = max(fits, key=fits.get)
        out.update(best_order=best, best_val_fit=fits[best], fits_by_order=fits)
        t_chosen, _ = cpu(
            lambda: cvib.n4sid(u, y, fit.order, dt=1 / FS, horizon=i, feedthrough=False)
        )
        t_true, _ = cpu(
            lambda: cvib.n4sid(u, y, out["true_order"], dt=1 / FS, horizon=i, feedthrough=False)
        )
        t_nf, _ = nfoursid_time(u, y, out["true_order"], i)
        out.update(
            explicit_chosen_s=t_chosen,
            explicit_true_s=t_true,
            nfoursid_true_s=t_nf,
            defaults_over_explicit=t_def / t_chosen,
            defaults_over_nfoursid=t_def / t_nf,
        )
    print(json.dumps(out, indent=1))
    (HERE / "results_mimo.json").write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
