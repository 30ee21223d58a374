"""The static book's explorers in a real browser, without a kernel: every control of the
pages that cvib.book.static_explorers writes changes the figure and the numbers, with no
JavaScript error. (Structure and numbers are checked in tests/test_widgets.py.)"""

import re

import pytest
from _chromium import chrome

import cvib
import cvib.book
import cvib.book.static_explorers
from cvib.book import static_explorers


@pytest.fixture(scope="module")
def pages(tmp_path_factory):
    out = tmp_path_factory.mktemp("static-explorers")
    lqg = static_explorers.lqg_static_explorer(
        cvib.book.paper.published_model(0.005),
        q_values=[1e-8, 1e-4, 1e-2, 1.0, 1e2],
        w_values=[1e0, 1e4, 1e8],
        targets={35.0: 0.05, 50.0: 2.0},
    )
    ident = static_explorers.identification_static_explorer(orders=(2, 4), duration=2.0)
    return {"lqg": lqg.save(out / "lqg.html"), "identification": ident.save(out / "id.html")}


@pytest.fixture(scope="module")
def driver(tmp_path_factory):
    drv = chrome(tmp_path_factory.mktemp("chromium"))
    yield drv
    drv.quit()


def _state(driver):
    """What the reader sees: every drawn path and the text beside the figure."""
    return driver.execute_script(
        "var r = document.querySelector('.cvib-explorer');"
        "return [Array.prototype.map.call(r.querySelectorAll('svg [data-k]'),"
        "  function (e) { return e.outerHTML; }).join(''),"
        "  r.querySelector('.cvib-summary').textContent];"
    )


def _errors(driver):
    return [e for e in driver.get_log("browser") if e["level"] == "SEVERE"]


def _open(driver, path):
    driver.get(path.as_uri())
    form = driver.find_element("css selector", ".cvib-explorer form")
    assert form.is_displayed(), "the script did not enable the controls"
    return form


def _changes(driver, action, timeout=10):
    """Do one thing to a control; wait until both the figure and the numbers have changed."""
    from selenium.webdriver.support.ui import WebDriverWait

    before = _state(driver)
    action()

    def changed(d):
        now = _state(d)
        return now if now[0] != before[0] and now[1] != before[1] else False

    return WebDriverWait(driver, timeout, poll_frequency=0.02).until(
        changed, "the figure and the numbers did not both change"
    )


def test_lqg_page_every_control_swaps_figure_and_numbers(driver, pages):
    from selenium.webdriver.common.keys import Keys
    from selenium.webdriver.support.ui import Select

    form = _open(driver, pages["lqg"])
    q = form.find_element("css selector", 'input[data-axis="q"]')
    w = form.find_element("css selector", 'input[data-axis="w"]')
    est = Select(form.find_element("css selector", 'select[data-axis="est"]'))
    out_q = form.find_element("css selector", f'output[for="{q.get_attribute("id")}"]')
    for _ in range(3):  # q = 1 -> 1e-8 with the keyboard, frame by frame
        _changes(driver, lambda: q.send_keys(Keys.ARROW_LEFT))
    assert out_q.text == "1e-08" and q.get_attribute("aria-valuetext") == "1e-08"
    summary = _state(driver)[1]
    assert summary.startswith("no suppression")
    assert (
        driver.execute_script(
            "return document.querySelector('[data-k=\"edge\"]').getAttribute('visibility')"
        )
        == "hidden"
    )
    _changes(driver, lambda: q.send_keys(Keys.END))
    _changes(driver, lambda: w.send_keys(Keys.ARROW_RIGHT))
    after = _changes(driver, lambda: est.select_by_visible_text("predictor"))
    assert "amplified ×" in after[1] and not re.search(r"-\d+(\.\d+)? ?%", after[1])
    assert not _errors(driver)


def test_identification_page_every_control_swaps_figure_and_numbers(driver, pages):
    from selenium.webdriver.common.keys import Keys
    from selenium.webdriver.support.ui import Select

    form = _open(driver, pages["identification"])
    sig = Select(form.find_element("css selector", 'select[data-axis="sig"]'))
    fs = Select(form.find_element("css selector", 'select[data-axis="fs"]'))
    order = form.find_element("css selector", 'input[data-axis="order"]')
    for label in ("PRBS", "white Gaussian noise", "chirp 0–300 Hz"):
        _changes(driver, lambda label=label: sig.select_by_visible_text(label))
    for label in ("500 Hz", "200 Hz"):
        after = _changes(driver, lambda label=label: fs.select_by_visible_text(label))
    assert f"fs {label[:-3]} Hz" in after[1]
    after = _changes(driver, lambda: order.send_keys(Keys.ARROW_LEFT))
    assert "order 2" in after[1] and "fit " in after[1] and "RMSE " in after[1]
    assert not _errors(driver)


def test_without_javascript_the_page_shows_a_figure_and_no_dead_control(tmp_path, pages):
    html = pages["lqg"].read_text(encoding="utf-8")
    static = tmp_path / "nojs.html"
    static.write_text(html.replace("<script>", '<script type="text/plain">'), "utf-8")
    drv = chrome(tmp_path)
    try:
        drv.get(static.as_uri())
        assert not drv.find_element("css selector", ".cvib-explorer form").is_displayed()
        d = drv.find_element("css selector", 'path[data-k="s"]').get_attribute("d")
        assert d.startswith("M") and d.count("L") > 100
    finally:
        drv.quit()


def test_in_print_the_figure_stays_and_the_controls_go(driver, pages):
    _open(driver, pages["identification"])
    driver.execute_cdp_cmd("Emulation.setEmulatedMedia", {"media": "print"})
    try:
        form = driver.find_element("css selector", ".cvib-explorer form")
        svg = driver.find_element("css selector", ".cvib-explorer svg")
        assert not form.is_displayed() and svg.is_displayed()
        assert svg.size["width"] > 300
    finally:
        driver.execute_cdp_cmd("Emulation.setEmulatedMedia", {"media": ""})
