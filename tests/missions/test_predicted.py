"""The plan's predicted as-flown figure (`predicted_imaged_fraction`): photo strips lengthened by
half a trigger distance, narrowed by PX4's tracking error on each side."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from shapely.geometry import LineString, box

from missions import rules
from missions.build.check import photo_strip, predicted_imaged
from missions.cli.main import main as swathwing


def test_a_photo_strip_reaches_half_a_trigger_distance_past_both_ends() -> None:
    strip = photo_strip(LineString([(0, 0), (100, 0)]), 50.0, 30.0, tracking=0.5)
    x0, y0, x1, y1 = strip.bounds
    assert (x0, x1) == pytest.approx((-15.0, 115.0))
    assert (y0, y1) == pytest.approx((-24.5, 24.5))
    assert strip.area == pytest.approx(130.0 * 49.0)


def test_a_bent_stretch_is_lengthened_along_its_end_directions() -> None:
    strip = photo_strip(LineString([(0, 0), (100, 0), (100, 100)]), 20.0, 20.0, tracking=0.0)
    assert strip.bounds == pytest.approx((-10.0, -10.0, 110.0, 110.0))


def test_a_degenerate_stretch_images_nothing() -> None:
    assert photo_strip(LineString([(5, 5), (5, 5)]), 50.0, 30.0).is_empty


def test_adjacent_strips_that_touch_leave_a_seam_twice_the_tracking_error() -> None:
    # two lanes one spacing apart over a 100 x 100 square: one seam 100 m long, and the two
    # outer edges, each losing `tracking`
    d, e = 50.0, rules.TRACKING_ERROR_M
    lanes = [LineString([(0, 25), (100, 25)]), LineString([(0, 75), (100, 75)])]
    strips = [photo_strip(ln, d, 40.0, e) for ln in lanes]
    got = predicted_imaged(strips, box(0, 0, 100, 100))
    assert got == pytest.approx(1.0 - 4 * e * 100.0 / 100.0**2)
    assert predicted_imaged([], box(0, 0, 1, 1)) == 0.0
    assert predicted_imaged(strips, box(0, 0, 0, 0)) == 1.0


def test_plan_reports_the_prediction_below_the_geometry(tmp_path, capsys) -> None:  # noqa: ANN001
    field = Path(__file__).resolve().parents[1] / "data" / "flight-small" / "field.geojson"
    out = tmp_path / "out"
    args = [str(field), "-o", str(out), "--no-preview", "--spacing", "50", "--turn-radius", "45"]
    assert swathwing(["plan", *args]) == 0
    info = json.loads((out / "summary.json").read_text())
    # the test field flown in SITL: 99.62-99.91 % over five flights (README)
    assert info["coverage_fraction"] == 1.0
    assert info["predicted_imaged_fraction"] == pytest.approx(0.99784, abs=1e-5)
    assert "(99.78 % predicted as flown)" in capsys.readouterr().out
