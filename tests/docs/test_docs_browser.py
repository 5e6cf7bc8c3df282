"""The built site in a real browser: Debian's chromium driven headless by selenium through the
system's chromedriver. Opens the index and the Dubins results page, asserts that the console
holds no error and that every image loaded (naturalWidth > 0), and saves a screenshot of each
under docs/screenshots/. Skips, saying why, where chromium, chromedriver or selenium is missing
(`.ci/run` installs them: `apt-get install -y chromium chromium-driver`)."""

from __future__ import annotations

import functools
import http.server
import shutil
import threading

import pytest

from conftest import ROOT

FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--no-first-run")
PAGES = {"index.html": "index.png", "results/dubins/index.html": "results_dubins.png"}


def _executables():
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    driver = shutil.which("chromedriver")
    if browser is None or driver is None:
        pytest.skip("no chromium / chromedriver installed "
                    "(apt-get update && apt-get install -y chromium chromium-driver)")
    return browser, driver


@pytest.fixture
def browser():
    browser_path, driver_path = _executables()
    webdriver = pytest.importorskip("selenium.webdriver",
                                    reason="selenium is not installed (the docs extra)")
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = browser_path
    for flag in FLAGS:
        options.add_argument(flag)
    options.add_argument("--window-size=1280,900")
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(executable_path=driver_path), options=options)
    driver.set_page_load_timeout(30)
    yield driver
    driver.quit()


@pytest.fixture
def served_site(built_site):
    """The built site over HTTP on localhost (search and the theme's scripts need http://)."""
    handler = functools.partial(http.server.SimpleHTTPRequestHandler, directory=str(built_site))
    handler.log_message = lambda *a, **k: None
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{server.server_address[1]}"
    server.shutdown()
    server.server_close()


def page_problems(driver, url: str) -> list[str]:
    """Console errors (level SEVERE) and images that did not load on ``url``."""
    driver.get(url)
    driver.execute_script("window.scrollTo(0, document.body.scrollHeight)")  # lazy images
    broken = driver.execute_script(
        "return Array.from(document.images).filter(i => !(i.complete && i.naturalWidth > 0))"
        ".map(i => i.getAttribute('src'))")
    errors = [e["message"] for e in driver.get_log("browser") if e["level"] == "SEVERE"]
    return [f"console: {e}" for e in errors] + [f"broken image: {b}" for b in broken]


def test_index_and_results_page_load_cleanly(browser, served_site):
    out = ROOT / "docs" / "screenshots"
    out.mkdir(exist_ok=True)
    for page, shot in PAGES.items():
        problems = page_problems(browser, f"{served_site}/{page}")
        assert not problems, f"{page}: {problems}"
        assert browser.execute_script("return document.images.length") > 0 or page == "index.html"
        browser.execute_script("window.scrollTo(0, 0)")
        tmp = out / (shot + ".tmp.png")
        assert browser.save_screenshot(str(tmp)), shot
        tmp.replace(out / shot)


def test_broken_image_is_reported(browser, served_site, built_site):
    """The check itself: a page with a missing image and a script error fails it."""
    (built_site / "broken.html").write_text(
        "<html><body><img src='missing.png'><script>throw new Error('boom')</script></body></html>")
    problems = page_problems(browser, f"{served_site}/broken.html")
    assert any("missing.png" in p for p in problems)
    assert any("boom" in p for p in problems)
