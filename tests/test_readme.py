"""The README's "Your own data in a dozen lines" runs as written (from the checkout's top
level), and its controller is one a real-time target can run: stable with one sample of
computation delay on the identified model and on its equally good neighbours."""

from __future__ import annotations

import os
import re
import warnings
from pathlib import Path

import control
import numpy as np
import pytest

import cvib

ROOT = Path(__file__).resolve().parents[1]


def _block() -> str:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split("## Your own data in a dozen lines", 1)[1].split("\n## ", 1)[0]
    return re.search(r"```python\n(.*?)```", section, flags=re.S).group(1)


def test_the_block_is_at_most_a_dozen_statements_long():
    code = _block()
    statements = [line for line in code.splitlines() if line and not line.startswith(" ")]
    assert len(statements) <= 12, statements


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """The block executed in a temporary folder: (its namespace, its output, the folder)."""
    code = _block()  # its data ship with cvib: it runs from any folder
    folder = tmp_path_factory.mktemp("readme")
    namespace: dict = {}
    cwd = os.getcwd()
    os.chdir(folder)  # the C file is written here, not into the checkout
    try:
        import contextlib
        import io

        out = io.StringIO()
        with warnings.catch_warnings(), contextlib.redirect_stdout(out):
            warnings.simplefilter("ignore")
            exec(compile(code, "README.md", "exec"), namespace)
    finally:
        os.chdir(cwd)
    return namespace, out.getvalue(), folder


def test_the_block_runs_and_writes_a_controller(run):
    _, out, folder = run
    fit = float(re.search(r"held-out fit (\S+) %", out).group(1))
    assert fit > 90.0  # the defaults on the robot arm: 97 %
    assert "limited by" in out
    source = (folder / "controller.c").read_text()
    assert "double cvib_controller_step(double y)" in source
    assert "t[k+1]" in source  # the timing is stated
    assert os.listdir(folder) == ["controller.c"]


def _radius_with_one_sample_of_delay(plant, controller) -> float:
    """Closed-loop radius of u[k+1] = -F y[k] around `plant`, by python-control alone."""
    delay = control.ss([[0.0]], [[1.0]], [[1.0]], [[0.0]], plant.dt)  # z^-1
    return float(
        np.max(np.abs(control.feedback(control.series(delay, plant), controller).poles()))
    )


def test_the_controller_is_stable_with_the_delay_on_the_model_and_its_neighbours(run):
    ns, _, _ = run
    fit, ident, valid, design = ns["fit"], ns["ident"], ns["valid"], ns["budget"].design
    assert design.delay_samples == 1
    controller = design.controller
    assert np.max(np.abs(controller.poles())) < 1.0  # a stable controller
    radii = {fit.order: _radius_with_one_sample_of_delay(fit.model, controller)}
    for order in (fit.order - 2, fit.order + 2):  # same horizon; kept if they fit as well
        other = cvib.n4sid(ident.u, ident.y, order, dt=ident.dt, horizon=fit.horizon)
        if other.fit_percent(valid.u, valid.y) >= 90.0:
            radii[order] = _radius_with_one_sample_of_delay(other.model, controller)
    assert len(radii) == 3, radii  # on this record both neighbours validate (97 %)
    # the margin to 1 is the conditioning: well above what another BLAS moves a pole by
    assert max(radii.values()) < 1.0 - 1e-4, radii
