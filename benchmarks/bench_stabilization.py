"""Stabilization diagram (issue 28): cost against ``n4sid``'s defaults, modes against the truth.

The simulated beam of :mod:`cvib.sim` (the paper's cantilever, its first four bending
modes: 32.8, 205, 575 and 1127 Hz, ζ = 1.3, 1, 1, 1 %) driven by white noise at the
exciter patch and read by displacement sensors (the beam's own mode shapes), sampled at
4 kHz, 2 % output noise per sensor. With three sensors at 7, 14 and 21 cm from the clamp
the third and fourth modes carry 0.87 % and 0.004 % of the response (the old 1 %
contribution rule drops both). Cases: three sensors with 2·10⁴ and 10⁵ samples, and 12
sensors (2–22 cm) with 10⁵ samples; orders 1–40 in both diagrams.

Reported, in one process, CPU time (one BLAS thread, best of 2):

- ``n4sid(u, y, dt=dt)`` with all defaults (the reference cost);
- ``stabilization_diagram`` (the older table: an output-error ``B`` and a modal
  contribution at every order; "before");
- ``cvib.stabilization`` (one factorization, all orders from one QR of the observability
  matrix, clustering; "after");

and the modes each finds: ``cvib.stabilization(...).modes`` against the truth (frequency and
damping errors, spurious modes), and the frequencies the older table marks stable in at
least 5 orders.

``python benchmarks/bench_stabilization.py`` from the top level; results in
``results_stabilization.json``.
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
import control  # noqa: E402
from _timing import best  # noqa: E402

import cvib  # noqa: E402
from cvib._lti import simulate  # noqa: E402
from cvib.sim.beam import CantileverBeam  # noqa: E402

FS = 4000.0
POSITIONS = (0.07, 0.14, 0.21)  # m from the clamp
#: The cases: (sensor positions, samples); the last one a many-sensor record
CASES = (
    (POSITIONS, 20_000),
    (POSITIONS, 100_000),
    (tuple(float(x) for x in np.linspace(0.02, 0.22, 12)), 100_000),
)
N_MODES = 4
NOISE = 0.02
ORDERS = range(1, 41)


def beam_plant(positions=POSITIONS):
    """The beam's exciter-to-sensors model (µm) and its true modes."""
    beam = CantileverBeam()
    mm = beam.modal_model(N_MODES)
    A = np.zeros((2 * N_MODES, 2 * N_MODES))
    B = np.zeros((2 * N_MODES, 1))
    C = np.zeros((len(positions), 2 * N_MODES))
    for k, (w, z) in enumerate(zip(mm.omegas, mm.damping_ratios, strict=True)):
        A[2 * k : 2 * k + 2, 2 * k : 2 * k + 2] = [[0, 1], [-(w**2), -2 * z * w]]
        B[2 * k + 1, 0] = mm.input_gains[k, 0]
        C[:, 2 * k] = [1e6 * float(beam.mode_shape(k + 1, x)) for x in positions]
    plant = control.ss(A, B, C, 0).sample(1 / FS)
    return plant, mm.frequencies_hz, mm.damping_ratios


def record(plant, n_samples, seed=0):
    rng = np.random.default_rng(seed)
    u = rng.standard_normal(n_samples)
    y = simulate(plant, u)
    return u, y + NOISE * y.std(axis=0) * rng.standard_normal(y.shape)


def cpu(f, k=2):
    return best(f, k, clock="cpu")


def compare(modes, f_true, z_true):
    """Each true mode's nearest found mode (within 2 %), and the found modes left over."""
    rows, used = [], set()
    for f, z in zip(f_true, z_true, strict=True):
        if len(modes):
            j = int(np.argmin(np.abs(modes["frequency_hz"].to_numpy() - f)))
            fj, zj = float(modes["frequency_hz"].iloc[j]), float(modes["damping"].iloc[j])
        if len(modes) and abs(fj - f) <= 0.02 * f:
            used.add(j)
            rows.append(
                {
                    "true_hz": float(f),
                    "true_damping": float(z),
                    "found_hz": fj,
                    "found_damping": zj,
                    "freq_error_pct": 100 * (fj - f) / f,
                    "damping_error_pct": 100 * (zj - z) / z,
                    "n_orders": int(modes["n_orders"].iloc[j]),
                    "mpc": float(modes["mpc"].iloc[j]),
                    "snr_db": float(modes["snr_db"].iloc[j]),
                    "contribution": float(modes["contribution"].iloc[j]),
                }
            )
        else:
            rows.append({"true_hz": float(f), "true_damping": float(z), "found_hz": None})
    spurious = [float(modes["frequency_hz"].iloc[j]) for j in range(len(modes)) if j not in used]
    return rows, spurious


def old_stable(table, min_orders=5):
    """Frequencies (Hz, rounded to 1 %) the older table marks stable in >= 5 orders."""
    stable = table[table["stable"]]
    bins = np.round(np.log(stable["frequency_hz"]) / np.log(1.01))
    counts = stable.groupby(bins)["order"].nunique()
    keep = counts[counts >= min_orders].index
    return sorted(float(stable.loc[bins == b, "frequency_hz"].median()) for b in keep)


def main() -> None:
    plant, f_true, z_true = beam_plant()
    truth = cvib.modal_table(plant)
    out = {
        "record": {
            "fs_hz": FS,
            "noise": NOISE,
            "orders": [ORDERS.start, ORDERS.stop - 1],
            "true_hz": [float(f) for f in f_true],
            "true_damping": [float(z) for z in z_true],
            "true_contribution_3_sensors": [float(c) for c in truth["contribution"]],
        },
        "runs": [],
    }
    with threadpool_limits(1), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for positions, n_samples in CASES:
            plant, f_true, z_true = beam_plant(positions)
            u, y = record(plant, n_samples)
            t_n4sid, fit = cpu(lambda u=u, y=y: cvib.n4sid(u, y, dt=1 / FS))
            t_old, table = cpu(
                lambda u=u, y=y: cvib.stabilization_diagram(u, y, dt=1 / FS, orders=ORDERS)
            )
            t_new, result = cpu(
                lambda u=u, y=y: cvib.stabilization(u, y, dt=1 / FS, orders=ORDERS)
            )
            rows, spurious = compare(result.modes, f_true, z_true)
            run = {
                "n_samples": n_samples,
                "sensors_m": [round(x, 4) for x in positions],
                "n4sid_defaults_s": t_n4sid,
                "n4sid_defaults_order": fit.order,
                "n4sid_defaults_horizon": fit.horizon,
                "before_stabilization_diagram_s": t_old,
                "after_stabilization_s": t_new,
                "before_over_n4sid": t_old / t_n4sid,
                "after_over_n4sid": t_new / t_n4sid,
                "horizon": result.horizon,
                "modes": rows,
                "spurious_modes_hz": spurious,
                "before_stable_hz": old_stable(table),
            }
            out["runs"].append(run)
            print(
                f"{len(positions)} sensors, N={n_samples}: n4sid {t_n4sid:.2f} s, "
                f"before {t_old:.2f} s "
                f"({t_old / t_n4sid:.1f}x), after {t_new:.2f} s ({t_new / t_n4sid:.1f}x); "
                f"found {sum(r['found_hz'] is not None for r in rows)}/{len(rows)} modes, "
                f"{len(spurious)} spurious; before: stable at {run['before_stable_hz']}"
            )
    path = HERE / "results_stabilization.json"
    path.write_text(json.dumps(out, indent=2) + "\n")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
