"""Headless Chromium for the tests that open pages as a reader would (reports, the documentation site).

Debian's ``chromium`` (``make browser`` installs it); ``UNIMARCH_CHROMIUM`` names another binary and
``UNIMARCH_SKIP_BROWSER=1`` skips the tests where there is none.
"""

from __future__ import annotations

import os
import shutil

import pytest

CHROMIUM_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-dev-shm-usage",
    "--virtual-time-budget=15000",
]


def chromium() -> str:
    """The headless browser: $UNIMARCH_CHROMIUM, else chromium on PATH (`make browser` installs it)."""
    exe = os.environ.get("UNIMARCH_CHROMIUM") or shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        if os.environ.get("UNIMARCH_SKIP_BROWSER") == "1":
            pytest.skip("UNIMARCH_SKIP_BROWSER=1 and no chromium")
        pytest.fail(
            "headless Chromium is needed for this test: `make browser` (as root), apt-get install "
            "chromium, or set UNIMARCH_CHROMIUM=/path (UNIMARCH_SKIP_BROWSER=1 skips it)"
        )
    return exe
