"""`pennate explore` in a real browser: Debian's chromium through Selenium (tests/helpers.py).

It opens the page, moves a slider, waits until the force trace changes, and saves a
screenshot. The same test measures the change-to-redraw time: with
``PENNATE_EXPLORE_ROM=out/rom/rom.npz PENNATE_EXPLORE_REPEATS=10`` it runs on that model and
logs the times of ten changes (``-o log_cli=true --log-cli-level=INFO`` shows them);
``PENNATE_EXPLORE_MAP=hide`` hides the belly map first.
"""

import json
import logging
import os
import statistics
import time

import pytest

try:
    import dash  # noqa: F401
except ImportError:
    if os.environ.get("CI", "").lower() == "true":
        raise  # under CI the explorer's extra is installed: a missing Dash is a failure
    pytest.skip("pennate explore needs Dash: pip install -e '.[explore]'",
                allow_module_level=True)

from analysis.explore.app import build_app, serve_in_thread, warm
from analysis.explore.session import Session
from fullfe.muscle.lengths import get_length
from tests.helpers import browser

log = logging.getLogger(__name__)
FORCE = ("var g = document.querySelector('#time-graph .js-plotly-plot');"
         "if (!g || !g.data) return null; var t = g.data.find(t => t.name === 'force');"
         "return t ? JSON.stringify(t.y) : null;")
A0 = '[id=\'{"family":"rhr","key":"A0","type":"param"}\'] [role=slider]'
# In-page clock: the key press and the force graph's next redraw (plotly_afterplot), without
# the WebDriver's round trips.
CLOCK = ("window.__t = {}; document.addEventListener('keydown', "
         "() => { window.__t = {key: performance.now()}; }, true);"
         "document.querySelector('#time-graph .js-plotly-plot').on('plotly_afterplot', () => {"
         "if (window.__t.key && !window.__t.plot) window.__t.plot = performance.now(); });")


@pytest.fixture(scope="module")
def driver(tmp_path_factory):
    d = browser(tmp_path_factory.mktemp("chromium"), 1400, 1700)  # skips without chromium
    yield d
    d.quit()


@pytest.fixture(scope="module")
def session(request):
    path = os.environ.get("PENNATE_EXPLORE_ROM") or request.getfixturevalue("e2e")[0]
    s = Session.from_file(path)
    warm(s)
    yield s
    s.close()


@pytest.fixture(scope="module")
def url(driver, session):
    server = serve_in_thread(build_app(session))
    yield f"http://127.0.0.1:{server.port}/"
    server.shutdown()


def _redraw_ms(driver, act) -> tuple[float, float]:
    """Milliseconds from ``act()`` (a key press on a control) until the force trace's data
    differs: seen from the test (WebDriver polling) and in the page (key press to the force
    graph's redraw)."""
    from selenium.webdriver.support.ui import WebDriverWait

    before = driver.execute_script(FORCE)
    t0 = time.perf_counter()
    act()
    WebDriverWait(driver, 60, poll_frequency=0.005).until(
        lambda d: d.execute_script(FORCE) not in (None, before))
    outside = 1e3 * (time.perf_counter() - t0)
    t = driver.execute_script("return window.__t")
    return outside, (t["plot"] - t["key"]) if t and "plot" in t else float("nan")


def test_slider_redraws_force_and_bad_input_is_inline(driver, url, tmp_path):
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys
    from selenium.webdriver.support.ui import WebDriverWait

    driver.get(url)
    WebDriverWait(driver, 60).until(lambda d: d.execute_script(FORCE))
    resources = driver.execute_script(
        "return performance.getEntriesByType('resource').map(e => e.name)")
    assert all(r.startswith(url) for r in resources), resources  # nothing from a CDN
    driver.execute_script(CLOCK)
    if os.environ.get("PENNATE_EXPLORE_MAP") == "hide":  # measuring without the belly map
        driver.find_element(By.CSS_SELECTOR, "#map-show input").click()
        WebDriverWait(driver, 30).until(lambda d: d.execute_script(
            "var g = document.querySelector('#map-graph .js-plotly-plot');"
            "return g && g.data && g.data.length === 0;"))
    thumb = driver.find_element(By.CSS_SELECTOR, A0)
    n = int(os.environ.get("PENNATE_EXPLORE_REPEATS", "1"))
    new = []
    for _ in range(n):  # measuring (n > 1): let the belly map of the last change finish first
        time.sleep(1.5 if n > 1 else 0.0)
        new.append(_redraw_ms(driver, lambda: thumb.send_keys(Keys.ARROW_RIGHT)))
    time.sleep(1.5 if n > 1 else 0.0)
    cached = _redraw_ms(driver, lambda: thumb.send_keys(Keys.ARROW_LEFT))
    for i, what in enumerate(("seen by the test", "in the page")):
        ms = [x[i] for x in new]
        log.info(f"explore: change-to-redraw {what} (ms): " + ", ".join(f"{x:.0f}" for x in ms))
        log.info(f"explore: change-to-redraw {what}: new history median "
                 f"{statistics.median(ms):.0f} ms (min {min(ms):.0f}, max {max(ms):.0f}, "
                 f"n = {n}); cached {cached[i]:.0f} ms")
    log.info("explore: " + driver.find_element(By.ID, "timing").text)
    shot = tmp_path / "explore.png"
    driver.save_screenshot(str(shot))
    assert shot.stat().st_size > 10_000
    # bad input: an inline message, the last good plot kept, the page still live
    driver.find_element(By.XPATH, "//label[contains(., 'free-form')]").click()
    WebDriverWait(driver, 60).until(lambda d: "free-form" in d.find_element(By.ID, "timing")
                                    .text)
    good = driver.execute_script(FORCE)
    cell = driver.find_element(By.CSS_SELECTOR, '[id=\'{"row":1,"type":"pt-a"}\']')
    cell.clear()
    cell.send_keys("1.5" + Keys.ENTER)
    error = driver.find_element(By.ID, "profile-error")
    WebDriverWait(driver, 30).until(lambda d: "outside the allowed range" in error.text)
    assert driver.execute_script(FORCE) == good
    cell.clear()
    cell.send_keys("0.3" + Keys.ENTER)
    WebDriverWait(driver, 60).until(lambda d: error.text == "")
    assert driver.execute_script(FORCE) != good


LOOP = ("var g = document.querySelector('#loop-graph .js-plotly-plot');"
        "if (!g || !g.data || !g.data.length) return null; return JSON.stringify(g.data[0].x);")


def test_a_length_history_runs_the_fe_and_draws_its_work_loop(driver, url, session, tmp_path):
    """Typing a work loop in the Contraction box: the FE runs in the background, the badge
    says so, and the work loop (force against the complex's length) is drawn when it is done;
    a bad box is an inline message."""
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys
    from selenium.webdriver.support.ui import WebDriverWait

    driver.get(url)
    WebDriverWait(driver, 60).until(lambda d: d.execute_script(FORCE))
    assert driver.execute_script(LOOP) is None  # isometric: no loop
    box = driver.find_element(By.ID, "length")
    box.clear()
    box.send_keys("sine:amp=5,f=2" + Keys.ENTER)
    error = driver.find_element(By.ID, "profile-error")
    WebDriverWait(driver, 30).until(lambda d: "contraction" in error.text)
    box.clear()
    box.send_keys("sine:amp=0.05,f=2" + Keys.ENTER)
    WebDriverWait(driver, 30).until(lambda d: "FE is running" in d.find_element(
        By.ID, "badge").text)
    WebDriverWait(driver, 240).until(lambda d: d.execute_script(LOOP))
    assert "FE answer" in driver.find_element(By.ID, "badge").text and error.text == ""
    L = [float(x) for x in json.loads(driver.execute_script(LOOP))]
    t = session.rom.times  # the work loop's 2 x 0.05 cm, as the model's grid samples it
    dL = get_length("sine:amp=0.05,f=2", duration=float(t[-1] - t[0]))(t)
    assert abs(max(L) - min(L) - (dL.max() - dL.min())) < 1e-6 and dL.max() - dL.min() > 0.099
    driver.save_screenshot(str(tmp_path / "explore-work-loop.png"))
