"""Modes from many sensors (issue 28): cvib.stabilization against sdypy-EMA and strid.

Two records:

- **beam**: the simulated cantilever of :mod:`cvib.sim` (its first four bending modes, 32.8,
  205, 575 and 1127 Hz, ζ = 1.3, 1, 1, 1 %: the truth), white noise at the exciter patch,
  12 displacement sensors from 2 to 22 cm, 4 kHz, 2·10⁴ samples, 2 % output noise (the
  plant and record of ``bench_stabilization.py``);
- **steel subframe**: DaISy 96-013 (``cvib/datasets/external/daisy-flexible-structure``: 2 shakers,
  28 accelerometers, 8523 samples at 1024 Hz), means removed; no truth, so the tools are
  compared with each other.

The tools, each with its own defaults where it has them:

- ``cvib.stabilization(u, y, dt=dt).modes`` (orders 1–40, its data-driven horizon, its
  clustering);
- sdypy-EMA 0.31.0: LSCF poles (``Model.get_poles("lscf")``, orders up to its default 100)
  on cvib's H1 FRFs (``cvib.h1_estimate``, its default segments; every output–input pair
  one FRF row: the poles are common), then ``select_closest_poles`` (its stable-pole
  chart) from starting frequencies that are the peaks of the FRFs' RMS over the rows
  (``scipy.signal.find_peaks``, 6 dB prominence: no cvib result is given to it), and
  LSFD (``get_constants("lsfd")``) for the modal constants;
- strid 0.4.3: combined deterministic–stochastic SSI (``CombinedDeterministicStochasticSID``,
  the input–output SSI) at orders 1–40 and cvib's block rows (at most 40), strid's
  stability criteria (``StabilizationDiagram.find_stable_modes``: 1 % frequency, 5 %
  damping, 1 − MAC < 2 % between neighbouring orders); strid leaves the picking to the
  user (a mouse click in its diagram), so the benchmark clusters its stable poles itself,
  by the rule of ``cvib.stabilization`` (frequencies within 2 %, a cluster needs poles of
  at least 30 % of the largest cluster's orders, and 3), and takes each cluster's median.

Reported: CPU time (one BLAS thread, best of 2) and wall time of each tool; the modes;
agreement (modes matched within 2 % in frequency: frequency difference %, damping
difference in percentage points of ζ and %); for the beam, errors against the truth. On the
measured record also the costs of ``cvib.stabilization`` and of an explicit-order
``cvib.n4sid(u, y, n)`` (n the defaults' order) against one ``cvib.n4sid`` call with
defaults, on the first 6000 samples (those of ``tests/test_measured.py``).

``python benchmarks/bench_modal_peers.py`` from the top level; results in
``results_modal_peers.json`` and ``results_modal_peers.md`` (the tables).
"""

from __future__ import annotations

import json
import os
import sys
import time
import warnings
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import numpy as np
import scipy.io
import scipy.signal
from threadpoolctl import threadpool_limits

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import strid  # noqa: E402
from bench_stabilization import beam_plant, record  # noqa: E402
from sdypy import EMA  # noqa: E402

import cvib  # noqa: E402
from cvib import datasets  # noqa: E402

DATA = datasets.folder("external") / "daisy-flexible-structure"
BEAM_SENSORS = tuple(float(x) for x in np.linspace(0.02, 0.22, 12))
BEAM_SAMPLES = 20_000
BEAM_FS = 4000.0
FLEX_DT = 1 / 1024
FLEX_IDENT = 6000
ORDERS = range(1, 41)
#: Two modes of two tools are the same mode when their frequencies differ by at most this
MATCH = 0.02
PEAK_PROMINENCE_DB = 6.0
#: strid's block rows: cvib's horizon, at most this (its LQ factor holds the whole
#: ``2 i (m + l) × N`` block Hankel matrix: 40 rows, 12 sensors, 2·10⁴ samples are 0.4 GB)
STRID_MAX_BLOCK_ROWS = 40


def flexible_structure():
    data = scipy.io.loadmat(DATA / "flexible_structure_dat.mat")["flexible_structure_dat"]
    data = data - data.mean(axis=0)
    return data[:, :2], data[:, 2:]


def timed(f, k=2):
    """Best CPU and wall time of ``k`` calls, and the last result."""
    cpu, wall, out = [], [], None
    for _ in range(k):
        c0, w0 = time.process_time(), time.perf_counter()
        out = f()
        cpu.append(time.process_time() - c0)
        wall.append(time.perf_counter() - w0)
    return min(cpu), min(wall), out


# ------------------------------------------------------------------------------ the tools
def run_cvib(u, y, dt):
    res = cvib.stabilization(u, y, dt=dt, orders=ORDERS)
    m = res.modes
    return {
        "frequency_hz": m["frequency_hz"].to_numpy(float),
        "damping": m["damping"].to_numpy(float),
        "horizon": res.horizon,
    }


def run_sdypy(u, y, dt, frf_form, upper_hz):
    frf = cvib.h1_estimate(u, y, dt=dt)
    H = frf.response.reshape(len(frf.f_hz), -1).T  # (p·m, n_f): one row per FRF
    f = frf.f_hz
    keep = f <= upper_hz
    H, f = H[:, keep], f[keep]
    rms_db = 10 * np.log10(np.mean(np.abs(H) ** 2, axis=0)[1:])
    peaks, _ = scipy.signal.find_peaks(rms_db, prominence=PEAK_PROMINENCE_DB)
    seeds = f[1:][peaks]
    # sdypy-EMA's LSCF maps the band to the z-plane with its own sampling time, 1 / (2 f_max)
    # of the FRFs it is given (its default): passing the record's dt shifts every pole
    model = EMA.Model(frf=H, freq=f, lower=float(f[1]), upper=float(f[-1]), frf_form=frf_form)
    model.get_poles("lscf", show_progress=False)
    model.select_closest_poles(list(seeds), f_window=max(4.0, 0.05 * float(seeds.min())))
    model.get_constants(method="lsfd")
    order = np.argsort(model.nat_freq)
    return {
        "frequency_hz": np.asarray(model.nat_freq, float)[order],
        "damping": np.asarray(model.nat_xi, float)[order],
        "seeds_hz": seeds,
        "nperseg": frf.nperseg,
    }


def run_strid(u, y, dt, block_rows):
    fs = 1 / dt
    ssid = strid.CombinedDeterministicStochasticSID(u.reshape(len(u), -1).T, y.T, fs)
    modes = {}
    for n in ORDERS:
        if n / block_rows > y.shape[1]:
            continue
        A, C = ssid.perform(n, block_rows)
        modes[n] = strid.Mode.find_modes_from_ss(A, C, fs)
    diagram = strid.StabilizationDiagram.__new__(strid.StabilizationDiagram)  # no figure
    stable = diagram.find_stable_modes(diagram.filter_modes(modes))
    poles = [(n, m.f, m.xi) for n, ms in stable.items() for m in ms]
    return {**cluster(poles), "n_stable_poles": len(poles)}


def cluster(poles):
    """Stable poles ``(order, f, ζ)`` grouped by frequency (gaps over 2 %), medians."""
    if not poles:
        return {"frequency_hz": np.zeros(0), "damping": np.zeros(0)}
    poles = sorted(poles, key=lambda p: p[1])
    groups, current = [], [poles[0]]
    for p in poles[1:]:
        if p[1] - current[-1][1] <= MATCH * current[-1][1]:
            current.append(p)
        else:
            groups.append(current)
            current = [p]
    groups.append(current)
    orders = [len({p[0] for p in g}) for g in groups]
    need = max(3, int(np.ceil(0.3 * max(orders))))
    kept = [g for g, k in zip(groups, orders, strict=True) if k >= need]
    return {
        "frequency_hz": np.array([np.median([p[1] for p in g]) for g in kept]),
        "damping": np.array([np.median([p[2] for p in g]) for g in kept]),
    }


# --------------------------------------------------------------------------- agreement
def match(ref_f, ref_z, f, z):
    """For each reference mode the nearest found mode within MATCH, and the differences."""
    rows = []
    for fr, zr in zip(ref_f, ref_z, strict=True):
        j = int(np.argmin(np.abs(f - fr))) if len(f) else -1
        if j >= 0 and abs(f[j] - fr) <= MATCH * fr:
            rows.append(
                {
                    "ref_hz": float(fr),
                    "ref_damping": float(zr),
                    "hz": float(f[j]),
                    "damping": float(z[j]),
                    "freq_diff_pct": float(100 * (f[j] - fr) / fr),
                    "damping_diff_points": float(100 * (z[j] - zr)),
                    "damping_diff_pct": float(100 * (z[j] - zr) / zr),
                }
            )
        else:
            rows.append({"ref_hz": float(fr), "ref_damping": float(zr), "hz": None})
    return rows


def summary(rows):
    hit = [r for r in rows if r["hz"] is not None]
    if not hit:
        return {"matched": 0, "of": len(rows)}
    return {
        "matched": len(hit),
        "of": len(rows),
        "max_abs_freq_diff_pct": max(abs(r["freq_diff_pct"]) for r in hit),
        "median_abs_damping_diff_pct": float(np.median([abs(r["damping_diff_pct"]) for r in hit])),
        "max_abs_damping_diff_points": max(abs(r["damping_diff_points"]) for r in hit),
    }


def compare_tools(u, y, dt, frf_form, upper_hz, truth=None):
    out = {}
    c, w, res = timed(lambda: run_cvib(u, y, dt))
    out["cvib"] = {"cpu_s": c, "wall_s": w, **res}
    c, w, res = timed(lambda: run_sdypy(u, y, dt, frf_form, upper_hz))
    out["sdypy-EMA"] = {"cpu_s": c, "wall_s": w, **res}
    rows = min(out["cvib"]["horizon"], STRID_MAX_BLOCK_ROWS)
    c, w, res = timed(lambda: run_strid(u, y, dt, rows))
    res["block_rows"] = rows
    out["strid"] = {"cpu_s": c, "wall_s": w, **res}
    ref = truth or (out["cvib"]["frequency_hz"], out["cvib"]["damping"])
    for tool in out.values():
        tool["agreement"] = match(*ref, tool["frequency_hz"], tool["damping"])
        tool["summary"] = summary(tool["agreement"])
    return out


def costs(u, y, dt):
    """cvib.stabilization and an explicit-order n4sid against one n4sid with defaults."""
    c_def, w_def, fit = timed(lambda: cvib.n4sid(u, y, dt=dt))
    c_exp, w_exp, explicit = timed(lambda: cvib.n4sid(u, y, fit.order, dt=dt))
    c_stab, w_stab, _ = timed(lambda: cvib.stabilization(u, y, dt=dt))
    return {
        "n_samples": len(u),
        "defaults_order": fit.order,
        "defaults_horizon": fit.horizon,
        "explicit_horizon": explicit.horizon,
        "n4sid_defaults_cpu_s": c_def,
        "n4sid_explicit_cpu_s": c_exp,
        "stabilization_cpu_s": c_stab,
        "n4sid_defaults_wall_s": w_def,
        "n4sid_explicit_wall_s": w_exp,
        "stabilization_wall_s": w_stab,
        "stabilization_over_defaults": c_stab / c_def,
        "explicit_over_defaults": c_exp / c_def,
        "defaults_over_explicit": c_def / c_exp,
    }


# ---------------------------------------------------------------------------- the report
def table(name, out, truth):
    ref = "truth" if truth else "cvib"
    lines = [
        f"### {name}",
        "",
        f"| tool | CPU (s) | wall (s) | modes | matched to {ref} | max abs Δf (%) | "
        "median abs Δζ (%) | max abs Δζ (points of %) |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for tool, r in out.items():
        s = r["summary"]
        if not s["matched"]:
            cells = ["—", "—", "—"]
        else:
            cells = [
                f"{s['max_abs_freq_diff_pct']:.2f}",
                f"{s['median_abs_damping_diff_pct']:.0f}",
                f"{s['max_abs_damping_diff_points']:.3f}",
            ]
        lines.append(
            f"| {tool} | {r['cpu_s']:.2f} | {r['wall_s']:.2f} | {len(r['frequency_hz'])} | "
            f"{s['matched']} of {s['of']} | " + " | ".join(cells) + " |"
        )
    sd, st = out["sdypy-EMA"], out["strid"]
    lines += [
        "",
        f"cvib's horizon {out['cvib']['horizon']} block rows (strid: {st['block_rows']}); "
        f"H1 segments of {sd['nperseg']} samples for sdypy-EMA, "
        f"{len(sd['seeds_hz'])} FRF peaks as its starting frequencies.",
        "",
        f"Modes (Hz, ζ in %) of each tool, matched to {ref}:",
        "",
    ]
    header = "| " + ("truth" if truth else "reference: cvib") + " | " + " | ".join(out) + " |"
    lines += [header, "|" + " --- |" * (len(out) + 1)]
    first = next(iter(out.values()))["agreement"]
    for k, row in enumerate(first):
        cells = [f"{row['ref_hz']:.2f}, {100 * row['ref_damping']:.3f}"]
        for r in out.values():
            a = r["agreement"][k]
            cells.append("—" if a["hz"] is None else f"{a['hz']:.2f}, {100 * a['damping']:.3f}")
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def jsonable(x):
    if isinstance(x, dict):
        return {k: jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return [float(v) for v in x]
    if isinstance(x, np.integer | np.floating):
        return x.item()
    return x


def main() -> None:
    results = {"load_average_before": os.getloadavg()[0]}
    with threadpool_limits(1), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        plant, f_true, z_true = beam_plant(BEAM_SENSORS)
        u, y = record(plant, BEAM_SAMPLES)
        # the beam_plant of bench_stabilization samples at its FS (4 kHz)
        beam = compare_tools(u, y, 1 / BEAM_FS, "receptance", 0.45 * BEAM_FS, (f_true, z_true))
        results["beam"] = beam
        uf, yf = flexible_structure()
        flex = compare_tools(uf, yf, FLEX_DT, "accelerance", 500.0)
        results["steel_subframe"] = flex
        results["costs_steel_subframe"] = costs(uf[:FLEX_IDENT], yf[:FLEX_IDENT], FLEX_DT)
    results["load_average_after"] = os.getloadavg()[0]
    c = results["costs_steel_subframe"]
    lines = [
        "## Modes from many sensors: cvib against sdypy-EMA and strid",
        "",
        f"Load average {results['load_average_before']:.1f} before, "
        f"{results['load_average_after']:.1f} after (2 cores); times are the best of 2.",
        "",
        *table(
            f"Simulated beam, 12 sensors, {BEAM_SAMPLES} samples (against the truth)",
            beam,
            True,
        ),
        "",
        *table("Steel subframe (DaISy 96-013), 28 sensors, 8523 samples (against cvib)", flex, 0),
        "",
        f"### Costs on the steel subframe's first {c['n_samples']} samples (CPU, 1 thread)",
        "",
        "| call | CPU (s) | wall (s) | order | horizon | ratio |",
        "| --- | ---: | ---: | ---: | ---: | --- |",
        f"| `n4sid(u, y, dt=dt)` (defaults) | {c['n4sid_defaults_cpu_s']:.2f} | "
        f"{c['n4sid_defaults_wall_s']:.2f} | {c['defaults_order']} | "
        f"{c['defaults_horizon']} | 1 |",
        f"| `n4sid(u, y, {c['defaults_order']}, dt=dt)` | {c['n4sid_explicit_cpu_s']:.2f} | "
        f"{c['n4sid_explicit_wall_s']:.2f} | {c['defaults_order']} | "
        f"{c['explicit_horizon']} | {c['explicit_over_defaults']:.2f} × defaults "
        f"(defaults {c['defaults_over_explicit']:.2f} × explicit) |",
        f"| `stabilization(u, y, dt=dt)` | {c['stabilization_cpu_s']:.2f} | "
        f"{c['stabilization_wall_s']:.2f} | 1–40 | — | "
        f"{c['stabilization_over_defaults']:.2f} × defaults |",
    ]
    text = "\n".join(lines) + "\n"
    print(text)
    (HERE / "results_modal_peers.md").write_text(text)
    path = HERE / "results_modal_peers.json"
    path.write_text(json.dumps(jsonable(results), indent=2) + "\n")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
