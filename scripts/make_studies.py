"""Precompute the Monte Carlo studies of chapters 7 and 8 into cvib/datasets/generated/.

Each study is a :func:`cvib.sweeps.sweep` of a run function of :mod:`cvib.book.studies` over a
list of settings (one factor at a time around a baseline) and seeds; the frame is written as
CSV (floats at full precision, so that a rerun of any row matches it exactly) with a JSON
sidecar holding the command, the settings, the seeds, the seed keys, the package versions,
the date, the machine and the run time.

Run from the repository's top level, one BLAS thread per process::

    OPENBLAS_NUM_THREADS=1 python scripts/make_studies.py chain --n-jobs 2
    OPENBLAS_NUM_THREADS=1 python scripts/make_studies.py chain-control --n-jobs 2
    OPENBLAS_NUM_THREADS=1 python scripts/make_studies.py accuracy --n-jobs 2
    OPENBLAS_NUM_THREADS=1 python scripts/make_studies.py horizon --n-jobs 2
    OPENBLAS_NUM_THREADS=1 python scripts/make_studies.py rig-horizon --n-jobs 2
    OPENBLAS_NUM_THREADS=1 python scripts/make_studies.py robustness --n-jobs 2
    OPENBLAS_NUM_THREADS=1 python scripts/make_studies.py certificate --n-jobs 2

``--time-one`` times one run of each setting instead (to plan the precomputation), and
``--seeds N`` runs only the first N seeds of every setting (a check; the file then says so
in its sidecar). On a cluster, ``--scheduler tcp://host:8786`` connects a
``dask.distributed.Client`` and runs the same sweep on its workers (the Dask backend of
:func:`cvib.sweeps.sweep`); the frame is the same, row for row.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np
import pandas as pd

import cvib
import cvib.book.studies
from cvib import datasets, sweeps
from cvib.book import studies

OUT = datasets.folder("generated")

# ---------------------------------------------------------------- the studies' designs
#: Chain study (chapter 7): baseline = chapter 4's experiment (60 s chirp at 200 Hz) with a
#: noisier sensor (300 µm per internal sample, 18 µm after the moving average: SNR 11 dB;
#: with the rig's 1 µm the identification is nearly exact), then one factor at a time.
CHAIN_BASE = {"fs": 200.0, "duration": 60.0, "noise_std_um": 300.0}
CHAIN_AXES = {"fs": [500.0, 1000.0], "duration": [15.0, 240.0], "noise_std_um": [1.0, 3000.0]}
CHAIN_SEEDS_BASE = 400
#: Chains of every other setting: the fewest for which 0 unstable loops give a one-sided
#: 95 % upper bound of at most 1 % (:func:`cvib.sweeps.chains_needed`: 299, seeds 0–298).
CHAIN_SEEDS_OTHER = sweeps.chains_needed(0.01)
#: The chain-control study (chapter 7): the same settings and seeds, the chirp driving the
#: control patch instead of the exciter (``identify_channel="control"``); seed keys of the
#: experiment only, so each of its chains sees the sensor noise of the chain study's chain
#: with the same setting and seed (common random numbers: the difference is the channel).
CONTROL_CHANNEL = {"identify_channel": "control"}
CHAIN_SEED_KEYS = ("fs", "duration", "noise_std_um")
#: Robustness predicted from the data alone (chapter 7): the chain study's first chains of
#: every setting (the same records: seed keys fs, duration, noise_std_um), each with a
#: bootstrap set of PRED_MODELS re-identifications.
PRED_SEEDS = 20
PRED_MODELS = 20
PRED_SEED_KEYS = ("fs", "duration", "noise_std_um")
#: ν-gap certificate (chapter 14): the same chains and bootstrap sets as the robustness
#: prediction, plus the asymptotic sets and the wide set (CERT_RECORDS other records).
CERT_SEEDS = 20
CERT_RECORDS = 2

#: Accuracy study (chapter 8): two-mode beam at 1 kHz, baseline 10⁵ samples, 20 dB, 20 block
#: rows; every weighting × estimator; the data depend only on (n_samples, snr_db) and the
#: seed, so every method and horizon sees the same records (common random numbers).
ACC_BASE = {"n_samples": 100_000, "snr_db": 20.0, "horizon": 20}
ACC_AXES = {
    "n_samples": [1_000, 3_000, 10_000, 30_000, 300_000, 1_000_000],
    "snr_db": [0.0, 10.0, 30.0, 40.0],
    "horizon": [5, 8, 10, 15, 30, 40, 60, 80],
}
ACC_METHODS = [
    {"weighting": w, "estimator": e}
    for w in ("n4sid", "moesp", "cva")
    for e in ("states", "shift", "output-error")
]
ACC_SEEDS = 20
ACC_SEED_KEYS = ("n_samples", "snr_db")

#: Horizon at other record lengths and SNRs (is the default near the best horizon there?).
HOR_CONDITIONS = [(3_000, 20.0), (10_000, 20.0), (100_000, 0.0), (100_000, 40.0)]
HOR_HORIZONS = [5, 8, 10, 15, 20, 30, 40, 60, 80]
HOR_METHODS = [
    {"weighting": "n4sid", "estimator": "states"},
    {"weighting": "moesp", "estimator": "shift"},
]

#: Horizon on the virtual rig (chapter 8): chirp 0–100 Hz at 1 kHz for 20 s, the sensor of
#: chapter 7's baseline (300 µm per internal sample: SNR 11 dB).
RIG_HORIZONS = [10, 20, 40, 77, 120]
RIG_METHODS = [
    {"weighting": "n4sid", "estimator": "states"},
    {"weighting": "moesp", "estimator": "output-error"},
]
RIG_SEEDS = 20
RIG_NOISE_UM = 300.0


def one_factor(base: dict, axes: dict) -> list[dict]:
    """The baseline, then each axis' other values with the rest at the baseline."""
    out = [dict(base)]
    for key, values in axes.items():
        out += [{**base, key: v} for v in values]
    return out


def chain_settings() -> list[tuple[dict, range]]:
    """(setting, seeds) pairs of the chain study: 400 + 6 × 299 = 2,194 chains in all."""
    sets = one_factor(CHAIN_BASE, CHAIN_AXES)
    return [(sets[0], range(CHAIN_SEEDS_BASE))] + [(s, range(CHAIN_SEEDS_OTHER)) for s in sets[1:]]


def implemented_settings() -> list[tuple[dict, range]]:
    """The chain study's settings, 299 chains each, with the implementation in the loop."""
    return [(s, range(CHAIN_SEEDS_OTHER)) for s, _ in chain_settings()]


def chain_control_settings() -> list[tuple[dict, range]]:
    """The chain study's settings and seeds, identified on the control patch's channel."""
    return [({**s, **CONTROL_CHANNEL}, seeds) for s, seeds in chain_settings()]


def prediction_settings() -> list[tuple[dict, range]]:
    """(setting, seeds) of the robustness prediction: the chain study's first chains."""
    return [({**s, "n_models": PRED_MODELS}, range(PRED_SEEDS)) for s, _ in chain_settings()]


def certificate_settings() -> list[tuple[dict, range]]:
    """(setting, seeds) of the certificate study: the robustness prediction's chains."""
    return [
        ({**s, "n_models": PRED_MODELS, "n_records": CERT_RECORDS}, range(CERT_SEEDS))
        for s, _ in chain_settings()
    ]


def accuracy_settings() -> list[tuple[dict, range]]:
    """Every setting × method; ``"output-error"`` only along the record length up to 10⁵.

    ``estimator="output-error"`` takes A and C from the shift invariance, so its poles (and
    errors) are those of ``"shift"`` by construction; its B refit costs seconds at 10⁶
    samples, so it is run only where the chapter checks that identity.
    """
    sets = one_factor(ACC_BASE, ACC_AXES)
    out = []
    for s in sets:
        on_n_axis = s["snr_db"] == ACC_BASE["snr_db"] and s["horizon"] == ACC_BASE["horizon"]
        for m in ACC_METHODS:
            if m["estimator"] == "output-error" and not (on_n_axis and s["n_samples"] <= 10**5):
                continue
            out.append(({**s, **m}, range(ACC_SEEDS)))
    return out


def horizon_settings() -> list[tuple[dict, range]]:
    return [
        ({"n_samples": n, "snr_db": snr, "horizon": h, **m}, range(ACC_SEEDS))
        for n, snr in HOR_CONDITIONS
        for m in HOR_METHODS
        for h in HOR_HORIZONS
    ]


def rig_settings() -> list[tuple[dict, range]]:
    return [
        ({"horizon": h, "noise_std_um": RIG_NOISE_UM, **m}, range(RIG_SEEDS))
        for h in RIG_HORIZONS
        for m in RIG_METHODS
    ]


#: name: (run function, settings, seed keys, output file stem)
STUDIES = {
    "chain": (studies.identify_design_run, chain_settings, None, "chain_study"),
    "chain-control": (
        studies.identify_design_run,
        chain_control_settings,
        CHAIN_SEED_KEYS,
        "chain_control",
    ),
    "implemented": (
        studies.implemented_chain_run,
        implemented_settings,
        CHAIN_SEED_KEYS,
        "implemented_chain_study",
    ),
    "accuracy": (studies.accuracy_run, accuracy_settings, ACC_SEED_KEYS, "subspace_accuracy"),
    "horizon": (studies.accuracy_run, horizon_settings, ACC_SEED_KEYS, "subspace_horizon"),
    "rig-horizon": (studies.rig_accuracy_run, rig_settings, (), "rig_horizon"),
    "robustness": (
        studies.robustness_prediction_run,
        prediction_settings,
        PRED_SEED_KEYS,
        "robustness_prediction",
    ),
    "certificate": (
        studies.certificate_run,
        certificate_settings,
        PRED_SEED_KEYS,
        "certificate_study",
    ),
}


def run(
    name: str,
    n_jobs: int,
    progress: bool = True,
    *,
    backend: str = "loky",
    n_seeds: int | None = None,
) -> pd.DataFrame:
    """Run one study; rows in the order of its settings, seeds within each.

    ``n_seeds`` keeps only the first seeds of every setting (a check of the script);
    ``backend="dask"`` runs on the workers of the current ``dask.distributed.Client``.
    """
    func, make, seed_keys, _ = STUDIES[name]
    frames = []
    for setting, seeds in make():
        frames.append(
            sweeps.sweep(
                func,
                [setting],
                seeds=seeds if n_seeds is None else seeds[:n_seeds],
                n_jobs=n_jobs,
                backend=backend,
                progress=progress,
                description=f"{name} {setting}",
                seed_keys=seed_keys,
            )
        )
    frame = pd.concat(frames, ignore_index=True)
    frame["warnings"] = frame["warnings"].map(" | ".join)
    return frame


def versions() -> dict[str, str]:
    import control
    import scipy

    return {
        "python": platform.python_version(),
        "cvib": cvib.__version__,
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "control": control.__version__,
        "pandas": pd.__version__,
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("study", choices=sorted(STUDIES))
    parser.add_argument("--n-jobs", type=int, default=2)
    parser.add_argument("--time-one", action="store_true", help="time one run per setting")
    parser.add_argument(
        "--seeds", type=int, default=None, help="only the first SEEDS seeds of every setting"
    )
    parser.add_argument(
        "--scheduler", default=None, help="a Dask scheduler's address: run on its workers"
    )
    parser.add_argument("--out", type=Path, default=OUT, help="output folder")
    args = parser.parse_args(argv)
    func, _, seed_keys, stem = STUDIES[args.study]
    make = STUDIES[args.study][1]
    if args.time_one:
        for setting, seeds in make():
            t0 = time.perf_counter()
            for seed in seeds[: args.seeds or 1]:
                func(**setting, rng=seed)
            each = (time.perf_counter() - t0) / len(seeds[: args.seeds or 1])
            print(f"{each:6.2f} s per run × {len(seeds)}  {setting}", flush=True)
        return
    backend, kernels, client = "loky", studies.blas_kernels(), None
    if args.scheduler is not None:
        from dask.distributed import Client

        client = Client(args.scheduler)  # the sweep's Dask backend finds it
        backend = "dask"
        # the rows are computed on the workers: record their kernels, not this process's
        on_workers = client.run(studies.blas_kernels).values()
        kernels = sorted({k for found in on_workers for k in found})
    t0 = time.perf_counter()
    frame = run(args.study, args.n_jobs, backend=backend, n_seeds=args.seeds)
    elapsed = time.perf_counter() - t0
    if client is not None:
        client.close()
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    frame.to_csv(out / f"{stem}.csv", index=False)
    flags = f" --n-jobs {args.n_jobs}" + (f" --seeds {args.seeds}" if args.seeds else "")
    settings = []
    for s, seeds in make():
        used = seeds if args.seeds is None else seeds[: args.seeds]
        settings.append({"setting": s, "seeds": [used.start, used.stop]})
    sidecar = {
        "command": f"OPENBLAS_NUM_THREADS=1 python scripts/make_studies.py {args.study}{flags}"
        + (" --scheduler <address>" if args.scheduler else ""),
        "run_function": f"cvib.book.studies.{func.__name__}",
        "seeding": "cvib.sweeps.sweep: numpy.random.default_rng(run_seed(setting, seed))"
        + (f" with seed_keys={list(seed_keys)}" if seed_keys else ""),
        "seed_keys": None if seed_keys is None else list(seed_keys),
        "settings": settings,
        "rows": len(frame),
        "date_utc": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M"),
        "machine": f"{platform.machine()}, {os.cpu_count()} cores (shared), {platform.system()}",
        "elapsed_s": round(elapsed, 1),
        "n_jobs": args.n_jobs,
        "backend": backend,
        "blas_threads": os.environ.get("OPENBLAS_NUM_THREADS"),
        # with these kernels and versions a rerun of any row gives the same bits
        "blas_kernels": kernels,
        "versions": versions(),
    }
    if args.study == "implemented":
        sidecar |= {
            "implementation": studies.IMPLEMENTATION,
            "delay_samples": studies.IMPLEMENTATION["delay_samples"],
            "anti_alias": studies.IMPLEMENTATION["anti_alias"],
            "voltage_limit_v": studies.IMPLEMENTATION["voltage_limit_v"],
            "adc_bits": studies.IMPLEMENTATION["adc_bits"],
            "closed_loop_run_s": studies.IMPLEMENTED_RUN_S,
            "procedures": {
                "dm-robust": (
                    "cvib.design_for_budget(fit, u_peak=VOLTAGE_LIMIT_V / AMPLIFIER_GAIN, "
                    "disturbance_hz=35, disturbance_amplitude=20, noise_variance=fit.RN, "
                    "modes=[32.8]) with every other argument at its default "
                    "(delay_samples=1, washout_hz='auto', disturbance_model=None: tried, "
                    "dropped with a warning if infeasible, stable_controller=True, "
                    "max_sensitivity=2), on cvib.book.studies.robust_model's stable "
                    "identification (cvib.book.studies.robust_design)"
                )
            },
        }
    (out / f"{stem}.json").write_text(json.dumps(sidecar, indent=1) + "\n")
    print(f"{stem}: {len(frame)} rows in {elapsed:.0f} s", file=sys.stderr)


if __name__ == "__main__":
    main()
