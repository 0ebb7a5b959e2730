"""A plan made for 8 m/s of wind, flown in it by PX4 v1.16 SITL (about 1.5 min of wall time).

The SIH airplane's full-throttle level speed is 13.7 m/s, so the plan asks 13 m/s (PX4's 15 m/s
trim is never reached there). Skipped without a PX4 SITL build; instance 25 only.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from flight_helpers import DATA, FIRST_INSTANCE

from missions.cli.main import main as swathwing
from missions.flight import simulate


def test_a_plan_for_the_wind_is_flown_on_time_with_its_photos_at_the_transect_ends(
    px4: Path, tmp_path: Path
) -> None:
    out = tmp_path / "windy"
    args = ["plan", str(DATA / "field.geojson"), "-o", str(out), "--no-preview"]
    assert swathwing([*args, "--spacing", "50", "--airspeed", "13", "--wind", "8/270"]) == 0
    report = simulate(
        out, px4=px4, wind=(8.0, 270.0), speed_factor=12, first_instance=FIRST_INSTANCE + 5
    )
    (v,) = report["vehicles"]
    assert v["armed"] and v["landed"], v["error"]
    # planned for the wind: flown within 5 % of the plan (today's calm-air plan: +41 %)
    assert v["flight_time_s"] == pytest.approx(v["planned_flight_time_s"], rel=0.05)
    # the camera switched by the ground speed: first and last photos within 2 m of every
    # transect's ends, up and down the wind (calm-air placement: 12.9 m late, 23.1 m early)
    assert report["first_photo_max_m"] <= 2.0
    assert report["last_photo_max_m"] <= 2.0
    assert report["imaged_fraction_tolerant"] >= 0.995
