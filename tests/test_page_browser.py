"""The published leaderboard page in a real browser (headless Chromium): it sorts, it
filters, it fits a 1280 px window. Skipped with the reason when no Chromium or Playwright
is installed (``apt-get install chromium``, ``pip install playwright``)."""

import json
import os
import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).parent.parent
#: The official board (a season's hidden evaluation: aggregates only), world 2's public
#: board and the paper world's board.
PAGES = {"official": ROOT / "leaderboard" / "index.html",
         "world2": ROOT / "leaderboard" / "world2" / "index.html",
         "paper-world": ROOT / "leaderboard" / "paper-world" / "index.html"}
#: The boards that publish every row (the hidden season's page publishes none).
ROW_PAGES = ("world2", "paper-world")


def _chromium() -> str | None:
    for name in (os.environ.get("ROADBENCH_CHROMIUM"), "chromium", "chromium-browser",
                 "google-chrome"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


@pytest.fixture(scope="module")
def browser():
    sync = pytest.importorskip("playwright.sync_api", reason="pip install playwright")
    exe = _chromium()
    if exe is None:
        pytest.skip("no chromium on PATH (Debian: apt-get install chromium)")
    with sync.sync_playwright() as p:
        b = p.chromium.launch(executable_path=exe, args=["--no-sandbox"])
        yield b
        b.close()


def _open(browser, path):
    pg = browser.new_page(viewport={"width": 1280, "height": 900})
    errors = []
    pg.on("pageerror", lambda e: errors.append(str(e)))
    pg.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    pg.goto(Path(path).resolve().as_uri())
    pg.errors = errors
    return pg


@pytest.fixture(scope="module", params=list(PAGES))
def page(browser, request):
    path = PAGES[request.param]
    if not path.exists():
        pytest.skip(f"{path} not published")
    pg = _open(browser, path)
    pg.board = request.param
    yield pg
    pg.close()


def _order(pg):
    return pg.eval_on_selector_all("#summary tbody tr", "rs => rs.map(r => r.dataset.estimator)")


def test_clicking_a_header_sorts_the_rows(page, tmp_path):
    before = _order(page)
    col = page.eval_on_selector_all("#summary thead th", "hs => hs.map(h => h.textContent)")
    j = next(i for i, h in enumerate(col) if h.startswith("median nRMSE"))
    values = page.eval_on_selector_all(
        "#summary tbody tr", f"rs => rs.map(r => parseFloat(r.cells[{j}].dataset.v))")
    expected = [n for _, n in sorted(zip(values, before, strict=True))]
    header = page.locator("#summary thead th").nth(j)
    header.click()
    after = _order(page)
    assert after == expected and after != before
    assert header.get_attribute("aria-sort") == "ascending"
    header.click()
    assert _order(page) == expected[::-1]
    shot = Path(os.environ.get("ROADBENCH_SCREENSHOT", tmp_path / "page.png"))
    page.screenshot(path=str(shot), full_page=False)
    assert shot.stat().st_size > 10_000
    assert page.errors == []


def test_no_horizontal_overflow_at_1280_px(page):
    width, client = page.evaluate(
        "[document.documentElement.scrollWidth, document.documentElement.clientWidth]")
    assert width <= client
    # and no table is cut off inside its container
    for tid, sw, cw in page.evaluate(
            "Array.from(document.querySelectorAll('table')).map("
            "t => [t.id, t.scrollWidth, t.parentElement.clientWidth])"):
        assert sw <= cw, (tid, sw, cw)


def test_filters_show_exactly_the_matching_rows(page):
    if page.board not in ROW_PAGES:
        pytest.skip("a hidden season's page publishes no rows (test_the_season_page_...)")
    data = json.loads(page.text_content("#rows-data"))
    j = data["columns"].index("estimator")
    name = data["rows"][0][j]
    page.select_option("select[name=estimator]", name)
    shown = page.eval_on_selector_all(
        "#rows tbody tr:not([hidden])", f"rs => rs.map(r => r.cells[{j}].textContent)")
    assert set(shown) == {name}
    assert len(shown) == sum(r[j] == name for r in data["rows"])
    assert page.text_content("#rows-count").startswith(f"{len(shown)} of ")
    page.select_option("select[name=estimator]", "")
    assert page.locator("#rows tbody tr:not([hidden])").count() == len(data["rows"])


def test_the_significance_verdicts_are_on_the_page(page):
    """The paper world's standard results' two statements of issue 17, as the browser
    shows them."""
    if page.board != "paper-world":
        pytest.skip("the verdicts are the paper world's (standard-v1) results")
    def verdict(a, b):
        for pair in (f"{a}|{b}", f"{b}|{a}"):
            loc = page.locator(f'#pairs tr[data-pair="{pair}"]')
            if loc.count():
                return loc.locator("td.verdict").text_content(), loc.locator(
                    "td.p-holm").text_content()
        raise AssertionError(f"no row for {a} vs {b}")

    v, p = verdict("mve-cuckoo", "mve-pso")
    assert v == "not significant" and float(p) >= 0.05
    v, p = verdict("mve-cuckoo-w", "mve-cuckoo")
    assert v == "mve-cuckoo-w better" and float(p) < 0.05


def _saved_page(tmp_path):
    """A page of a run directory with one saved estimate: ``(path, embedded estimate)``;
    checks that the embedded samples are the saved ones, every ``step``-th."""
    import types

    import numpy as np

    from roadbench.bench.reporting.leaderboard import load_results, render
    from roadbench.bench.running.estimator import Estimate
    from roadbench.bench.running.rows import _save_estimate, estimate_path
    from roadbench.bench.running.store import ResultsStore

    store = ResultsStore(tmp_path)
    x = np.linspace(10.0, 20.0, 1000)
    prof = np.c_[1e-3 * np.sin(x), 1e-3 * np.cos(x)]
    for name, v in (("mine", 0.05), ("other", 0.06)):
        for scn in ("A-v15-n10-u8-s0", "A-v15-n10-u8-s1"):
            store.append({"estimator": name, "version": "1", "scenario": scn, "status": "ok",
                          "nrmse": v, "rmse_m": v / 100, "wall_s": 1.0, "error": ""})
    task = types.SimpleNamespace(x=x, scenario_id="A-v15-n10-u8-s0")
    _save_estimate(estimate_path(tmp_path, "mine", "A-v15-n10-u8-s0"), task,
                   Estimate(profile=prof, parameters={}), "1")
    html = render(load_results(tmp_path), "html", run_dir=tmp_path)
    blob = html.split('id="estimates-data">')[1].split("</script>")[0]
    saved = json.loads(blob)["mine|A-v15-n10-u8-s0"]
    step = int(np.ceil(len(x) / 400))
    np.testing.assert_array_equal(saved["front"], prof[::step, 0])
    np.testing.assert_array_equal(saved["x"], x[::step])
    out = tmp_path / "index.html"
    out.write_text(html)
    return out, saved


def test_saved_estimates_are_embedded(tmp_path):
    _saved_page(tmp_path)


def test_a_row_with_a_saved_estimate_draws_its_profile(browser, tmp_path):
    """A run directory with saved estimates: a click on its row draws the front and rear
    profiles; a row without one says so."""
    out, saved = _saved_page(tmp_path)
    pg = _open(browser, out)
    pg.select_option("select[name=estimator]", "mine")
    pg.fill("#f-scenario", "-s0")
    rows = pg.locator("#rows tbody tr:not([hidden])")
    assert rows.count() == 1
    rows.first.click()
    assert pg.locator("#profile svg polyline").count() == 2
    pts = pg.locator("#profile svg polyline").first.get_attribute("points").split()
    assert len(pts) == len(saved["x"])
    pg.select_option("select[name=estimator]", "other")
    pg.locator("#rows tbody tr:not([hidden])").first.click()
    assert "No saved estimate" in pg.text_content("#profile")
    assert pg.errors == []
    pg.close()


def _at(browser, path, width):
    pg = browser.new_page(viewport={"width": width, "height": 844 if width < 640 else 900})
    errors = []
    pg.on("pageerror", lambda e: errors.append(str(e)))
    pg.goto(Path(path).resolve().as_uri())
    pg.errors = errors
    return pg


@pytest.mark.parametrize("width", [390, 1280])
@pytest.mark.parametrize("board", list(PAGES))
def test_the_page_never_scrolls_sideways_and_opens_with_the_summary(browser, board, width):
    """A phone (390 px) and a desktop (1280 px): the page is no wider than the window
    (wide tables scroll in their own box), the summary table is the first table and its
    ranks and estimators are in view, and the notes are collapsed."""
    if not PAGES[board].exists():
        pytest.skip(f"{PAGES[board]} not published")
    pg = _at(browser, PAGES[board], width)
    sw, iw = pg.evaluate("[document.scrollingElement.scrollWidth, innerWidth]")
    assert sw <= iw, (sw, iw)
    first = pg.evaluate("document.querySelector('table').id")
    assert first == "summary"
    # every table wider than the window is inside a box that scrolls by itself
    for tid, box in pg.evaluate(
            "Array.from(document.querySelectorAll('table')).filter(t => t.scrollWidth > "
            "innerWidth).map(t => [t.id, getComputedStyle(t.parentElement).overflowX])"):
        assert box == "auto", tid
    # rank, estimator and score of the summary's first row are inside the window
    right = pg.evaluate("Array.from(document.querySelectorAll('#summary tbody tr')[0].cells)"
                        ".slice(0, 3).map(c => c.getBoundingClientRect().right)")
    visible = pg.evaluate("Array.from(document.querySelectorAll('#summary thead th'))"
                          ".filter(h => h.offsetWidth > 0).map(h => h.textContent)")
    assert max(right) <= iw
    assert visible[0].startswith("rank") and visible[1].startswith("estimator"), visible
    assert any(v.startswith("score") for v in visible[2:4]), visible
    # notes: collapsed, not banners above the table
    assert pg.evaluate("Array.from(document.querySelectorAll('details')).every(d => !d.open)")
    top = pg.evaluate("document.querySelector('#summary').getBoundingClientRect().top")
    notes = pg.evaluate("Array.from(document.querySelectorAll('.note')).map("
                        "n => n.getBoundingClientRect().top)")
    assert all(t > top for t in notes)
    assert pg.errors == []
    pg.close()


def _visible_rows(pg, j):
    return pg.eval_on_selector_all("#rows tbody tr:not([hidden])",
                                   f"rs => rs.map(r => r.cells[{j}].textContent)")


@pytest.mark.parametrize("width", [390, 1280])
def test_filters_by_vehicle_and_sensor_grade_change_the_table(browser, width):
    """World 2's board (four vehicles, three sensor grades): a vehicle, then a sensor
    grade, leave exactly the rows of the embedded data with those values."""
    path = PAGES["world2"]
    if not path.exists():
        pytest.skip(f"{path} not published")
    pg = _at(browser, path, width)
    data = json.loads(pg.text_content("#rows-data"))
    cols, rows = data["columns"], data["rows"]
    jv, js = cols.index("vehicle"), cols.index("sensor")
    total = pg.locator("#rows tbody tr:not([hidden])").count()
    assert total == len(rows)
    vehicles = sorted({r[jv] for r in rows})
    grades = sorted({r[js] for r in rows})
    assert len(vehicles) >= 2 and len(grades) >= 2
    for v in vehicles:
        pg.select_option("select[name=vehicle]", v)
        shown = _visible_rows(pg, jv)
        assert set(shown) == {v} and len(shown) == sum(r[jv] == v for r in rows) < total
    pg.select_option("select[name=sensor]", grades[-1])
    want = sum(r[jv] == vehicles[-1] and r[js] == grades[-1] for r in rows)
    assert len(_visible_rows(pg, js)) == want > 0
    assert pg.text_content("#rows-count").startswith(f"{want} of {total}")
    pg.select_option("select[name=vehicle]", "")
    assert set(_visible_rows(pg, js)) == {grades[-1]}
    pg.select_option("select[name=sensor]", "")
    assert pg.locator("#rows tbody tr:not([hidden])").count() == total
    assert pg.errors == []
    pg.close()


def test_the_breakdown_by_vehicle_is_the_median_of_the_rows(browser):
    """Each cell of the page's by-vehicle table is the median nRMSE of the embedded rows
    of that estimator and vehicle (pandas, independently of the page's code), for every
    axis of the suite that varies."""
    import numpy as np
    import pandas as pd

    path = PAGES["world2"]
    if not path.exists():
        pytest.skip(f"{path} not published")
    pg = _at(browser, path, 1280)
    data = json.loads(pg.text_content("#rows-data"))
    df = pd.DataFrame(data["rows"], columns=data["columns"])
    ok = df[df["status"] == "ok"]
    for axis in ("vehicle", "sensor", "road_class", "speed", "noise_pct"):
        assert pg.locator(f"#by-{axis}").count() == 1, axis
        heads = pg.eval_on_selector_all(f"#by-{axis} thead th", "hs => hs.map(h => "
                                        "h.childNodes[0].textContent)")[1:]
        for tr in pg.eval_on_selector_all(f"#by-{axis} tbody tr", "rs => rs.map(r => "
                                          "[r.dataset.estimator, Array.from(r.cells).slice(1)"
                                          ".map(c => parseFloat(c.dataset.v))])"):
            name, cells = tr
            for head, v in zip(heads, cells, strict=True):
                sel = ok[(ok["estimator"] == name)
                         & (ok[axis].astype(str).str.replace(r"\.0$", "", regex=True)
                            == head)]
                assert np.isclose(v, sel["nrmse"].median(), rtol=1e-12), (axis, name, head)
    pg.close()


def test_the_season_page_publishes_no_scenario_and_sorts_its_aggregates(browser):
    """The official (hidden) board: no row data, no scenario id of its suite anywhere in
    the page, every figure of the summary at 3 significant digits; its summary sorts."""
    from roadbench.scenarios import OFFICIAL_SUITE, suite_ids

    path = PAGES["official"]
    if not path.exists():
        pytest.skip(f"{path} not published")
    text = path.read_text()
    assert 'id="rows-data"' not in text and "Hidden evaluation, season" in text
    assert not [s for s in suite_ids(OFFICIAL_SUITE) if s in text]
    pg = _open(browser, path)
    col = pg.eval_on_selector_all("#summary thead th", "hs => hs.map(h => h.textContent)")
    j = next(i for i, h in enumerate(col) if h.startswith("median nRMSE"))
    cells = pg.eval_on_selector_all("#summary tbody tr", f"rs => rs.map(r => r.cells[{j}]"
                                    ".dataset.v)")
    assert cells and all(float(c) == float(f"{float(c):.3g}") for c in cells if c)
    pg.locator("#summary thead th").nth(j).click()
    values = [float(c) for c in pg.eval_on_selector_all(
        "#summary tbody tr", f"rs => rs.map(r => r.cells[{j}].dataset.v)") if c]
    assert values == sorted(values) and len(values) >= 3
    assert pg.errors == []
    pg.close()
