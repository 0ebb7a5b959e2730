"""`upload`, `standin`, `simulate` and `flown`: missions to autopilots, flights measured."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from geo.errors import InputError
from missions.cli.common import (
    _Bars,
    _count,
    _examples,
    _Help,
    _num,
    _pct,
    _positive,
    _px4_param,
    _wind,
)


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
    if report.get("first_photo_max_m") is not None:
        print(
            f"photos at the transect ends: every first one within "
            f"{report['first_photo_max_m']:.1f} m of its start, every last one within "
            f"{report['last_photo_max_m']:.1f} m of its end"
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
            params=dict(args.px4_param),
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
        epilog=_examples(
            "simulate out",
            "simulate out-team --wind 5/270 --speed-factor 12 --json",
            "simulate out --px4-param NPFG_PERIOD=5",
        ),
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
        "--px4-param",
        type=_px4_param,
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="set a PX4 parameter at boot, e.g. your airframe's tuning; repeat for several "
        "(default: PX4's own). Imaging legs within 2 m of the line in calm air: "
        "NPFG_PERIOD=5 (README, 'Flying the lines')",
    )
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
