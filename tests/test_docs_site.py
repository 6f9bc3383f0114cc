"""The documentation site as a reader sees it: built with --strict, served on 127.0.0.1, looked
at by Debian's headless Chromium (``make browser`` installs it; nothing is downloaded).

Every internal link and image of the start page, a variant page, the leaderboard page and the
API reference must resolve (no 404), every image must decode (``naturalWidth > 0``) and the
leaderboard table must be there. Screenshots go to ``results/docs-screenshots/``.
"""

from __future__ import annotations

import functools
import http.server
import shutil
import subprocess
import sys
import threading
import urllib.error
import urllib.parse
import urllib.request
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHOTS = ROOT / "results" / "docs-screenshots"
PAGES = ["", "variants/Tracking/", "variants/", "zoo/", "api/"]


def _browser_parts():
    chromium, driver = shutil.which("chromium"), shutil.which("chromedriver")
    if chromium is None or driver is None:
        pytest.fail("Debian's chromium and chromium-driver are needed: `make browser` installs them.")
    pytest.importorskip("selenium", reason="the docs extra (pip install -e '.[docs]') has selenium")
    return chromium, driver


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    out = tmp_path_factory.mktemp("site")
    done = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--quiet", "-d", str(out)],
                          cwd=ROOT, capture_output=True, text=True, env={**__import__("os").environ,
                                                                          "NO_MKDOCS_2_WARNING": "1"})
    assert done.returncode == 0, done.stderr[-3000:]
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(out))
    handler.log_message = lambda *a, **k: None
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{server.server_address[1]}/"
    server.shutdown()
    server.server_close()


@pytest.fixture(scope="module")
def browser():
    chromium, driver_path = _browser_parts()
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = chromium
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                "--window-size=1280,1600"):
        opts.add_argument(arg)
    drv = webdriver.Chrome(service=Service(driver_path), options=opts)
    yield drv
    drv.quit()


def _load(browser, url: str, images: bool = False):
    """Open ``url`` and wait (up to 20 s) until it has loaded, with its images if asked."""
    from selenium.webdriver.support.ui import WebDriverWait

    browser.get(url)
    script = ("return document.readyState === 'complete' && "
              + ("document.images.length > 0 && [...document.images].every(i => i.complete)" if images
                 else "true"))
    WebDriverWait(browser, 20).until(lambda d: d.execute_script(script))


def _status(url: str) -> int:
    try:
        with urllib.request.urlopen(url, timeout=10) as r:
            return r.status
    except urllib.error.HTTPError as exc:
        return exc.code


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p or "start")
def test_a_page_has_no_broken_link_or_image(site, browser, page):
    _load(browser, site + page)
    SHOTS.mkdir(parents=True, exist_ok=True)
    browser.save_screenshot(str(SHOTS / f"{(page.strip('/') or 'start').replace('/', '_')}.png"))
    hrefs = browser.execute_script("return [...document.querySelectorAll('a[href]')].map(a => a.href)")
    images = browser.execute_script(
        "return [...document.images].map(i => [i.currentSrc || i.src, i.complete, i.naturalWidth])")
    assert "404" not in browser.title
    internal = sorted({urllib.parse.urldefrag(h)[0] for h in hrefs if h.startswith(site)})
    assert internal, "no internal links found"
    broken = [h for h in internal if _status(h) != 200]
    assert broken == []
    bad = [src for src, complete, width in images if not (complete and width > 0)]
    assert bad == []


def test_the_leaderboard_table_and_a_variant_picture_are_there(site, browser):
    _load(browser, site + "zoo/")
    headers = browser.execute_script(
        "return [...document.querySelectorAll('table th')].map(t => t.textContent.trim())")
    assert "P(entry better)" in headers, headers
    cells = browser.execute_script("return [...document.querySelectorAll('table td')].map(t => t.textContent)")
    assert "success (mean)" in cells
    _load(browser, site + "variants/Tracking/", images=True)
    widths = browser.execute_script("return [...document.images].map(i => i.naturalWidth)")
    assert widths and min(widths) > 0
    _load(browser, site + "api/")
    assert "FormationWorld" in browser.execute_script("return document.body.innerText")
