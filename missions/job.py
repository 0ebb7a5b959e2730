"""`swathwing plan` end to end: a local job -> routes -> missions -> files and a summary."""

from __future__ import annotations

import json
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from shapely.ops import unary_union

from geo.job import LocalJob
from missions.aircraft.vehicle import MissionSettings
from missions.build.check import check_missions, photo_count
from missions.build.geometry import imaging_spans, mission_polyline, span_polyline
from missions.build.mission import build_sorties, landing_pattern, takeoff_pose
from missions.build.timing import flight_time
from missions.errors import MissionError
from missions.files.atomic import OutputDir
from missions.files.drawing import plan_geojson, plan_kml
from missions.files.mission import write_plan, write_waypoints
from missions.item import NAV_LAND, MissionItem
from missions.terrain import Profile, Terrain
from missions.terrain.imaging import terrain_profile, terrain_summary
from planner.coverage import union_cells
from planner.path import Pose
from planner.plan import Coverage, PlanOptions, plan_coverage
from planner.progress import report
from planner.route import Route
from planner.team import cell_options, plan_team
from planner.team.fields import plan_team_fields
from planner.wind import crab_angle


@dataclass(frozen=True)
class VehiclePlan:
    """One vehicle's route and the missions (sorties) that fly it."""

    id: int
    launch: Pose
    launch_source: str
    route: Route
    sorties: tuple[tuple[MissionItem, ...], ...]
    altitude_m: float  # survey altitude (a team's vehicles may be stacked)
    profiles: tuple[Profile, ...] = ()  # with terrain: each sortie's altitude profile

    def files(self, suffix: str) -> list[str]:
        """File names of this vehicle's missions with this suffix."""
        if len(self.sorties) == 1:
            return [f"vehicle-{self.id}{suffix}"]
        return [f"vehicle-{self.id}-sortie-{j + 1}{suffix}" for j in range(len(self.sorties))]


@dataclass(frozen=True)
class JobPlan:
    """Everything `swathwing plan` produces for a job."""

    job: LocalJob
    options: PlanOptions
    settings: MissionSettings
    cover: Coverage
    vehicles: tuple[VehiclePlan, ...]
    check: dict
    runtime_s: float
    cell_vehicles: tuple[int, ...]  # the vehicle that flies each cell
    team: dict  # chi per vehicle, the split's figures and the initial split's (teams only)


def resolve_launches(
    job: LocalJob, given: Sequence[tuple[float, float, float | None]], n: int
) -> list[tuple[Pose, str]]:
    """Launch poses (local) for n vehicles, and where each came from.

    `given` are (x, y, heading or None) from the command line; they win over the files' launch
    points. A missing heading points the takeoff at the field's centroid; a vehicle without a
    launch point of its own launches from the first one, or from the field's nearest corner.
    """
    field = unary_union(list(job.fields))
    c = field.centroid
    points = [(x, y, h, "--launch") for x, y, h in given] or [
        (q.x, q.y, q.heading, f"field file ({q.id or 'launch'})") for q in job.launches
    ]
    if not points:
        minx, miny = field.bounds[:2]
        corner = min(
            (np.hypot(x - minx, y - miny), x, y) for x, y in field.convex_hull.exterior.coords
        )
        points = [(corner[1], corner[2], None, "none given: field's south-west corner")]
    out = []
    for k in range(n):
        x, y, h, src = (
            points[k] if k < len(points) else (*points[0][:3], points[0][3] + " (shared)")
        )
        if h is None:
            h = math.atan2(c.y - y, c.x - x) if (c.x, c.y) != (x, y) else 0.0
            src += ", heading towards the field"
        out.append(((float(x), float(y), float(h)), src))
    return out


def plan_job(
    job: LocalJob,
    options: PlanOptions,
    settings: MissionSettings,
    launches: Sequence[tuple[float, float, float | None]] = (),
    vehicles: int = 1,
    reopt: bool = True,
    altitude_step_m: float = 0.0,
    landings: Sequence[Pose] = (),
) -> JobPlan:
    """Plan the job: routes, missions and the project's own checks of them.

    A team (vehicles > 1) splits the field with planner.team, starting from the cells drawn in
    the field file (`job.cells`, one per vehicle, kept with their vehicles if the file names
    them) or from area-balanced strips; reopt=False keeps that initial split. Several fields
    are shared out in pieces (planner.team.fields; reopt=False: the first allotment).

    Vehicle k (from 1) flies `altitude_step_m` x (k - 1) above the settings' altitudes
    (`MissionSettings.raised`), so that no two cross at one altitude; lanes and photos stay
    those of the lowest (higher vehicles image wider, with more overlap).

    `landings` (local poses) replace the settings' landing point: one for every vehicle, or one
    per vehicle in order.

    Each vehicle's route is flown in sorties (`build_sorties`) within the settings' item limit
    and endurance; a transect that cannot be flown alone within them is refused (MissionError,
    naming the vehicle).
    """
    t0 = time.perf_counter()
    if job.cells and len(job.cells) != vehicles:
        raise MissionError(
            f"the field file draws {len(job.cells)} team cells for {vehicles} "
            f"vehicle{'s' if vehicles > 1 else ''}: one cell per vehicle "
            f"(--vehicles {len(job.cells)})"
        )
    if len(landings) not in (0, 1, vehicles):
        raise MissionError(
            f"{len(landings)} landing points for {vehicles} vehicle{'s' if vehicles > 1 else ''}: "
            "give one for all of them or one per vehicle"
        )
    resolved = resolve_launches(job, launches, vehicles)
    if settings.terrain is not None:
        # turns reach about 3 R beyond the lanes' lead-ins and run-outs
        reach = 3.0 * options.turn_radius + options.lead_in + settings.max_switch_distance + 50.0
        settings = replace(settings, terrain=_bind_terrain(settings.terrain, job, reach))
    stacked = [settings.raised(k * altitude_step_m) for k in range(vehicles)]
    if landings:
        stacked = [
            replace(s, landing=landings[min(k, len(landings) - 1)]) for k, s in enumerate(stacked)
        ]
    centroid = unary_union(list(job.fields)).centroid
    starts = [takeoff_pose(launch, s) for (launch, _), s in zip(resolved, stacked, strict=True)]
    ends = [
        landing_pattern(launch, s, came_from=(centroid.x, centroid.y)).entry
        if settings.end == "land"
        else None
        for (launch, _), s in zip(resolved, stacked, strict=True)
    ]
    team: dict = {}
    if vehicles == 1:
        cover, route = plan_coverage(job.fields, starts[0], options, nofly=job.nofly, end=ends[0])
        routes = [route]
        cell_vehicles = [1] * len(cover.cells)
    else:
        team_of = _fields_team if len(job.fields) > 1 else _field_team
        routes, cover, cell_vehicles, team = team_of(job, options, starts, ends, reopt)
        team["altitude_step_m"] = altitude_step_m
    plans = []
    for k, ((launch, source), route, s) in enumerate(zip(resolved, routes, stacked, strict=True)):
        report("missions", k, len(routes))
        profiles: list[Profile] = []
        try:
            sorties = build_sorties(
                route, job.frame, s, launch, nofly=list(job.nofly) or None, profiles=profiles
            )
        except MissionError as e:
            raise MissionError(f"vehicle {k + 1}: {e}") from None
        plans.append(
            VehiclePlan(k + 1, launch, source, route, tuple(sorties), s.altitude_m, tuple(profiles))
        )
    report("checks", 0, 1)
    check = check_missions(
        [s for v in plans for s in v.sorties],
        job.frame,
        job.fields,
        options.spacing,
        options.turn_radius,
        nofly=job.nofly,
        switch=settings.switch_distance,
        trigger=settings.trigger_distance_m,
        ground=None if settings.terrain is None else settings.terrain.ground,
        spacing_height=None
        if settings.terrain is None
        else settings.altitude_m - settings.terrain.tolerance_m,
    )
    plan = JobPlan(
        job,
        options,
        settings,
        cover,
        tuple(plans),
        check,
        time.perf_counter() - t0,
        tuple(cell_vehicles),
        team,
    )
    return plan


def _bind_terrain(terrain: Terrain, job: LocalJob, margin: float) -> Terrain:
    """The terrain bound to the job's frame, the DEM under the fields and `margin` metres
    around them (the turns) read at once, in a thread while the routes are planned; what lies
    further out (launch points, transits, landings) is read when first sampled."""
    bound = terrain.on(job.frame)
    assert bound.ground is not None
    minx, miny, maxx, maxy = unary_union([*job.fields, *job.nofly]).bounds
    gx, gy = np.meshgrid(
        np.linspace(minx - margin, maxx + margin, 9), np.linspace(miny - margin, maxy + margin, 9)
    )
    bound.ground.prefetch(gx.ravel(), gy.ravel(), background=True)
    return bound


def _field_team(
    job: LocalJob, options: PlanOptions, starts: list[Pose], ends: list, reopt: bool
) -> tuple[list[Route], Coverage, list[int], dict]:
    """One field split among the vehicles (planner.team): routes, cells, each cell's vehicle
    and the team's figures."""
    vehicles = len(starts)
    initial, split_source = _drawn(job), "area-balanced strips"
    if initial is not None:
        split_source = f"{len(job.cells)} cells drawn in the field file, " + (
            "each for the vehicle it names" if job.cell_vehicles else "assigned to vehicles"
        )
    pinned = bool(job.cell_vehicles)
    split = plan_team(
        job.fields[0],
        starts,
        options,
        nofly=job.nofly,
        ends=ends,
        reopt=reopt,
        initial=initial,
        pinned=pinned,
    )
    routes = list(split.routes)
    msa = sum(r.metrics.get("sum_min_altitude_m", 0.0) for r in routes)
    team = {
        "chi": list(split.chi),
        "final": {
            "max_chi": split.max_chi,
            "range_chi": split.range_chi,
            "makespan_m": split.makespan_m,
            "balance": split.balance,
            "range_m": split.range_m,
        },
        "initial": dict(split.initial),
        "initial_split": split_source,
    }
    return routes, Coverage(split.cells, (), msa), list(range(1, vehicles + 1)), team


def _drawn(job: LocalJob) -> list | None:
    """The drawn team cells (None: none), vehicle 1's first, then 2's, ... if the file says
    whose is whose."""
    if not job.cells:
        return None
    if not job.cell_vehicles:
        return list(job.cells)
    return [job.cells[job.cell_vehicles.index(v)] for v in range(1, len(job.cells) + 1)]


def _fields_team(
    job: LocalJob, options: PlanOptions, starts: list[Pose], ends: list, reopt: bool
) -> tuple[list[Route], Coverage, list[int], dict]:
    """Several fields shared out among the vehicles in pieces (planner.team.fields), as
    `_field_team`."""
    drawn, pinned = _drawn(job), bool(job.cell_vehicles)
    tp = plan_team_fields(
        job.fields,
        starts,
        options,
        nofly=job.nofly,
        ends=ends,
        reopt=reopt,
        drawn=drawn,
        pinned=pinned,
    )
    routes = list(tp.routes)
    msa = sum(r.metrics.get("sum_min_altitude_m", 0.0) for r in routes)
    cells = [c for mine in tp.pieces for c in mine]
    owners = [v + 1 for v, mine in enumerate(tp.pieces) for _ in mine]
    chis = list(tp.chi)
    team = {
        "chi": chis,
        "final": {
            "max_chi": max(chis),
            "range_chi": max(chis) - min(chis),
            "makespan_m": tp.makespan_m,
            "balance": tp.balance,
            "range_m": tp.range_m,
        },
        "initial": dict(tp.initial),
        "initial_split": (
            f"{len(job.fields)} fields in {len(cells)} pieces (whole, or area-balanced cells "
            "of the larger), allotted to the vehicles"
            if drawn is None
            else f"{len(drawn)} cells drawn in the field file over {len(job.fields)} fields, "
            + (
                "each for the vehicle it names (flown as drawn)"
                if job.cell_vehicles
                else "assigned to vehicles"
            )
        ),
    }
    return routes, Coverage(tuple(cells), (), msa), owners, team


def _landing(items: Sequence[MissionItem]) -> dict | None:
    """Where a mission lands (lat, lon of its NAV_LAND), or None for a return to launch."""
    land = [it for it in items if it.command == NAV_LAND]
    return {"lat": round(land[-1].lat, 7), "lon": round(land[-1].lon, 7)} if land else None


def summary(plan: JobPlan, used: dict | None = None) -> dict:
    """summary.json: the job's figures and one entry per vehicle."""
    settings, opts = plan.settings, plan.options
    # what the routes were planned with: a team's cells without bridges
    lane_rules = (cell_options(opts) if len(plan.vehicles) > 1 else opts).lane_rules
    vehicles = []
    for v, checked in zip(plan.vehicles, _per_vehicle(plan), strict=True):
        length = sum(m["path_length_m"] for m in checked)
        # flight time from the launch point (and back to it after an RTL): what the endurance
        # bounds per sortie
        times = [
            flight_time(s, plan.job.frame, v.launch, settings.airspeed_ms, settings.wind)
            for s in v.sorties
        ]
        imaging = sum(m["imaging_length_m"] for m in checked)
        files = v.files(".plan")
        vehicles.append(
            {
                "id": v.id,
                "plan": files[0],
                "sorties": [
                    {
                        "plan": f,
                        "items": m["items"],
                        "path_length_m": round(m["path_length_m"], 1),
                        "flight_time_s": round(t, 1),
                    }
                    for f, m, t in zip(files, checked, times, strict=True)
                ],
                "launch": {"source": v.launch_source},
                "landing": _landing(v.sorties[0]),
                "altitude_m": round(v.altitude_m, 2),
                "transects": len(v.route.transects),
                # lanes beside no-fly zones left out: no turn onto them clears the zone
                "unreachable_lanes": int(v.route.metrics.get("unreachable_lanes", 0)),
                "turns": max(0, len(v.route.transects) - 1),
                "path_length_m": round(length, 1),
                "imaging_length_m": round(imaging, 1),
                "flight_time_s": round(sum(times), 1),
                **_in_wind(plan, v),
                "photos": sum(
                    photo_count(s, plan.job.frame, settings.switch_distance) for s in v.sorties
                ),
                "items": sum(m["items"] for m in checked),
            }
        )
        if plan.team:
            vehicles[-1]["chi"] = round(plan.team["chi"][v.id - 1], 1)
    team = {}
    if plan.team:
        lengths = [v["path_length_m"] for v in vehicles]
        final = plan.team["final"]
        team = {
            "max_chi": round(final["max_chi"], 1),
            "range_chi": round(final["range_chi"], 1),
            "makespan_m": round(max(lengths), 1),
            "balance": round(max(lengths) / (sum(lengths) / len(lengths)), 4),
            # the split's own figures on the planner's routes (launch to landing entry), beside
            # the initial split's on the same measure: the re-optimisation's effect
            "split": {k: round(float(x), 4) for k, x in final.items()},
            "initial": {k: round(float(x), 4) for k, x in plan.team["initial"].items()},
            # where the initial split came from: area-balanced strips or the drawn cells
            "initial_split": plan.team["initial_split"],
            # vehicle k flies this much higher than vehicle k - 1 (0: all at one altitude)
            "altitude_step_m": round(plan.team["altitude_step_m"], 2),
        }
    out = {
        "field": ", ".join(plan.job.field_names),
        "strategy": opts.strategy,
        "lane_spacing_m": round(opts.spacing, 3),
        "turn_radius_m": round(opts.turn_radius, 3),
        # longest gap outside the field a transect flies across imaging (0: lanes stay inside)
        "bridge_m": round(lane_rules.bridge, 1),
        "altitude_m": round(settings.altitude_m, 2),
        "trigger_distance_m": round(settings.trigger_distance_m, 3),
        "airspeed_ms": round(settings.airspeed_ms, 3),
        # the wind planned for (calm: 0; a speed without direction is only a radius margin)
        "wind": wind_summary(settings.wind),
        **(
            {}
            if settings.switch_distance_m is None
            else {"switch_distance_m": round(settings.switch_distance_m, 3)}
        ),
        "lead_in_m": round(opts.lead_in, 3),
        "cells": len(plan.cover.cells),
        "sum_min_altitude_m": round(plan.cover.msa, 1),
        "coverage_fraction": round(plan.check["coverage_fraction"], 5),
        **{
            k: round(plan.check[k], 5)
            for k in (
                "nofly_field_fraction",
                "coverage_outside_nofly_fraction",
                "predicted_imaged_fraction",
            )
            if k in plan.check
        },
        "hole_imaging_m": round(plan.check["hole_imaging_m"], 2),
        "nofly_m": round(plan.check["nofly_m"], 2),
        "runtime_s": round(plan.runtime_s, 3),
        **team,
        "settings": used or {},
        "vehicles": vehicles,
    }
    if settings.terrain is not None:
        out["terrain"] = terrain_summary(
            settings, plan.check, plan.vehicles, out["vehicles"], used or {}
        )
    return out


def _in_wind(plan: JobPlan, v: VehiclePlan) -> dict:
    """What the planned wind does to a vehicle's missions: the same missions' flight time in
    calm air, and the largest crab angle on its transects (a camera fixed to the airframe
    yaws its footprint by as much)."""
    s = plan.settings
    if s.wind == (0.0, 0.0):
        return {}
    calm = sum(flight_time(m, plan.job.frame, v.launch, s.airspeed_ms) for m in v.sorties)
    headings = np.array([t.heading for t in v.route.transects])
    beta = np.abs(crab_angle(s.airspeed_ms, s.wind, headings)) if len(headings) else [0.0]
    return {
        "calm_flight_time_s": round(calm, 1),
        "crab_deg_max": round(math.degrees(float(np.max(beta))), 2),
    }


def wind_summary(wind: tuple[float, float]) -> dict:
    """The planned wind as summary.json keeps it: speed, direction it blows from (degrees
    true, None in calm), and the air's velocity east and north."""
    speed = math.hypot(*wind)
    frm = round(math.degrees(math.atan2(-wind[0], -wind[1])) % 360.0, 2) if speed > 0 else None
    return {
        "speed_ms": round(speed, 3),
        "from_deg": frm,
        "east_ms": round(wind[0], 4),
        "north_ms": round(wind[1], 4),
    }


def _per_vehicle(plan: JobPlan) -> list[list[dict]]:
    out, k = [], 0
    for v in plan.vehicles:
        out.append(plan.check["missions"][k : k + len(v.sorties)])
        k += len(v.sorties)
    return out


def write_outputs(
    plan: JobPlan, out_dir: str | Path, used: dict | None = None, preview: bool = False
) -> dict:
    """Write every file of the plan into out_dir atomically (`preview`: preview.png too);
    returns the summary."""
    job, frame = plan.job, plan.job.frame
    nofly_ll = [
        [tuple(reversed(c)) for c in frame.geometry_to_geo(z).exterior.coords] for z in job.nofly
    ]
    info = summary(plan, used)
    geo_vehicles = []
    with OutputDir(out_dir) as stage:
        for v in plan.vehicles:
            home_lon, home_lat = frame.to_geo(np.array([v.launch[0]]), np.array([v.launch[1]]))
            terrain = plan.settings.terrain
            # with terrain the altitudes are AMSL: home at the launch point's ground height
            home_alt = (
                0.0
                if terrain is None or terrain.ground is None
                else terrain.ground.height(v.launch[0], v.launch[1], "the launch point")
            )
            home = (float(home_lat[0]), float(home_lon[0]), home_alt)
            files = zip(v.sorties, v.files(".plan"), v.files(".waypoints"), strict=True)
            for j, (items, pf, wf) in enumerate(files):
                write_plan(
                    stage / pf,
                    items,
                    home=home,
                    cruise_speed=plan.settings.airspeed_ms,
                    nofly_polygons=nofly_ll,
                )
                write_waypoints(stage / wf, items, home)
                pts, camera = mission_polyline(items, frame)
                spans = imaging_spans(pts, camera, plan.settings.switch_distance, cascade=False)
                geo_vehicles.append(
                    {
                        "id": v.id if len(v.sorties) == 1 else f"{v.id}.{j + 1}",
                        "path": pts,
                        "imaging": [span_polyline(pts, s0, s1) for s0, s1 in spans],
                    }
                )
        lanes = [(t.entry, t.exit) for v in plan.vehicles for t in v.route.transects]
        field = unary_union(list(job.fields))
        kw = dict(
            cells=plan.cover.cells,
            lanes=lanes,
            vehicles=geo_vehicles,
            nofly=job.nofly,
            field=field,
            launches=[
                {"x": v.launch[0], "y": v.launch[1], "heading": v.launch[2], "id": str(v.id)}
                | {"vehicle": v.id}
                for v in plan.vehicles
            ],
            cell_vehicles=list(plan.cell_vehicles),
        )
        (stage / "plan.geojson").write_text(json.dumps(plan_geojson(frame, **kw)))
        if plan.team:
            # the team's split as drawn cells, one per vehicle (role cell, vehicle k; over
            # several fields a MultiPolygon of its pieces): to edit and plan again
            mine = [
                union_cells(
                    [
                        c
                        for c, k in zip(plan.cover.cells, plan.cell_vehicles, strict=True)
                        if k == v.id
                    ]
                )
                for v in plan.vehicles
            ]
            ids = [v.id for v in plan.vehicles]
            split = plan_geojson(frame, cells=mine, cell_vehicles=ids)
            (stage / "cells.geojson").write_text(json.dumps(split))
        (stage / "plan.kml").write_text(plan_kml(frame, **kw))
        (stage / "summary.json").write_text(json.dumps(info, indent=1) + "\n")
        if plan.settings.terrain is not None and plan.settings.terrain.ground is not None:
            profile = terrain_profile(plan.vehicles, frame, plan.settings.terrain.ground)
            (stage / "profile.json").write_text(json.dumps(profile) + "\n")
        if preview:
            from missions.preview import render_png  # matplotlib: only when drawing

            report("preview", 0, 1)
            render_png(stage)
    return info
