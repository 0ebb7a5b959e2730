import json
import subprocess
import sys
from pathlib import Path

import pytest

from missions.aircraft.profile import load_profile
from missions.errors import MissionError

DATA = Path(__file__).resolve().parents[1] / "data"
EXE = Path(sys.executable).with_name("swathwing")


def test_bundled_profiles_have_vehicles_and_every_camera_preset():
    prof = load_profile()
    assert {"small-wing", "survey-wing", "long-range-wing"} <= set(prof.vehicles)
    assert "sony-rx1r-ii" in prof.cameras
    v = prof.vehicle("survey-wing")
    assert v.airspeed_ms > 0 and v.endurance_min > 0


def test_profile_file_adds_vehicles_and_cameras(tmp_path):
    p = tmp_path / "fleet.toml"
    p.write_text(
        "[vehicles.bob]\nairspeed_ms = 16\nmax_bank_deg = 25\nendurance_min = 70\n"
        "turn_radius_m = 60\n"
        "[cameras.MyCam]\nsensor_width_mm = 13.2\nsensor_height_mm = 8.8\n"
        "image_width_px = 5472\nimage_height_px = 3648\nfocal_length_mm = 8.8\n"
    )
    prof = load_profile(p)
    assert prof.vehicle("bob").turn_radius_m == 60.0
    assert prof.camera("mycam").gsd_cm(100.0) == pytest.approx(13.2 * 100 * 100 / (8.8 * 5472))
    assert "small-wing" in prof.vehicles  # bundled ones stay


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[vehicles.a]\nairspeed_ms = 16\n", "missing 'max_bank_deg'"),
        ("[vehicles.a]\nairspeed_ms = 'fast'\n", "'airspeed_ms' must be a number"),
        (
            "[vehicles.a]\nairspeed_ms = 16\nmax_bank_deg = 80\nendurance_min = 5\n",
            "max_bank_deg in (0, 60]",
        ),
        ("[vehicles.a]\nspeed = 1\n", "unknown key(s) speed"),
        ("[planes.a]\n", "unknown section(s) planes"),
        ("[vehicles.a\n", "not valid TOML"),
    ],
)
def test_bad_profiles_say_what_is_wrong(tmp_path, text, message):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(MissionError) as err:
        load_profile(p)
    assert message in str(err.value) and str(p) in str(err.value)


def test_unknown_names_list_the_known_ones():
    with pytest.raises(MissionError, match="known: small-wing"):
        load_profile().vehicle("concorde")


def run(*args):
    return subprocess.run([str(EXE), *map(str, args)], capture_output=True, text=True, timeout=120)


def test_cli_reports_where_each_value_came_from(tmp_path):
    out = tmp_path / "o"
    r = run(
        "plan",
        DATA / "farm-60ha-convex.geojson",
        "-o",
        out,
        "--vehicle",
        "survey-wing",
        "--camera",
        "sony-a6000-20mm",
        "--gsd",
        "3",
        "--turn-radius",
        "50",
        "--json",
    )
    assert r.returncode == 0, r.stderr
    used = json.loads(r.stdout)["settings"]
    assert used["turn_radius_m"] == {"value": 50.0, "source": "--turn-radius"}
    assert used["airspeed_ms"]["source"] == "vehicle 'survey-wing'"
    assert used["lane_spacing_m"]["source"].startswith("camera 'sony-a6000-20mm'")
    assert used["endurance_min"]["value"] == 90.0


def test_a_mission_longer_than_the_endurance_is_flown_in_sorties(tmp_path):
    out = tmp_path / "o"
    field = DATA / "farm-150ha-u-two-holes.geojson"
    r = run("plan", field, "-o", out, "--endurance", "10", "--json", "--no-preview")
    assert r.returncode == 0, r.stderr
    (v,) = json.loads(r.stdout)["vehicles"]
    assert len(v["sorties"]) >= 4
    assert all(s["flight_time_s"] <= 600.0 for s in v["sorties"])
    assert {s["plan"] for s in v["sorties"]} == {p.name for p in out.glob("*.plan")}
    # a transect that does not fit alone is refused, naming the vehicle; nothing is written
    bad = tmp_path / "bad"
    r = run("plan", field, "-o", bad, "--endurance", "1")
    assert r.returncode == 2 and r.stderr.count("\n") == 1
    assert "vehicle 1: the endurance (1.0 min) is too short: transect 0 alone" in r.stderr
    assert not bad.exists()
