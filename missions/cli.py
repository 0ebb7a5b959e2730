"""The `swathwing` command line."""

from __future__ import annotations

import argparse
import json
import math
import sys
import traceback
from collections.abc import Sequence

from geo.errors import InputError
from geo.job import LocalJob
from geo.read import load
from missions.errors import MissionError
from planner.errors import PlanningError

# Everything a user can cause; the CLI reports these on one line with exit status 2.
USER_ERRORS = (InputError, PlanningError, MissionError)


def _field_report(job: LocalJob, i: int) -> dict:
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
    }


def cmd_inspect(args: argparse.Namespace) -> int:
    """Print what the input files hold."""
    job = load(args.files)
    report = {
        "frame": {"lat0": round(job.frame.lat0, 9), "lon0": round(job.frame.lon0, 9)},
        "fields": [_field_report(job, i) for i in range(len(job.fields))],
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
    print(f"no-fly zones: {len(job.nofly)}")
    for q in report["fields"][0]["launch"]:
        hd = "" if q["heading_deg"] is None else f", heading {q['heading_deg']:g}°"
        print(f"launch {q['id'] or '-'}: lat {q['lat']:.7f}, lon {q['lon']:.7f}{hd}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every subcommand."""
    ap = argparse.ArgumentParser(
        prog="swathwing",
        description="Minimum-turn survey missions for teams of fixed-wing UAVs.",
    )
    ap.add_argument("--debug", action="store_true", help="print tracebacks of internal errors")
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")
    p = sub.add_parser(
        "inspect",
        help="show the fields, holes, no-fly zones and launch points of input files",
        description="Read field files (GeoJSON, KML, QGroundControl .plan, WKT), validate them "
        "and print per field its area, perimeter, vertices, holes, the no-fly zones and launch "
        "points found, and the local frame's centre.",
    )
    p.add_argument("files", nargs="+", metavar="FILE", help=".geojson/.json, .kml, .plan or .wkt")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    p.set_defaults(func=cmd_inspect)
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
