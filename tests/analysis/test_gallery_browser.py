"""The shipped gallery (results/gallery) in a real headless browser: every figure the page lists is
a file of the gallery and loads, every figure file is listed, each thesis figure stands beside the
thesis's caption, and the page runs no script."""

from __future__ import annotations

import os
import re
from pathlib import Path

from poleharness.analysis.gallery import thesis_captions

from helpers.browser import headless_chromium
from helpers.paths import ROOT

SHIPPED = ROOT / "results" / "gallery"
#: Where the screenshot goes when asked (POLEHARNESS_GALLERY_SCREENSHOT), else the test's tmp_path.
SCREENSHOT = os.environ.get("POLEHARNESS_GALLERY_SCREENSHOT")


def test_the_shipped_gallery_shows_every_figure_in_a_real_browser(tmp_path):
    page = SHIPPED / "gallery.html"
    text = page.read_text()
    assert "<script" not in text.lower()
    with headless_chromium(width=1400, height=1600) as browser:
        browser.get(page.as_uri())
        images = browser.find_elements("css selector", "section.figure img")
        sources = [Path(browser.execute_script("return decodeURIComponent(new URL(arguments[0].src).pathname)", i))
                   for i in images]
        assert len(images) > 40
        assert all(s.parent == SHIPPED and s.is_file() for s in sources), [s for s in sources if not s.is_file()]
        assert {s.name for s in sources} == {p.name for p in SHIPPED.glob("*.png")}
        loaded = [browser.execute_script("return arguments[0].complete && arguments[0].naturalWidth > 0", i)
                  for i in images]
        assert all(loaded), [s.name for s, ok in zip(sources, loaded, strict=True) if not ok]
        captions = thesis_captions()
        for section in browser.find_elements("css selector", "section.figure"):
            number = re.fullmatch(r"figure (\d+\.\d+)", section.find_element("css selector", ".number").text)
            if number:
                quote = section.find_element("css selector", "blockquote.thesis").text
                assert quote == f"Thesis, figure {number[1]}: {captions[number[1]]}"
        for link in browser.find_elements("css selector", "section.figure a"):
            assert (SHIPPED / link.get_attribute("href").rsplit("/", 1)[1]).is_file()
        shot = Path(SCREENSHOT) if SCREENSHOT else tmp_path / "gallery.png"
        assert browser.save_screenshot(str(shot))
        assert shot.stat().st_size > 10_000
