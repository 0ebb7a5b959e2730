"""The single-direction baseline: the whole field in the one direction flown with fewest lanes.

Directions on a fixed angle step are ranked by their main lanes (counted without building them,
with a lower bound that skips directions that cannot rank among the best few), then the best
few are re-ranked with the full sweep, patches included. Also the full sweep of the whole field
in given directions, for the layout's candidates (`direction_sweep`, `best_direction`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import shapely
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry

from planner.errors import PlanningError
from planner.sweep.holes import _Holes, _holes_of, shared_holes
from planner.sweep.lanes import (
    HOLE_CLEARANCE,
    MIN_PIECE,
    PLAIN_RULES,
    Lane,
    LaneRules,
    _check_spacing,
    _lane_count,
)
from planner.sweep.lines import _main_lanes, _main_lines, _pieces
from planner.sweep.patch import COVERAGE_TARGET, _patch

# Runners-up of the fast single-direction search that are re-ranked with the full sweep.
_BASELINE_RERANK = 5
# Lanes a hole may swallow whole in the bound on a direction's lane count (lanes lying along
# a hole's edge, or in a corridor beside it, are moved or dropped).
_BASELINE_BOUND_SLACK = 1


def _flown_cost(lanes: Sequence[Lane], theta: float) -> tuple[int, float, float]:
    """Ranking of a single-direction sweep: lanes, then total length, then angle."""
    return (len(lanes), round(sum(ln.length for ln in lanes), 6), theta)


def _main_cost(
    field: Polygon, theta: float, spacing: float, holes: _Holes, rules: LaneRules
) -> tuple[int, float, float]:
    """`_flown_cost` of the field's main lanes (no fitting), without building the lanes."""
    count = 0
    lengths: list[float] = []
    for frame, lines in _main_lines([field], [theta], spacing, holes, False, rules):
        pc = _pieces(lines, holes, frame, spacing, gap=rules.gap)
        count += len(pc.src)
        # The same arithmetic as Lane.length of the lanes `_from_frame` would build.
        c, n = math.cos(frame), math.sin(frame)
        x0, y0 = pc.c * c - pc.t0 * n, pc.c * n + pc.t0 * c
        x1, y1 = pc.c * c - pc.t1 * n, pc.c * n + pc.t1 * c
        lengths += map(math.hypot, (x1 - x0).tolist(), (y1 - y0).tolist())
    return count, round(sum(lengths), 6), theta


def single_direction_sweep(
    field: Polygon,
    spacing: float,
    step_deg: float = 1.0,
    *,
    keep_out: BaseGeometry | None = None,
    rules: LaneRules = PLAIN_RULES,
) -> tuple[float, tuple[Lane, ...]]:
    """The baseline: the whole field in one direction, the one flown with fewest lanes.

    Directions k * step_deg in [0, 180) are ranked by the lanes flown (pieces after clipping
    to the field and splitting at holes), then total lane length, then angle; the best few
    are re-ranked with the full sweep (patches included). Returns (theta, lanes). `rules`: as
    in `sweep`.
    """
    with shared_holes():
        thetas = baseline_directions(field, spacing, step_deg, keep_out=keep_out, rules=rules)
        best = best_direction(field, spacing, thetas, keep_out=keep_out, rules=rules)
    assert best is not None
    return best


def baseline_directions(
    field: Polygon,
    spacing: float,
    step_deg: float = 1.0,
    *,
    keep_out: BaseGeometry | None = None,
    rules: LaneRules = PLAIN_RULES,
) -> tuple[float, ...]:
    """The directions the baseline re-ranks with the full sweep, best main-lane count first.

    Directions k * step_deg in [0, 180) ranked by their main lanes (before patches), then
    total lane length, then angle.
    """
    _check_spacing(spacing)
    if not (math.isfinite(step_deg) and step_deg > 0.0):
        raise PlanningError(f"angle step must be a positive number of degrees, got {step_deg}")
    holes = _holes_of(field, keep_out)
    n = max(1, math.ceil(180.0 / step_deg - 1e-9))
    thetas = np.radians(np.arange(n) * step_deg)
    bound = _lane_bound(field, thetas, spacing)
    ranked: list[tuple[int, float, float]] = []
    # Narrowest first; once the bound of the rest is over the count of the best few, none of
    # them can rank among those.
    for k in sorted(range(n), key=lambda k: (bound[k], k)):
        if len(ranked) >= _BASELINE_RERANK and bound[k] > ranked[_BASELINE_RERANK - 1][0]:
            break
        ranked.append(_main_cost(field, float(thetas[k]), spacing, holes, rules))
        ranked.sort()
    return tuple(theta for _, _, theta in ranked[:_BASELINE_RERANK])


def _lane_bound(field: Polygon, thetas: np.ndarray, spacing: float) -> list[int]:
    """Per direction, a lower bound on the main lanes of the field alone (`_main_cost`).

    The tiling puts `_lane_count(width)` lanes across the field (measured without its parts
    thinner than MIN_PIECE), each on a piece of it, spaced at most d over [s_min + d/2,
    s_max - d/2]; a lane through a hole well inside the field (field on both sides along the
    lane) leaves a piece either side of it, and at least ceil(L / d) - 2 lanes pass through a
    hole L wide (a margin kept for nudged lanes). Holes close together count as the widest of
    them, holes near the outline not at all; the bound is then lowered by
    _BASELINE_BOUND_SLACK.
    """
    c, s = np.cos(thetas)[:, None], np.sin(thetas)[:, None]

    def widths(ring) -> np.ndarray:
        xy = shapely.get_coordinates(ring)
        proj = c * xy[None, :, 0] + s * xy[None, :, 1]
        return proj.max(axis=1) - proj.min(axis=1)

    d = spacing
    # Only strips holding a piece of MIN_PIECE or more fly a lane: measure the field without
    # what is thinner (a spike left by a cut, the tip of a sharp corner).
    opened = shapely.buffer(shapely.buffer(field, -MIN_PIECE, join_style="mitre"), MIN_PIECE)
    if opened.is_empty:
        return [1 - _BASELINE_BOUND_SLACK] * len(thetas)
    # parts joined by a thin neck: lanes over the neck may not fly, count the widest part
    counts = [
        [_lane_count(w, d) for w in widths(part.exterior).tolist()]
        for part in shapely.get_parts(opened)
    ]
    bound = np.max(np.array(counts), axis=0)
    near = 2.0 * HOLE_CLEARANCE + MIN_PIECE + 1.0
    holes = [Polygon(r) for r in field.interiors]
    holes = [h for h in holes if h.distance(field.exterior) > near]
    if holes:
        groups = shapely.get_parts(shapely.union_all(shapely.buffer(holes, near / 2.0)))
        extra = np.zeros((len(groups), len(thetas)))
        tree = shapely.STRtree(groups)
        for h in holes:
            g = int(tree.query(h.representative_point(), predicate="within")[0])
            through = np.ceil((widths(h.exterior) - 1.1 * d) / d) - 1.0
            extra[g] = np.maximum(extra[g], through)
        bound = bound + np.maximum(extra, 0.0).sum(axis=0).astype(int)
    return (bound - _BASELINE_BOUND_SLACK).tolist()


def best_direction(
    field: Polygon,
    spacing: float,
    thetas: Sequence[float],
    *,
    keep_out: BaseGeometry | None = None,
    at_most: int | None = None,
    rules: LaneRules = PLAIN_RULES,
) -> tuple[float, tuple[Lane, ...]] | None:
    """Of `thetas`, the one whose full sweep of the whole field flies fewest lanes.

    Ties go to less lane length, then the smaller angle. With `at_most`, a direction whose
    main lanes alone are more than that is not swept (patches only add lanes): the answer is
    the same whenever it flies at most `at_most` lanes, and None if no direction can.
    `rules`: as in `sweep`.
    """
    _check_spacing(spacing)
    holes = _holes_of(field, keep_out)
    return best_sweep(
        [(th, _direction_sweep(field, th, spacing, holes, rules, at_most)) for th in thetas],
        at_most,
    )


def direction_sweep(
    field: Polygon,
    theta: float,
    spacing: float,
    *,
    keep_out: BaseGeometry | None = None,
    rules: LaneRules = PLAIN_RULES,
    at_most: int | None = None,
) -> tuple[Lane, ...] | None:
    """The full sweep of the whole field in direction theta (`sweep` of the field as one
    cell); None if its main lanes alone are more than `at_most`."""
    _check_spacing(spacing)
    return _direction_sweep(field, theta, spacing, _holes_of(field, keep_out), rules, at_most)


def _direction_sweep(
    field: Polygon,
    theta: float,
    spacing: float,
    holes: _Holes,
    rules: LaneRules,
    at_most: int | None,
) -> tuple[Lane, ...] | None:
    main = _main_lanes([field], [theta], spacing, holes, rules=rules)
    if at_most is not None and len(main) > at_most:
        return None
    return tuple(_patch(field, [field], [theta], spacing, holes, main, COVERAGE_TARGET))


def best_sweep(
    sweeps: Sequence[tuple[float, tuple[Lane, ...] | None]], at_most: int | None = None
) -> tuple[float, tuple[Lane, ...]] | None:
    """Of (theta, lanes) sweeps of one field (lanes None: not swept), the `best_direction`:
    fewest lanes, then less lane length, then the smaller angle; None if it flies more than
    `at_most` lanes.

    A direction left unswept because its main lanes were more than `at_most`, or swept though
    they were, gives the same answer: it flies more than `at_most` either way.
    """
    got = [(_flown_cost(lanes, th), th, lanes) for th, lanes in sweeps if lanes is not None]
    if not got:
        return None
    _, theta, lanes = min(got, key=lambda g: g[0])
    if at_most is not None and len(lanes) > at_most:
        return None
    return theta, lanes
