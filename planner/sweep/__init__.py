"""Parallel sweep lanes per cell (the thesis's line decomposition), with coverage to the edges.

One module per step, each importing only modules before it in this list: `lanes` (`Lane`,
`LaneRules`, the rotated frame, shared tolerances), `offsets` (where a cell's lanes go across
it: strips tiling its whole offset range, fitted to its holes, or on a grid shared with cells of
the same direction), `holes` (what lanes must not cross, and lanes nudged off hole edges),
`lines` (how far each lane runs: extents to the cell's edges, pieces merged along lane lines,
split at holes), `patch` (extra lanes where holes still leave ground unimaged, until
COVERAGE_TARGET), `cells` (`sweep`: all of it for a set of cells; `LaneCounter`) and `baseline`
(the whole field in the one direction flown with fewest lanes).

Beyond the thesis: every lane runs over the full projection of (cell ∩ its strip), so edges and
corners are imaged too; lanes never cross a hole; collinear pieces merge across cuts into one
lane (fewer turns); what holes still leave unimaged is patched.
"""

from planner.sweep.baseline import (
    baseline_directions,
    best_direction,
    best_sweep,
    direction_sweep,
    single_direction_sweep,
)
from planner.sweep.cells import LaneCounter, sweep
from planner.sweep.holes import shared_holes
from planner.sweep.lanes import (
    DIRECTION_TOL,
    HOLE_CLEARANCE,
    MERGE_GAP,
    MIN_PIECE,
    PLAIN_RULES,
    WIDTH_SLACK,
    Lane,
    LaneRules,
)
from planner.sweep.patch import COVERAGE_TARGET, PATCH_MIN_AREA_FRACTION, polygonal

__all__ = [
    "COVERAGE_TARGET",
    "DIRECTION_TOL",
    "HOLE_CLEARANCE",
    "MERGE_GAP",
    "MIN_PIECE",
    "PATCH_MIN_AREA_FRACTION",
    "PLAIN_RULES",
    "WIDTH_SLACK",
    "Lane",
    "LaneCounter",
    "LaneRules",
    "baseline_directions",
    "best_direction",
    "best_sweep",
    "direction_sweep",
    "polygonal",
    "shared_holes",
    "single_direction_sweep",
    "sweep",
]
