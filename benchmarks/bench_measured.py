"""cvib, sippy-unipi and nfoursid on public measured records: defaults and best settings.

Records (``cvib/datasets/external/``, see their READMEs): the flexible robot arm (SISO, 1024
samples, periodic sine sweep; first 600 identify, last 424 validate) and the CD player arm (2
inputs, 2 outputs, 2048 samples, coloured inputs, means removed; first 1200 identify, last 848
validate).

Score: the validation *simulation* fit, ``100 (1 − ‖y − ŷ‖ / ‖y − ȳ‖)`` in %, averaged over
the outputs, of each tool's ``(A, B, C, D)`` driven by the validation input alone with the
initial state fitted by least squares (the same function for every tool); an unstable model
scores "unstable".

- **defaults**: what a user gets from each tool's own defaults. cvib: ``n4sid(u, y, dt=1)``.
  nfoursid 1.0.2: ``NFourSID(...)`` (2 block rows) and ``system_identification()`` (order
  = outputs × block rows). sippy-unipi 1.0.1: ``OLSims(y, u, f)`` has no default horizon;
  ``f = 20`` (its README's example value), N4SID weights, order from its 0.1 singular-value
  threshold, no D.
- **best**: the best validation fit over a grid of settings, chosen *on the validation
  data* (an optimistic upper bound, not something a user could do blind): orders 1–12,
  horizons 10, 15, 20, 30; cvib: weighting × estimator × feedthrough; sippy-unipi:
  N4SID/MOESP/CVA × D; nfoursid: its one method (it always estimates D).
- **order 4 / 8**: the robot arm at order 4 (the order its DaISy/SLICOT demo uses) and the
  CD player arm at order 8 (SLICOT's ``cmp_ident.m``), with each tool's best other settings.

Run from the top level: ``python benchmarks/bench_measured.py`` (about a minute). Results:
``results_measured.json`` and the table printed, copied into README.md.
"""

from __future__ import annotations

import itertools
import json
import time
import warnings
from pathlib import Path

import numpy as np
import scipy.io

import cvib
from cvib import datasets
from cvib._lti import observability_rows, state_trajectory

DATA = datasets.folder("external")
ORDERS = range(1, 13)
HORIZONS = (10, 15, 20, 30)


def robot_arm():
    d = scipy.io.loadmat(DATA / "daisy-robot-arm" / "robot_arm_dat.mat")["robot_arm_dat"]
    return d[:600, :1], d[:600, 1:], d[600:, :1], d[600:, 1:]


def cd_player_arm():
    d = scipy.io.loadmat(DATA / "daisy-cd-player-arm" / "CD_player_arm_dat.mat")
    d = d["CD_player_arm_dat"]
    d = d - d.mean(axis=0)
    return d[:1200, :2], d[:1200, 2:], d[1200:, :2], d[1200:, 2:]


RECORDS = {"robot arm": (robot_arm, 4), "CD player arm": (cd_player_arm, 8)}


def validation_fit(A, B, C, D, u, y) -> float:
    """Mean simulation fit (%) over the outputs, initial state fitted; NaN if unstable."""
    A, B, C, D = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (A, B, C, D))
    if not np.all(np.isfinite(A)) or np.max(np.abs(np.linalg.eigvals(A))) >= 1.0:
        return float("nan")
    y0 = state_trajectory(A, B, u) @ C.T + u @ D.T
    obs = observability_rows(A, C, len(u)).reshape(-1, A.shape[0])
    x0 = np.linalg.lstsq(obs, (y - y0).reshape(-1), rcond=None)[0]
    y_hat = y0 + (obs @ x0).reshape(y.shape)
    fit = 100 * (1 - np.linalg.norm(y - y_hat, axis=0) / np.linalg.norm(y - y.mean(0), axis=0))
    return float(np.mean(fit))


def cvib_model(u, y, order=None, **options):
    fit = cvib.n4sid(u, y, order, dt=1.0, **options)
    m = fit.model
    return m.A, m.B, m.C, m.D


def sippy_model(u, y, order=None, horizon=20, weights="N4SID", d=False):
    from sippy_unipi import OLSims_methods

    fixed = np.nan if order is None else order
    A, B, C, D = OLSims_methods.OLSims(
        y.T, u.T, horizon, weights, 0.1, np.nan, fixed, D_required=d
    )[:4]
    return A, B, C, D


def nfoursid_model(u, y, order=None, horizon=2):
    import pandas as pd
    from nfoursid.nfoursid import NFourSID

    cols_u = [f"u{k}" for k in range(u.shape[1])]
    cols_y = [f"y{k}" for k in range(y.shape[1])]
    frame = pd.DataFrame(np.hstack([u, y]), columns=cols_u + cols_y)
    peer = NFourSID(frame, output_columns=cols_y, input_columns=cols_u, num_block_rows=horizon)
    peer.subspace_identification()
    ss = peer.system_identification(rank=order)[0]
    return ss.a, ss.b, ss.c, ss.d


def score(make, u, y, uv, yv, **kw):
    t0 = time.perf_counter()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            A, B, C, D = make(u, y, **kw)
        value = validation_fit(A, B, C, D, uv, yv)
        order = int(np.atleast_2d(A).shape[0])
    except Exception as exc:  # a peer's failure is a result, not a crash
        return {"fit": float("nan"), "order": None, "error": f"{type(exc).__name__}: {exc}"}
    return {"fit": value, "order": order, "time_s": time.perf_counter() - t0, "settings": kw}


def best(make, u, y, uv, yv, grid, order=None):
    results = []
    for kw in grid:
        if order is not None:
            kw = kw | {"order": order}
        results.append(score(make, u, y, uv, yv, **kw))
    finite = [r for r in results if np.isfinite(r["fit"])]
    return max(finite, key=lambda r: r["fit"]) if finite else results[0]


def grids():
    cvib_grid = [
        {"order": n, "horizon": i, "weighting": w, "estimator": e, "feedthrough": f}
        for n, i, w, e, f in itertools.product(
            ORDERS,
            HORIZONS,
            ("n4sid", "moesp", "cva"),
            ("states", "shift", "output-error"),
            (False, True),
        )
    ]
    sippy_grid = [
        {"order": n, "horizon": i, "weights": w, "d": d}
        for n, i, w, d in itertools.product(
            ORDERS, HORIZONS, ("N4SID", "MOESP", "CVA"), (False, True)
        )
    ]
    nfoursid_grid = [{"order": n, "horizon": i} for n, i in itertools.product(ORDERS, HORIZONS)]
    return {"cvib": cvib_grid, "sippy-unipi": sippy_grid, "nfoursid": nfoursid_grid}


TOOLS = {"cvib": cvib_model, "sippy-unipi": sippy_model, "nfoursid": nfoursid_model}


def strip_order(grid):
    return [dict(t) for t in {tuple((k, v) for k, v in g.items() if k != "order") for g in grid}]


def main() -> None:
    rows = []
    all_grids = grids()
    for name, (load, fixed_order) in RECORDS.items():
        u, y, uv, yv = load()
        for tool, make in TOOLS.items():
            defaults = score(make, u, y, uv, yv)
            top = best(make, u, y, uv, yv, all_grids[tool])
            at_order = best(make, u, y, uv, yv, strip_order(all_grids[tool]), order=fixed_order)
            rows.append(
                {
                    "record": name,
                    "tool": tool,
                    "defaults": defaults,
                    "best": top,
                    f"order {fixed_order}": at_order,
                    "fixed_order": fixed_order,
                }
            )
            print(json.dumps(rows[-1], default=str), flush=True)

    def cell(r):
        if r.get("order") is None:
            return "failed"
        fit = "unstable" if not np.isfinite(r["fit"]) else f"{r['fit']:.1f} %"
        return f"{fit} (n = {r['order']})"

    print("\n| record | tool | defaults | best over the grid | at the demo's order |")
    print("| --- | --- | --- | --- | --- |")
    for r in rows:
        fixed = f"order {r['fixed_order']}"
        print(
            f"| {r['record']} | {r['tool']} | {cell(r['defaults'])} | {cell(r['best'])} | "
            f"{cell(r[fixed])} |"
        )
    print("\nbest settings:")
    for r in rows:
        print(f"  {r['record']}, {r['tool']}: {r['best'].get('settings')}")
    out = Path(__file__).with_name("results_measured.json")
    out.write_text(json.dumps(rows, indent=1, default=str) + "\n")


if __name__ == "__main__":
    main()
