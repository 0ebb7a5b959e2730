"""The sweep of a set of cells: main lanes, then patches (`sweep`); main lanes fast for ranking
candidate layouts (`LaneCounter`)."""

from __future__ import annotations

from collections.abc import Sequence

from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry

from planner.errors import PlanningError
from planner.sweep.holes import _holes_of
from planner.sweep.lanes import PLAIN_RULES, Lane, LaneRules, _check_spacing
from planner.sweep.lines import _main_lanes, _main_lines, _pieces
from planner.sweep.patch import COVERAGE_TARGET, _patch


def sweep(
    field: Polygon,
    cells: Sequence[Polygon],
    thetas: Sequence[float],
    spacing: float,
    *,
    target: float = COVERAGE_TARGET,
    keep_out: BaseGeometry | None = None,
    rules: LaneRules = PLAIN_RULES,
) -> tuple[Lane, ...]:
    """Lanes for every cell in its direction, imaging the cells to the edges, never over holes.

    `target`: patch lanes are added until this fraction of the cells (holes excluded) is
    imaged (0: none). `keep_out`: areas lanes must not cross either (e.g. no-fly zones; lanes
    otherwise reach past the field edge by up to their strip's projection). `rules`: the
    aircraft's (LaneRules) for the main lanes; patch lanes keep to the cells.
    """
    if len(cells) != len(thetas):
        raise PlanningError(f"{len(cells)} cells but {len(thetas)} sweep directions")
    _check_spacing(spacing)
    holes = _holes_of(field, keep_out)
    lanes = _main_lanes(cells, thetas, spacing, holes, rules=rules)
    if target > 0.0:
        lanes = _patch(field, cells, thetas, spacing, holes, lanes, target)
    return tuple(lanes)


class LaneCounter:
    """Lanes of single cells before patching, for ranking candidate layouts fast.

    The holes (and keep-out areas) of one field are prepared once; `lanes` then costs about a
    millisecond per cell on a thesis-size field.
    """

    def __init__(
        self,
        field: Polygon,
        spacing: float,
        keep_out: BaseGeometry | None = None,
        *,
        fit: bool = True,
        rules: LaneRules = PLAIN_RULES,
    ) -> None:
        _check_spacing(spacing)
        self.spacing = spacing
        self.fit = fit  # False: skip fitting offsets to holes (faster, a lane off at times)
        self.rules = rules
        self._holes = _holes_of(field, keep_out)

    def lanes(self, cell: BaseGeometry, theta: float) -> list[Lane]:
        """The main lanes of `cell` alone in direction `theta` (no patches), never over holes."""
        return _main_lanes([cell], [theta], self.spacing, self._holes, self.fit, self.rules)

    def count(self, cell: BaseGeometry, theta: float) -> tuple[int, float]:
        """How many main lanes `lanes` gives, and their total length (to rounding)."""
        n, length = 0, 0.0
        for frame, lines in _main_lines(
            [cell], [theta], self.spacing, self._holes, self.fit, self.rules
        ):
            pc = _pieces(lines, self._holes, frame, self.spacing, gap=self.rules.gap)
            n += len(pc.src)
            length += float((pc.t1 - pc.t0).sum())
        return n, length
