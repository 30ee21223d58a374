"""Precompute the Monte Carlo studies of chapters 7 and 8 into data/generated/.

Each study is a :func:`cvib.sweeps.sweep` of a run function of :mod:`cvib.book.studies` over a
list of settings (one factor at a time around a baseline) and seeds; the frame is written as
CSV (floats at full precision, so that a rerun of any row matches it exactly) with a JSON
sidecar holding the command, the settings, the seeds, the seed keys, the package versions,
the date, the machine and the run time.

Run from the repository's top level, one BLAS thread per process::

    OPENBLAS_NUM_THREADS=1 python scripts/make_studies.py chain --n-jobs 2
    OPENBLAS_NUM_THREADS=1 python scripts/make_studies.py accuracy --n-jobs 2
    OPENBLAS_NUM_THREADS=1 python scripts/make_studies.py horizon --n-jobs 2
    OPENBLAS_NUM_THREADS=1 python scripts/make_studies.py rig-horizon --n-jobs 2
    OPENBLAS_NUM_THREADS=1 python scripts/make_studies.py robustness --n-jobs 2
    OPENBLAS_NUM_THREADS=1 python scripts/make_studies.py certificate --n-jobs 2

``--n-seeds N`` runs only the first N seeds of every setting (a quick study, recorded in
the sidecar's command); ``--time-one`` times one run of each setting instead (to plan the
precomputation).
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
from cvib import sweeps
from cvib.book import studies

OUT = Path(__file__).resolve().parent.parent / "data" / "generated"

# ---------------------------------------------------------------- the studies' designs
#: Chain study (chapter 7): baseline = chapter 4's experiment (60 s chirp at 200 Hz) with a
#: noisier sensor (300 µm per internal sample, 18 µm after the moving average: SNR 11 dB;
#: with the rig's 1 µm the identification is nearly exact), then one factor at a time.
CHAIN_BASE = {"fs": 200.0, "duration": 60.0, "noise_std_um": 300.0}
CHAIN_AXES = {"fs": [500.0, 1000.0], "duration": [15.0, 240.0], "noise_std_um": [1.0, 3000.0]}
CHAIN_SEEDS_BASE = 400
CHAIN_SEEDS_OTHER = 100
#: Robustness predicted from the data alone (chapter 7): the chain study's first chains of
#: every setting (the same records: seed keys fs, duration, noise_std_um), each with a
#: bootstrap set of PRED_MODELS re-identifications.
PRED_SEEDS = 20
PRED_MODELS = 20
PRED_SEED_KEYS = ("fs", "duration", "noise_std_um")
#: ν-gap certificate (chapter 13): the same chains and bootstrap sets as the robustness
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
    """(setting, seeds) pairs of the chain study: 1,000 chains in all."""
    sets = one_factor(CHAIN_BASE, CHAIN_AXES)
    return [(sets[0], range(CHAIN_SEEDS_BASE))] + [(s, range(CHAIN_SEEDS_OTHER)) for s in sets[1:]]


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


def settings_of(name: str, n_seeds: int | None = None) -> list[tuple[dict, range]]:
    """The (setting, seeds) pairs of a study, only the first ``n_seeds`` seeds if given."""
    make = STUDIES[name][1]
    if n_seeds is None:
        return make()
    return [(s, range(seeds.start, min(seeds.stop, seeds.start + n_seeds))) for s, seeds in make()]


def run(name: str, n_jobs: int, progress: bool = True, n_seeds: int | None = None) -> pd.DataFrame:
    """Run one study; rows in the order of its settings, seeds within each."""
    func, _, seed_keys, _ = STUDIES[name]
    frames = []
    for setting, seeds in settings_of(name, n_seeds):
        frames.append(
            sweeps.sweep(
                func,
                [setting],
                seeds=seeds,
                n_jobs=n_jobs,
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
    parser.add_argument("--n-seeds", type=int, default=None, help="first N seeds only")
    parser.add_argument("--time-one", action="store_true", help="time one run per setting")
    args = parser.parse_args(argv)
    func, _, seed_keys, stem = STUDIES[args.study]
    settings = settings_of(args.study, args.n_seeds)
    if args.time_one:
        for setting, _ in settings:
            t0 = time.perf_counter()
            func(**setting, rng=0)
            print(f"{time.perf_counter() - t0:6.2f} s  {setting}", flush=True)
        return
    t0 = time.perf_counter()
    frame = run(args.study, args.n_jobs, n_seeds=args.n_seeds)
    elapsed = time.perf_counter() - t0
    OUT.mkdir(parents=True, exist_ok=True)
    frame.to_csv(OUT / f"{stem}.csv", index=False)
    sidecar = {
        "command": "OPENBLAS_NUM_THREADS=1 python scripts/make_studies.py "
        f"{args.study} --n-jobs {args.n_jobs}"
        + (f" --n-seeds {args.n_seeds}" if args.n_seeds is not None else ""),
        "run_function": f"cvib.book.studies.{func.__name__}",
        "seeding": "cvib.sweeps.sweep: numpy.random.default_rng(run_seed(setting, seed))"
        + (f" with seed_keys={list(seed_keys)}" if seed_keys else ""),
        "seed_keys": None if seed_keys is None else list(seed_keys),
        "settings": [{"setting": s, "seeds": [seeds.start, seeds.stop]} for s, seeds in settings],
        "rows": len(frame),
        "date_utc": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M"),
        "machine": f"{platform.machine()}, {os.cpu_count()} cores (shared), {platform.system()}",
        "elapsed_s": round(elapsed, 1),
        "n_jobs": args.n_jobs,
        "blas_threads": os.environ.get("OPENBLAS_NUM_THREADS"),
        "versions": versions(),
    }
    (OUT / f"{stem}.json").write_text(json.dumps(sidecar, indent=1) + "\n")
    print(f"{stem}: {len(frame)} rows in {elapsed:.0f} s", file=sys.stderr)


if __name__ == "__main__":
    main()
