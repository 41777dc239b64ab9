"""Headless Chromium for the web tests: Debian's ``chromium`` driven by Playwright for Python
(never ``playwright install``: nothing is downloaded). Tests skip when either is missing."""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

CHROMIUM = os.environ.get("MAVCLASS_CHROMIUM", "/usr/bin/chromium")
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def need_browser() -> Any:
    """The Playwright module, or skip the test (no playwright package or no chromium binary)."""
    sync_api = pytest.importorskip("playwright.sync_api")
    if not (Path(CHROMIUM).is_file() or shutil.which(CHROMIUM)):
        pytest.skip(f"no chromium at {CHROMIUM} (apt-get install chromium)")
    return sync_api


@contextlib.contextmanager
def browser_context(**options: Any) -> Iterator[Any]:
    """A fresh Chromium profile (its own user-data-dir) with the flags above; closed afterwards."""
    sync_api = need_browser()
    profile = tempfile.mkdtemp(prefix="mavclass-chromium-")
    try:
        with sync_api.sync_playwright() as pw:
            ctx = pw.chromium.launch_persistent_context(profile, executable_path=CHROMIUM, args=ARGS, headless=True,
                                                        viewport={"width": 1400, "height": 1000}, **options)
            try:
                yield ctx
            finally:
                ctx.close()
    finally:
        shutil.rmtree(profile, ignore_errors=True)


def save_screenshot(page: Any, tmp_path: Path, name: str) -> Path:
    """A screenshot as a test artifact (the README's pictures come from scripts/web_screenshots.py)."""
    out = tmp_path / name
    page.screenshot(path=str(out), full_page=False)
    return out
