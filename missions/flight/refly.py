"""A mission that images only what a flight left unimaged (`flown --refly DIR`).

The gaps are those of the tolerant measure (photos, strips 1.1 lane spacings wide): the
seams where strips one spacing wide only just touch are not worth a flight. Each gap is
widened by a quarter of the lane spacing (a lane through it then images it with room to
spare), clipped to the field, and planned as a field of its own with the original plan's lane
spacing, turn radius, trigger distance, altitude and airspeed, from vehicle 1's launch point.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import shapely
from shapely.geometry import Polygon
from shapely.geometry.polygon import orient

from geo.job import LocalJob
from missions import rules
from missions.aircraft.vehicle import MissionSettings
from missions.build.check import CheckFailed, enforce
from missions.errors import MissionError
from missions.flight.plandir import PlanDir, planned_wind
from missions.job import plan_job, write_outputs
from planner.errors import PlanningError
from planner.plan import PlanOptions

WIDEN = 0.25
"""Each gap is widened by this many lane spacings before it is planned."""


def _setting(plan: PlanDir, key: str, default: float) -> float:
    entry = (plan.summary.get("settings") or {}).get(key)
    value = entry.get("value") if isinstance(entry, dict) else None
    return float(value) if value is not None else default


def refly_fields(plan: PlanDir, gaps: Sequence[Polygon]) -> list[Polygon]:
    """The gaps as fields to plan: widened, clipped to the area to image, CCW."""
    out: list[Polygon] = []
    for g in gaps:
        grown = g.buffer(WIDEN * plan.spacing_m, join_style="mitre")
        piece = shapely.make_valid(shapely.intersection(grown, plan.area))
        out.extend(orient(p, 1.0) for p in shapely.get_parts(piece) if isinstance(p, Polygon))
    return [p for p in out if p.area > 0]


def write_refly(plan: PlanDir, gaps: Sequence[Polygon], out_dir: str | Path) -> dict:
    """Plan the gaps into `out_dir` (as `swathwing plan` writes it); what was written.

    Returns {"written": False, "reason": ...} when there is nothing to fly or the planner
    refuses the gaps (its reason), without writing anything.
    """
    fields = refly_fields(plan, gaps)
    if not fields:
        return {"written": False, "reason": "no gaps to image"}
    radius = _setting(plan, "turn_radius_m", float(plan.summary.get("turn_radius_m") or 0.0))
    if not radius > 0:
        return {"written": False, "reason": "summary.json has no turn radius"}
    settings = MissionSettings(
        altitude_m=_setting(plan, "altitude_m", float(plan.summary.get("altitude_m", 120.0))),
        airspeed_ms=_setting(plan, "airspeed_ms", rules.AIRSPEED_MS),
        trigger_distance_m=plan.trigger_m,
        wind=planned_wind(plan.summary),
    )
    options = PlanOptions(plan.spacing_m, radius, min_lane_length=settings.max_switch_distance)
    lat, lon, _ = plan.vehicles[0].sorties[0].home
    x, y = plan.frame.to_local(np.array([lon]), np.array([lat]))
    job = LocalJob(
        frame=plan.frame,
        fields=tuple(fields),
        field_names=tuple(f"gap {k + 1}" for k in range(len(fields))),
        field_properties=tuple({} for _ in fields),
        nofly=plan.nofly,
        launches=(),
    )
    try:
        planned = plan_job(job, options, settings, launches=[(float(x[0]), float(y[0]), None)])
        enforce(planned.check, landing=settings.end == "land")
        info = write_outputs(planned, out_dir, preview=False)
    except (MissionError, PlanningError, CheckFailed) as e:
        return {"written": False, "reason": f"the planner refused the gaps: {e}"}
    v = info["vehicles"][0]
    return {
        "written": True,
        "dir": str(out_dir),
        "gaps": len(fields),
        "area_m2": round(sum(f.area for f in fields), 1),
        "coverage_fraction": info["coverage_fraction"],
        "items": sum(s["items"] for vv in info["vehicles"] for s in vv["sorties"]),
        "flight_time_s": v["flight_time_s"],
    }
