"""Latency of one explorer update (computation, figure and text), measured in a real kernel.

An IPython kernel is started with jupyter_client (the kernel JupyterLab would start), the
explorer is built there, and then its controls are set from code, one change at a time, in
the order a student might make them; each change runs the explorer's observer in the kernel
(view, drawing into the one reused figure, PNG, text) and is timed with perf_counter. The
widget messages go out over the kernel's comm channel as they do under JupyterLab; the
browser's share (decoding the PNG) is not included.

Targets (issue 13): median under 150 ms for the LQG explorer, under 250 ms for the
identification explorer.

Usage: python benchmarks/bench_widgets.py [--repeat 40] [--json results_widgets.json]
"""

from __future__ import annotations

import argparse
import json
import sys
import textwrap

from jupyter_client.manager import start_new_kernel

KERNEL_CODE = textwrap.dedent(
    """
    import os, json, time
    os.environ["OPENBLAS_NUM_THREADS"] = "1"
    import numpy as np
    from cvib.book import views, widgets

    def timed(changes):
        out = []
        for control, value in changes:
            t = time.perf_counter()
            control.value = value
            out.append(time.perf_counter() - t)
        return out

    rng = np.random.default_rng(0)
    REPEAT = {repeat}

    # LQG: random slider positions (0.25-decade steps, as the sliders move), the estimator
    # toggled every fourth change, the frequency axis every seventh.
    t0 = time.perf_counter()
    box = widgets.lqg_explorer()
    build_lqg = time.perf_counter() - t0
    (q, w), (est, axis) = box.children[0].children, box.children[1].children
    changes = []
    for i in range(REPEAT):
        changes.append((q, 10 ** (rng.integers(-32, 25) / 4)))
        changes.append((w, 10 ** (rng.integers(-24, 33) / 4)))
        if i % 4 == 3:
            changes.append((est, "predictor" if est.value == "current" else "current"))
        if i % 7 == 6:
            changes.append((axis, "log" if axis.value == "linear" else "linear"))
    lqg_times = timed(changes)

    # Identification: every control in turn, new settings each time (few cache hits).
    t0 = time.perf_counter()
    box = widgets.identification_explorer()
    build_id = time.perf_counter() - t0
    exc, rate, seed = box.children[0].children
    noise, order, length = box.children[1].children
    auto, rows = box.children[2].children
    excitations = list(views.IDENTIFICATION_EXCITATIONS)
    changes = []
    for i in range(REPEAT):
        k = i % 7
        if k == 0:
            nxt = (excitations.index(exc.value) + 1) % len(excitations)
            changes.append((exc, excitations[nxt]))
        elif k == 1:
            changes.append((rate, [1000.0, 500.0, 200.0][i % 3]))
        elif k == 2:
            changes.append((order, [2, 4, 6][i % 3]))
        elif k == 3:
            changes.append((seed, i))
        elif k == 4:
            changes.append((length, [5.0, 10.0, 20.0][i % 3]))
        elif k == 5:
            changes.append((noise, [0.3, 1.0, 3.0][i % 3]))
        else:
            changes.append((order, 4))
    id_times = []
    for control, value in changes:
        id_times += timed([(control, value)])
    auto.value = False
    id_times += timed([(rows, h) for h in (30, 45, 60, 20)])
    print(json.dumps({{
        "lqg": lqg_times, "identification": id_times,
        "build_lqg": build_lqg, "build_identification": build_id,
        "errors": [c for c in (box.children[3].value,) if "No result" in c],
    }}))
    """
)


def run(repeat: int) -> dict:
    """Start a kernel, run the timings in it, return the raw times (s)."""
    km, kc = start_new_kernel(kernel_name="python3")
    try:
        chunks: list[str] = []

        def collect(msg):
            if msg["header"]["msg_type"] == "stream" and msg["content"]["name"] == "stdout":
                chunks.append(msg["content"]["text"])
            if msg["header"]["msg_type"] == "error":
                raise RuntimeError("\n".join(msg["content"]["traceback"]))

        reply = kc.execute_interactive(
            KERNEL_CODE.format(repeat=repeat), timeout=900, output_hook=collect
        )
        if reply["content"]["status"] != "ok":
            raise RuntimeError(f"the benchmark failed in the kernel: {reply['content']}")
        return json.loads("".join(chunks).strip().splitlines()[-1])
    finally:
        kc.stop_channels()
        km.shutdown_kernel(now=True)


def _stats(times: list[float]) -> dict:
    import numpy as np

    t = np.asarray(times) * 1e3
    return {
        "n": int(t.size),
        "median_ms": float(np.median(t)),
        "p90_ms": float(np.percentile(t, 90)),
        "max_ms": float(t.max()),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=40, help="changes per explorer (~)")
    parser.add_argument("--json", help="write the raw times and the statistics here")
    args = parser.parse_args(argv)
    raw = run(args.repeat)
    stats = {k: _stats(raw[k]) for k in ("lqg", "identification")}
    targets = {"lqg": 150.0, "identification": 250.0}
    print(f"{'explorer':16} {'updates':>7} {'median':>9} {'p90':>9} {'max':>9}  target")
    for name, s in stats.items():
        ok = "met" if s["median_ms"] < targets[name] else "MISSED"
        print(
            f"{name:16} {s['n']:7d} {s['median_ms']:7.0f}ms {s['p90_ms']:7.0f}ms "
            f"{s['max_ms']:7.0f}ms  < {targets[name]:.0f} ms median: {ok}"
        )
    print(
        f"build: lqg {raw['build_lqg'] * 1e3:.0f} ms, "
        f"identification {raw['build_identification'] * 1e3:.0f} ms"
    )
    if raw["errors"]:
        print("errors shown by the explorer:", raw["errors"])
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump({"stats": stats, "raw": raw}, fh, indent=1)
    return 0 if all(stats[k]["median_ms"] < targets[k] for k in targets) else 1


if __name__ == "__main__":
    sys.exit(main())
