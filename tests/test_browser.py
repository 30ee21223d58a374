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
