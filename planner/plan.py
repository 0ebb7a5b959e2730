"""The single-vehicle planner: decomposition, sweep lanes and a lane tour, with metrics."""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from shapely.geometry import LineString, Polygon
from shapely.geometry.base import BaseGeometry
from shapely.ops import unary_union

from planner.altitude import altitude
from planner.coverage import coverage_fraction, length_over
from planner.decompose import decompose
from planner.errors import PlanningError
from planner.path import Pose
from planner.route import Route
from planner.sweep import Lane, single_direction_sweep, sweep
from planner.tolerance import LENGTH_EPS
from planner.tour import plan_route

STRATEGIES = ("min-turn", "boustrophedon")


@dataclass(frozen=True)
class PlanOptions:
    """What the planner needs to know about the aircraft, the camera and the objective."""

    spacing: float  # lane spacing d (m): each lane images d/2 either side
    turn_radius: float  # minimum turn radius R (m)
    lead_in: float = 30.0  # straight flight before imaging starts (m)
    run_out: float = 30.0  # straight flight after imaging stops (m)
    c2: float = 0.0  # weight of the heading change (m per radian) in the transition cost
    strategy: str = "min-turn"
    # Lanes shorter than this are lengthened past the field edge (or dropped where a hole or a
    # no-fly zone is in the way): PX4 cannot switch a camera on and off within a shorter leg.
    min_lane_length: float = 0.0
    time_budget_s: float = 1.0  # tour solver budget

    def __post_init__(self) -> None:
        for name in ("spacing", "turn_radius"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise PlanningError(f"{name.replace('_', ' ')} must be a positive number, got {v}")
        for name in ("lead_in", "run_out", "c2", "min_lane_length"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise PlanningError(f"{name.replace('_', ' ')} must be >= 0, got {v}")
        if self.strategy not in STRATEGIES:
            raise PlanningError(
                f"unknown strategy '{self.strategy}' (expected {', '.join(STRATEGIES)})"
            )


@dataclass(frozen=True)
class Coverage:
    """The lanes of a job before touring: per-field cells and lanes, the objective's figures."""

    cells: tuple[Polygon, ...]
    lanes: tuple[Lane, ...]
    msa: float  # sum over cells of min altitudes (decomposition) or the baseline's altitude


def lanes_for(fields: Sequence[Polygon], options: PlanOptions) -> Coverage:
    """Cells and sweep lanes covering every field with the chosen strategy."""
    cells: list[Polygon] = []
    lanes: list[Lane] = []
    msa = 0.0
    for field in fields:
        base = len(cells)
        if options.strategy == "min-turn":
            dec = decompose(field)
            field_lanes = sweep(field, dec.cells, dec.thetas, options.spacing)
            cells.extend(dec.cells)
            msa += dec.msa
        else:
            theta, field_lanes = single_direction_sweep(field, options.spacing)
            cells.append(field)
            msa += altitude(field, theta)
        lanes.extend(replace(ln, cell=ln.cell + base) for ln in field_lanes)
    return Coverage(tuple(cells), tuple(lanes), msa)


def lengthen_short_lanes(
    lanes: Sequence[Lane], min_length: float, keep_out: BaseGeometry
) -> tuple[Lane, ...]:
    """Lanes at least `min_length` long: short ones grow at both ends, or at the free one."""
    out = []
    for ln in lanes:
        a, b = np.asarray(ln.a, dtype=float), np.asarray(ln.b, dtype=float)
        length = float(np.hypot(*(b - a)))
        if length >= min_length:
            out.append(ln)
            continue
        u = (b - a) / length if length > 0 else np.array([-math.sin(ln.theta), math.cos(ln.theta)])
        grow = min_length - length
        for back, ahead in ((grow / 2, grow / 2), (0.0, grow), (grow, 0.0)):
            a2, b2 = a - back * u, b + ahead * u
            if keep_out.is_empty or LineString([a2, b2]).intersection(keep_out).length < LENGTH_EPS:
                out.append(
                    replace(ln, a=(float(a2[0]), float(a2[1])), b=(float(b2[0]), float(b2[1])))
                )
                break
    return tuple(out)


def plan_coverage(
    fields: Sequence[Polygon],
    start: Pose,
    options: PlanOptions,
    *,
    nofly: Sequence[Polygon] = (),
    end: Pose | None = None,
) -> tuple[Coverage, Route]:
    """The lanes over every field and a route flying them from `start` (to `end`)."""
    t0 = time.perf_counter()
    cover = lanes_for(fields, options)
    holes = unary_union([Polygon(r) for f in fields for r in f.interiors])
    if options.min_lane_length > 0:
        keep_out = unary_union([holes, *nofly])
        cover = replace(
            cover, lanes=lengthen_short_lanes(cover.lanes, options.min_lane_length, keep_out)
        )
    if not cover.lanes:
        raise PlanningError("no lane fits in the field at this lane spacing")
    zones = None
    if nofly:
        from planner.detour import NoFlyMap

        zones = NoFlyMap(list(nofly), options.turn_radius)
    route = plan_route(
        cover.lanes,
        start,
        options.turn_radius,
        lead_in=options.lead_in,
        run_out=options.run_out,
        end=end,
        c2=options.c2,
        nofly=zones,
        time_budget_s=options.time_budget_s,
    )
    area = unary_union(list(fields))
    metrics = dict(route.metrics)
    metrics.update(
        strategy=options.strategy,
        cells=len(cover.cells),
        sum_min_altitude_m=cover.msa,
        coverage_fraction=sum(
            coverage_fraction(f, [ln for ln in cover.lanes], options.spacing) * f.area
            for f in fields
        )
        / area.area,
        lane_length_over_holes_m=length_over(cover.lanes, holes) if not holes.is_empty else 0.0,
        transects=len(route.transects),
        runtime_s=time.perf_counter() - t0,
    )
    return cover, replace(route, metrics=metrics)
