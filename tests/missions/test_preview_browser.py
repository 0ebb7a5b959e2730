"""preview.html in a real headless Chromium: no script errors, every layer shown and toggled, pan/zoom.

Needs selenium (the `test` extra), and Debian's chromium and chromium-driver (/usr/bin/chromium,
/usr/bin/chromedriver; `.ci/run` installs them); skips, saying what is missing, without them.
The browser runs offline: the page must fetch nothing, and the flags below keep Chromium itself
from calling home.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterator
from pathlib import Path

import pytest

from geo.read import load
from missions.aircraft.vehicle import MissionSettings
from missions.job import plan_job, write_outputs
from missions.preview import render_html
from planner.plan import PlanOptions

webdriver = pytest.importorskip(
    "selenium.webdriver", reason="selenium is not installed (pip install -e '.[test]')"
)

DATA = Path(__file__).resolve().parents[1] / "data"
FIELD = "farm-150ha-u-two-holes"  # two holes, a no-fly zone, launch points
# Every layer a team plan with holes and a no-fly zone draws, in the page's order.
LAYERS = (
    "field",
    "cells",
    "swath",
    "gaps",
    "holes",
    "nofly",
    "lanes",
    "paths",
    "imaging",
    "launches",
)
CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--window-size=1400,900",
)


def _find(env: str, *names: str) -> str | None:
    """The program named by $env, else the first of `names` on PATH."""
    if os.environ.get(env):
        return shutil.which(os.environ[env])
    for name in names:
        found = shutil.which(name)
        if found:
            return found
    return None


@pytest.fixture(scope="module")
def page(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """preview.html of a two-vehicle plan of a field with holes and a no-fly zone."""
    job = load([DATA / f"{FIELD}.geojson"])
    props = job.field_properties[0]
    settings = MissionSettings(trigger_distance_m=30.0)
    options = PlanOptions(
        props["lane_spacing_m"],
        props["turn_radius_m"],
        min_lane_length=settings.max_switch_distance,
    )
    out = tmp_path_factory.mktemp("browser") / "team"
    write_outputs(plan_job(job, options, settings, vehicles=2), out, preview=False)
    return render_html(out)


@pytest.fixture(scope="module")
def browser(tmp_path_factory: pytest.TempPathFactory) -> Iterator[object]:
    """A headless Chromium driven by chromedriver, with a fresh profile and its console log."""
    chromium = _find("CHROMIUM", "chromium", "chromium-browser", "google-chrome")
    driver_path = _find("CHROMEDRIVER", "chromedriver")
    if chromium is None:
        pytest.skip("no Chromium found (apt-get install chromium, or set CHROMIUM)")
    if driver_path is None:
        pytest.skip("no chromedriver found (apt-get install chromium-driver, or set CHROMEDRIVER)")
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = chromium
    for flag in CHROMIUM_FLAGS:
        options.add_argument(flag)
    options.add_argument(f"--user-data-dir={tmp_path_factory.mktemp('chromium-profile')}")
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    # An explicit driver path: Selenium Manager (which would go online) is never asked.
    driver = webdriver.Chrome(service=Service(executable_path=driver_path), options=options)
    try:
        yield driver
    finally:
        driver.quit()


def _severe(driver: object) -> list[dict]:
    return [e for e in driver.get_log("browser") if e["level"] == "SEVERE"]


def _shown(driver: object, el: object) -> bool:
    # Selenium's own test, and the computed style up the tree: a hidden <g> hides its children.
    visible = driver.execute_script(
        "for (var e = arguments[0]; e && e.nodeType === 1; e = e.parentNode) {"
        "  var s = getComputedStyle(e);"
        "  if (s.display === 'none' || s.visibility === 'hidden') { return false; }"
        "} return true;",
        el,
    )
    return bool(visible) and el.is_displayed()


def _view_box(driver: object) -> list[float]:
    return driver.execute_script(
        "var v = document.getElementById('map').viewBox.baseVal;"
        "return [v.x, v.y, v.width, v.height];"
    )


@pytest.fixture()
def opened(browser: object, page: Path) -> object:
    """The page freshly loaded, its console log emptied of earlier pages."""
    browser.get(page.as_uri())
    return browser


def test_page_loads_without_console_errors(opened: object) -> None:
    from selenium.webdriver.common.by import By

    assert opened.find_element(By.ID, "map").tag_name == "svg"
    assert _severe(opened) == []
    # the page's script ran to its end: the scale bar has a length
    assert opened.find_element(By.ID, "scaletext").text.endswith(("m", "km"))


def test_every_layer_is_shown_and_toggles(opened: object) -> None:
    from selenium.webdriver.common.by import By

    boxes = {
        b.get_attribute("data-layer"): b
        for b in opened.find_elements(By.CSS_SELECTOR, "input[data-layer]")
    }
    assert tuple(boxes) == LAYERS
    for layer, box in boxes.items():
        groups = opened.find_elements(By.CSS_SELECTOR, f"g.layer-{layer}")
        assert groups, f"no <g> for layer {layer}"
        assert all(g.find_elements(By.XPATH, "./*") for g in groups), f"{layer}: an empty group"
        assert all(_shown(opened, g) for g in groups), f"{layer}: not shown on load"
        assert box.is_selected()
        box.click()
        assert not box.is_selected()
        assert not any(_shown(opened, g) for g in groups), f"{layer}: still shown when off"
        box.click()
        assert box.is_selected()
        assert all(_shown(opened, g) for g in groups), f"{layer}: not shown again when on"
    assert _severe(opened) == []


def test_pan_and_zoom_do_not_throw(opened: object) -> None:
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.actions.wheel_input import ScrollOrigin
    from selenium.webdriver.common.by import By

    svg = opened.find_element(By.ID, "map")
    home = _view_box(opened)
    bar = opened.find_element(By.ID, "scalebar")
    scale = (bar.value_of_css_property("width"), opened.find_element(By.ID, "scaletext").text)

    ActionChains(opened).scroll_from_origin(ScrollOrigin.from_element(svg), 0, -300).perform()
    zoomed = _view_box(opened)
    assert zoomed[2] < home[2] and zoomed[3] < home[3]  # wheel up: closer
    now = (bar.value_of_css_property("width"), opened.find_element(By.ID, "scaletext").text)
    assert now != scale  # the scale bar follows the zoom

    ActionChains(opened).move_to_element(svg).click_and_hold().move_by_offset(
        120, 80
    ).release().perform()
    panned = _view_box(opened)
    assert panned[2:] == zoomed[2:]  # a drag moves the view, same zoom
    assert panned[0] < zoomed[0] and panned[1] < zoomed[1]  # the map follows the pointer

    ActionChains(opened).double_click(svg).perform()
    assert _view_box(opened) == pytest.approx(home)  # double-click: the whole plan again
    assert _severe(opened) == []
