"""Headless Chromium for the browser tests (tests/test_static_explorers.py,
tests/test_jupyterlab.py): Debian's /usr/bin/chromium and /usr/bin/chromedriver driven by
selenium. Without them the tests are skipped on a developer's machine and fail in CI
(``CI`` set), where a missing browser is a broken set-up, not a reason to pass."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

CHROMIUM = Path("/usr/bin/chromium")
CHROMEDRIVER = Path("/usr/bin/chromedriver")
FLAGS = (
    "--headless=new",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-dev-shm-usage",  # containers (CI) often have a small /dev/shm
)


def in_ci() -> bool:
    """Whether the tests run in CI (``CI`` set to anything but empty, 0 or false)."""
    return os.environ.get("CI", "").strip().lower() not in ("", "0", "false", "no")


def unavailable(reason: str):
    """Skip on a developer's machine, fail in CI."""
    if in_ci():
        pytest.fail(f"{reason} (in CI the browser tests must run)")
    pytest.skip(reason)


def chrome(tmp_path: Path, *, width: int = 1400, height: int = 1000, extra: tuple[str, ...] = ()):
    """A headless Chromium WebDriver with its own profile directory under ``tmp_path``.

    ``width`` × ``height`` is the window in CSS pixels; ``extra`` adds Chromium flags.
    """
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        unavailable("selenium is not installed")
    for exe in (CHROMIUM, CHROMEDRIVER):
        if not (exe.exists() or shutil.which(exe.name)):
            unavailable(f"{exe} is not installed (apt-get install chromium chromium-driver)")
    options = webdriver.ChromeOptions()
    options.binary_location = str(CHROMIUM)
    for flag in (*FLAGS, f"--window-size={width},{height}", *extra):
        options.add_argument(flag)
    options.add_argument(f"--user-data-dir={tmp_path / 'chromium-profile'}")
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service(str(CHROMEDRIVER)), options=options)
