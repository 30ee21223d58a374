"""The wheel smoke script's checks, run on the checkout (CI runs them on the installed wheel)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "wheel_smoke.py"


def _load():
    spec = importlib.util.spec_from_file_location("wheel_smoke", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_exercise_runs_on_the_checkout(capsys):
    _load().exercise()
    assert "wheel smoke test passed" in capsys.readouterr().out


def test_main_refuses_the_checkout():
    checkout = SCRIPT.parents[1]
    with pytest.raises(AssertionError, match=r"checkout|installed wheel"):
        _load().main(checkout)
