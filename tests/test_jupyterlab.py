"""The live explorers in a real JupyterLab, driven in headless Chromium as a student would.

A JupyterLab server is started from this environment on 127.0.0.1 (a free port, its own
token, its own config/runtime/settings/workspace directories) and stopped by PID (its
process group) when the tests end. Each explorer gets a small notebook, written into a
temporary directory: the import cell and the explorer cell, as the chapters have them.
Every control is changed (selects chosen, sliders moved with the keyboard, buttons and
boxes clicked, values typed, a CSV file sent through the own-data explorer's FileUpload);
after each change the figure (the ``<img>`` source) and the text must change, and no
traceback may appear in the output.

Nothing waits for a fixed time or for a quiet period: each step waits for a condition.
A change that sends one update is done when the figure and the text have changed; one that
sends several (a key pressed several times) when the text shows the expected end state,
either a phrase ("horizon 20") or the very text of the view that the explorer computes
for the final control values (:mod:`cvib.book.views`, computed here).
"""

import json
import math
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
    "own_data": "from cvib.book.own_data import own_data_explorer\n\nown_data_explorer()",
}

STARTUP_S = 90  # a busy 2-core machine: the server and a kernel can take a while
STEP_S = 30  # one update, at most
ANALYSIS_S = 120  # one update of the own-data explorer: n4sid, a design, its checks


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


def _open_and_run(driver, lab, name, ready=None):
    """Open a notebook, run all its cells, wait for ``ready`` (default: a figure)."""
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
    ready = ready or (lambda d: _img(d))
    _wait(driver, ready, "the explorer's first state", timeout=STARTUP_S)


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


def _change(driver, action, what, *, expect=None, text_changes=True, timeout=STEP_S):
    """Do one thing to a control; wait (each wait at most ``timeout`` s) for a new figure,
    new text and, when the change sends several updates, the ``expect``-ed end state (a
    phrase in the text, or a predicate of the text); then check the text and the log."""
    img, text = _img(driver), _text(driver)
    action()
    _wait(driver, lambda d: _img(d) != img, f"a new figure after {what}", timeout)
    if text_changes:
        _wait(driver, lambda d: _text(d) != text, f"new numbers after {what}", timeout)
    if expect is not None:
        done = (lambda t: expect in t) if isinstance(expect, str) else expect
        try:
            _wait(driver, lambda d: done(_text(d)), f"the state after {what}", timeout)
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


def _rig_csv(path):
    """A record of the virtual rig (fixed seeds) written as a CSV file: time (s), the
    command before the amplifier (V), the sensor (µm); 2 s at 1 kHz. Returns its bytes."""
    import numpy as np

    from cvib.sim import Rig

    u = 0.1 * np.random.default_rng(3).standard_normal(2000)
    rec = Rig(1000.0).run(u, rng=5).to_record()
    rows = zip(rec.t, rec.u[:, 0], rec.y[:, 0], strict=True)
    lines = ["time_s,command_V,sensor_um"] + [f"{t:.3f},{a:.9g},{b:.9g}" for t, a, b in rows]
    content = ("\n".join(lines) + "\n").encode()
    path.write_bytes(content)
    return content


def _choose_file(driver, button, path):
    """Send a file through an ipywidgets FileUpload as its file dialog would.

    The FileUpload keeps its ``<input type=file>`` out of the document and calls its
    ``click()`` when the button is clicked, which opens the system's file dialog. Here that
    one ``click()`` puts the input into the document instead, and the file is sent to it
    with ``send_keys``, which fires its ``change`` event: the widget's own code then reads
    the file and sends it to the kernel."""

    def act():
        driver.execute_script(
            "var click = HTMLInputElement.prototype.click;"
            "HTMLInputElement.prototype.click = function () {"
            "  if (this.type !== 'file') return click.call(this);"
            "  HTMLInputElement.prototype.click = click;"
            "  this.setAttribute('data-cvib-chooser', '');"
            "  document.body.appendChild(this);"
            "};"
        )
        button.click()
        (chooser,) = _wait(
            driver,
            lambda d: d.find_elements("css selector", "input[data-cvib-chooser]"),
            "the FileUpload's file input",
        )
        chooser.send_keys(str(path))
        driver.execute_script("arguments[0].removeAttribute('data-cvib-chooser')", chooser)

    return act


def _report(driver):
    """The own-data explorer's report as the browser shows it: the summary table
    (quantity -> value), the notes, the download links (file name -> href)."""
    node = driver.execute_script("return window.jupyterapp.shell.currentWidget.node")
    return driver.execute_script(
        "var el = arguments[0].querySelector('.jp-OutputArea-output .widget-html-content');"
        "if (!el) return null;"
        "var rows = {}, links = {};"
        "el.querySelectorAll('tr').forEach(function (r) {"
        "  rows[r.cells[0].textContent] = r.cells[1].textContent; });"
        "el.querySelectorAll('a[download]').forEach(function (a) {"
        "  links[a.getAttribute('download')] = a.getAttribute('href'); });"
        "var notes = Array.from(el.querySelectorAll('li'), function (li) {"
        "  return li.textContent; });"
        "return {rows: rows, notes: notes, links: links};",
        node,
    )


@pytest.mark.slow
def test_own_data_explorer_in_jupyterlab(driver, lab, tmp_path):
    import base64
    import warnings

    from selenium.webdriver.common.keys import Keys
    from selenium.webdriver.support.ui import Select

    from cvib.book import own_data

    csv_path = tmp_path / "rig_run.csv"
    content = _rig_csv(csv_path)
    _open_and_run(driver, lab, "own_data", ready=lambda d: "Upload a CSV file" in (_text(d) or ""))
    _no_traceback(driver)
    (upload,) = _find(driver, ".widget-upload")
    step = {"timeout": ANALYSIS_S}
    _change(driver, _choose_file(driver, upload, csv_path), "the CSV file uploaded", **step)
    u_box, y_box, t_box = (Select(s) for s in _find(driver, ".widget-dropdown select"))
    assert [o.text for o in u_box.options] == ["time_s", "command_V", "sensor_um"]
    assert t_box.first_selected_option.text.startswith("(none")
    # the output first: the input first would pick u == y on the way, a message
    _change(driver, lambda: y_box.select_by_visible_text("sensor_um"), "output", **step)
    _change(driver, lambda: u_box.select_by_visible_text("command_V"), "input", **step)
    (fs,) = _find(driver, ".widget-text input")

    def type_fs():
        fs.send_keys(Keys.CONTROL, "a")
        fs.send_keys("1000", Keys.ENTER)

    def shows(quantity, value):
        return lambda _t: (_report(driver) or {"rows": {}})["rows"].get(quantity) == value

    _change(driver, type_fs, "fs = 1000 Hz", expect=shows("sample rate", "1000"), **step)
    # each slider has a track to move on, beside its long description
    for i in (0, 1):
        track = _slider(driver, i).find_element("css selector", ".noUi-target")
        assert track.rect["width"] >= 150, f"slider {i}: a track of {track.rect['width']} px"
    budget = _slider(driver, 1)
    _change(
        driver,
        _type_into_readout(driver, budget, "0.05"),
        "a budget of 0.05 V",
        expect=shows("command budget (peak)", "0.05"),
        **step,
    )
    # what the explorer computes for these choices, computed here
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rec = own_data.record_from_csv(
            content, u="command_V", y="sensor_um", fs=1000.0, name="rig_run.csv"
        )
    expected = own_data.analyse(rec, fraction=own_data.FRACTION, u_peak=0.05)
    table = own_data.summary_table(expected).set_index("quantity")["value"].to_dict()
    shown = _report(driver)
    assert shown["rows"] == table
    # the model, its checks and the margins of a loop that settles
    assert shown["rows"]["model order (n4sid)"] == str(expected.fit.order)
    assert shown["rows"]["closed loop"].startswith(("stable", "conditionally stable"))
    for margin in ("gain margin", "phase margin", "disk margin"):
        assert math.isfinite(float(shown["rows"][margin])), margin
    # the loader's caveat (the beam's mode above fs / 4) is in the report, naming the file
    loader = [str(w.message) for w in caught]
    assert loader and loader[0].startswith("rig_run.csv: the sample rate 1000 Hz is too low")
    assert shown["notes"] == list(dict.fromkeys([*loader, *expected.notes]))
    # the exported controller, as the links download it
    c_mime, c_data = shown["links"]["controller.c"].split(",", 1)
    assert c_mime == "data:text/x-c;base64"
    c_code = base64.b64decode(c_data).decode()
    assert "cvib_controller_step" in c_code
    spec = json.loads(base64.b64decode(shown["links"]["controller.json"].split(",", 1)[1]))
    assert len(spec["A"]) == expected.budget.design.controller.nstates
    # the figure is an image the browser decoded
    (img,) = _find(driver, ".widget-image")
    _wait(
        driver,
        lambda d: d.execute_script(
            "return arguments[0].complete && arguments[0].naturalWidth > 0;", img
        ),
        "the figure to be decoded",
    )
    # and no warning or traceback reached the cell's stderr
    node = driver.execute_script("return window.jupyterapp.shell.currentWidget.node")
    stderr = node.find_elements(
        "css selector", '.jp-RenderedText[data-mime-type="application/vnd.jupyter.stderr"]'
    )
    assert not [e.text for e in stderr]
