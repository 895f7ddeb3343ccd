"""The real report (the end-to-end run's ``index.html``) opens in a real browser, Debian's
chromium through Selenium: every image decodes, every table renders, nothing is broken."""

from tests.helpers import browser

CHECK = """
const imgs = Array.from(document.images);
return {images: imgs.length,
        decoded: imgs.filter(i => i.complete && i.naturalWidth > 0).length,
        tables: document.querySelectorAll('table').length,
        strong_choice: Array.from(document.querySelectorAll('strong'))
                            .filter(b => b.textContent === '[choice]').length,
        h2: Array.from(document.querySelectorAll('h2')).map(h => h.textContent)};
"""


def test_the_real_report_renders(e2e, tmp_path):
    out, _ = e2e
    page = out / "report" / "index.html"
    driver = browser(tmp_path)
    try:
        driver.get(page.as_uri())
        state = driver.execute_script(CHECK)
        driver.save_screenshot(str(tmp_path / "report.png"))
    finally:
        driver.quit()
    n_png = len(list((out / "report").glob("fig*.png")))
    assert state["images"] == n_png > 10
    assert state["decoded"] == state["images"], state  # every embedded figure decodes
    assert state["tables"] >= 8 and state["strong_choice"] > 5
    assert state["h2"][0] == "Summary" and state["h2"][-1].startswith("Appendix A")
    assert (tmp_path / "report.png").stat().st_size > 10_000
