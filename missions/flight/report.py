"""`simulate` and `flown`: what a team's flights imaged, measured from PX4's flight logs.

`simulate` flies the missions of a plan directory in PX4 SITL (one instance per vehicle, all
at once, each vehicle's sorties in order) and measures the logs; `flown` measures logs that
exist (from SITL or real aircraft). Both return the same report and write it into the
directory as flown.json (figures) and flown.geojson (tracks, camera-on legs, photos, gaps, in
lon/lat), atomically.

The report (flown.json), for the team and per vehicle (`vehicles`, each with its `sorties`):

- `imaged_fraction`, `imaged_fraction_tolerant`: photos, strips 1.0 and 1.1 lane spacings wide;
  `imaged_fraction_track`, `imaged_fraction_track_tolerant`: the track while a camera-on item
  was in force. The team's over the field (holes and no-fly zones excluded), a vehicle's over
  its cells (plan.geojson) when it is one of a team;
- `xte_max_m`, `xte_rms_m`: distance of the track flown while imaging to the nearest planned
  imaging leg (each leg's line extended 50 m both ways, so that a camera switched a little
  early or late is measured across the leg);
- `flight_time_s` (takeoff to touchdown, summed over a vehicle's sorties; the team's: its
  longest vehicle) and `planned_flight_time_s` (summary.json); `distance_m` (track length,
  takeoff to touchdown); `photos` and `planned_photos`;
- `first_photo_max_m`, `last_photo_max_m`: the largest distance, early or late, of a planned
  imaging leg's first photo from its start and of its last photo from its end;
- `planned_coverage_fraction` and `predicted_imaged_fraction`: the plan's own figures
  (summary.json): the file's geometry, and its prediction of `imaged_fraction`;
- `armed`, `landed` (every sortie), `error` (what went wrong, with PX4's reason);
- the team's `gaps` and `gaps_tolerant`: the field left unimaged (count, area, largest), drawn
  in flown.geojson with role "gap".
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from shapely.geometry import LineString, MultiLineString, MultiPoint, Polygon
from shapely.geometry.base import BaseGeometry

from missions.files.atomic import OutputDir
from missions.files.drawing import feature_collection
from missions.flight import measure
from missions.flight.errors import FlightError
from missions.flight.plandir import PlanDir, Sortie, Vehicle, read_plan_dir
from missions.flight.ulog import FlightLog, read_flight, trim

TOLERANT = 1.1
"""The wider strip (x lane spacing) that closes the seams between strips that only touch."""

Progress = Callable[[int, int, float, float], None]
"""progress(vehicle id, sortie, simulated seconds since its arming, planned seconds of the
sortie); calls are serialised."""


@dataclass
class _Flight:
    """One sortie's log in the plan's local frame."""

    sortie: Sortie
    log: FlightLog | None
    error: str | None = None
    t: np.ndarray | None = None
    xy: np.ndarray | None = None
    photos: np.ndarray | None = None
    photo_lines: list[LineString] | None = None
    photo_headings: np.ndarray | None = None
    camera_lines: list[LineString] | None = None
    xte: np.ndarray | None = None
    distance_m: float = 0.0


def wind_ne(speed_mps: float, from_deg: float) -> tuple[float, float]:
    """The air's velocity (north, east, m/s) of a wind of `speed_mps` blowing FROM `from_deg`
    (degrees clockwise from north): a wind from the west (270) blows east."""
    to = math.radians(from_deg + 180.0)
    return speed_mps * math.cos(to), speed_mps * math.sin(to)


# ----------------------------------------------------------------------------- measuring


def _local_flight(plan: PlanDir, sortie: Sortie, log: FlightLog) -> _Flight:
    f = _Flight(sortie, log)
    frame, trig = plan.frame, sortie.trigger_m or plan.trigger_m
    x, y = frame.to_local(log.track_lon, log.track_lat)
    f.t, f.xy = log.track_t, np.column_stack((x, y))
    px, py = frame.to_local(log.photo_lon, log.photo_lat)
    f.photos = np.column_stack((px, py)).reshape(-1, 2)
    # a lone photo's strip lies along the direction flown at that moment
    hdg = measure.headings(f.xy)
    k = np.clip(np.searchsorted(f.t, log.photo_t), 0, max(0, len(f.t) - 1))
    f.photo_lines = measure.photo_lines(f.photos, trig, hdg[k].tolist() if len(hdg) else None)
    f.photo_headings = hdg[k] if len(hdg) else None
    on = log.camera_on()
    if not log.camera and len(log.photo_t):
        # no vehicle_command in the log: the camera counts as on from each run's first photo
        # to its last
        on, start = [], 0
        for run in measure.photo_runs(f.photos, trig):
            on.append((float(log.photo_t[start]), float(log.photo_t[start + len(run) - 1])))
            start += len(run)
    f.camera_lines = measure.split_by_time(f.t, f.xy, on)
    imaging = measure.points_in(f.t, on)
    f.xte = measure.cross_track(f.xy[imaging], list(sortie.legs))
    f.distance_m = sum(
        measure.path_length(f.xy[(f.t >= t0) & (f.t <= (math.inf if t1 is None else t1))])
        for t0, t1 in log.airborne
    )
    return f


def _fractions(lines_photo: list, lines_track: list, area: BaseGeometry, spacing: float) -> dict:
    out = {}
    for key, lines in (("", lines_photo), ("_track", lines_track)):
        for suffix, factor in (("", 1.0), ("_tolerant", TOLERANT)):
            imaged = measure.footprint(lines, spacing * factor)
            out[f"imaged_fraction{key}{suffix}"] = round(measure.imaged_fraction(imaged, area), 6)
    return out


def _xte(values: list[np.ndarray]) -> dict:
    v = np.concatenate(values) if values else np.empty(0)
    if not len(v):
        return {"xte_max_m": None, "xte_rms_m": None}
    return {
        "xte_max_m": round(float(v.max()), 3),
        "xte_rms_m": round(float(np.sqrt(np.mean(v**2))), 3),
    }


def _gap_summary(polys: list) -> dict:
    return {
        "count": len(polys),
        "area_m2": round(float(sum(p.area for p in polys)), 1),
        "largest_m2": round(float(polys[0].area), 1) if polys else 0.0,
    }


def _ends(ends: list[np.ndarray]) -> dict:
    """The photos at the transects' ends (`measure.photo_ends`): the largest distance of a
    first photo from its transect's start and of a last photo from its end, either way."""
    both = np.vstack(ends) if ends else np.empty((0, 2))
    both = both[~np.isnan(both).any(axis=1)]
    if not len(both):
        return {"first_photo_max_m": None, "last_photo_max_m": None}
    return {
        "first_photo_max_m": round(float(np.abs(both[:, 0]).max()), 2),
        "last_photo_max_m": round(float(np.abs(both[:, 1]).max()), 2),
    }


def _round(x: float | None, nd: int = 1) -> float | None:
    return None if x is None else round(float(x), nd)


def _vehicle_report(plan: PlanDir, v: Vehicle, flights: list[_Flight], sysid: int | None) -> dict:
    logs = [f.log for f in flights if f.log is not None]
    # a flight stopped in the air (a time limit) still imaged what it flew
    good = [f for f in flights if f.log is not None]
    area = plan.cells.get(v.id, plan.area) if len(plan.vehicles) > 1 else plan.area
    photo_lines = [ln for f in good for ln in f.photo_lines or []]
    track_lines = [ln for f in good for ln in f.camera_lines or []]
    times = [f.log.flight_time_s for f in flights if f.log is not None]
    sorties = []
    for f in flights:
        log = f.log
        sorties.append(
            {
                "sortie": f.sortie.number,
                "plan": f.sortie.path.name,
                "log": None if log is None else log.path,
                "armed": bool(log and log.armed),
                "landed": bool(log and log.landed),
                "mission_finished": bool(log and log.mission_finished),
                "flight_time_s": _round(log.flight_time_s if log else None),
                "planned_flight_time_s": _round(f.sortie.planned_time_s),
                "distance_m": round(f.distance_m, 1),
                "photos": 0 if log is None else len(log.photo_t),
                "photo_source": None if log is None else log.photo_source,
                **_xte([f.xte] if f.xte is not None else []),
                "error": f.error,
            }
        )
    errors = [f"sortie {s['sortie']}: {s['error']}" for s in sorties if s["error"]]
    ends = [
        measure.photo_ends(f.photos, list(f.sortie.legs), plan.spacing_m / 2, f.photo_headings)
        for f in good
        if f.photos is not None
    ]
    return {
        "id": v.id,
        "sysid": sysid,
        "armed": bool(sorties) and all(s["armed"] for s in sorties),
        "landed": bool(sorties) and all(s["landed"] for s in sorties),
        **_fractions(photo_lines, track_lines, area, plan.spacing_m),
        **_xte([f.xte for f in good if f.xte is not None]),
        "flight_time_s": _round(sum(t for t in times if t is not None)) if times else None,
        "planned_flight_time_s": _round(v.planned_time_s),
        "distance_m": round(sum(f.distance_m for f in flights), 1),
        "photos": int(sum(len(log.photo_t) for log in logs)),
        "planned_photos": v.planned_photos,
        **_ends(ends),
        "sorties": sorties,
        "error": "; ".join(errors) or None,
    }


def _report(
    plan: PlanDir, flights: Mapping[int, list[_Flight]], sysids: Mapping[int, int | None]
) -> tuple[dict, list[tuple[dict, BaseGeometry]], list[Polygon]]:
    """The report (flown.json), the features of flown.geojson and the tolerant gaps."""
    vehicles = [_vehicle_report(plan, v, flights[v.id], sysids.get(v.id)) for v in plan.vehicles]
    every = [f for v in plan.vehicles for f in flights[v.id] if f.log is not None]
    photo_lines = [ln for f in every for ln in f.photo_lines or []]
    track_lines = [ln for f in every for ln in f.camera_lines or []]
    sp = plan.spacing_m
    imaged = measure.footprint(photo_lines, sp)
    imaged_tol = measure.footprint(photo_lines, sp * TOLERANT)
    gaps = measure.gaps(plan.area, imaged)
    gaps_tol = measure.gaps(plan.area, imaged_tol)
    times = [v["flight_time_s"] for v in vehicles if v["flight_time_s"] is not None]
    planned_times = [v["planned_flight_time_s"] for v in vehicles if v["planned_flight_time_s"]]
    planned_photos = [v["planned_photos"] for v in vehicles if v["planned_photos"] is not None]
    report = {
        "plan_dir": str(plan.path),
        "lane_spacing_m": round(sp, 3),
        "trigger_distance_m": round(plan.trigger_m, 3),
        "area_m2": round(plan.area.area, 1),
        "planned_coverage_fraction": plan.planned_coverage,
        # the plan's prediction of `imaged_fraction` (PX4's tracking error and the photos' reach)
        "predicted_imaged_fraction": plan.summary.get("predicted_imaged_fraction"),
        # photos, strips one lane spacing wide (the project's measure of a flight)
        "imaged_fraction": round(measure.imaged_fraction(imaged, plan.area), 6),
        "imaged_fraction_tolerant": round(measure.imaged_fraction(imaged_tol, plan.area), 6),
        **{
            k: val
            for k, val in _fractions([], track_lines, plan.area, sp).items()
            if k.startswith("imaged_fraction_track")
        },
        "armed": all(v["armed"] for v in vehicles),
        "landed": all(v["landed"] for v in vehicles),
        **_xte([f.xte for f in every if f.xte is not None]),
        # the team's makespan: its longest vehicle
        "flight_time_s": max(times) if times else None,
        "planned_flight_time_s": max(planned_times) if planned_times else None,
        "distance_m": round(sum(v["distance_m"] for v in vehicles), 1),
        "photos": sum(v["photos"] for v in vehicles),
        "planned_photos": sum(planned_photos) if planned_photos else None,
        **{
            k: max((v[k] for v in vehicles if v[k] is not None), default=None)
            for k in ("first_photo_max_m", "last_photo_max_m")
        },
        "gaps": _gap_summary(gaps),
        "gaps_tolerant": _gap_summary(gaps_tol),
        "vehicles": vehicles,
    }
    feats: list[tuple[dict, BaseGeometry]] = []
    for v in plan.vehicles:
        for f in flights[v.id]:
            if f.log is None or f.xy is None:
                continue
            tag = {"vehicle": v.id, "sortie": f.sortie.number}
            if len(f.xy) >= 2:
                # simplified to 0.2 m: the log's track has points every 0.1 m
                feats.append(({"role": "track", **tag}, LineString(f.xy).simplify(0.2)))
            if f.camera_lines:
                lines = MultiLineString(f.camera_lines).simplify(0.2)
                feats.append(({"role": "camera_on", **tag}, lines))
            if f.photos is not None and len(f.photos):
                feats.append(
                    ({"role": "photos", "count": len(f.photos), **tag}, MultiPoint(f.photos))
                )
    for strip, polys in ((1.0, gaps), (TOLERANT, gaps_tol)):
        for k, p in enumerate(polys):
            props = {"role": "gap", "strip_factor": strip, "index": k, "area_m2": round(p.area, 2)}
            feats.append((props, p))
    return report, feats, gaps_tol


def _write(out_dir: Path, report: dict, doc: dict, logs: Mapping[str, Path] | None = None) -> None:
    with OutputDir(out_dir) as stage:
        for name, src in (logs or {}).items():
            (stage / "logs").mkdir(exist_ok=True)
            trim(src, stage / "logs" / name)
        (stage / "flown.geojson").write_text(json.dumps(doc))
        (stage / "flown.json").write_text(json.dumps(report, indent=1) + "\n")


def _measure_logs(
    plan: PlanDir, assigned: Mapping[int, list[tuple[Sortie, FlightLog | None, str | None]]]
) -> dict[int, list[_Flight]]:
    out = {}
    for v in plan.vehicles:
        out[v.id] = [
            _local_flight(plan, s, log) if log is not None else _Flight(s, None, err)
            for s, log, err in assigned[v.id]
        ]
        for f, (_, _, err) in zip(out[v.id], assigned[v.id], strict=True):
            f.error = err
    return out


# ----------------------------------------------------------------------------- flown


def _match(
    plan: PlanDir, logs: Sequence[FlightLog], sysids: Mapping[int, int] | None
) -> tuple[dict[int, list[FlightLog]], str]:
    """Each vehicle's logs, in the order given, and how they were matched."""
    ids = [v.id for v in plan.vehicles]
    got = [log.sysid for log in logs]
    known = sorted({s for s in got if s is not None})
    if sysids:
        unknown = sorted(set(sysids) - set(ids))
        if unknown:
            raise FlightError(f"sysids name vehicle {unknown[0]}, but the plan has no such vehicle")
        by_sysid = {s: v for v, s in sysids.items()}
        how = "by MAV_SYS_ID, as given"
    elif None not in got and set(known) <= set(ids):
        by_sysid, how = {v: v for v in ids}, "by MAV_SYS_ID (vehicle K flew as sysid K)"
    elif None not in got and len(known) == len(ids):
        # PX4 SITL instance i flies as sysid i + 1: the lowest sysid is vehicle 1, and so on
        by_sysid = dict(zip(known, ids, strict=True))
        how = "by MAV_SYS_ID in ascending order (lowest sysid = vehicle 1)"
    else:
        out: dict[int, list[FlightLog]] = {v: [] for v in ids}
        queue = [(v.id, s) for v in plan.vehicles for s in v.sorties]
        if len(logs) > len(queue):
            raise FlightError(f"{len(logs)} logs for {len(queue)} missions of the plan")
        for log, (vid, _) in zip(logs, queue, strict=False):
            out[vid].append(log)
        return out, "by order (vehicle 1's sorties first, then vehicle 2's, ...)"
    out = {v: [] for v in ids}
    for log in logs:
        found = by_sysid.get(log.sysid) if log.sysid is not None else None
        if found is None:
            raise FlightError(f"{log.path}: sysid {log.sysid} is none of the plan's vehicles")
        out[found].append(log)
    return out, how


def flown(
    logs: Sequence[str | os.PathLike[str]],
    plan_dir: str | os.PathLike[str],
    *,
    refly_dir: str | os.PathLike[str] | None = None,
    sysids: Mapping[int, int] | None = None,
    out_dir: str | os.PathLike[str] | None = None,
    write: bool = True,
) -> dict:
    """Measure existing flight logs (ULog) against the plan in `plan_dir`; the report, also
    written to OUT_DIR (default: the plan directory) as flown.json and flown.geojson.

    A log goes to the vehicle whose id is its MAV_SYS_ID; logs whose sysids are not vehicle
    ids but one per vehicle go by ascending sysid (PX4 SITL instance i flies as i + 1); logs
    without sysids go by order, vehicle 1's sorties first. `sysids` (vehicle -> sysid)
    overrides. A vehicle's logs are its sorties, in the order given. `refly_dir`: also plan
    a mission that images only the gaps (`refly.write_refly`) into it; the report's `refly`
    says what was written (or why nothing was).
    """
    if not logs:
        raise FlightError("no flight log given")
    plan = read_plan_dir(Path(plan_dir))
    read = [read_flight(p) for p in logs]
    matched, how = _match(plan, read, sysids)
    assigned = {}
    for v in plan.vehicles:
        mine = matched[v.id]
        if len(mine) > len(v.sorties):
            raise FlightError(
                f"vehicle {v.id}: {len(mine)} logs for {len(v.sorties)} sortie(s): "
                f"{', '.join(log.path for log in mine)}"
            )
        assigned[v.id] = [
            (s, mine[j] if j < len(mine) else None, None if j < len(mine) else "no log")
            for j, s in enumerate(v.sorties)
        ]
    flights = _measure_logs(plan, assigned)
    sysid_of = {v: logs_[0].sysid for v, logs_ in matched.items() if logs_}
    report, feats, gaps = _report(plan, flights, sysid_of)
    report = {"source": "flown", "matched": how, **report}
    if refly_dir is not None:
        from missions.flight.refly import write_refly

        report["refly"] = write_refly(plan, gaps, Path(refly_dir))
    if write:
        _write(
            Path(out_dir) if out_dir is not None else plan.path,
            report,
            feature_collection(plan.frame, feats),
        )
    return report


# ----------------------------------------------------------------------------- simulate


def _param_errors(
    log: FlightLog, params: Mapping[str, str | float | int] | None, error: str | None
) -> str | None:
    """`error`, with what the flight log says PX4 did not take of `params` (a name it does
    not know, or another value: PX4 ignores a bad PX4_PARAM_* and flies on)."""
    said = [error] if error else []
    for name, value in (params or {}).items():
        got = log.parameters.get(name)
        if got is None:
            said.append(f"PX4 has no parameter {name}")
        elif not math.isclose(float(got), float(value), rel_tol=1e-6, abs_tol=1e-6):
            said.append(f"PX4 flew with {name} = {got:g}, not {value}")
    return "; ".join(said) or None


def simulate(
    out_dir: str | os.PathLike[str],
    *,
    px4: str | os.PathLike[str] | None = None,
    wind: tuple[float, float] | None = None,
    speed_factor: float = 12.0,
    timeout_s: float | None = None,
    first_instance: int = 0,
    sim_limit_s: float | None = None,
    params: Mapping[str, str | float | int] | None = None,
    progress: Progress | None = None,
    keep_logs: bool = True,
) -> dict:
    """Fly the plan in OUT_DIR in PX4 SITL and measure what it imaged; the report, also
    written to OUT_DIR as flown.json and flown.geojson (and the flight logs, trimmed to the
    topics measured, as logs/vehicle-K[-sortie-J].ulg if `keep_logs`).

    One PX4 instance per vehicle (instances `first_instance`, ...; sysid = instance + 1), all
    flying at once; each vehicle's sorties are uploaded (swathwing's own upload, read back),
    flown and landed in order, PX4 running on between them. `wind`: (speed m/s, direction it
    blows FROM in degrees clockwise from north). `speed_factor`: PX4_SIM_SPEED_FACTOR.
    `sim_limit_s`: simulated seconds a sortie may take from arming (default twice its planned
    time plus 600 s); `timeout_s`: the wall-clock bound of every PX4 process (default: from
    the limits and the speed factor). `params`: PX4 parameters set at boot (NAME -> value),
    over the SITL airframe's own (`sitl.PARAMS` stay: the camera trigger, the log profile).
    A vehicle that is refused (upload or arming, with
    PX4's reason) or does not land is reported so; later sorties of it are not flown.
    """
    from missions.flight.fly import fly_sortie
    from missions.flight.sitl import Sitl

    plan = read_plan_dir(Path(out_dir))
    limits = {
        (v.id, s.number): sim_limit_s or 2.0 * (s.planned_time_s or 1800.0) + 600.0
        for v in plan.vehicles
        for s in v.sorties
    }
    if timeout_s is None:
        longest = max(sum(limits[(v.id, s.number)] for s in v.sorties) for v in plan.vehicles)
        timeout_s = 1.5 * longest / speed_factor + 120.0 * len(plan.vehicles) + 120.0
    n, e = wind_ne(*wind) if wind else (0.0, 0.0)
    homes = [v.sorties[0].home for v in plan.vehicles]
    lock = threading.Lock()
    t0 = time.monotonic()

    def tell(sysid: int, sortie: int, sim_s: float, planned_s: float) -> None:
        if progress is not None:
            with lock:
                progress(vid_of[sysid], sortie, sim_s, planned_s)

    with tempfile.TemporaryDirectory(prefix="swathwing-flights-") as tmp:
        results: dict[int, list] = {}
        with Sitl(
            homes,
            px4=px4,
            first=first_instance,
            wind_ne=(n, e),
            speed_factor=speed_factor,
            timeout_s=timeout_s,
            params=params,
        ) as sitl:
            vid_of = {
                inst.sysid: v.id for inst, v in zip(sitl.instances, plan.vehicles, strict=True)
            }

            def run(inst: Any, v: Vehicle) -> None:
                mine = results.setdefault(v.id, [])
                try:
                    for s in v.sorties:
                        r = fly_sortie(
                            inst,
                            s.items,
                            s.number,
                            Path(tmp) / f"{v.id}-{s.number}.ulg",
                            fence=s.fence,
                            sim_limit_s=limits[(v.id, s.number)],
                            planned_s=s.planned_time_s or 0.0,
                            progress=tell,
                        )
                        mine.append(r)
                        if not r.landed:
                            break
                except Exception as exc:  # one vehicle's failure must not hide the others'
                    mine.append(exc)

            threads = [
                threading.Thread(target=run, args=(inst, v), name=f"vehicle {v.id}", daemon=True)
                for inst, v in zip(sitl.instances, plan.vehicles, strict=True)
            ]
            for th in threads:
                th.start()
            for th in threads:
                th.join()
        wall = time.monotonic() - t0
        assigned, copies = {}, {}
        for v in plan.vehicles:
            rows: list[tuple[Sortie, FlightLog | None, str | None]] = []
            for j, s in enumerate(v.sorties):
                rs = results.get(v.id, [])
                r = rs[j] if j < len(rs) else None
                if r is None:
                    rows.append((s, None, "not flown (an earlier sortie failed)"))
                elif isinstance(r, Exception):
                    rows.append((s, None, f"internal error: {r!r}"))
                elif r.log is None:
                    rows.append((s, None, r.error or "no flight log"))
                else:
                    try:
                        log = read_flight(r.log, need_photos=False)
                    except FlightError as exc:  # PX4 cut short: that vehicle's result
                        rows.append((s, None, f"{r.error + '; ' if r.error else ''}{exc}"))
                        continue
                    rows.append((s, log, _param_errors(log, params, r.error)))
                    copies[s.path.name.removesuffix(".plan") + ".ulg"] = r.log
            assigned[v.id] = rows
        flights = _measure_logs(plan, assigned)
        sysids = {v.id: first_instance + k + 1 for k, v in enumerate(plan.vehicles)}
        report, feats, _ = _report(plan, flights, sysids)
        report = {
            "source": "simulate",
            **report,
            "simulation": {
                "px4": str(sitl.root),
                "first_instance": first_instance,
                "speed_factor": speed_factor,
                "px4_params": {k: str(v) for k, v in (params or {}).items()},
                "wind": {
                    "speed_mps": wind[0] if wind else 0.0,
                    "from_deg": wind[1] if wind else None,
                    "north_mps": round(n, 3),
                    "east_mps": round(e, 3),
                },
                "wall_time_s": round(wall, 1),
            },
        }
        if keep_logs:
            for v in report["vehicles"]:
                for s in v["sorties"]:
                    name = s["plan"].removesuffix(".plan") + ".ulg"
                    s["log"] = f"logs/{name}" if name in copies else None
        _write(
            Path(out_dir),
            report,
            feature_collection(plan.frame, feats),
            copies if keep_logs else {},
        )
    return report
