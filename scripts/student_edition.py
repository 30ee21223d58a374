"""Build the student edition of the book: every exercise, no worked solution.

The full book (``jupyter-book build book/``) is the instructor's edition. This script builds
the student's from the same sources, without changing them:

1. copies ``book/`` to a temporary folder (the symbolic links ``_config.yml`` and
   ``_toc.yml`` become files; ``_build`` is left out), with the files of the top level that
   its pages include (``../CHANGELOG.md``, ...);
2. strips every notebook, the chapters' and the labs', with
   :func:`cvib.book.grading.strip_solutions` (no solution region, no autograder check; every
   statement stays), and every markdown page with
   :func:`cvib.book.grading.strip_solution_text`. The downloadable notebooks (each page's
   download button, ``_sources/``) are these stripped copies;
3. in the copied ``_config.yml``, turns on sphinx-exercise's ``hide_solutions`` (a solution
   left anywhere is not rendered), marks the title and shows a banner on every page
   (``html: announcement``) saying that this is the student edition;
4. builds it as ``.ci/run`` builds the full book, warnings as errors
   (``jupyter-book build TMP -W -n --keep-going``), and moves the HTML to ``OUT/html``.

Usage::

    python scripts/student_edition.py                  # book/_build/student/html
    python scripts/student_edition.py --out DIR        # DIR/html
    python scripts/student_edition.py --keep           # also keep the stripped sources

Exit status: the build's (0 when it passed with no warning). ``tests/test_browser.py``
checks the result: no page holds a solution, every statement is there, and no downloadable
notebook holds a solution or a check.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import nbformat
import yaml

ROOT = Path(__file__).resolve().parent.parent
BOOK = ROOT / "book"
DEFAULT_OUT = BOOK / "_build" / "student"
#: The banner on every page of the student edition.
ANNOUNCEMENT = (
    "Student edition: the exercises without their worked solutions. "
    "The full book (instructor's edition) is built with <code>jupyter-book build book/</code>."
)
# a file of the top level that a page includes: ```{include} ../CHANGELOG.md
_INCLUDE = re.compile(r"\{(?:literal)?include\}[ \t]+\.\./([\w./-]+)")

sys.path.insert(0, str(ROOT))
from cvib.book.grading import strip_solution_text, strip_solutions  # noqa: E402


def stage(dest: Path) -> dict[str, int]:
    """Copy the book to ``dest/book``, stripped, with the student's configuration.

    Returns the count of notebooks and pages stripped (and the solution cells removed).
    """
    dest.mkdir(parents=True, exist_ok=True)
    src = dest / "book"
    shutil.copytree(
        BOOK,
        src,
        symlinks=False,  # _config.yml and _toc.yml: their targets' text
        ignore=shutil.ignore_patterns("_build", ".ipynb_checkpoints", "__pycache__"),
    )
    counts = {"notebooks": 0, "pages": 0, "cells removed": 0}
    for page in sorted(src.rglob("*.md")):
        text = page.read_text(encoding="utf-8")
        for name in _INCLUDE.findall(text):
            if (ROOT / name).is_file() and not (dest / name).exists():
                (dest / name).parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(ROOT / name, dest / name)
        stripped = strip_solution_text(text)
        if stripped != text:
            page.write_text(stripped, encoding="utf-8")
            counts["pages"] += 1
    for path in sorted(src.rglob("*.ipynb")):
        nb = nbformat.read(path, as_version=4)
        student = strip_solutions(nb)
        nbformat.write(student, path)
        counts["notebooks"] += 1
        counts["cells removed"] += len(nb.cells) - len(student.cells)

    config_path = src / "_config.yml"
    config = yaml.safe_load(config_path.read_text(encoding="utf-8"))
    config["title"] = f"{config['title']} (student edition)"
    config.setdefault("html", {})["announcement"] = ANNOUNCEMENT
    sphinx = config.setdefault("sphinx", {})
    (sphinx.get("config") or sphinx.setdefault("config", {}))["hide_solutions"] = True
    config_path.write_text(
        "# The student edition's configuration, written by scripts/student_edition.py\n"
        + yaml.safe_dump(config, sort_keys=False, allow_unicode=True),
        encoding="utf-8",
    )
    return counts


def build(src: Path, out: Path) -> int:
    """Build ``src`` with warnings as errors; move its HTML to ``out/html``."""
    staging = src.parent / "out"
    jb = shutil.which("jupyter-book") or str(Path(sys.executable).with_name("jupyter-book"))
    env = dict(os.environ)
    # the pages that execute (the status page) and the API reference import this checkout
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    command = [jb, "build", str(src), "-W", "-n", "--keep-going", "--path-output", str(staging)]
    print("$", " ".join(command), flush=True)
    rc = subprocess.call(command, env=env)
    html = staging / "_build" / "html"
    if html.is_dir():
        if (out / "html").exists():
            shutil.rmtree(out / "html")
        out.mkdir(parents=True, exist_ok=True)
        shutil.move(str(html), str(out / "html"))
    if rc != 0:
        for report in sorted((out / "html" / "reports").glob("*.log")):
            print(f"---- {report}\n{report.read_text()}")
    return rc


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output folder")
    parser.add_argument(
        "--keep", action="store_true", help="keep the stripped sources in OUT/source"
    )
    args = parser.parse_args(argv)
    out = args.out.resolve()
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="cvib-student-") as tmp:
        counts = stage(Path(tmp))
        print(
            f"stripped {counts['notebooks']} notebooks ({counts['cells removed']} cells "
            f"removed) and {counts['pages']} markdown pages",
            flush=True,
        )
        rc = build(Path(tmp) / "book", out)
        if args.keep:
            if (out / "source").exists():
                shutil.rmtree(out / "source")
            shutil.copytree(Path(tmp) / "book", out / "source")
    print(
        f"student edition: {out / 'html'} (exit status {rc}, {time.perf_counter() - start:.0f} s)"
    )
    return rc


if __name__ == "__main__":
    sys.exit(main())
