"""Rings as arrays of points: the arithmetic the cut space and the mesh share.

A ring is an (n, 2) array of its points, not repeated at the end; cells are counter-clockwise.
Also the tolerances of the decomposition: what counts as a gain, a vertex and a parallel cut.
"""

from __future__ import annotations

import math

import numpy as np
from shapely.geometry import Polygon

from planner.tolerance import ANGLE_EPS, LENGTH_EPS

# A change must lower the sum of altitudes by more than this (1 mm): smaller gains are rounding
# noise or slightly skewed edges of a projected field, and chasing them only costs time.
_GAIN = 1e3 * LENGTH_EPS
# Cut endpoints this close to a vertex end at the vertex; vertices this close to a cut's line
# stop it. Projected fields have "straight" corners that are off by about 1e-4 m.
_SNAP = 1e3 * LENGTH_EPS
# Cut directions within this angle (radians) of a polygon edge run along that edge.
_PARALLEL = 1e-5


def _rolled(xy: np.ndarray, i: int) -> np.ndarray:
    """The ring's points starting at point i (np.roll(xy, -i, axis=0), without its overhead)."""
    if len(xy) == 0:
        return xy
    i %= len(xy)
    return np.concatenate((xy[i:], xy[:i]))


def _edges(xy: np.ndarray) -> np.ndarray:
    """Edge vectors of the closed ring through the points `xy` (not repeated at the end)."""
    return _rolled(xy, 1) - xy


def _turns(xy: np.ndarray) -> np.ndarray:
    """Per vertex of a CCW ring: -1 reflex, 0 straight, +1 convex (relative angle tolerance)."""
    e_in = xy - _rolled(xy, -1)
    e_out = _rolled(xy, 1) - xy
    cross = e_in[:, 0] * e_out[:, 1] - e_in[:, 1] * e_out[:, 0]
    scale = np.hypot(*e_in.T) * np.hypot(*e_out.T) * ANGLE_EPS
    return np.where(cross > scale, 1, np.where(cross < -scale, -1, 0))


def _inward_bisector(xy: np.ndarray) -> np.ndarray:
    """Unit vector halving the interior angle at vertex 0 of the CCW ring `xy`."""
    d_next = xy[1] - xy[0]
    d_prev = xy[-1] - xy[0]
    # The interior at a vertex of a CCW ring spans from the next edge CCW to the previous one.
    phi = math.atan2(
        d_next[0] * d_prev[1] - d_next[1] * d_prev[0], d_next[0] * d_prev[0] + d_next[1] * d_prev[1]
    ) % (2.0 * math.pi)
    base = math.atan2(d_next[1], d_next[0]) + phi / 2.0
    return np.array([math.cos(base), math.sin(base)])


def _ccw(xy: np.ndarray) -> bool:
    """Whether the ring through `xy` runs counter-clockwise."""
    nxt = _rolled(xy, 1)
    return float((xy[:, 0] * nxt[:, 1] - xy[:, 1] * nxt[:, 0]).sum()) > 0.0


def _polygon_edges(poly: Polygon) -> np.ndarray:
    """Edge vectors of all rings of `poly`."""
    rings = [poly.exterior, *poly.interiors]
    return np.concatenate([_edges(np.asarray(r.coords, dtype=float)[:-1, :2]) for r in rings])
