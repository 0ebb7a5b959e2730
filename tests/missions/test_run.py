"""`swathwing plan` end to end on bench fields: the DESIGN.md rules, checked on the files."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from pymavlink import mavwp
from shapely.geometry import Point

from geo.read import load
from missions.aircraft.vehicle import MissionSettings
from missions.build.check import check_missions, violations
from missions.errors import MissionError
from missions.files.mission import read_plan_items
from missions.item import DO_LAND_START, NAV_LAND, NAV_TAKEOFF, NAV_WAYPOINT
from missions.job import plan_job, write_outputs
from planner.coverage import union_cells
from planner.plan import PlanOptions

DATA = Path(__file__).resolve().parents[1] / "data"
FIELDS = ["farm-150ha-u-two-holes", "thesis-comb-holes", "thesis-spiral", "vm25-03"]


def _plan(name: str, tmp_path: Path, **mission) -> tuple[dict, Path, object]:
    job = load([DATA / f"{name}.geojson"])
    props = job.field_properties[0]
    settings = MissionSettings(trigger_distance_m=20.0, **mission)
    options = PlanOptions(
        props["lane_spacing_m"],
        props["turn_radius_m"],
        min_lane_length=settings.max_switch_distance,
    )
    plan = plan_job(job, options, settings)
    out = tmp_path / name
    return write_outputs(plan, out), out, plan


@pytest.mark.parametrize("name", FIELDS)
def test_every_bench_mission_passes_the_rules(tmp_path, mission_raw, name):
    info, out, plan = _plan(name, tmp_path)
    job = plan.job
    plans = sorted(out.glob("*.plan"))
    assert [p.name for p in plans] == [s["plan"] for v in info["vehicles"] for s in v["sorties"]]
    missions = [read_plan_items(p)[0] for p in plans]
    report = check_missions(
        missions,
        job.frame,
        job.fields,
        plan.options.spacing,
        plan.options.turn_radius,
        nofly=job.nofly,
        switch=plan.settings.switch_distance,
    )
    assert violations(report) == []
    assert report["coverage_fraction"] >= 0.995
    for items in missions:
        cmds = [it.command for it in items]
        assert cmds.count(NAV_TAKEOFF) == 1 and cmds[0] == NAV_TAKEOFF
        assert cmds[-1] == NAV_LAND and DO_LAND_START in cmds
        assert len(items) <= 500
    # third-party readers take every file we wrote
    for p, items in zip(plans, missions, strict=True):
        imported = mission_raw.import_qgroundcontrol_mission(str(p))
        assert len(imported.mission_items) == len(items)
        wp = mavwp.MAVWPLoader()
        assert wp.load(str(p.with_suffix(".waypoints"))) == len(items) + 1  # + home
    summary = json.loads((out / "summary.json").read_text())
    assert summary == info
    for key in ("strategy", "lane_spacing_m", "turn_radius_m", "altitude_m", "cells"):
        assert key in summary
    (v,) = summary["vehicles"]
    assert v["transects"] == len(plan.vehicles[0].route.transects)
    assert v["items"] == sum(len(m) for m in missions)


def test_no_fly_zone_is_never_entered(tmp_path):
    info, _, plan = _plan("farm-150ha-u-two-holes", tmp_path)
    assert plan.job.nofly and info["nofly_m"] == 0.0 and plan.check["nofly_m"] == 0.0


def test_small_item_budget_splits_into_sorties(tmp_path):
    info, out, plan = _plan("thesis-spiral", tmp_path, max_items=120)
    (v,) = info["vehicles"]
    assert len(v["sorties"]) >= 3
    assert all(s["items"] <= 120 for s in v["sorties"])
    assert (out / "vehicle-1-sortie-1.plan").exists() and not (out / "vehicle-1.plan").exists()
    assert violations(plan.check) == []
    assert sum(m["transects"] for m in plan.check["missions"]) == v["transects"]


def test_same_input_same_files(tmp_path):
    _, a, _ = _plan("thesis-comb-holes", tmp_path / "a")
    _, b, _ = _plan("thesis-comb-holes", tmp_path / "b")
    for f in ("vehicle-1.plan", "vehicle-1.waypoints", "plan.geojson", "plan.kml"):
        assert (a / f).read_bytes() == (b / f).read_bytes(), f


@pytest.mark.parametrize(
    "path",
    [
        DATA / "farm-150ha-u-two-holes.geojson",
        DATA.parents[1] / "examples" / "riverina-team.geojson",
    ],
)
def test_team_missions_split_the_field_and_pass_the_rules(tmp_path, mission_raw, path):
    job = load([path])
    props = job.field_properties[0]
    settings = MissionSettings(trigger_distance_m=30.0)
    options = PlanOptions(
        props["lane_spacing_m"],
        props["turn_radius_m"],
        min_lane_length=settings.max_switch_distance,
    )
    plan = plan_job(job, options, settings, vehicles=3)
    info = write_outputs(plan, tmp_path / "team", preview=False)
    assert [v["id"] for v in info["vehicles"]] == [1, 2, 3]
    assert violations(plan.check) == []  # includes no imaging over any hole of the field
    assert plan.check["coverage_fraction"] >= 0.995
    for key in ("max_chi", "range_chi", "makespan_m", "balance", "initial"):
        assert key in info
    assert all("chi" in v for v in info["vehicles"])
    # the three launch points of the file, one per vehicle
    assert len({v.launch[:2] for v in plan.vehicles}) == 3
    for k in (1, 2, 3):
        p = tmp_path / "team" / f"vehicle-{k}.plan"
        assert len(mission_raw.import_qgroundcontrol_mission(str(p)).mission_items) > 0


def test_a_team_stacked_by_altitude_flies_each_vehicle_at_its_own(tmp_path):
    job = load([DATA / "farm-60ha-convex.geojson"])
    props = job.field_properties[0]
    settings = MissionSettings(trigger_distance_m=30.0, transit_altitude_m=100.0)
    options = PlanOptions(
        props["lane_spacing_m"],
        props["turn_radius_m"],
        min_lane_length=settings.max_switch_distance,
    )
    plan = plan_job(job, options, settings, vehicles=3, altitude_step_m=20.0)
    info = write_outputs(plan, tmp_path / "stacked", preview=False)
    assert violations(plan.check) == [] and plan.check["coverage_fraction"] >= 0.995
    assert [v["altitude_m"] for v in info["vehicles"]] == [120.0, 140.0, 160.0]
    assert info["altitude_step_m"] == 20.0
    for k, v in enumerate(plan.vehicles):
        items = [it for sortie in v.sorties for it in sortie]
        takeoff = next(it for it in items if it.command == NAV_TAKEOFF)
        assert takeoff.alt == pytest.approx(120.0 + 20.0 * k)  # clearance: the survey altitude
        heights = {round(it.alt, 6) for it in items if it.command == NAV_WAYPOINT}
        # survey and transit waypoints raised alike; the landing pattern's stay as they are
        assert {120.0 + 20.0 * k, 100.0 + 20.0 * k} <= heights
    # lanes laid out for the lowest vehicle: the same spacing for all
    assert info["lane_spacing_m"] == props["lane_spacing_m"]
    assert MissionSettings().raised(0.0) == MissionSettings()
    with pytest.raises(ValueError, match="altitude raise"):
        MissionSettings().raised(-1.0)


def test_drawn_team_cells_are_flown_by_the_vehicles_they_name(tmp_path):
    # The example's three paddocks, west to east, given to vehicles 3, 2, 1 and flown as drawn.
    examples = DATA.parents[1] / "examples"
    doc = json.loads((examples / "riverina-cells.geojson").read_text())
    for f in doc["features"]:
        f["properties"]["vehicle"] = 4 - f["properties"]["vehicle"]
    cells = tmp_path / "cells.geojson"
    cells.write_text(json.dumps(doc))
    job = load([examples / "riverina-team.geojson", cells])
    assert job.cell_vehicles == (3, 2, 1)
    props = job.field_properties[0]
    settings = MissionSettings(trigger_distance_m=30.0)
    options = PlanOptions(
        props["lane_spacing_m"],
        props["turn_radius_m"],
        min_lane_length=settings.max_switch_distance,
    )
    plan = plan_job(job, options, settings, vehicles=3, reopt=False)
    info = write_outputs(plan, tmp_path / "drawn", preview=False)
    assert violations(plan.check) == [] and plan.check["coverage_fraction"] >= 0.995
    assert info["initial_split"] == "3 cells drawn in the field file, each for the vehicle it names"
    for v in (1, 2, 3):
        drawn = job.cells[job.cell_vehicles.index(v)]
        flown = plan.cover.cells[v - 1]
        assert flown.symmetric_difference(drawn).area < 1e-4 * drawn.area
        # and vehicle v's transects lie in its own paddock
        for t in plan.vehicles[v - 1].route.transects:
            mid = ((t.entry[0] + t.exit[0]) / 2, (t.entry[1] + t.exit[1]) / 2)
            assert drawn.buffer(1.0).contains(Point(mid))
    with pytest.raises(MissionError, match="draws 3 team cells for 2 vehicles"):
        plan_job(job, options, settings, vehicles=2)


def test_a_team_over_several_fields_flies_them_all(tmp_path):
    # Three paddocks apart (farm-60 twice and at half size), three vehicles from one point.
    doc = json.loads((DATA / "farm-60ha-convex.geojson").read_text())
    field = next(f for f in doc["features"] if f["geometry"]["type"] == "Polygon")
    ring = field["geometry"]["coordinates"][0]
    lon0, lat0 = min(p[0] for p in ring), min(p[1] for p in ring)

    def paddock(dlon, dlat, scale):
        moved = [
            [lon0 + (x - lon0) * scale + dlon, lat0 + (y - lat0) * scale + dlat] for x, y in ring
        ]
        return {**field, "geometry": {"type": "Polygon", "coordinates": [moved]}}

    doc["features"] = [
        paddock(0.0, 0.0, 1.0),
        paddock(0.02, 0.0, 1.0),
        paddock(0.0, -0.012, 0.5),
        *(f for f in doc["features"] if f["geometry"]["type"] == "Point"),
    ]
    path = tmp_path / "paddocks.geojson"
    path.write_text(json.dumps(doc))
    job = load([path])
    settings = MissionSettings(trigger_distance_m=30.0)
    options = PlanOptions(50.0, 40.0, min_lane_length=settings.max_switch_distance)
    plan = plan_job(job, options, settings, vehicles=3)
    info = write_outputs(plan, tmp_path / "team", preview=False)
    assert violations(plan.check) == [] and plan.check["coverage_fraction"] >= 0.995
    assert [v["id"] for v in info["vehicles"]] == [1, 2, 3]
    assert all(v["transects"] > 0 for v in info["vehicles"])
    assert info["balance"] < 1.10
    assert info["split"]["makespan_m"] <= info["initial"]["makespan_m"] + 1e-6
    assert info["initial_split"].startswith("3 fields in ")
    # every piece is some vehicle's, and the pieces partition the fields
    assert set(plan.cell_vehicles) == {1, 2, 3}
    whole = union_cells(list(job.fields))
    assert union_cells(list(plan.cover.cells)).symmetric_difference(whole).area < 1e-4 * whole.area
    # the split written as drawn cells, one per vehicle over the fields, flies the same again
    again = plan_job(
        load([path, tmp_path / "team" / "cells.geojson"]),
        options,
        settings,
        vehicles=3,
        reopt=False,
    )
    assert [v.route.total_length for v in again.vehicles] == pytest.approx(
        [v.route.total_length for v in plan.vehicles], abs=1.0
    )
    # drawn cells across the fields: the two big paddocks for vehicle 2, the small one for 1
    cut = lat0 - 0.0005
    cells = [
        [
            [lon0 - 0.01, cut],
            [lon0 + 0.05, cut],
            [lon0 + 0.05, lat0 + 0.02],
            [lon0 - 0.01, lat0 + 0.02],
        ],
        [
            [lon0 - 0.01, lat0 - 0.03],
            [lon0 + 0.05, lat0 - 0.03],
            [lon0 + 0.05, cut],
            [lon0 - 0.01, cut],
        ],
    ]
    doc["features"] += [
        {
            "type": "Feature",
            "properties": {"role": "cell", "vehicle": 2 - k},
            "geometry": {"type": "Polygon", "coordinates": [ring + ring[:1]]},
        }
        for k, ring in enumerate(cells)
    ]
    path.write_text(json.dumps(doc))
    job = load([path])
    plan = plan_job(job, options, settings, vehicles=2)
    info = write_outputs(plan, tmp_path / "drawn", preview=False)
    assert violations(plan.check) == [] and plan.check["coverage_fraction"] >= 0.995
    assert info["initial_split"].endswith("each for the vehicle it names (flown as drawn)")
    big = union_cells(list(job.fields[:2]))
    mine = [
        union_cells(
            [c for c, v in zip(plan.cover.cells, plan.cell_vehicles, strict=True) if v == k]
        )
        for k in (1, 2)
    ]
    assert mine[1].symmetric_difference(big).area < 1e-4 * big.area
    assert mine[0].symmetric_difference(job.fields[2]).area < 1e-4 * job.fields[2].area
