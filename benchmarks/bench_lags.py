"""Lagged products of the correlation method: blocks against FFT (issue 19).

The correlation method's Hankel factor needs ``P[s, τ, s'] = Σ_{k<j} z[k, s] z[k + τ, s']``
for the ``h = 2 i`` lags (``z = [u, y]``, ``d`` channels). Two ways are measured here, one
BLAS thread, white noise, best of 3 (wall time):

- *blocks* (``cvib.subspace._data._lag_products``): blocks of ``h`` samples, two matrix products
  of ``h · d`` columns, every lag read off their diagonals;
- *FFT*: the cross-correlations of all channel pairs by real FFTs of length
  ``≥ N + h`` (what ``_r_factor_correlation`` used alone for long horizons before).

The rule in ``cvib.subspace`` (``BLOCK_LAG_ROWS``, ``FFT_SAMPLES_PER_LAG``): blocks unless
``h > 40`` and ``N < 50 · h · d``. The script prints, per shape, the ratio blocks / FFT and
which way the rule takes, and counts the shapes where the rule takes the slower way by more
than 1.5×.

``python benchmarks/bench_lags.py`` from the top level; results in ``results_lags.json``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import scipy.fft
from _timing import best
from threadpoolctl import threadpool_limits

from cvib.subspace import _data

HERE = Path(__file__).resolve().parent


def fft_lags(z: np.ndarray, j: int, h: int) -> np.ndarray:
    n_s = z.shape[0]
    nf = scipy.fft.next_fast_len(n_s + h)
    Z = scipy.fft.rfft(z, nf, axis=0)
    Zh = np.conj(scipy.fft.rfft(z[:j], nf, axis=0))
    corr = scipy.fft.irfft(Zh[:, :, None] * Z[:, None, :], nf, axis=0)[:h]
    return corr.transpose(1, 0, 2)


def main() -> None:
    rng = np.random.default_rng(0)
    rows = []
    with threadpool_limits(1, "blas"):
        for n_samples in (2_000, 10_000, 100_000):
            for d in (2, 4, 10):
                for h in (20, 40, 80, 128, 200):
                    if 4 * h > n_samples:
                        continue
                    z = rng.standard_normal((n_samples, d))
                    j = n_samples - h + 1
                    t_fft, p_fft = best(lambda z=z, j=j, h=h: fft_lags(z, j, h))
                    t_blk, p_blk = best(lambda z=z, j=j, h=h: _data._lag_products(z, j, h))
                    rule_fft = (
                        h > _data.BLOCK_LAG_ROWS
                        and n_samples < _data.FFT_SAMPLES_PER_LAG * h * d
                        and n_samples * d * d <= _data.FFT_MAX
                    )
                    rows.append(
                        dict(
                            n_samples=n_samples,
                            channels=d,
                            lags=h,
                            fft_ms=1e3 * t_fft,
                            blocks_ms=1e3 * t_blk,
                            blocks_over_fft=t_blk / t_fft,
                            rule="fft" if rule_fft else "blocks",
                            relative_difference=float(
                                np.abs(p_blk - p_fft).max() / np.abs(p_fft).max()
                            ),
                        )
                    )
                    print(json.dumps(rows[-1]))
    slower = [
        r
        for r in rows
        if (r["rule"] == "blocks" and r["blocks_over_fft"] > 1.5)
        or (r["rule"] == "fft" and r["blocks_over_fft"] < 1 / 1.5)
    ]
    out = {
        "rows": rows,
        "rule_slower_by_1.5x_at": [(r["n_samples"], r["channels"], r["lags"]) for r in slower],
        "largest_relative_difference": max(r["relative_difference"] for r in rows),
    }
    print(json.dumps({k: v for k, v in out.items() if k != "rows"}, indent=1))
    (HERE / "results_lags.json").write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
