"""The `swathwing` command line."""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
import time
import traceback
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NoReturn

from geo.errors import InputError
from geo.frame import LocalFrame
from geo.job import LocalJob
from geo.read import load
from geo.validate import check_coordinate
from missions import rules
from missions.aircraft.camera import PRESETS
from missions.build.check import enforce
from missions.build.geometry import imaging_spans, mission_polyline, span_polyline
from missions.errors import MissionError
from missions.files.atomic import write_text_atomic
from missions.files.drawing import plan_geojson, plan_kml
from missions.files.mission import read_plan_items, read_waypoints, write_plan, write_waypoints
from missions.job import plan_job, write_outputs
from missions.preview import render_html, render_png
from missions.settings import Choices, resolve
from planner.altitude import min_altitude
from planner.decompose import decompose
from planner.errors import PlanningError
from planner.plan import STRATEGIES, TOUR_SOLVERS
from planner.progress import reporting

# Everything a user can cause; the CLI reports these on one line with exit status 2.
USER_ERRORS = (InputError, PlanningError, MissionError)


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


def _latlon(text: str, what: str, heading: bool) -> tuple[float, float, float | None]:
    parts = text.split(",")
    if len(parts) not in ((2, 3) if heading else (2,)):
        form = "LAT,LON[,HEADING]" if heading else "LAT,LON"
        raise InputError(f"{what} '{text}': expected {form} in degrees")
    try:
        vals = [float(v) for v in parts]
    except ValueError:
        raise InputError(f"{what} '{text}': not numbers") from None
    check_coordinate(vals[1], vals[0], f"{what} '{text}'")
    return vals[0], vals[1], vals[2] if len(vals) == 3 else None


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
        wind_ms=args.wind,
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
    )


def cmd_plan(args: argparse.Namespace) -> int:
    """Plan missions for the job and write them to the output directory."""
    job = load(args.files)
    resolved = resolve(_choices(args), job.field_properties[0], drawn_cells=len(job.cells))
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
            info = write_outputs(plan, args.output, used, preview=not args.no_preview)
        finally:
            bars.clear()
    if args.json:
        print(json.dumps(info, indent=1))
    else:
        _print_summary(info, args.output)
    return 0


def cmd_preview(args: argparse.Namespace) -> int:
    """Draw an output directory as preview.png (and preview.html)."""
    out = Path(args.dir)
    written = [render_png(out, Path(args.output) if args.output else None)]
    if args.html:
        written.append(render_html(out))
    print("written: " + ", ".join(map(str, written)))
    return 0


class _Bars:
    """Progress lines on stderr, one per row (a vehicle, or the planning job), redrawn in place.

    Silent when stderr is not a terminal or with --quiet; redraws at most every 0.1 s except
    when a step starts or completes (a quick step is still shown).
    """

    def __init__(self, rows: Sequence[str], enabled: bool) -> None:
        self.rows = {r: "waiting" for r in rows}
        self.stages = {r: "" for r in rows}
        self.enabled = enabled
        self.drawn = 0
        self.last = 0.0

    def __call__(self, row: str, stage: str, done: int, total: int) -> None:
        """Show `done` of `total` units of `stage` on `row` (total 0: unknown)."""
        if not self.enabled:
            return
        now = time.monotonic()
        if now - self.last < 0.1 and done != total and stage == self.stages.get(row):
            return
        self.last = now
        self.stages[row] = stage
        width = 30
        fill = int(width * done / total) if total else (width if stage == "done" else 0)
        count = f" {done}/{total}" if total else ""
        self.rows[row] = f"[{'#' * fill}{'.' * (width - fill)}] {stage}{count}"
        self._draw()

    def _draw(self) -> None:
        if self.drawn:
            sys.stderr.write(f"\x1b[{self.drawn}F")
        for r, line in self.rows.items():
            sys.stderr.write(f"\x1b[2K{r} {line}\n")
        sys.stderr.flush()
        self.drawn = len(self.rows)

    def clear(self) -> None:
        """Erase the lines drawn so far."""
        if self.enabled and self.drawn:
            sys.stderr.write(f"\x1b[{self.drawn}F\x1b[0J")
            sys.stderr.flush()
            self.drawn = 0


def _vehicle_row(sysid: int) -> str:
    return f"vehicle sysid {sysid:3d}"


def cmd_upload(args: argparse.Namespace) -> int:
    """Upload vehicle-<k>.plan to each vehicle, read it back and compare."""
    from missions.files.mission import load_plans
    from missions.link.mavlink import upload_team

    sysids = {}
    for text in args.sysid:
        k, sep, ident = text.partition("=")
        if not sep or not k.isdigit() or not ident.isdigit():
            raise InputError(f"--sysid '{text}': expected K=ID (vehicle k to sysid ID)")
        sysids[int(k)] = int(ident)
    plans, fences = load_plans(args.dir, sysids, args.sortie)
    bars = _Bars([_vehicle_row(s) for s in sorted(plans)], sys.stderr.isatty() and not args.quiet)
    results = upload_team(
        plans,
        args.connect,
        via=args.via,
        fence=fences if args.fence else None,
        clear=args.clear,
        set_current=args.set_current,
        timeout_s=args.timeout,
        progress=lambda sysid, *state: bars(_vehicle_row(sysid), *state),
    )
    print(f"{'sysid':>5} {'items':>6} {'fence':>6} {'seconds':>8}  result")
    for r in results:
        verdict = "verified" if r.ok else f"FAILED: {r.error}"
        print(f"{r.sysid:5d} {r.items:6d} {r.fence_items:6d} {r.seconds:8.2f}  {verdict}")
    failed = [r for r in results if not r.ok]
    if failed:
        print(
            f"swathwing: error: {len(failed)} of {len(results)} vehicles not verified: "
            + ", ".join(f"sysid {r.sysid}" for r in failed),
            file=sys.stderr,
        )
        return 1
    return 0


def cmd_standin(args: argparse.Namespace) -> int:
    """Stand-in autopilots that take missions the way PX4 SITL vehicles do."""
    from missions.link.extra import require_mavsdk

    require_mavsdk("swathwing standin (MAVSDK's mission server)")
    from missions.link.standin import serve

    serve(args.vehicles, args.base_port, args.host, args.seconds)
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


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (usage stays in --help)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        # Values starting with '-' and a digit are values, not options: a southern latitude
        # (--launch -34.62,146.05,90) or a negative number. No option of ours looks like that.
        self._negative_number_matcher = re.compile(r"^-\.?\d")

    def error(self, message: str) -> NoReturn:
        """Print the error on one line and exit with status 2."""
        self.exit(2, f"swathwing: error: {message} (see {self.prog} --help)\n")


class _Help(argparse.ArgumentDefaultsHelpFormatter):
    """Shows a default only where the help text does not already say it."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if action.default in (None, False, []) or "default" in text or "(" in text:
            return text
        return super()._get_help_string(action) or text

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        if text.startswith("examples:"):  # one command per line, as typed
            return "".join(indent + line for line in text.splitlines(keepends=True))
        return super()._fill_text(text, width, indent)


def _examples(*lines: str) -> str:
    return "examples:\n" + "".join(f"  swathwing {ln}\n" for ln in lines)


def _number(text: str, *, strict: bool) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a number") from None
    if not (math.isfinite(v) and (v > 0 if strict else v >= 0)):
        raise argparse.ArgumentTypeError(
            f"must be a number {'>' if strict else '>='} 0, got {text}"
        )
    return v


def _wind(text: str) -> tuple[float, float]:
    """--wind SPEED/FROM_DEG of simulate: (m/s, degrees true it blows from)."""
    speed, sep, frm = text.partition("/")
    try:
        w = (float(speed), float(frm) if sep else 0.0)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}': expected SPEED/FROM_DEG, e.g. 5/270") from None
    if not (math.isfinite(w[0]) and 0.0 <= w[0] < 30.0 and math.isfinite(w[1])):
        raise argparse.ArgumentTypeError(f"'{text}': wind speed must be 0 to 30 m/s")
    if w[0] > 0.0 and not sep:
        raise argparse.ArgumentTypeError(f"'{text}': give the direction it blows from: SPEED/DEG")
    return w


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100.0 * x:.2f} %"


def _num(x: float | None, fmt: str = ".0f") -> str:
    return "-" if x is None else format(x, fmt)


def _print_flown(report: dict, where: str) -> None:
    """The per-vehicle table of a simulate / flown report, then the team's line."""
    print(
        f"{'vehicle':>7} {'armed':>5} {'landed':>6} {'flown s':>8} {'planned s':>9} "
        f"{'km':>6} {'photos':>7} {'imaged':>8} {'xte max':>7}"
    )
    for v in report["vehicles"]:
        print(
            f"{v['id']:7d} {'yes' if v['armed'] else 'no':>5} {'yes' if v['landed'] else 'no':>6} "
            f"{_num(v['flight_time_s']):>8} {_num(v['planned_flight_time_s']):>9} "
            f"{v['distance_m'] / 1000.0:6.2f} {v['photos']:7d} {_pct(v.get('imaged_fraction')):>8} "
            f"{_num(v.get('xte_max_m'), '.2f'):>7}" + (f"  {v['error']}" if v.get("error") else "")
        )
    gaps = report.get("gaps") or {}
    print(
        f"imaged {_pct(report['imaged_fraction'])} of the field by the photos "
        f"({_pct(report['imaged_fraction_tolerant'])} with strips 1.1 x the spacing), "
        f"plan's own figure {_pct(report.get('planned_coverage_fraction'))}, predicted as "
        f"flown {_pct(report.get('predicted_imaged_fraction'))}; "
        f"{gaps.get('count', 0)} gaps, {gaps.get('area_m2', 0.0):.0f} m2"
    )
    print(f"written to {where}: flown.json, flown.geojson")


def _flown_status(report: dict) -> int:
    bad = [v["id"] for v in report["vehicles"] if not (v["armed"] and v["landed"])]
    if bad:
        print(
            f"swathwing: error: vehicle {', '.join(map(str, bad))} did not fly and land "
            "(see the table)",
            file=sys.stderr,
        )
        return 1
    return 0


def cmd_simulate(args: argparse.Namespace) -> int:
    """Fly the plan in PX4 SITL (one instance per vehicle) and measure what was imaged."""
    from missions.flight import simulate

    bars = _Bars([], sys.stderr.isatty() and not args.quiet and not args.json)

    def progress(vehicle: int, sortie: int, t: float, planned: float) -> None:
        # simulated seconds since arming, of the sortie's planned flight time
        row = f"vehicle {vehicle:3d} sortie {sortie}"
        bars(row, "flying, simulated s", int(t), int(max(planned, t, 1.0)))

    try:
        report = simulate(
            args.dir,
            px4=args.px4,
            wind=args.wind,
            speed_factor=args.speed_factor,
            first_instance=args.instance,
            progress=progress,
        )
    finally:
        bars.clear()
    if args.json:
        print(json.dumps(report, indent=1))
    else:
        _print_flown(report, args.dir)
    return _flown_status(report)


def cmd_flown(args: argparse.Namespace) -> int:
    """Measure flight logs against the plan: the field imaged, cross-track error, gaps."""
    from missions.flight import flown

    report = flown(args.logs, args.plan, refly_dir=args.refly)
    if args.json:
        print(json.dumps(report, indent=1))
        return 0
    _print_flown(report, args.plan)
    refly = report.get("refly")
    if refly is not None and refly.get("written"):
        print(
            f"refly: {refly['gaps']} gaps ({refly['area_m2']:.0f} m2), {refly['items']} items, "
            f"{refly['flight_time_s'] / 60.0:.1f} min, written to {refly['dir']}"
        )
    elif refly is not None:
        print(f"refly: nothing written: {refly['reason']}")
    return 0


def _positive(text: str) -> float:
    """A number > 0 (argparse type)."""
    return _number(text, strict=True)


def _non_negative(text: str) -> float:
    """A number >= 0 (argparse type)."""
    return _number(text, strict=False)


def _count(text: str) -> int:
    """An integer >= 1 (argparse type)."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not an integer") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text}")
    return v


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
        "--wind", type=_non_negative, metavar="M/S", help="wind margin for the turn radius (0)"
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
        default=rules.SWITCH_DISTANCE_M,
        metavar="M",
        help="how far before a waypoint PX4 runs the items after it (camera on/off placement)",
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
    p.add_argument("--json", action="store_true", help="also print summary.json on stdout")
    p.add_argument("--no-preview", action="store_true", help="do not draw preview.png")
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


def _add_upload(sub: Any) -> None:
    """`swathwing upload`: missions to vehicles, read back."""
    p = sub.add_parser(
        "upload",
        help="upload each vehicle's mission over MAVLink, read it back and compare",
        description="Upload DIR/vehicle-<k>.plan to the vehicle whose HEARTBEAT sysid is k (or "
        "--sysid k=ID), on one shared link or one link per vehicle, all vehicles in parallel; "
        "read every mission back and compare it item by item. Exit status 0 only if every "
        "vehicle's mission is verified. PX4 SITL multi-vehicle: instance i has sysid i+1 and "
        "its API link on udpin:127.0.0.1:14540+i. A telemetry radio: /dev/ttyUSB0,57600.",
        epilog=_examples(
            "upload out --connect udpin:127.0.0.1:14540",
            "upload out-team --connect udpin:127.0.0.1:14540 --connect udpin:127.0.0.1:14541 "
            "--fence",
            "upload out --connect /dev/ttyUSB0,57600 --sysid 1=7 --clear --set-current",
            "upload out --connect tcp:127.0.0.1:5760 --via mavsdk --sortie 2",
        ),
        formatter_class=_Help,
    )
    p.add_argument("dir", metavar="DIR", help="output directory of swathwing plan")
    p.add_argument(
        "--connect",
        action="append",
        required=True,
        metavar="URL",
        help="pymavlink connection (udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, "
        "DEVICE[,BAUD]); repeat for one link per vehicle",
    )
    p.add_argument(
        "--sysid",
        action="append",
        default=[],
        metavar="K=ID",
        help="send vehicle-K.plan to sysid ID (default: sysid K)",
    )
    p.add_argument(
        "--sortie",
        type=_count,
        metavar="J",
        help="upload sortie J of vehicles whose work was split into sorties",
    )
    p.add_argument(
        "--via", choices=("pymavlink", "mavsdk"), default="pymavlink", help="MAVLink implementation"
    )
    p.add_argument(
        "--fence",
        action="store_true",
        help="also upload the no-fly zones as exclusion geofence polygons",
    )
    p.add_argument("--clear", action="store_true", help="clear the vehicle's mission first")
    p.add_argument("--set-current", action="store_true", help="set the current item to 0")
    p.add_argument(
        "--timeout",
        type=_positive,
        default=10.0,
        metavar="S",
        help="seconds to wait for each vehicle's heartbeat",
    )
    p.add_argument(
        "--quiet", action="store_true", help="no progress bars (none are drawn off a terminal)"
    )
    p.set_defaults(func=cmd_upload)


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


def _add_standin(sub: Any) -> None:
    """`swathwing standin`: stand-in autopilots."""
    p = sub.add_parser(
        "standin",
        help="stand-in autopilots for rehearsing an upload without aircraft (PX4 SITL layout)",
        description="Run N stand-in vehicles laid out like a PX4 SITL multi-vehicle run: "
        "instance i has sysid i+1 and sends its MAVLink (1 Hz heartbeats, mission protocol "
        "answers) to UDP HOST:BASE_PORT+i, where swathwing upload listens with --connect "
        "udpin:HOST:BASE_PORT+i. Each is MAVSDK's mission server (MissionRawServer); every "
        "mission or geofence it receives is printed. Stops after --for seconds, on Ctrl-C or "
        "SIGTERM.",
        epilog=_examples(
            "standin --vehicles 3 --for 120",
            "standin --base-port 14550 --host 127.0.0.1",
        ),
        formatter_class=_Help,
    )
    p.add_argument("--vehicles", type=_count, default=1, metavar="N", help="how many vehicles")
    p.add_argument(
        "--base-port", type=_count, default=14540, metavar="P", help="UDP port of instance 0"
    )
    p.add_argument("--host", default="127.0.0.1", help="where the ground station listens")
    p.add_argument(
        "--for",
        dest="seconds",
        type=_positive,
        metavar="S",
        help="stop after this many seconds (default: run until Ctrl-C)",
    )
    p.set_defaults(func=cmd_standin)


def _add_simulate(sub: Any) -> None:
    """`swathwing simulate`: a rehearsal in PX4 SITL."""
    p = sub.add_parser(
        "simulate",
        help="rehearse the missions in PX4 SITL: fly, land, and measure what was imaged",
        description="Upload every vehicle's missions (all sorties, in order) to a PX4 SITL "
        "autopilot of its own with swathwing's upload, arm, fly and land them (all vehicles at "
        "once), then measure from PX4's flight logs what the photos imaged (strips one lane "
        "spacing wide, and 1.1 spacings), the cross-track error on imaging legs, flight time "
        "flown against planned and the gaps. Writes DIR/flown.json, DIR/flown.geojson and the "
        "trimmed logs in DIR/logs/. PX4 SITL build: --px4, $SWATHWING_PX4 or ../shared/px4-sitl "
        "(upstream PX4 v1.16: make px4_sitl_default). Exit status 1 if a vehicle does not fly "
        "and land.",
        epilog=_examples("simulate out", "simulate out-team --wind 5/270 --speed-factor 12 --json"),
        formatter_class=_Help,
    )
    p.add_argument("dir", metavar="DIR", help="output directory of swathwing plan")
    p.add_argument(
        "--wind",
        type=_wind,
        metavar="SPEED/FROM_DEG",
        help="steady wind, m/s and the direction it blows from (degrees true)",
    )
    p.add_argument(
        "--speed-factor",
        type=_positive,
        default=12.0,
        metavar="K",
        help="simulated seconds per wall second (PX4_SIM_SPEED_FACTOR)",
    )
    p.add_argument("--px4", metavar="DIR", help="PX4 SITL build (bin/px4 and etc/)")
    p.add_argument(
        "--instance",
        type=int,
        default=0,
        metavar="N",
        help="first PX4 instance number (vehicle k flies as instance N+k-1, sysid N+k)",
    )
    p.add_argument("--json", action="store_true", help="print the report as one JSON object")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=cmd_simulate)


def _add_flown(sub: Any) -> None:
    """`swathwing flown`: flight logs against the plan."""
    p = sub.add_parser(
        "flown",
        help="measure flight logs (PX4 ULog) against the plan: imaged fraction, gaps",
        description="Read PX4 flight logs (ULog, from SITL or a real aircraft) with their camera "
        "trigger events and track, and report what the photos imaged of the field planned in "
        "PLAN_DIR (the same figures and --json keys as simulate), writing flown.json and "
        "flown.geojson (tracks, camera-on legs, photos, gaps) to PLAN_DIR. A log goes to the "
        "vehicle whose id is its MAV_SYS_ID; logs of other sysids, one per vehicle, go by "
        "ascending sysid (PX4 SITL instance i flies as sysid i+1); logs without one go by "
        "order. A vehicle's logs are its sorties, in the order given.",
        epilog=_examples(
            "flown log/12_31_07.ulg --plan out --json",
            "flown v1.ulg v2.ulg --plan out-team --refly out-refly",
        ),
        formatter_class=_Help,
    )
    p.add_argument("logs", nargs="+", metavar="LOG.ulg", help="PX4 flight logs")
    p.add_argument("--plan", required=True, metavar="DIR", help="output directory of the plan")
    p.add_argument(
        "--refly",
        metavar="DIR",
        help="also plan a mission (every format, landing included, no-fly zones kept) that "
        "images only the gaps, into DIR",
    )
    p.add_argument("--json", action="store_true", help="print the report as one JSON object")
    p.set_defaults(func=cmd_flown)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every subcommand."""
    ap = _Parser(
        prog="swathwing",
        description="Minimum-turn survey missions for teams of fixed-wing UAVs.",
    )
    ap.add_argument("--debug", action="store_true", help="print tracebacks of internal errors")
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _add_inspect(sub)
    _add_plan(sub)
    _add_preview(sub)
    _add_upload(sub)
    _add_export(sub)
    _add_standin(sub)
    _add_simulate(sub)
    _add_flown(sub)
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the `swathwing` command; returns the exit status."""
    ap = build_parser()
    args = ap.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except USER_ERRORS as e:
        print(f"swathwing: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("swathwing: interrupted", file=sys.stderr)
        return 130
    except Exception as e:  # internal error: short message, traceback only on request
        if args.debug:
            traceback.print_exc()
        print(
            f"swathwing: internal error: {type(e).__name__}: {e} (rerun with --debug for details)",
            file=sys.stderr,
        )
        return 1


if __name__ == "__main__":
    sys.exit(main())
