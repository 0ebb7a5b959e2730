"""Track benchmark: how precisely PX4 SITL flies swathwing's imaging legs (issues 16 and 18).

    .venv/bin/python tests/bench/bench_track.py [FIELD ...] [--lead-in 0,10,20,30]
        [--turn-radius 45] [--turn-step 60] [--wind 0,5/270] [--px4-params SET ...]
        [--spacing 50] [--first-instance 40] [--speed-factor 12] [--json OUT.json]
        [--logs DIR] [--transects]

Every combination of the fields, lead-ins (= run-outs), turn radii, turn steps, winds
(SPEED/FROM_DEG, 0 = calm) and PX4 parameter sets (`--px4-params "NPFG_PERIOD=7,NPFG_DAMPING=0.8"`,
"" = PX4's own) is planned with swathwing's CLI and flown in PX4 SITL (missions.flight: one
instance, `--first-instance`, one flight at a time). Default field: the 8.8 ha test field
(tests/data/flight-small), a few minutes of wall time a flight at 12x.

Per flight, from the raw flight log (all topics):
- per transect (imaging legs joined where they go straight on, `measure.transects`): the
  cross-track error at the first imaging metre and its largest value and RMS from there to the
  transect's end (`measure.transect_errors`), of the position PX4 estimated
  (vehicle_global_position: what the controller tracks, what a real aircraft logs, what
  `simulate` reports) and of the simulator's true position
  (vehicle_global_position_groundtruth, SITL only: what the camera really sees); and PX4's
  own cross-track error (npfg_status.signed_track_error) at the same moments;
- `simulate`'s figures (missions.flight.report.flown on the log): imaged fraction by photos
  with strips 1.0 and 1.1 lane spacings wide, xte max / RMS on the imaging legs;
- the plan's survey path (the mission polyline from the first imaging leg's start to the last
  one's end) and the bound LB = field area / lane spacing.

Prints one row a flight (with --transects also one a transect) and writes --json.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import io
import itertools
import json
import math
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from missions import rules  # noqa: E402
from missions.build.geometry import imaging_spans, mission_polyline  # noqa: E402
from missions.cli.main import main as swathwing  # noqa: E402
from missions.flight import measure  # noqa: E402
from missions.flight.fly import fly_sortie  # noqa: E402
from missions.flight.plandir import PlanDir, read_plan_dir  # noqa: E402
from missions.flight.report import flown, wind_ne  # noqa: E402
from missions.flight.sitl import Sitl  # noqa: E402
from missions.flight.ulog import read_flight  # noqa: E402

SMALL_FIELD = ROOT / "tests" / "data" / "flight-small" / "field.geojson"
TOPICS = [
    "vehicle_global_position",
    "vehicle_global_position_groundtruth",
    "npfg_status",
    "vehicle_attitude",
]


def survey_path(plan: PlanDir) -> float:
    """Planned survey path (m), summed over sorties: along each mission's polyline from the
    start of its first imaging span to the end of its last (`imaging_spans`, as PX4 flies)."""
    total = 0.0
    for v in plan.vehicles:
        for s in v.sorties:
            pts, camera = mission_polyline(list(s.items), plan.frame)
            spans = imaging_spans(pts, camera, rules.SWITCH_DISTANCE_M, cascade=False)
            if spans:
                total += spans[-1][1] - spans[0][0]
    return total


def _params(text: str) -> dict[str, str]:
    out = {}
    for part in filter(None, (p.strip() for p in text.split(","))):
        name, sep, value = part.partition("=")
        if not sep or not name.isidentifier():
            raise SystemExit(f"--px4-params {text!r}: expected NAME=VALUE[,NAME=VALUE...]")
        out[name.upper()] = value
    return out


def _wind(text: str) -> tuple[float, float] | None:
    speed, _, from_deg = text.partition("/")
    if float(speed) == 0:
        return None
    return float(speed), float(from_deg or 0.0)


def _local(plan: PlanDir, d: dict, lat: str = "lat", lon: str = "lon") -> tuple:
    ok = np.isfinite(d[lat]) & np.isfinite(d[lon]) & (d[lat] != 0)
    x, y = plan.frame.to_local(d[lon][ok].astype(float), d[lat][ok].astype(float))
    return d["timestamp"][ok] / 1e6, np.column_stack((x, y))


def _roll_deg(att: dict) -> np.ndarray:
    q0, q1, q2, q3 = (att[f"q[{i}]"] for i in range(4))
    return np.degrees(np.arctan2(2 * (q0 * q1 + q2 * q3), 1 - 2 * (q1**2 + q2**2)))


def measure_log(plan: PlanDir, log: Path) -> tuple[list[dict], dict]:
    """Per transect of the plan's first vehicle's first sortie: estimated and true
    cross-track errors, and PX4's own, as the module docstring says; and the flight's largest
    roll and NPFG's period (median, as it adapted it)."""
    from pyulog import ULog

    u = ULog(str(log), message_name_filter_list=TOPICS)
    topics = {d.name: d.data for d in u.data_list if d.multi_id == 0}
    extra = {}
    if "vehicle_attitude" in topics:
        extra["roll_max_deg"] = round(float(np.abs(_roll_deg(topics["vehicle_attitude"])).max()), 1)
    lines = measure.transects(plan.vehicles[0].sorties[0].legs)
    te, pe = _local(plan, topics["vehicle_global_position"])
    est = measure.transect_errors(te, pe, lines)
    gt_data = topics.get("vehicle_global_position_groundtruth")
    truth = (
        measure.transect_errors(*_local(plan, gt_data), lines) if gt_data else [None] * len(lines)
    )
    # where the camera came on and went off, along each transect, from its start and end
    # (the camera-on interval whose start is nearest the transect's start)
    flight = read_flight(log)
    x, y = plan.frame.to_local(flight.track_lon, flight.track_lat)
    ends = []
    for t0, t1 in flight.camera_on():
        p0 = np.array([np.interp(t0, flight.track_t, x), np.interp(t0, flight.track_t, y)])
        p1 = np.array([np.interp(t1, flight.track_t, x), np.interp(t1, flight.track_t, y)])
        ends.append((p0, p1))
    nz = topics.get("npfg_status")
    if nz is not None:
        extra["npfg_period_s"] = round(float(np.median(nz["adapted_period"])), 2)
    rows = []
    for k, (line, e, g) in enumerate(zip(lines, est, truth, strict=True)):
        row: dict = {"transect": k, "length_m": round(line.length, 1)}
        if e is not None:
            row.update({f"est_{n}": e[n] for n in ("xte_first_m", "xte_max_m", "xte_rms_m")})
            if nz is not None:
                tn = nz["timestamp"] / 1e6
                # PX4's sign: right of the path positive; ours: left positive
                row["px4_xte_first_m"] = round(
                    -float(np.interp(e["t_first_s"], tn, nz["signed_track_error"])), 3
                )
        a, b = np.asarray(line.coords[0]), np.asarray(line.coords[-1])
        d = (b - a) / line.length
        if ends:
            p0, p1 = min(ends, key=lambda e: float(np.hypot(*(e[0] - a))))
            if np.hypot(*(p0 - a)) < 60.0:
                row["camera_on_m"] = round(float((p0 - a) @ d), 1)  # + = late
                row["camera_off_m"] = round(float((p1 - b) @ d), 1)  # - = early
        if g is not None:
            row.update({f"true_{n}": g[n] for n in ("xte_first_m", "xte_max_m", "xte_rms_m")})
        rows.append(row)
    return rows, extra


def fly_one(
    plan_dir: Path,
    log: Path,
    wind: tuple[float, float] | None,
    params: dict,
    first: int,
    speed_factor: float,
) -> dict:
    plan = read_plan_dir(plan_dir)
    s = plan.vehicles[0].sorties[0]
    t0 = time.monotonic()
    limit = 2.0 * (s.planned_time_s or 900.0) + 600.0
    with Sitl(
        [s.home],
        first=first,
        wind_ne=wind_ne(*wind) if wind else (0.0, 0.0),
        speed_factor=speed_factor,
        timeout_s=limit / speed_factor * 1.5 + 120.0,
        params=params,
    ) as sitl:
        r = fly_sortie(
            sitl.instances[0],
            s.items,
            1,
            log,
            fence=s.fence,
            sim_limit_s=limit,
            planned_s=s.planned_time_s or 0.0,
        )
    return {
        "armed": r.armed,
        "landed": r.landed,
        "error": r.error,
        "wall_s": round(time.monotonic() - t0, 1),
    }


def _fmt(row: dict, key: str) -> str:
    return "   -" if row.get(key) is None else f"{row[key]:4.2f}"


def _num(x: float | None) -> str:
    return "    -" if x is None else f"{x:5.1f}"


def _stat(rows: list[dict], key: str, how: str) -> float | None:
    vals = [abs(r[key]) for r in rows if r.get(key) is not None]
    if not vals:
        return None
    return round(max(vals) if how == "max" else statistics.median(vals), 2)


def main() -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("fields", nargs="*", type=Path, default=[SMALL_FIELD])
    ap.add_argument("--lead-in", default=f"{rules.LEAD_IN_M:g}", help="comma-separated metres")
    ap.add_argument(
        "--turn-radius", default="45", help="comma-separated metres (0: the field's own)"
    )
    ap.add_argument(
        "--turn-step", default=f"{rules.TURN_STEP_DEG:g}", help="comma-separated degrees"
    )
    ap.add_argument("--wind", default="0", help="comma-separated SPEED/FROM_DEG (0: calm)")
    ap.add_argument(
        "--px4-params",
        action="append",
        default=None,
        help='a parameter set "NAME=VALUE,..." ("" = stock); repeat for several',
    )
    ap.add_argument("--spacing", type=float, default=50.0, help="0: the field's own")
    ap.add_argument("--plan-args", default="", help="more `swathwing plan` options (one string)")
    ap.add_argument("--first-instance", type=int, default=40)
    ap.add_argument("--speed-factor", type=float, default=12.0)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--logs", type=Path, help="keep the raw flight logs here")
    ap.add_argument("--transects", action="store_true", help="print one row a transect too")
    ap.add_argument(
        "--plan-only", action="store_true", help="plan only: the survey path and LB, no flight"
    )
    args = ap.parse_args()

    nums = lambda text: [float(x) for x in text.split(",") if x.strip()]  # noqa: E731
    combos = list(
        itertools.product(
            args.fields,
            nums(args.turn_radius),
            nums(args.turn_step),
            nums(args.lead_in),
            args.wind.split(","),
            args.px4_params or [""],
        )
    )
    results = []
    print(
        f"{'field':18} {'R':>3} {'step':>4} {'lead':>4} {'wind':>6} {'params':24} "
        f"{'first est/true/px4':>18} {'max est/true':>12} {'rms':>5} {'img1.1':>7} "
        f"{'path/LB':>7} {'roll':>4} {'P':>4} {'cam on/off':>10} {'wall':>5}",
        flush=True,
    )
    with tempfile.TemporaryDirectory(prefix="bench-track-") as tmp:
        for n, (field, radius, step, lead, wind_text, ptext) in enumerate(combos):
            out = Path(tmp) / f"plan-{n}"
            cmd = [
                "plan",
                str(field),
                "-o",
                str(out),
                "--no-preview",
                "--quiet",
                *(["--spacing", f"{args.spacing:g}"] if args.spacing > 0 else []),
                *(["--turn-radius", f"{radius:g}"] if radius > 0 else []),
                "--lead-in",
                f"{lead:g}",
                "--turn-step",
                f"{step:g}",
                *args.plan_args.split(),
            ]
            with contextlib.redirect_stdout(io.StringIO()):
                code = swathwing(cmd)
            if code != 0:
                print(f"plan failed ({code}): {' '.join(cmd)}", file=sys.stderr)
                return 1
            params, wind = _params(ptext), _wind(wind_text)
            log = (args.logs or Path(tmp)) / f"flight-{n}.ulg"
            log.parent.mkdir(parents=True, exist_ok=True)
            flight = (
                {"armed": False, "landed": True, "error": None, "wall_s": 0.0}
                if args.plan_only
                else fly_one(out, log, wind, params, args.first_instance, args.speed_factor)
            )
            plan = read_plan_dir(out)
            row = {
                "field": field.stem,
                "turn_radius_m": radius,
                "turn_step_deg": step,
                "lead_in_m": lead,
                "wind": wind_text,
                "px4_params": params,
                **flight,
                "survey_path_m": round(survey_path(plan), 1),
                "lb_m": round(plan.area.area / plan.spacing_m, 1),
            }
            row["path_over_lb"] = round(row["survey_path_m"] / row["lb_m"], 4)
            if flight["armed"] and log.is_file():
                tr, extra = measure_log(plan, log)
                row.update(extra)
                rep = flown([log], out, write=False)
                row.update(
                    transects=tr,
                    imaged_fraction=rep["imaged_fraction"],
                    imaged_fraction_tolerant=rep["imaged_fraction_tolerant"],
                    xte_max_m=rep["xte_max_m"],
                    xte_rms_m=rep["xte_rms_m"],
                    flight_time_s=rep["flight_time_s"],
                )
                for key in ("camera_on_m", "camera_off_m"):
                    vals = [t[key] for t in tr if key in t]
                    row[f"{key}_median"] = round(statistics.median(vals), 1) if vals else None
                for key in (
                    "est_xte_first_m",
                    "true_xte_first_m",
                    "px4_xte_first_m",
                    "est_xte_max_m",
                    "true_xte_max_m",
                ):
                    row[f"{key}_max"] = _stat(tr, key, "max")
                    row[f"{key}_median"] = _stat(tr, key, "median")
            results.append(row)
            f = functools.partial(_fmt, row)
            print(
                f"{field.stem[:18]:18} {radius:3.0f} {step:4.0f} {lead:4.0f} {wind_text:>6} "
                f"{(ptext or 'stock')[:24]:24} "
                f"{f('est_xte_first_m_max')}/{f('true_xte_first_m_max')}/{f('px4_xte_first_m_max')}"
                f"     {f('est_xte_max_m_max')}/{f('true_xte_max_m_max')} {f('xte_rms_m')} "
                f"{row.get('imaged_fraction_tolerant', math.nan):7.4f} {row['path_over_lb']:7.4f} "
                f"{row.get('roll_max_deg', math.nan):4.0f} {row.get('npfg_period_s', math.nan):4.1f} "
                f"{_num(row.get('camera_on_m_median'))}{_num(row.get('camera_off_m_median'))} "
                f"{flight['wall_s']:5.0f}" + ("" if flight["landed"] else f"  {flight['error']}"),
                flush=True,
            )
            if args.transects:
                for t in row.get("transects", []):
                    print("    " + " ".join(f"{k}={v}" for k, v in t.items()), flush=True)
            if args.json:
                args.json.write_text(json.dumps(results, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
