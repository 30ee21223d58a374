"""Open every page of the built book in headless Chromium, with no network, as a reader would.

Reuses the HTML that the build made (``book/_build/html``, or ``CVIB_BOOK_HTML``): it does
not build. Without a build the tests are skipped, unless ``CVIB_REQUIRE_BUILD=1`` (as in
``.ci/run``), which turns the skip into a failure. Needs Chromium and its driver
(``/usr/bin/chromium``, ``/usr/bin/chromedriver``: Debian's ``chromium`` and
``chromium-driver``); Selenium Manager is not used.

For each page it checks that the maths is typeset by the MathJax shipped with the book (no
raw ``\\(`` or ``\\[`` left, a MathJax container for every maths element), that nothing
was requested from outside the build, that every image has loaded, that no ``NaN``,
traceback or ``<Figure size …>`` text shows, that no code, output, table or equation block is
wider than its column (at 1366, 1280 and 1024 px), that every figure and every output
table has a numbered caption, and that no chapter page (every page but the API reference) is
taller than 15,000 px at 1280 px: a longer page is split, or its audit of the paper is folded
into a collapsed admonition.
A screenshot of each page goes to ``book/_build/screenshots/`` (next to the HTML folder).
"""

import os
import re
from pathlib import Path

import pytest
from _chromium import CHROMEDRIVER, CHROMIUM, chrome

ROOT = Path(__file__).resolve().parents[1]
HTML = Path(os.environ.get("CVIB_BOOK_HTML", ROOT / "book" / "_build" / "html"))
REQUIRE = os.environ.get("CVIB_REQUIRE_BUILD") == "1"
# pages Sphinx makes that are not the book's reading pages
NOT_PAGES = {"genindex.html", "search.html", "py-modindex.html"}


def _is_redirect(path: Path) -> bool:
    """Whether a page only sends the browser on (Jupyter Book's index.html does)."""
    return (
        path.read_text(encoding="utf-8").lstrip().lower().startswith('<meta http-equiv="refresh"')
    )


def _pages() -> list[str]:
    if not (HTML / "index.html").exists():
        return []
    return sorted(
        p.relative_to(HTML).as_posix()
        for p in HTML.rglob("*.html")
        if not p.relative_to(HTML).parts[0].startswith(("_", "reports"))
        and p.name not in NOT_PAGES
        and not _is_redirect(p)
    )


PAGES = _pages()


def _missing(reason: str) -> None:
    if REQUIRE:
        pytest.fail(f"{reason} (CVIB_REQUIRE_BUILD=1)")
    pytest.skip(reason)


@pytest.fixture(scope="module")
def driver(tmp_path_factory):
    if not PAGES:
        _missing(f"no built book in {HTML}: run `jupyter-book build book/` first")
    if not (CHROMIUM.exists() and CHROMEDRIVER.exists()):
        _missing("Chromium or chromedriver missing: apt-get install chromium chromium-driver")
    browser = chrome(
        tmp_path_factory.mktemp("browser"),
        width=1366,
        extra=(
            # no network at all: every host name fails to resolve
            "--host-resolver-rules=MAP * ~NOTFOUND , EXCLUDE localhost",
            "--allow-file-access-from-files",
        ),
    )
    browser.set_page_load_timeout(60)
    browser.set_script_timeout(60)
    yield browser
    browser.quit()


# The blocks (code, outputs, tables, display maths, figures) that scroll sideways in their box.
WIDE_BLOCKS = r"""
const WIDE_BLOCKS = main => {
  const visible = el => !!(el.offsetWidth || el.offsetHeight || el.getClientRects().length);
  const wide = [];
  for (const el of main.querySelectorAll(
      "pre, div.highlight, div.cell_output, div.output, div.pst-scrollable-table-container,"
      + " mjx-container[display='true'], div.math-wrapper, figure")) {
    if (visible(el) && el.scrollWidth > el.clientWidth + 1) {
      wide.push(el.tagName.toLowerCase() + "." + (el.className || "") + ": "
                + el.scrollWidth + " > " + el.clientWidth + " px: "
                + (el.innerText || "").slice(0, 80).replace(/\s+/g, " "));
    }
  }
  return wide;
};
"""

# Runs in the page; returns everything the assertions need in one round trip.
INSPECT = (
    WIDE_BLOCKS
    + r"""
const done = arguments[arguments.length - 1];
(async () => {
  // wait for the images and for MathJax (if the page loads it) to finish
  await Promise.all([...document.images].map(img => img.complete ? null :
      new Promise(r => { img.onload = img.onerror = r; setTimeout(r, 10000); })));
  if (window.MathJax && MathJax.startup && MathJax.startup.promise) {
    await MathJax.startup.promise;
  }
  const main = document.querySelector("main") || document.body;
  const visible = el => !!(el.offsetWidth || el.offsetHeight || el.getClientRects().length);
  const text = el => el.innerText || "";
  const wide = WIDE_BLOCKS(main);
  const outputs = [...main.querySelectorAll("div.cell_output, div.output")];
  const uncaptionedTables = [];
  for (const out of outputs) {
    for (const t of out.querySelectorAll("table")) {
      const cap = t.querySelector("caption span.caption-number");
      if (!cap) uncaptionedTables.push(text(t).slice(0, 80).replace(/\s+/g, " "));
    }
  }
  const uncaptionedImages = [];
  for (const out of outputs) {
    for (const img of out.querySelectorAll("img")) {
      if (!img.closest("figure")) uncaptionedImages.push(img.getAttribute("src"));
    }
  }
  const uncaptionedFigures = [...main.querySelectorAll("figure")]
    .filter(f => !f.querySelector("figcaption span.caption-number"))
    .map(f => text(f).slice(0, 80));
  // prose and outputs, without code listings (a docstring's doctest may show a traceback)
  const clone = main.cloneNode(true);
  for (const el of clone.querySelectorAll("div.cell_input, div.doctest, div.highlight")) {
    if (!el.closest("div.cell_output")) el.remove();
  }
  const proseText = clone.textContent;
  const numericText = [...main.querySelectorAll(
      "div.cell_output, table, figcaption, .pasted-text, .pasted-inline")]
    .map(text).join("\n");
  done({
    text: text(main),
    proseText: proseText,
    numericText: numericText,
    mathElements: main.querySelectorAll(".math").length,
    mathJaxContainers: main.querySelectorAll("mjx-container").length,
    mathJaxLoaded: !!(window.MathJax && MathJax.version),
    mathJaxVersion: window.MathJax ? (MathJax.version || "") : "",
    brokenImages: [...document.images].filter(i => !(i.complete && i.naturalWidth > 0))
        .map(i => i.getAttribute("src")),
    external: performance.getEntriesByType("resource").map(e => e.name)
        .filter(u => !u.startsWith("file:") && !u.startsWith("data:")),
    wide: wide,
    uncaptionedTables: uncaptionedTables,
    uncaptionedImages: uncaptionedImages,
    uncaptionedFigures: uncaptionedFigures,
    height: Math.min(document.documentElement.scrollHeight, 20000),
  });
})();
"""
)

# The same page at narrower windows (sphinx-book-theme shows both sidebars from 1200 px, the
# left one alone from 960 px): no block may scroll sideways at any of them.
NARROWER = (1280, 1024)
WIDE_AT = (
    WIDE_BLOCKS
    + r"""
return WIDE_BLOCKS(document.querySelector("main") || document.body);
"""
)

# The tallest a chapter page may be at 1280 px (CSS pixels); the API reference is exempt (a
# reference page is searched, not read from top to bottom).
MAX_HEIGHT, HEIGHT_AT = 15_000, 1280
assert HEIGHT_AT in NARROWER  # measured in the loop over the narrower windows
# The page's height once the browser has laid it out at the new width: two animation frames
# after the resize (the first runs before the layout, the second after it).
HEIGHT = r"""
const done = arguments[arguments.length - 1];
requestAnimationFrame(() => requestAnimationFrame(
    () => done(document.documentElement.scrollHeight)));
"""


# MyST that the build did not turn into a rendered element: a directive's fence or one of its
# options left as text (e.g. a list-table indented under a list item becomes a code block)
RAW_MYST = re.compile(r"```\{[a-z-]+\}|^:(?:label|header-rows|widths|class|name): ", re.MULTILINE)


def _is_chapter(page: str) -> bool:
    return not page.startswith("api")


@pytest.mark.parametrize("page", PAGES or ["(no build)"])
def test_page_reads_well_offline(driver, page):
    driver.set_window_size(1366, 1000)
    driver.get_log("browser")  # the previous page's messages
    driver.get((HTML / page).as_uri())
    info = driver.execute_async_script(INSPECT)
    console_errors = [e["message"] for e in driver.get_log("browser") if e["level"] == "SEVERE"]

    shots = HTML.parent / "screenshots"
    shots.mkdir(exist_ok=True)
    driver.set_window_size(1366, max(1000, info["height"]))
    driver.save_screenshot(str(shots / (page.replace("/", "__")[: -len(".html")] + ".png")))

    problems = []
    if info["external"]:
        problems.append(f"requested from outside the build: {info['external']}")
    if console_errors:
        problems.append(f"errors in the browser console: {console_errors[:3]}")
    raw_myst = RAW_MYST.findall(info["proseText"])
    if raw_myst:
        problems.append(f"raw MyST in the visible text: {raw_myst[:3]}")
    if info["mathElements"]:
        if not info["mathJaxLoaded"]:
            problems.append("page has maths but MathJax did not load")
        elif not info["mathJaxVersion"].startswith("3."):
            problems.append(f"MathJax {info['mathJaxVersion']}, expected 3.x")
        if info["mathJaxContainers"] < info["mathElements"]:
            problems.append(
                f"{info['mathElements']} maths elements, only "
                f"{info['mathJaxContainers']} typeset by MathJax"
            )
    raw_tex = re.findall(r".{0,30}\\[(\[].{0,30}", info["text"])
    if raw_tex:
        problems.append(f"raw TeX in the visible text: {raw_tex[:3]}")
    if re.search(r"\b(NaN|nan)\b", info["numericText"]):
        problems.append("NaN in an output, table, caption or glued number")
    for bad in ("Traceback (most recent call last)", "<Figure size"):
        if bad in info["proseText"]:
            problems.append(f"{bad!r} in the visible text")
    if info["brokenImages"]:
        problems.append(f"images that did not load: {info['brokenImages']}")
    if info["wide"]:
        problems.append("blocks wider than their column: " + "; ".join(info["wide"][:5]))
    for width in NARROWER:
        driver.set_window_size(width, 1000)
        wide = driver.execute_script(WIDE_AT)
        if wide:
            problems.append(
                f"at {width} px, blocks wider than their column ({len(wide)}): "
                + "; ".join(wide[:5])
            )
        if width == HEIGHT_AT and _is_chapter(page):
            height = driver.execute_async_script(HEIGHT)
            if height > MAX_HEIGHT:
                problems.append(
                    f"at {width} px the page is {height} px tall, more than {MAX_HEIGHT}: "
                    "split it, or fold its audit of the paper into a collapsed admonition"
                )
    for kind in ("uncaptionedTables", "uncaptionedImages", "uncaptionedFigures"):
        if info[kind]:
            problems.append(f"{kind}: {info[kind][:3]}")
    assert not problems, f"{page}:\n  " + "\n  ".join(problems)


def test_index_sends_the_reader_to_the_first_page():
    if not PAGES:
        _missing(f"no built book in {HTML}: run `jupyter-book build book/` first")
    index = HTML / "index.html"
    assert _is_redirect(index), "index.html is a page of its own: add it to the page checks"
    target = re.search(r'url=([^"]+)"', index.read_text(encoding="utf-8")).group(1)
    assert target in PAGES, f"index.html sends the reader to {target}, which is not a page"


# The student edition (scripts/student_edition.py): the same book without the worked
# solutions, in book/_build/student/html (or CVIB_STUDENT_HTML). Required, like the full
# build, with CVIB_REQUIRE_BUILD=1 (.ci/run builds it after the full book).
STUDENT = Path(os.environ.get("CVIB_STUDENT_HTML", ROOT / "book" / "_build" / "student" / "html"))
# sphinx-exercise's solution admonition (<div class="solution dropdown admonition" ...>) and
# its title ("Solution to Exercise 3")
SOLUTION_CLASS = re.compile(r"""class=["'][^"']*\bsolution\b""")
SOLUTION_TITLE = re.compile(r"Solution to\s*(<[^>]*>\s*)*Exercise")
SOLUTION_MARKER = re.compile(r"\{solution(-start|-end)?\}")


def _student_pages() -> list[str]:
    if not (STUDENT / "index.html").exists():
        return []
    return sorted(
        p.relative_to(STUDENT).as_posix()
        for p in STUDENT.rglob("*.html")
        if not p.relative_to(STUDENT).parts[0].startswith(("_", "reports"))
        and p.name not in NOT_PAGES
        and not _is_redirect(p)
    )


def _exercise_pages() -> dict[str, list[str]]:
    """Each page of the book with exercises (``00_one_mode.html``) and their labels."""
    from cvib.book.grading import exercise_labels

    book = ROOT / "book"
    pages: dict[str, list[str]] = {}
    for source in sorted(book.rglob("*.ipynb")):
        if "_build" not in source.parts and (labels := exercise_labels(source)):
            pages[source.relative_to(book).with_suffix(".html").as_posix()] = labels
    for source in sorted(book.rglob("*.md")):
        if "_build" in source.parts:
            continue
        labels = re.findall(
            r"^[`:]{3,}\{exercise(?:-start)?\}[^\n]*\n(?:[ \t]*:[\w-]+:[^\n]*\n)*?"
            r"[ \t]*:label:[ \t]*(\S+)",
            source.read_text(encoding="utf-8"),
            re.M,
        )
        if labels:
            pages[source.relative_to(book).with_suffix(".html").as_posix()] = labels
    return pages


def _student_built() -> list[str]:
    pages = _student_pages()
    if not pages:
        _missing(f"no student edition in {STUDENT}: run `python scripts/student_edition.py`")
    return pages


def test_the_student_edition_shows_every_exercise_and_no_solution():
    pages = _student_built()
    problems = []
    for page in pages:
        text = (STUDENT / page).read_text(encoding="utf-8")
        if SOLUTION_CLASS.search(text):
            problems.append(f"{page}: a solution admonition")
        if SOLUTION_TITLE.search(text):
            problems.append(f"{page}: a solution's title")
        # (the API reference of cvib.book.grading names the markers it strips)
        if SOLUTION_MARKER.search(text) and not page.startswith("api"):
            problems.append(f"{page}: a solution's marker")
        if "Student edition" not in text:
            problems.append(f"{page}: no student-edition banner")
    exercises = _exercise_pages()
    assert exercises, "no exercise found in the book's sources"
    for page, labels in exercises.items():
        if page not in pages:
            problems.append(f"{page}: not in the student edition")
            continue
        text = (STUDENT / page).read_text(encoding="utf-8")
        missing = [label for label in labels if f'id="{label}"' not in text]
        if missing:
            problems.append(f"{page}: exercise statements missing: {missing}")
    assert not problems, "\n  ".join(["the student edition:", *problems])


def test_the_student_edition_downloads_hold_no_solution():
    import nbformat

    pages = _student_built()
    sources = STUDENT / "_sources"
    notebooks = sorted(sources.rglob("*.ipynb"))
    assert notebooks, f"no downloadable notebook in {sources}"
    problems = []
    for path in notebooks:
        nb = nbformat.read(path, as_version=4)
        name = path.relative_to(sources).as_posix()
        for i, cell in enumerate(nb.cells):
            if cell.cell_type == "markdown" and SOLUTION_MARKER.search(cell.source):
                problems.append(f"{name}: cell {i} holds a solution marker")
            tags = cell.get("metadata", {}).get("tags", [])
            if "autograder" in tags or cell.source.lstrip().startswith("# autograder:"):
                problems.append(f"{name}: cell {i} is an autograder check")
    for path in sorted(sources.rglob("*.md")):
        if SOLUTION_MARKER.search(path.read_text(encoding="utf-8")):
            problems.append(f"{path.relative_to(sources)}: a solution directive")
    # the download button of every page points into _sources (checked above)
    linked = 0
    for page in pages:
        text = (STUDENT / page).read_text(encoding="utf-8")
        for href in re.findall(r'href="([^"#?]*_sources/[^"#?]+)"', text):
            target = ((STUDENT / page).parent / href).resolve()
            linked += 1
            if not target.is_file() or sources.resolve() not in target.parents:
                problems.append(f"{page}: its download link {href} leads nowhere checked")
    if not linked:
        problems.append("no page links a downloadable source")
    assert not problems, "\n  ".join(["the student edition's downloads:", *problems])


@pytest.mark.parametrize("page", sorted(_exercise_pages()))
def test_the_student_edition_in_the_browser(driver_student, page):
    """As a reader sees it: each exercise is shown, no solution or its toggle is."""
    driver_student.get((STUDENT / page).as_uri())
    seen = driver_student.execute_script(
        r"""
const main = document.querySelector("main") || document.body;
return {
  exercises: [...main.querySelectorAll("div.exercise")].map(e => e.id),
  solutions: main.querySelectorAll("div.solution, details.solution").length,
  text: main.innerText,
  banner: (document.querySelector(".bd-header-announcement") || {}).innerText || "",
};"""
    )
    labels = _exercise_pages()[page]
    assert set(labels) <= set(seen["exercises"]), f"{page}: exercises shown {seen['exercises']}"
    assert seen["solutions"] == 0, f"{page}: {seen['solutions']} solution admonitions"
    assert not SOLUTION_TITLE.search(seen["text"]), f"{page}: a solution's title shows"
    assert "Student edition" in seen["banner"], f"{page}: banner {seen['banner']!r}"


@pytest.fixture(scope="module")
def driver_student(tmp_path_factory):
    _student_built()
    if not (CHROMIUM.exists() and CHROMEDRIVER.exists()):
        _missing("Chromium or chromedriver missing: apt-get install chromium chromium-driver")
    browser = chrome(
        tmp_path_factory.mktemp("student-browser"),
        width=1280,
        extra=("--host-resolver-rules=MAP * ~NOTFOUND , EXCLUDE localhost",),
    )
    browser.set_page_load_timeout(60)
    yield browser
    browser.quit()
