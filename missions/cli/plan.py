"""`inspect`, `plan`, `preview` and `export`: fields in, missions and drawings out."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from geo.errors import InputError
from geo.frame import LocalFrame
from geo.job import LocalJob
from geo.read import load
from missions import rules
from missions.aircraft.camera import PRESETS
from missions.build.check import enforce
from missions.build.geometry import imaging_spans, mission_polyline, span_polyline
from missions.cli.common import (
    _Bars,
    _count,
    _examples,
    _Help,
    _latlon,
    _non_negative,
    _positive,
)
from missions.files.atomic import write_text_atomic
from missions.files.drawing import plan_geojson, plan_kml
from missions.files.mission import read_plan_items, read_waypoints, write_plan, write_waypoints
from missions.job import plan_job, write_outputs
from missions.settings import Choices, resolve
from planner.altitude import min_altitude
from planner.decompose import decompose
from planner.plan import STRATEGIES, TOUR_SOLVERS
from planner.progress import reporting


def _field_report(job: LocalJob, i: int, spacing: float | None) -> dict:
    poly = job.fields[i]
    lon, lat = job.frame.to_geo([q.x for q in job.launches], [q.y for q in job.launches])
    return {
        "name": job.field_names[i],
        "area_m2": round(poly.area, 1),
        "area_ha": round(poly.area / 1e4, 3),
        "perimeter_m": round(poly.exterior.length + sum(r.length for r in poly.interiors), 1),
        "vertices": len(poly.exterior.coords) - 1,
        "holes": len(poly.interiors),
        "nofly": [{"area_m2": round(z.area, 1)} for z in job.nofly],
        "launch": [
            {
                "id": q.id,
                "lat": round(float(lat[k]), 8),
                "lon": round(float(lon[k]), 8),
                "heading_deg": None
                if q.heading is None
                else round(90 - math.degrees(q.heading), 3),
            }
            for k, q in enumerate(job.launches)
        ],
        **_planner_figures(poly, spacing or job.field_properties[i].get("lane_spacing_m")),
    }


def _planner_figures(poly, spacing: float | None) -> dict:
    """Minimum altitude and, at a lane spacing, the decomposition's cells and MSA."""
    alpha, theta = min_altitude(poly)
    out = {
        "min_altitude_m": round(alpha, 2),
        # lanes run perpendicular to the altitude direction; as a compass bearing
        "best_lane_bearing_deg": round((90.0 - math.degrees(theta + math.pi / 2)) % 180.0, 2),
    }
    if spacing:
        dec = decompose(poly)
        out.update(
            lane_spacing_m=spacing,
            lanes_estimate=math.ceil(alpha / spacing),
            cells=len(dec.cells),
            sum_min_altitude_m=round(dec.msa, 2),
            lanes_estimate_decomposed=sum(
                math.ceil(min_altitude(c)[0] / spacing) for c in dec.cells
            ),
        )
    return out


def cmd_inspect(args: argparse.Namespace) -> int:
    """Print what the input files hold."""
    job = load(args.files)
    report = {
        "frame": {"lat0": round(job.frame.lat0, 9), "lon0": round(job.frame.lon0, 9)},
        "fields": [_field_report(job, i, args.spacing) for i in range(len(job.fields))],
        # team cells drawn in the files, as clipped to the field
        "cells": [
            {
                "name": name,
                "area_ha": round(c.area / 1e4, 4),
                "vehicle": job.cell_vehicles[k] if job.cell_vehicles else None,
            }
            for k, (name, c) in enumerate(zip(job.cell_names, job.cells, strict=True))
        ],
    }
    if args.json:
        print(json.dumps(report, indent=1))
        return 0
    fr = report["frame"]
    print(f"frame centre: lat {fr['lat0']:.7f}, lon {fr['lon0']:.7f} (azimuthal equidistant)")
    for f in report["fields"]:
        print(
            f"field '{f['name']}': {f['area_m2']:.0f} m² ({f['area_ha']:.2f} ha), "
            f"perimeter {f['perimeter_m']:.0f} m, {f['vertices']} vertices, {f['holes']} holes"
        )
        print(
            f"  minimum altitude {f['min_altitude_m']:.0f} m, lanes best at bearing "
            f"{f['best_lane_bearing_deg']:g}°"
        )
        if "cells" in f:
            print(
                f"  at {f['lane_spacing_m']:g} m spacing: {f['lanes_estimate']} lanes in one "
                f"direction, {f['cells']} cells with sum of min altitudes "
                f"{f['sum_min_altitude_m']:.0f} m ({f['lanes_estimate_decomposed']} lanes)"
            )
    print(f"no-fly zones: {len(job.nofly)}")
    for q in report["fields"][0]["launch"]:
        hd = "" if q["heading_deg"] is None else f", heading {q['heading_deg']:g}°"
        print(f"launch {q['id'] or '-'}: lat {q['lat']:.7f}, lon {q['lon']:.7f}{hd}")
    for c in report["cells"]:
        who = "" if c["vehicle"] is None else f", for vehicle {c['vehicle']}"
        print(f"team cell '{c['name']}': {c['area_ha']:.2f} ha of the field{who}")
    return 0


def _choices(args: argparse.Namespace) -> Choices:
    """The user's choices of `plan`, from its flags (None: a flag not given)."""
    return Choices(
        profile=args.profile,
        vehicle=args.vehicle,
        camera=args.camera,
        spacing_m=args.spacing,
        gsd_cm=args.gsd,
        front_overlap=args.front_overlap,
        side_overlap=args.side_overlap,
        trigger_distance_m=args.trigger_distance,
        altitude_m=args.altitude,
        transit_altitude_m=args.transit_altitude,
        endurance_min=args.endurance,
        turn_radius_m=args.turn_radius,
        airspeed_ms=args.airspeed,
        bank_deg=args.bank,
        wind=args.wind,
        vehicles=args.vehicles,
        altitude_step_m=args.altitude_step,
        strategy=args.strategy,
        bridge=not args.no_bridge,
        tour_solver=args.tour_solver,
        lead_in_m=args.lead_in,
        switch_distance_m=args.switch_distance,
        turn_step_deg=args.turn_step,
        end=args.end,
        glide_slope_deg=args.glide_slope,
        max_items=args.max_items,
        photos_in_turns=args.photos_in_turns,
        dem=args.dem,
        terrain_tolerance_m=args.terrain_tolerance,
    )


def cmd_plan(args: argparse.Namespace) -> int:
    """Plan missions for the job and write them to the output directory."""
    job = load(args.files)
    resolved = resolve(
        _choices(args),
        job.field_properties[0],
        drawn_cells=len(job.cells),
        field_dir=Path(args.files[0]).parent,
    )
    options, settings, used = resolved.options, resolved.settings, resolved.used
    launches = []
    for text in args.launch:
        lat, lon, hd = _latlon(text, "--launch", True)
        x, y = job.frame.to_local([lon], [lat])
        launches.append((float(x[0]), float(y[0]), None if hd is None else math.radians(90.0 - hd)))
    landings = []
    for text in args.landing:
        lat, lon, hd = _latlon(text, "--landing", True)
        if hd is None:
            raise InputError(f"--landing '{text}': give LAT,LON,HEADING")
        x, y = job.frame.to_local([lon], [lat])
        landings.append((float(x[0]), float(y[0]), math.radians(90.0 - hd)))
    bars = _Bars(["planning"], sys.stderr.isatty() and not args.quiet)
    with reporting(lambda *state: bars("planning", *state)):
        try:
            plan = plan_job(
                job,
                options,
                settings,
                launches,
                vehicles=resolved.vehicles,
                reopt=not args.no_reopt,
                altitude_step_m=args.altitude_step,
                landings=landings,
            )
            enforce(plan.check, landing=settings.end == "land")
            info = write_outputs(plan, args.output, used, preview=args.preview)
        finally:
            bars.clear()
    if args.json:
        print(json.dumps(info, indent=1))
    else:
        _print_summary(info, args.output)
    return 0


def cmd_preview(args: argparse.Namespace) -> int:
    """Draw an output directory as preview.png (and preview.html)."""
    from missions.preview import render_html, render_png  # matplotlib: only when drawing

    out = Path(args.dir)
    written = [render_png(out, Path(args.output) if args.output else None)]
    if args.html:
        written.append(render_html(out))
    print("written: " + ", ".join(map(str, written)))
    return 0


EXPORTS = ("waypoints", "plan", "geojson", "kml")


def cmd_export(args: argparse.Namespace) -> int:
    """Convert a mission file to another format."""
    src = Path(args.file)
    suffix = src.suffix.lower()
    if suffix == ".plan":
        items, doc = read_plan_items(src)
        home = tuple(doc["mission"].get("plannedHomePosition") or (0.0, 0.0, 0.0))
        cruise = float(doc["mission"].get("cruiseSpeed") or rules.AIRSPEED_MS)
    elif suffix == ".waypoints":
        items, home = read_waypoints(src)
        cruise = rules.AIRSPEED_MS
    else:
        raise InputError(
            f"{src}: unknown mission file type '{suffix}' (expected .plan, .waypoints)"
        )
    out = Path(args.output) if args.output else src.with_suffix("." + args.to)
    if out.resolve() == src.resolve():
        raise InputError(f"{out}: would overwrite the input; give -o")
    if args.to == "waypoints":
        write_waypoints(out, items, home)
    elif args.to == "plan":
        write_plan(out, items, home=home, cruise_speed=cruise)
    else:
        positional = [it for it in items if it.positional and (it.lat or it.lon)]
        if not positional:
            raise InputError(f"{src}: no positional mission item to draw")
        frame = LocalFrame.around([it.lon for it in positional], [it.lat for it in positional])
        pts, camera = mission_polyline(items, frame)
        spans = imaging_spans(pts, camera, args.switch_distance, cascade=False)
        layers = {
            "vehicles": [
                {
                    "id": src.stem,
                    "path": pts,
                    "imaging": [span_polyline(pts, a, b) for a, b in spans],
                }
            ]
        }
        if args.to == "geojson":
            write_text_atomic(out, json.dumps(plan_geojson(frame, **layers)))
        else:
            write_text_atomic(out, plan_kml(frame, **layers))
    print(f"{src} -> {out} ({len(items)} items)")
    return 0


def _print_summary(info: dict, out: str) -> None:
    for name, u in info["settings"].items():
        v = u["value"]
        print(
            f"{name:>20} = {v:.4g}  ({u['source']})"
            if isinstance(v, float)
            else f"{name:>20} = {v}  ({u['source']})"
        )
    print(
        f"{info['strategy']}: {info['cells']} cells, lane spacing {info['lane_spacing_m']:g} m, "
        f"turn radius {info['turn_radius_m']:g} m, "
        f"coverage {100 * info['coverage_fraction']:.2f} %"
        + (
            f" ({100 * info['predicted_imaged_fraction']:.2f} % predicted as flown), "
            if "predicted_imaged_fraction" in info
            else ", "
        )
        + f"planned in {info['runtime_s']:.2f} s"
    )
    for v in info["vehicles"]:
        if v.get("unreachable_lanes"):
            print(
                f"vehicle {v['id']}: {v['unreachable_lanes']} lane(s) beside a no-fly zone left "
                "out: no turn onto them clears the zone"
            )
    if "nofly_field_fraction" in info:
        print(
            f"no-fly zones cover {100 * info['nofly_field_fraction']:.2f} % of the field (not "
            f"imaged); coverage of the rest {100 * info['coverage_outside_nofly_fraction']:.2f} %"
        )
    if "terrain" in info:
        t = info["terrain"]
        lo, hi = t["imaging_height_m"]
        gsd = f", GSD {t['gsd_cm'][0]:.2f}-{t['gsd_cm'][1]:.2f} cm/px" if "gsd_cm" in t else ""
        print(
            f"terrain: {t['height_above_ground_m']:g} m above the ground +- {t['tolerance_m']:g} m "
            f"(altitudes AMSL; datum {t['vertical_datum']}); imaging legs {lo:.1f}-{hi:.1f} m "
            f"above the ground{gsd}; {t['items_added']} waypoints added, worst height error "
            f"{t['worst_height_error_m']:.1f} m ({t['worst_band_error_m']:.1f} m off the "
            "climb- and sink-limited profile), steepest climb "
            f"{100 * t['max_climb_gradient']:.1f} % (limit {100 * t['climb_gradient_limit']:.1f}), "
            "descent "
            f"{100 * t['max_sink_gradient']:.1f} % (limit {100 * t['sink_gradient_limit']:.1f})"
        )
    wind = info.get("wind") or {}
    if wind.get("from_deg") is not None:
        for v in info["vehicles"]:
            print(
                f"vehicle {v['id']}: in {wind['speed_ms']:g} m/s of wind from "
                f"{wind['from_deg']:g} degrees {v['flight_time_s'] / 60:.1f} min of flight "
                f"({v['calm_flight_time_s'] / 60:.1f} min in calm air), crabbed up to "
                f"{v['crab_deg_max']:.1f} degrees on the transects"
            )
    print()
    print(_table(info))
    for v in info["vehicles"]:
        if len(v["sorties"]) > 1:
            times = ", ".join(f"{s['flight_time_s'] / 60:.1f}" for s in v["sorties"])
            print(f"vehicle {v['id']}: {len(v['sorties'])} sorties of {times} min")
    if "makespan_m" in info:
        fin, ini = info["split"], info["initial"]
        print(
            f"team: longest mission {info['makespan_m'] / 1000:.2f} km, "
            f"balance {info['balance']:.3f} (longest / mean)"
        )
        print(
            f"routes (launch to landing entry): longest {fin['makespan_m'] / 1000:.2f} km, "
            f"balance {fin['balance']:.3f}; initial split {ini['makespan_m'] / 1000:.2f} km, "
            f"{ini['balance']:.3f} ({info['initial_split']})"
        )
        alts = ", ".join(f"{v['altitude_m']:g}" for v in info["vehicles"])
        if info["altitude_step_m"] > 0:
            print(f"altitudes (m, vehicle 1 up): {alts}; landing approaches at one altitude")
        else:
            print(
                f"all vehicles at {info['vehicles'][0]['altitude_m']:g} m: their transits may "
                "cross (--altitude-step M stacks them)"
            )
        points: dict[tuple, list[str]] = {}
        for v in info["vehicles"]:
            if v["landing"] is not None:
                points.setdefault((v["landing"]["lat"], v["landing"]["lon"]), []).append(v["id"])
        for (lat, lon), ids in points.items():
            if len(ids) > 1:
                print(
                    f"vehicles {', '.join(map(str, ids))} land at one point ({lat:.6f}, "
                    f"{lon:.6f}) on one orbit: land them one after another, or give a --landing "
                    "per vehicle"
                )
    print(f"written to {out}/")


def _table(info: dict) -> str:
    """The per-vehicle table of the plan's summary, and a total row for a team."""
    head = ("vehicle", "transects", "turns", "km", "min", "photos", "items", "files")
    rows = [
        (
            str(v["id"]),
            str(v["transects"]),
            str(v["turns"]),
            f"{v['path_length_m'] / 1000:.2f}",
            f"{v['flight_time_s'] / 60:.1f}",
            str(v["photos"]),
            str(v["items"]),
            ", ".join(s["plan"] for s in v["sorties"]),
        )
        for v in info["vehicles"]
    ]
    if len(rows) > 1:
        vs = info["vehicles"]
        rows.append(
            (
                "total",
                str(sum(v["transects"] for v in vs)),
                str(sum(v["turns"] for v in vs)),
                f"{sum(v['path_length_m'] for v in vs) / 1000:.2f}",
                f"{sum(v['flight_time_s'] for v in vs) / 60:.1f}",
                str(sum(v["photos"] for v in vs)),
                str(sum(v["items"] for v in vs)),
                "",
            )
        )
    widths = [max(len(r[i]) for r in (head, *rows)) for i in range(len(head))]
    lines = []
    for r in (head, *rows):
        cells = [c.rjust(w) for c, w in zip(r[:-1], widths, strict=False)] + [r[-1]]
        lines.append("  ".join(cells).rstrip())
    return "\n".join(lines)


def _add_inspect(sub: Any) -> None:
    """`swathwing inspect`: what the input files hold."""
    p = sub.add_parser(
        "inspect",
        help="show the fields, holes, no-fly zones and launch points of input files",
        description="Read field files (GeoJSON, KML, QGroundControl .plan, WKT), validate them "
        "and print per field its area, perimeter, vertices, holes, the no-fly zones and launch "
        "points found, and the local frame's centre.",
        epilog=_examples(
            "inspect examples/farm-u-pond.geojson",
            "inspect field.kml survey.plan --spacing 40 --json",
        ),
        formatter_class=_Help,
    )
    p.add_argument("files", nargs="+", metavar="FILE", help=".geojson/.json, .kml, .plan or .wkt")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    p.add_argument(
        "--spacing",
        type=_positive,
        metavar="M",
        help="lane spacing for the decomposition figures (default: the field's lane_spacing_m)",
    )
    p.set_defaults(func=cmd_inspect)


def _add_plan(sub: Any) -> None:
    """`swathwing plan`: the job, its settings and its outputs."""
    p = sub.add_parser(
        "plan",
        help="plan survey missions and write .plan, .waypoints, GeoJSON, KML and summary.json",
        description="Plan minimum-turn coverage of the fields and write one PX4 fixed-wing "
        "mission per vehicle (split into sorties when over --max-items or --endurance).",
        epilog=_examples(
            "plan examples/farm-u-pond.geojson -o out",
            "plan field.geojson -o out --spacing 50 --turn-radius 45 --altitude 120",
            "plan field.kml -o out --camera sony-a6000-16mm --gsd 3 --vehicle survey-wing",
            "plan field.geojson -o out --profile fleet.toml --vehicle mapper-2m --camera rx100-vii",
            "plan examples/riverina-team.geojson -o out-team --vehicles 3",
            "plan examples/riverina-team.geojson examples/riverina-cells.geojson -o out-drawn",
            "plan examples/farm-convex.geojson -o out-sorties --endurance 20",
            "plan field.geojson -o out --dem dem.tif --terrain-tolerance 5",
            "plan field.geojson -o out --launch -34.62,146.05,90 --end rtl --max-items 1000",
        ),
        formatter_class=_Help,
    )
    p.add_argument("files", nargs="+", metavar="FILE", help=".geojson/.json, .kml, .plan or .wkt")
    p.add_argument("-o", "--output", default="out", metavar="DIR", help="output directory")
    g = p.add_argument_group("lanes and camera")
    g.add_argument(
        "--spacing",
        type=_positive,
        metavar="M",
        help="lane spacing in metres (default: from --camera, else the field's lane_spacing_m)",
    )
    g.add_argument(
        "--camera",
        metavar="NAME",
        help="camera from --profile or the built-in presets: " + ", ".join(PRESETS),
    )
    g.add_argument(
        "--gsd", type=_positive, metavar="CM", help="target ground sample distance (cm/px)"
    )
    g.add_argument("--front-overlap", type=_non_negative, metavar="P", help="front overlap %% (70)")
    g.add_argument("--side-overlap", type=_non_negative, metavar="P", help="side overlap %% (70)")
    g.add_argument(
        "--trigger-distance",
        type=_positive,
        metavar="M",
        help="camera trigger distance (default: from --camera, else 2/3 of the lane spacing)",
    )
    g.add_argument(
        "--altitude",
        type=_positive,
        metavar="M",
        help=f"survey altitude above home ({rules.ALTITUDE_M:g}, or from --camera and --gsd)",
    )
    g.add_argument(
        "--transit-altitude",
        type=_positive,
        metavar="M",
        help="altitude of the launch and landing transits (survey altitude)",
    )
    g = p.add_argument_group("aircraft")
    g.add_argument(
        "--profile",
        metavar="FILE",
        help="TOML file of [vehicles.NAME] and [cameras.NAME] (adds to the bundled profiles)",
    )
    g.add_argument(
        "--vehicle",
        metavar="NAME",
        help="vehicle profile: airspeed, bank, endurance (bundled: small-wing, survey-wing, "
        "long-range-wing)",
    )
    g.add_argument(
        "--endurance",
        type=_positive,
        metavar="MIN",
        help="flight time one sortie may take (minutes; the endurance less your reserve): "
        "longer missions are split into sorties, each taking off and landing",
    )
    g.add_argument(
        "--turn-radius",
        type=_positive,
        metavar="M",
        help="minimum turn radius (default: from --airspeed/--bank/--wind, else the field's "
        "turn_radius_m, else 15 m/s at 30 degrees bank)",
    )
    g.add_argument("--airspeed", type=_positive, metavar="M/S", help="survey airspeed (15)")
    g.add_argument("--bank", type=_positive, metavar="DEG", help="maximum bank angle (30)")
    g.add_argument(
        "--wind",
        metavar="SPEED[/FROM_DEG]",
        help="steady wind, m/s and the direction it blows from (degrees true): turns, flight "
        "time, sorties and camera switching are planned in it; a speed alone is a turn radius "
        "margin for any direction (default: the field's property wind, else calm)",
    )
    g = p.add_argument_group("mission")
    g.add_argument(
        "--vehicles",
        type=_count,
        metavar="N",
        help="vehicles in the team: the field is split to minimise the longest mission "
        "(vehicles without a --launch of their own launch from the first one); default: one "
        "per team cell drawn in the field file (role cell), else 1",
    )
    g.add_argument(
        "--no-reopt",
        action="store_true",
        help="keep the initial team split (the drawn cells, else area-balanced strips): no "
        "re-optimisation",
    )
    g.add_argument(
        "--altitude-step",
        type=_non_negative,
        default=0.0,
        metavar="M",
        help="team: vehicle k flies (k - 1) x M higher (survey, transit and takeoff altitudes) "
        "so that their paths never cross at one altitude; lanes and photos are laid out for "
        "the lowest (0: all at one altitude)",
    )
    g.add_argument(
        "--launch",
        action="append",
        default=[],
        metavar="LAT,LON[,HEADING]",
        help="launch point (heading in degrees clockwise from north); repeat per vehicle; "
        "overrides the files' launch points",
    )
    g.add_argument(
        "--strategy",
        choices=STRATEGIES,
        default="min-turn",
        help="min-turn: minimum-altitude decomposition (or one direction where that flies fewer "
        "lanes); boustrophedon: the whole field in the one direction with fewest lanes",
    )
    g.add_argument(
        "--no-bridge",
        action="store_true",
        help="keep every transect inside the field: by default a min-turn lane flies on, "
        "imaging, across a gap outside the field (a notch, a bay) shorter than the turn it "
        "saves (lead-in, run-out and a half circle); holes and no-fly zones always split lanes",
    )
    g.add_argument(
        "--tour-solver",
        choices=TOUR_SOLVERS,
        default="local",
        help="local: our seeded search, same output every run; fast-tsp: about 0.5 %% shorter "
        "transitions, but runs may differ",
    )
    g.add_argument(
        "--lead-in",
        type=_non_negative,
        default=rules.LEAD_IN_M,
        metavar="M",
        help="straight before and after every transect",
    )
    g.add_argument(
        "--switch-distance",
        type=_non_negative,
        metavar="M",
        help="how far before a waypoint PX4 runs the items after it (camera on/off placement; "
        f"default: {rules.SWITCH_TIME_S:g} s at each leg's ground speed, PX4's NPFG switch)",
    )
    g.add_argument(
        "--turn-step",
        type=_positive,
        default=rules.TURN_STEP_DEG,
        metavar="DEG",
        help="turns are flown as waypoints on the circumscribed polygon of their arcs, one "
        "vertex per DEG of turn",
    )
    g.add_argument(
        "--end",
        choices=("land", "rtl"),
        default="land",
        help="'land': landing pattern back at the launch point (PX4 fixed wing requires a "
        "landing by default, MIS_TKO_LAND_REQ = 2); 'rtl': return to launch, only for "
        "vehicles with MIS_TKO_LAND_REQ = 0",
    )
    g.add_argument(
        "--landing",
        metavar="LAT,LON,HEADING",
        action="append",
        default=[],
        help="landing point and direction (default: the vehicle's launch point, into its launch "
        "heading); once for every vehicle, or repeat once per vehicle",
    )
    g.add_argument(
        "--glide-slope",
        type=_positive,
        default=rules.GLIDE_SLOPE_DEG,
        metavar="DEG",
        help="final approach",
    )
    g.add_argument(
        "--max-items",
        type=_count,
        default=rules.MAX_ITEMS,
        metavar="N",
        help=f"mission size of the autopilot ({rules.MAX_ITEMS} on most PX4 boards, 1000 on some)",
    )
    g.add_argument("--photos-in-turns", action="store_true", help="keep the camera on in turns")
    g = p.add_argument_group("terrain following")
    g.add_argument(
        "--dem",
        metavar="FILE",
        help='a digital elevation model (GeoTIFF, any CRS; SRTM 1", Copernicus GLO-30): the '
        "altitudes become heights above its ground, sent AMSL (needs the terrain extra); "
        "default: the field's dem property",
    )
    g.add_argument(
        "--terrain-tolerance",
        type=_positive,
        metavar="M",
        help="with --dem: a waypoint is added where the line between two would fly more than M "
        f"above or below the wanted height ({rules.TERRAIN_TOLERANCE_M:g})",
    )
    p.add_argument("--json", action="store_true", help="also print summary.json on stdout")
    p.add_argument(
        "--preview",
        action=argparse.BooleanOptionalAction,
        default=False,
        help="also draw preview.png (about 0.7 s: matplotlib; `swathwing preview DIR` draws it "
        "later; default: not drawn)",
    )
    p.add_argument(
        "--quiet", action="store_true", help="no progress line (none is drawn off a terminal)"
    )
    p.set_defaults(func=cmd_plan)


def _add_preview(sub: Any) -> None:
    """`swathwing preview`: redraw an output directory."""
    p = sub.add_parser(
        "preview",
        help="draw a plan's output directory as a PNG map (and an offline HTML map)",
        description="Draw DIR/plan.geojson and DIR/summary.json (written by swathwing plan) as "
        "DIR/preview.png: field, holes, no-fly zones, cells by vehicle, lanes, turns, launch "
        "points, scale bar, north arrow and per-vehicle figures. --html also writes "
        "DIR/preview.html, a self-contained page (pan, zoom, layer toggles) that opens offline.",
        epilog=_examples("preview out", "preview out-team --html -o team.png"),
        formatter_class=_Help,
    )
    p.add_argument("dir", metavar="DIR", help="output directory of swathwing plan")
    p.add_argument("-o", "--output", metavar="PNG", help="PNG path (default: DIR/preview.png)")
    p.add_argument("--html", action="store_true", help="also write DIR/preview.html")
    p.set_defaults(func=cmd_preview)


def _add_export(sub: Any) -> None:
    """`swathwing export`: a mission in another format."""
    p = sub.add_parser(
        "export",
        help="convert a .plan or .waypoints mission to another format",
        description="Convert a mission: QGroundControl .plan <-> Mission Planner .waypoints, or "
        "draw it as GeoJSON / KML (flight path and imaging legs).",
        epilog=_examples(
            "export out/vehicle-1.plan --to waypoints",
            "export mission.waypoints --to plan -o mission.plan",
            "export out/vehicle-1.plan --to kml -o vehicle-1.kml",
        ),
        formatter_class=_Help,
    )
    p.add_argument("file", metavar="FILE", help="a .plan or .waypoints mission")
    p.add_argument("--to", choices=EXPORTS, required=True, help="output format")
    p.add_argument("-o", "--output", metavar="PATH", help="output file (default: FILE.<to>)")
    p.add_argument(
        "--switch-distance",
        type=_non_negative,
        default=rules.SWITCH_DISTANCE_M,
        metavar="M",
        help="camera switch model for the imaging legs drawn (PX4 runs items this far early)",
    )
    p.set_defaults(func=cmd_export)
