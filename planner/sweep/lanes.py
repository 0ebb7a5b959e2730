"""Lanes and the rules of their placement: the vocabulary of the sweep.

A cell's direction `theta` is the direction along which its width (altitude) is measured; its
lanes run perpendicular to it (heading theta + pi/2) and each images a strip of width `spacing`.
Working in the frame rotated by -theta, a point has an offset s (across lanes) and a position t
(along lanes): lanes are vertical segments s = c, t0 <= t <= t1. This module holds `Lane`,
`LaneRules` (what the aircraft asks of lane placement), the frame's conversions and the
tolerances every step of the sweep shares.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry.base import BaseGeometry

from planner.errors import PlanningError

Point = tuple[float, float]
# A cell at most this much wider than k strips gets k lanes: projected fields have "straight"
# edges off by about 1e-4 m, and a lane more for a 1 cm sliver would be absurd.
WIDTH_SLACK = 0.01
# Cells whose directions differ by less than this (radians) are swept as one direction, so
# that their lanes can share a grid and merge; 1e-4 rad moves a lane 0.1 m over a kilometre.
DIRECTION_TOL = 1e-4
# A lane piece shorter than this costs a whole turn for at most MIN_PIECE * spacing of area.
MIN_PIECE = 1.0
# Collinear pieces closer than this are flown as one: the short gap is cheaper than a turn.
MERGE_GAP = 1.0
# Lanes stop this far short of holes, so that rounding waypoints to 1e-7 degrees (about 1 cm)
# cannot push an imaging leg into a hole.
HOLE_CLEARANCE = 0.05


@dataclass(frozen=True)
class Lane:
    """One straight imaging lane from `a` to `b`, swept for cell `cell` in direction `theta`."""

    a: Point
    b: Point
    cell: int
    theta: float

    @property
    def length(self) -> float:
        """Length in metres."""
        return math.hypot(self.b[0] - self.a[0], self.b[1] - self.a[1])


@dataclass(frozen=True)
class LaneRules:
    """What the aircraft asks of lane placement beyond the spacing (`PlanOptions.lane_rules`).

    min_gap: a cell's neighbouring lanes are at least this far apart (m, at most the spacing):
      twice the turn radius where the spacing allows, so that the turn onto the next lane is a
      half circle, not a loop. A cell whose width would space them closer has its outer strips
      reach past its extremes instead; lanes sharing an offset grid with other cells are
      `spacing` apart.
    bridge: collinear pieces of a lane line closer than this (m) are flown as one lane, imaging
      across the gap (outside the field, or over another cell); holes and keep-out areas still
      split it. Worth it up to what an extra transect costs: its straight ends and a half turn.
      Below MERGE_GAP it is MERGE_GAP.
    """

    min_gap: float = 0.0
    bridge: float = 0.0

    @property
    def gap(self) -> float:
        """The merge gap along a lane line."""
        return max(MERGE_GAP, self.bridge)


# No gap floor, no bridges: lanes as the geometry alone places them.
PLAIN_RULES = LaneRules()


def _to_frame(geom: BaseGeometry, theta: float) -> BaseGeometry:
    """The geometry in the (s, t) frame of direction theta."""
    c, s = math.cos(theta), math.sin(theta)

    def rot(xy: np.ndarray) -> np.ndarray:
        return np.column_stack((xy[:, 0] * c + xy[:, 1] * s, -xy[:, 0] * s + xy[:, 1] * c))

    return shapely.transform(geom, rot)


def _from_frame(s: float, t: float, theta: float) -> Point:
    """The (x, y) point at offset s and position t in the frame of direction theta."""
    c, n = math.cos(theta), math.sin(theta)
    return (s * c - t * n, s * n + t * c)


def _lane_count(width: float, spacing: float) -> int:
    """Strips of width `spacing` needed across `width` (a width of about k strips needs k)."""
    return max(1, math.ceil((width - WIDTH_SLACK) / spacing))


def _check_spacing(spacing: float) -> None:
    """Refuse a lane spacing that is not a positive number."""
    if not (math.isfinite(spacing) and spacing > 0.0):
        raise PlanningError(f"lane spacing must be a positive number of metres, got {spacing}")
