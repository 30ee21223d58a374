"""The benchmarks' one timing helper: the best of ``k`` calls.

A script run as ``python benchmarks/bench_x.py`` has ``benchmarks/`` on ``sys.path`` (Python
puts the script's directory first), so ``from _timing import best`` works from any working
directory; the child processes of ``bench_scale.py`` and ``bench_defaults_ab.py`` put it
there themselves.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

#: The clocks: wall time, or the CPU time of this process (with one BLAS thread, far less
#: sensitive than the wall clock to the other jobs of a shared machine).
CLOCKS = {"wall": time.perf_counter, "cpu": time.process_time}


def best(f: Callable[[], Any], k: int = 3, *, clock: str = "wall") -> tuple[float, Any]:
    """The smallest time (s) of ``k`` calls of ``f()`` on ``clock``, and the last result."""
    now = CLOCKS[clock]
    times, out = [], None
    for _ in range(k):
        t0 = now()
        out = f()
        times.append(now() - t0)
    return min(times), out
