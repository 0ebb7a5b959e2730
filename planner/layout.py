"""Lane layouts of one field: the min-turn layout and the single-direction baseline."""

from __future__ import annotations

from dataclasses import dataclass

from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry

from planner.altitude import altitude
from planner.decompose import decompose
from planner.sweep import Lane, single_direction_sweep, sweep


@dataclass(frozen=True)
class Layout:
    """Cells of a field and the lanes that cover it; msa is the sum of the cells' altitudes."""

    cells: tuple[Polygon, ...]
    lanes: tuple[Lane, ...]
    msa: float


def flown(lanes: tuple[Lane, ...]) -> tuple[int, float]:
    """How a lane set ranks: fewer lanes (turns) first, then less lane length."""
    return len(lanes), round(sum(ln.length for ln in lanes), 3)


def baseline_layout(field: Polygon, spacing: float, keep_out: BaseGeometry | None) -> Layout:
    """The whole field in the one direction flown with fewest lanes (QGC, Fields2Cover)."""
    theta, lanes = single_direction_sweep(field, spacing, keep_out=keep_out)
    return Layout((field,), lanes, altitude(field, theta))


def min_turn_layout(field: Polygon, spacing: float, keep_out: BaseGeometry | None) -> Layout:
    """The minimum-altitude decomposition's lanes, or the baseline where that flies fewer.

    The sum of altitudes is the thesis's proxy for turns; the lane count is the turns
    themselves, so the layout flown with fewer lanes wins.
    """
    dec = decompose(field)
    best = Layout(
        dec.cells, sweep(field, dec.cells, dec.thetas, spacing, keep_out=keep_out), dec.msa
    )
    base = baseline_layout(field, spacing, keep_out)
    return base if flown(base.lanes) < flown(best.lanes) else best
