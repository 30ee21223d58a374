"""The live explorers in a real JupyterLab, driven in headless Chromium as a student would.

A JupyterLab server is started from this environment on 127.0.0.1 (a free port, its own
token, its own config/runtime/settings/workspace directories) and stopped by PID (its
process group) when the tests end. Each explorer gets a small notebook, written into a
temporary directory: the import cell and the explorer cell, as the chapters have them.
Every control is changed (selects chosen, sliders moved with the keyboard, buttons and
boxes clicked, values typed); after each change the figure (the ``<img>`` source) and
the text must change, and no traceback may appear in the output.

Nothing waits for a fixed time or for a quiet period: each step waits for a condition.
A change that sends one update is done when the figure and the text have changed; one that
sends several (a key pressed several times) when the text shows the expected end state,
either a phrase ("horizon 20") or the very text of the view that the explorer computes
for the final control values (:mod:`cvib.book.views`, computed here).
"""

import json
import os
import signal
import socket
import subprocess
import sys
import urllib.request
import uuid

import nbformat
import pytest
from _chromium import chrome

try:
    from selenium.common.exceptions import TimeoutException
except ImportError:  # no selenium: chrome() skips (or fails in CI) before any wait
    TimeoutException = Exception

IMPORTS = """\
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
import cvib
"""

EXPLORERS = {
    "lqg": "from cvib.book.widgets import lqg_explorer\n\nlqg_explorer()",
    "identification": (
        "from cvib.book.widgets import identification_explorer\n\n"
        "identification_explorer(duration=4.0)"
    ),
}

STARTUP_S = 90  # a busy 2-core machine: the server and a kernel can take a while
STEP_S = 30  # one update, at most


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    """A JupyterLab server serving a temporary directory of notebooks; stopped by PID."""
    root = tmp_path_factory.mktemp("lab")
    for name, code in EXPLORERS.items():
        nb = nbformat.v4.new_notebook()
        nb.cells = [nbformat.v4.new_code_cell(IMPORTS), nbformat.v4.new_code_cell(code)]
        nb.metadata["kernelspec"] = {
            "name": "python3",
            "display_name": "Python 3",
            "language": "python",
        }
        nbformat.write(nb, root / f"{name}.ipynb")
    settings = root / ".settings" / "@jupyterlab" / "apputils-extension"
    settings.mkdir(parents=True)
    (settings / "notification.jupyterlab-settings").write_text(
        json.dumps({"fetchNews": "false", "checkForUpdates": False})
    )
    port, token = _free_port(), uuid.uuid4().hex
    env = dict(
        os.environ,
        JUPYTER_CONFIG_DIR=str(root / ".config"),
        JUPYTER_RUNTIME_DIR=str(root / ".runtime"),
        OPENBLAS_NUM_THREADS="1",
        OMP_NUM_THREADS="1",
    )
    cmd = [
        sys.executable,
        "-m",
        "jupyterlab",
        "--no-browser",
        "--ServerApp.ip=127.0.0.1",
        f"--ServerApp.port={port}",
        "--ServerApp.port_retries=0",
        f"--IdentityProvider.token={token}",
        f"--ServerApp.root_dir={root}",
        f"--LabApp.user_settings_dir={root / '.settings'}",
        f"--LabApp.workspaces_dir={root / '.workspaces'}",
        "--LabApp.expose_app_in_browser=True",
        "--LabApp.news_url=None",
        "--LabApp.check_for_updates_class=jupyterlab.NeverCheckForUpdate",
        "--LabApp.extension_manager=readonly",
        "--ServerApp.terminals_enabled=False",
    ]
    if os.geteuid() == 0:  # CI containers run as root
        cmd.append("--allow-root")
    log = (root / "server.log").open("wb")
    proc = subprocess.Popen(cmd, cwd=root, env=env, stdout=log, stderr=log, start_new_session=True)
    url = f"http://127.0.0.1:{port}"

    def up(_):
        if proc.poll() is not None:
            pytest.fail(f"JupyterLab stopped: {(root / 'server.log').read_text()}")
        try:
            with urllib.request.urlopen(f"{url}/api/status?token={token}", timeout=5):
                return True
        except OSError:
            return False

    try:
        try:
            _until(None, up, STARTUP_S, poll_s=0.5)
        except TimeoutException:
            pytest.fail(f"JupyterLab did not start: {(root / 'server.log').read_text()}")
        yield url, token, root
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGTERM)  # the server and its kernels
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(timeout=10)
        log.close()


@pytest.fixture(scope="module")
def driver(tmp_path_factory):
    drv = chrome(tmp_path_factory.mktemp("chromium"))
    yield drv
    drv.quit()


def _until(driver, condition, timeout, *, poll_s=0.1, message=""):
    from selenium.webdriver.support.ui import WebDriverWait

    return WebDriverWait(driver, timeout, poll_frequency=poll_s).until(condition, message)


def _wait(driver, condition, what, timeout=STEP_S):
    return _until(driver, condition, timeout, message=f"timed out waiting for {what}")


def _open_and_run(driver, lab, name):
    url, token, _ = lab
    driver.get(f"{url}/lab/workspaces/{name}/tree/{name}.ipynb?reset&token={token}")
    _wait(
        driver,
        lambda d: d.execute_script(
            "var a = window.jupyterapp; if (!a) return false;"
            "var w = a.shell.currentWidget;"
            "return !!(w && w.context && w.context.path === arguments[0] &&"
            " w.sessionContext && w.sessionContext.session &&"
            " w.sessionContext.session.kernel &&"
            " w.sessionContext.session.kernel.status === 'idle');",
            f"{name}.ipynb",
        ),
        "the notebook and an idle kernel",
        timeout=STARTUP_S,
    )
    driver.execute_script("window.jupyterapp.commands.execute('notebook:run-all-cells')")
    _wait(driver, lambda d: _img(d), "the explorer's figure", timeout=STARTUP_S)


def _find(driver, css):
    """Elements of the notebook in front (the other notebook's tab stays in the page)."""
    node = driver.execute_script("return window.jupyterapp.shell.currentWidget.node")
    return node.find_elements("css selector", f".jp-OutputArea-output {css}")


def _img(driver):
    els = _find(driver, ".widget-image")
    return els[0].get_attribute("src") if els else None


def _text(driver):
    els = _find(driver, ".widget-html-content")
    return els[0].get_attribute("textContent") if els else None


def _no_traceback(driver):
    errors = driver.find_elements(
        "css selector", '.jp-RenderedText[data-mime-type="application/vnd.jupyter.stderr"]'
    )  # in either notebook
    shown = [e.text for e in errors if "Traceback" in e.text or "Error" in e.text]
    assert not shown, f"an error reached the output: {shown}"


def _change(driver, action, what, *, expect=None, text_changes=True):
    """Do one thing to a control; wait for a new figure, new text and, when the change sends
    several updates, the ``expect``-ed end state (a phrase in the text, or a predicate of
    the text); then check the text and the log."""
    img, text = _img(driver), _text(driver)
    action()
    _wait(driver, lambda d: _img(d) != img, f"a new figure after {what}")
    if text_changes:
        _wait(driver, lambda d: _text(d) != text, f"new numbers after {what}")
    if expect is not None:
        done = (lambda t: expect in t) if isinstance(expect, str) else expect
        try:
            _wait(driver, lambda d: done(_text(d)), f"the state after {what}")
        except TimeoutException:
            pytest.fail(f"{what}: the explorer shows {_text(driver)!r}, not the expected state")
    _no_traceback(driver)
    assert "No result" not in _text(driver), f"{what}: {_text(driver)}"
    return _text(driver)


def _shown(summary):
    """A view's summary as the explorer's text line reads (textContent of its HTML)."""
    return summary.replace(" · ", " \xa0|\xa0 ")


def _lqg_text(q, w, estimator="current"):
    from cvib.book import paper, views

    return _shown(views.lqg_view(paper.published_model(0.005), q, w, estimator).summary)


def _identification_text(**state):
    from cvib.book import views

    return _shown(views.identification_view(**state).summary)


def _enabled(slider):
    """Whether the slider takes keys (the browser's state, not the kernel's)."""
    return slider.find_element("css selector", ".noUi-target").get_attribute("disabled") is None


def _slider(driver, index):
    return _find(driver, ".widget-slider")[index]


def _press(driver, slider, key, times=1):
    handle = slider.find_element("css selector", ".noUi-handle")

    def act():
        for _ in range(times):
            handle.send_keys(key)

    return act


def _type_into_readout(driver, slider, value):
    from selenium.webdriver.common.keys import Keys

    readout = slider.find_element("css selector", ".widget-readout")

    def act():
        driver.execute_script("arguments[0].focus(); document.execCommand('selectAll')", readout)
        readout.send_keys(value, Keys.ENTER)

    return act


@pytest.mark.slow
def test_lqg_explorer_in_jupyterlab(driver, lab):
    from selenium.webdriver.common.keys import Keys

    _open_and_run(driver, lab, "lqg")
    _no_traceback(driver)
    assert _text(driver).startswith("|S| < 1 from")
    q, w = _slider(driver, 0), _slider(driver, 1)
    # a quarter decade a key: q 1 -> 0.1, then w 1e4 -> 1e2
    for slider, keys, what, state in (
        (q, 4, "q down a decade", (0.1, 1e4)),
        (w, 8, "w down two decades", (0.1, 1e2)),
    ):
        shown = _lqg_text(*state)
        act = _press(driver, slider, Keys.ARROW_LEFT, keys)
        _change(driver, act, what, expect=lambda t, shown=shown: t == shown)
    buttons = _find(driver, ".widget-toggle-button")
    by_label = {b.text: b for b in buttons}
    _change(driver, by_label["predictor"].click, "the predictor estimator")
    _change(driver, by_label["log"].click, "a log frequency axis", text_changes=False)
    _change(driver, by_label["current"].click, "the current estimator")
    # typed values beyond the slider are clamped, never an exception
    text = _change(driver, _type_into_readout(driver, q, "1e-99"), "q typed below its range")
    assert text.startswith("no suppression") and "band edge" not in text
    _change(driver, _type_into_readout(driver, q, "1e99"), "q typed above its range")
    assert "amplified ×" in _text(driver)


@pytest.mark.slow
def test_identification_explorer_in_jupyterlab(driver, lab):
    from selenium.webdriver.common.keys import Keys
    from selenium.webdriver.support.ui import Select

    _open_and_run(driver, lab, "identification")
    _no_traceback(driver)
    assert "fit " in _text(driver) and "RMSE " in _text(driver)
    selects = _find(driver, ".widget-dropdown select")
    excitation_box, rate = Select(selects[0]), Select(selects[1])
    assert [o.text for o in rate.options] == ["1000", "500", "200"]
    _change(driver, lambda: excitation_box.select_by_visible_text("PRBS"), "PRBS")
    text = _change(driver, lambda: rate.select_by_visible_text("200"), "fs = 200 Hz")
    assert "fs 200 Hz" in text and "horizon 16" in text
    noise, order, length = (_slider(driver, i) for i in range(3))
    state = {"excitation": "PRBS", "fs": 200.0, "duration": 4.0, "noise_std_um": 10.0}
    noisy = _identification_text(**state)  # 4 steps of a quarter decade: 1 µm -> 10 µm
    _change(
        driver,
        _press(driver, noise, Keys.ARROW_RIGHT, 4),
        "more sensor noise",
        expect=lambda t: t.startswith(noisy),
    )
    _change(driver, _press(driver, order, Keys.ARROW_LEFT, 2), "order 2", expect="order 2")
    _change(driver, _press(driver, length, Keys.ARROW_RIGHT), "a longer record")
    (seed,) = _find(driver, ".widget-text input")

    def type_seed(value):
        def act():
            seed.send_keys(Keys.CONTROL, "a")
            seed.send_keys(value, Keys.ENTER)

        return act

    _change(driver, type_seed("5"), "seed 5")
    (auto,) = _find(driver, ".widget-checkbox input")
    horizon = _slider(driver, 3)
    assert not _enabled(horizon)
    auto.click()  # manual horizon: the same value, so nothing to redraw yet
    _wait(driver, lambda d: _enabled(horizon), "the horizon slider to be enabled")
    text = _change(
        driver,
        _press(driver, horizon, Keys.ARROW_RIGHT, 4),
        "a longer horizon",
        expect="horizon 20",
    )
    assert "horizon 20" in text and "order 2" in text
    # a value typed outside a bounded box is clamped, never an exception
    _change(driver, type_seed("-7"), "seed typed negative")
    assert _find(driver, ".widget-text input")[0].get_attribute("value") == "0"
    _no_traceback(driver)
