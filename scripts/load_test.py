"""The browser tests on a busy machine: run them while CPU-bound processes compete for the
cores, several times in a row, and count the runs that pass.

Usage (from the top of the checkout, in the project's environment, with a built book)::

    jupyter-book build book/
    python scripts/load_test.py --runs 5            # two busy processes beside the tests

The tests are ``tests/test_browser.py`` (every page of the built book),
``tests/test_jupyterlab.py`` (the live explorers in JupyterLab) and
``tests/test_static_explorers.py`` (the static explorers), run by pytest with ``CI=1`` and
``CVIB_REQUIRE_BUILD=1``, so that a missing browser or build fails instead of skipping
(``CVIB_BOOK_HTML`` points at a build elsewhere, as for ``tests/test_browser.py``).
``--hogs`` processes (default 2, one per core of a 2-core machine) spin in a Python loop
from before the first run until after the last; they are started by this script and
stopped by their PIDs. Each run's pytest output goes to ``--log-dir``; the failed tests of
each run are printed. The exit status is 0 only if every run passed.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TESTS = ["tests/test_browser.py", "tests/test_jupyterlab.py", "tests/test_static_explorers.py"]
SPIN = "while True:\n    pass\n"


def _summary(output: str) -> str:
    """pytest's closing line ("3 failed, 40 passed in 97.1s"), or the last line."""
    lines = [line.strip("= ").strip() for line in output.splitlines() if line.strip()]
    for line in reversed(lines):
        if re.search(r"\d+ (passed|failed|error)", line):
            return line
    return lines[-1] if lines else "(no output)"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=5, help="consecutive runs (default 5)")
    parser.add_argument("--hogs", type=int, default=2, help="CPU-bound processes (default 2)")
    parser.add_argument("--log-dir", type=Path, default=None, help="where the logs go")
    parser.add_argument("pytest_args", nargs="*", help="more arguments for pytest")
    args = parser.parse_args(argv)
    if args.runs < 1 or args.hogs < 0:
        parser.error("--runs must be at least 1 and --hogs at least 0")
    html = Path(os.environ.get("CVIB_BOOK_HTML", ROOT / "book" / "_build" / "html"))
    if not (html / "index.html").exists():
        parser.error(f"no built book in {html}: run `jupyter-book build book/` first")
    log_dir = args.log_dir or Path(tempfile.mkdtemp(prefix="cvib-load-"))
    log_dir.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, CI="1", CVIB_REQUIRE_BUILD="1")
    command = [sys.executable, "-m", "pytest", "-p", "no:cacheprovider", "-rfE", *TESTS]
    command += args.pytest_args

    hogs = [subprocess.Popen([sys.executable, "-c", SPIN]) for _ in range(args.hogs)]
    print(f"{args.hogs} CPU-bound processes (PIDs {', '.join(str(h.pid) for h in hogs)})")
    print(f"{os.cpu_count()} CPUs; logs in {log_dir}", flush=True)
    passed = 0
    try:
        for run in range(1, args.runs + 1):
            start = time.monotonic()
            result = subprocess.run(
                command, cwd=ROOT, env=env, capture_output=True, text=True, check=False
            )
            output = result.stdout + result.stderr
            (log_dir / f"run-{run}.log").write_text(output)
            ok = result.returncode == 0
            passed += ok
            took = time.monotonic() - start
            print(f"run {run}: {'passed' if ok else 'FAILED'} in {took:.0f} s: {_summary(output)}")
            for line in output.splitlines():
                if line.startswith(("FAILED ", "ERROR ")):
                    print(f"    {line}")
            sys.stdout.flush()
    finally:
        for hog in hogs:
            hog.terminate()
        for hog in hogs:
            hog.wait(timeout=10)
    print(f"{passed} of {args.runs} runs passed with {args.hogs} CPU-bound processes beside")
    return 0 if passed == args.runs else 1


if __name__ == "__main__":
    sys.exit(main())
