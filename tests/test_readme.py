"""The README's "Your own data in ten lines" runs as written (from the checkout's top level)."""

from __future__ import annotations

import os
import re
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _block() -> str:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split("## Your own data in ten lines", 1)[1].split("\n## ", 1)[0]
    return re.search(r"```python\n(.*?)```", section, flags=re.S).group(1)


def test_the_block_is_at_most_ten_statements_long():
    code = _block()
    statements = [line for line in code.splitlines() if line and not line.startswith(" ")]
    assert len(statements) <= 10, statements


def test_the_ten_lines_run_and_write_a_controller(tmp_path, monkeypatch, capsys):
    code = _block().replace('"data/external/', f'"{ROOT}/data/external/')
    monkeypatch.chdir(tmp_path)  # the C file is written here, not into the checkout
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        exec(compile(code, "README.md", "exec"), {})
    out = capsys.readouterr().out
    fit = float(re.search(r"held-out fit (\S+) %", out).group(1))
    assert fit > 90.0  # the defaults on the robot arm: 97 %
    source = (tmp_path / "controller.c").read_text()
    assert "double cvib_controller_step(double y)" in source
    assert os.listdir(tmp_path) == ["controller.c"]
