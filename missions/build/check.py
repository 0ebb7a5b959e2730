"""The DESIGN.md rules, checked on mission items with the project's own geometry."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import shapely
from shapely import LineString, Polygon
from shapely.geometry.base import BaseGeometry
from shapely.ops import unary_union

from geo.frame import LocalFrame
from missions import rules
from missions.build.geometry import (
    Switch,
    fillet_violations,
    imaging_in_fillets,
    imaging_spans,
    mission_polyline,
    span_polyline,
)
from missions.item import DO_SET_CAM_TRIGG_DIST, NAV_LAND, NAV_TAKEOFF, MissionItem
from missions.terrain.dem import Ground
from missions.terrain.imaging import positional_alts, span_heights, strip
from planner.tolerance import LENGTH_EPS

# Stations along imaging legs where the footprint's width follows the flown height (m).
TERRAIN_STATION_M = 25.0


def check_missions(
    missions: Sequence[Sequence[MissionItem]],
    frame: LocalFrame,
    fields: Sequence[Polygon],
    spacing: float,
    radius: float,
    *,
    nofly: Sequence[Polygon] = (),
    switch: Switch = rules.SWITCH_DISTANCE_M,
    trigger: float | None = None,
    tracking: float = rules.TRACKING_ERROR_M,
    ground: Ground | None = None,
    spacing_height: float | None = None,
) -> dict:
    """Coverage, imaging over holes, no-fly intrusion, fillets and landing of every mission.

    Where no-fly zones cover part of the fields, the report adds that part
    (`nofly_field_fraction`) and the coverage of the rest (`coverage_outside_nofly_fraction`).

    The camera is modelled as PX4 executes it: items after waypoint k take effect `switch`
    metres before k (the per-leg model of DESIGN.md; by the leg's course in wind). With the
    camera's `trigger` distance the report adds `predicted_imaged_fraction`
    (`predicted_imaged`): what the photos of the flight will image, of the field outside any
    no-fly zones.

    With `ground` (terrain following: altitudes AMSL) the footprint is taken at the flown
    height: a strip `spacing` wide at `spacing_height` above the ground is as much wider or
    narrower as the aircraft flies higher or lower there (`imaging_height_m`: the lowest and
    highest height above the ground on imaging legs).
    """
    area = unary_union(list(fields))
    holes = unary_union([Polygon(r) for f in fields for r in f.interiors])
    zones = unary_union(list(nofly)) if nofly else None
    footprints, per, flown = [], [], []
    heights: list[tuple[float, float]] = []
    hole_m = nofly_m = 0.0
    for items in missions:
        pts, camera = mission_polyline(items, frame)
        spans = imaging_spans(pts, camera, switch, cascade=False)
        lines = [LineString(span_polyline(pts, s0, s1)) for s0, s1 in spans]
        if trigger is not None:
            flown.extend(photo_strip(ln, spacing, trigger, tracking) for ln in lines)
        if ground is not None and spacing_height:
            alts = positional_alts(items)
            for s0, s1 in spans:
                at, h = span_heights(pts, alts, s0, s1, ground, TERRAIN_STATION_M)
                heights.append((float(h.min()), float(h.max())))
                footprints.extend(strip(at, spacing / 2 * np.maximum(h, 0.0) / spacing_height))
        else:
            footprints.extend(ln.buffer(spacing / 2, cap_style="flat") for ln in lines)
        if not holes.is_empty:
            hole_m += sum(ln.intersection(holes).length for ln in lines)
        path = LineString(pts) if len(pts) > 1 else None
        if zones is not None and path is not None:
            nofly_m += path.intersection(zones).length
        cmds = [it.command for it in items]
        per.append(
            {
                "items": len(items),
                "takeoffs": cmds.count(NAV_TAKEOFF),
                "landing": NAV_LAND in cmds,
                "transects": len(spans),
                "path_length_m": float(path.length) if path is not None else 0.0,
                "imaging_length_m": float(sum(ln.length for ln in lines)),
                "fillet_violations": len(fillet_violations(pts, radius)),
                "curved_imaging_legs": len(imaging_in_fillets(pts, spans, radius)),
            }
        )
    # snap-rounded: GEOS 3.14.1's floating overlay can return a wrong union (libgeos/geos#1344)
    imaged = shapely.union_all(footprints, grid_size=LENGTH_EPS) if footprints else Polygon()
    out = {
        "coverage_fraction": shapely.intersection(imaged, area, grid_size=LENGTH_EPS).area
        / area.area,
        "hole_imaging_m": hole_m,
        "nofly_m": nofly_m,
        "missions": per,
    }
    if heights:
        out["imaging_height_m"] = (min(h[0] for h in heights), max(h[1] for h in heights))
    # ground under a no-fly zone cannot be imaged from lanes that never enter it
    outside = area.difference(zones) if zones is not None else area
    if trigger is not None:
        out["predicted_imaged_fraction"] = predicted_imaged(flown, outside)
    if outside.area < area.area - 1e-6 * area.area:
        out["nofly_field_fraction"] = 1.0 - outside.area / area.area
        out["coverage_outside_nofly_fraction"] = (
            shapely.intersection(imaged, outside, grid_size=LENGTH_EPS).area / outside.area
            if outside.area > 0.0
            else 1.0
        )
    return out


def photo_strip(
    line: LineString, spacing: float, trigger: float, tracking: float = rules.TRACKING_ERROR_M
) -> Polygon:
    """The ground a camera-on stretch's photos image as PX4 flies it: the stretch lengthened by
    half the trigger distance at both ends along its end directions (the first photo is taken
    where the camera comes on, the last where it goes off, and each images half a trigger
    distance either way), `spacing` wide less `tracking` on each side (flat ends)."""
    pts = np.asarray(line.coords, dtype=float)
    pts = pts[np.concatenate(([True], np.hypot(*np.diff(pts, axis=0).T) > LENGTH_EPS))]
    if len(pts) < 2:
        return Polygon()
    d0, d1 = pts[1] - pts[0], pts[-1] - pts[-2]
    d0, d1 = d0 / np.hypot(*d0), d1 / np.hypot(*d1)
    ext = trigger / 2.0
    longer = LineString(np.vstack((pts[0] - ext * d0, pts[1:-1], pts[-1] + ext * d1)))
    return longer.buffer(max(spacing / 2.0 - tracking, LENGTH_EPS), cap_style="flat")


def predicted_imaged(strips: Sequence[Polygon], area: BaseGeometry) -> float:
    """The part of `area` (0..1) the photo strips (`photo_strip`) image: the plan's prediction
    of a flight's `imaged_fraction` (strips one spacing wide)."""
    if area.area <= 0.0:
        return 1.0
    imaged = shapely.union_all(list(strips), grid_size=LENGTH_EPS) if strips else Polygon()
    return float(shapely.intersection(imaged, area, grid_size=LENGTH_EPS).area / area.area)


class CheckFailed(RuntimeError):
    """Planned missions break the rules of the project's own checks: a planner fault, never
    written out."""


def violations(report: dict, landing: bool = True) -> list[str]:
    """The rules a checked set of missions breaks, as short sentences (empty: all pass)."""
    out = []
    # of the field outside the no-fly zones, where those cover part of it
    coverage = report.get("coverage_outside_nofly_fraction", report["coverage_fraction"])
    if coverage < rules.COVERAGE_MIN:
        out.append(f"coverage {coverage:.4f} < {rules.COVERAGE_MIN}")
    if report["hole_imaging_m"] > 0.5:
        out.append(f"{report['hole_imaging_m']:.1f} m imaged over holes")
    if report["nofly_m"] > 0.0:
        out.append(f"{report['nofly_m']:.1f} m flown inside no-fly zones")
    for k, m in enumerate(report["missions"]):
        for key in ("fillet_violations", "curved_imaging_legs"):
            if m[key]:
                out.append(f"mission {k}: {m[key]} {key.replace('_', ' ')}")
        if landing and not m["landing"]:
            out.append(f"mission {k}: no landing")
        if m["takeoffs"] != 1:
            out.append(f"mission {k}: {m['takeoffs']} takeoffs")
    return out


def enforce(report: dict, landing: bool = True) -> None:
    """Raise CheckFailed naming the rules a checked set of missions breaks (nothing written).

    The coverage rule is never off: where no-fly zones cover part of the fields, it holds for
    the ground outside them (`coverage_outside_nofly_fraction`).
    """
    broken = violations(report, landing=landing)
    if broken:
        raise CheckFailed(
            f"the missions break the rules of swathwing's own checks ({'; '.join(broken)})"
            ": nothing written; please report the field"
        )


def photo_count(items: Sequence[MissionItem], frame: LocalFrame, switch: Switch) -> int:
    """Photos a mission takes: one at each camera start, then one per trigger distance."""
    pts, camera = mission_polyline(items, frame)
    spans = imaging_spans(pts, camera, switch, cascade=False)
    trig = [
        it.params[0] for it in items if it.command == DO_SET_CAM_TRIGG_DIST and it.params[0] > 0
    ]
    if not spans or not trig:
        return 0
    return int(sum(np.floor((s1 - s0) / trig[0]) + 1 for s0, s1 in spans))
