"""A real headless browser for tests of the static pages (leaderboard, gallery): Debian's
`chromium` and `chromedriver`, driven through Selenium pointed at those binaries (Selenium never
downloads a browser or driver here). `.ci/run` installs the Debian packages when they are missing."""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterator
from contextlib import contextmanager

#: Where Debian puts the browser and its driver; POLEHARNESS_CHROMIUM / POLEHARNESS_CHROMEDRIVER override.
CHROMIUM = os.environ.get("POLEHARNESS_CHROMIUM") or shutil.which("chromium") or "/usr/bin/chromium"
CHROMEDRIVER = os.environ.get("POLEHARNESS_CHROMEDRIVER") or shutil.which("chromedriver") or "/usr/bin/chromedriver"


@contextmanager
def headless_chromium(width: int = 1280, height: int = 2000) -> Iterator[object]:
    """A Selenium WebDriver on headless Chromium; fails (never skips) when the browser is missing."""
    for path, package in ((CHROMIUM, "chromium"), (CHROMEDRIVER, "chromium-driver")):
        assert os.access(path, os.X_OK), f"{path} is missing: apt-get install {package} (.ci/run does)"
    os.environ.setdefault("SE_AVOID_STATS", "true")
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for flag in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                 f"--window-size={width},{height}", "--allow-file-access-from-files"):
        options.add_argument(flag)
    driver = webdriver.Chrome(service=Service(executable_path=CHROMEDRIVER), options=options)
    try:
        yield driver
    finally:
        driver.quit()
