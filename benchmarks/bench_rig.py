"""Speed of the virtual rig: 10⁶ samples of the 3-mode beam (target: under 0.5 s).

Run from the repository's top level::

    python benchmarks/bench_rig.py

It times, best of ``--repeat`` runs, for ``--samples`` samples at 1 kHz:

* ``cvib.sim.rig.Rig.simulate`` without and with the sensor's 265-sample moving average
  (the exact modal lfilter form), two inputs;
* ``cvib.sim.rig.Rig.run``, the whole chain (amplifier, beam, averaged sensor noise,
  offset, drift, detrending);
* as peers, on a tenth of the samples, the same discrete model run by
  ``scipy.signal.dlsim`` and ``control.forced_response`` (scaled ×10 in the table).

and checks the fast path against the matrix-exponential state recursion.
"""

from __future__ import annotations

import argparse
import platform
import warnings

import control
import numpy as np
import scipy
import scipy.signal
from _timing import best

from cvib import signals
from cvib.sim import rig
from cvib.sim.beam import CantileverBeam


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=1_000_000)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    n, fs = args.samples, 1000.0
    beam = CantileverBeam()
    u = signals.chirp(n / fs, fs, f0_hz=0.0, f1_hz=100.0, amplitude=0.1)
    v = np.c_[30 * u, np.zeros(n)]
    quiet = np.zeros(n)  # the control command
    raw = rig.Rig(fs, beam=beam, moving_average=1)
    bench = rig.Rig(fs, beam=beam)

    rows = [
        ("Rig.simulate, no average", best(lambda: raw.simulate(u, quiet), args.repeat)[0]),
        (
            "Rig.simulate, average of 265 at 50 kHz",
            best(lambda: bench.simulate(u, quiet), args.repeat)[0],
        ),
        ("Rig.run (whole chain)", best(lambda: bench.run(u, rng=0), args.repeat)[0]),
    ]
    m = n // 10
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sysd = beam.discrete(fs, 3)
    dl = (sysd.A, sysd.B, sysd.C, sysd.D, 1 / fs)
    rows.append(
        (
            "scipy.signal.dlsim (×10 from n/10)",
            10 * best(lambda: scipy.signal.dlsim(dl, v[:m]), 1)[0],
        )
    )
    rows.append(
        (
            "control.forced_response (×10 from n/10)",
            10 * best(lambda: control.forced_response(sysd, U=v[:m].T), 1)[0],
        )
    )

    # accuracy against the matrix-exponential recursion on the first 20 000 samples
    k = 20_000
    x = np.zeros(sysd.nstates)
    ref = np.empty(k)
    for i in range(k):
        ref[i] = (sysd.C @ x)[0]
        x = sysd.A @ x + sysd.B @ v[i]
    fast = raw.simulate(u[:k], quiet[:k])
    err = np.max(np.abs(fast - ref)) / np.max(np.abs(ref))

    print(f"{n:,} samples at {fs:g} Hz, 3 modes, 2 inputs; best of {args.repeat}")
    print(
        f"python {platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__},"
        f" control {control.__version__}, {platform.machine()}"
    )
    for name, t in rows:
        print(f"  {name:<42s} {t:8.3f} s")
    print(f"  max relative error vs expm recursion (first {k:,} samples): {err:.1e}")


if __name__ == "__main__":
    main()
