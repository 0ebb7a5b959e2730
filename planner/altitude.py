"""Altitude of a polygon across a direction, counted with multiplicity (thesis Algorithm 1).

Algorithm 1 sweeps a line perpendicular to `theta` and integrates half the number of boundary
crossings. Each boundary edge is crossed exactly while the sweep position lies inside the
edge's projection onto the direction, so the integral is half the total length of all edge
projections: alpha(W, theta) = 1/2 * sum_e |e . u(theta)| over the edges of every ring. That
closed form is exact, O(n) per direction, and vectorises over directions as one matrix product.
"""

from __future__ import annotations

import numpy as np
from shapely.geometry import Polygon

from planner.errors import PlanningError
from planner.tolerance import ANGLE_EPS, LENGTH_EPS


def ring_edges(poly: Polygon) -> np.ndarray:
    """Edge vectors of the exterior and every hole, shape (n, 2); zero-length edges dropped."""
    rings = [poly.exterior, *poly.interiors]
    parts = [np.diff(np.asarray(r.coords, dtype=float)[:, :2], axis=0) for r in rings]
    edges = np.concatenate(parts) if parts else np.empty((0, 2))
    return edges[np.hypot(edges[:, 0], edges[:, 1]) > LENGTH_EPS]


def edges_altitudes(edges: np.ndarray, thetas: np.ndarray) -> np.ndarray:
    """Altitudes of the closed rings with these edge vectors, one per direction in `thetas`."""
    thetas = np.asarray(thetas, dtype=float)
    u = np.stack((np.cos(thetas), np.sin(thetas)))
    return 0.5 * np.abs(np.asarray(edges, dtype=float) @ u.reshape(2, -1)).sum(axis=0).reshape(
        thetas.shape
    )


def edges_directions(edges: np.ndarray) -> np.ndarray:
    """Normals of these edge vectors in [0, pi), sorted, equal ones (mod pi) merged."""
    edges = np.asarray(edges, dtype=float)
    if len(edges) == 0:
        return np.empty(0)
    normals = np.mod(np.arctan2(edges[:, 1], edges[:, 0]) + np.pi / 2.0, np.pi)
    normals = np.sort(normals)
    keep = np.concatenate(([True], np.diff(normals) > ANGLE_EPS))
    normals = normals[keep]
    # The circle of directions closes at pi: a normal just below pi is the same as 0.
    if len(normals) > 1 and normals[-1] - np.pi + ANGLE_EPS >= normals[0]:
        normals = normals[:-1]
    return normals


def edges_min_altitude(edges: np.ndarray) -> tuple[float, float]:
    """(alpha*, theta*) of the rings with these edge vectors; ties go to the smallest theta."""
    thetas = edges_directions(edges)
    if len(thetas) == 0:
        raise PlanningError("cannot measure the altitude of a polygon without edges")
    alphas = edges_altitudes(edges, thetas)
    # Directions within LENGTH_EPS of the best are ties; taking the first (smallest theta)
    # keeps the answer stable under rounding noise.
    i = int(np.flatnonzero(alphas <= alphas.min() + LENGTH_EPS)[0])
    return float(alphas[i]), float(thetas[i])


def altitude(poly: Polygon, theta: float) -> float:
    """Altitude of `poly` (all rings, with multiplicity) measured along direction `theta`."""
    return float(edges_altitudes(ring_edges(poly), np.asarray(theta, dtype=float)))


def altitudes(poly: Polygon, thetas: np.ndarray) -> np.ndarray:
    """Altitudes of `poly` along each direction in `thetas` (same shape as `thetas`)."""
    return edges_altitudes(ring_edges(poly), thetas)


def candidate_directions(poly: Polygon) -> np.ndarray:
    """Normals of all exterior and hole edges in [0, pi), deduplicated (Proposition 4.1.1)."""
    return edges_directions(ring_edges(poly))


def min_altitude(poly: Polygon) -> tuple[float, float]:
    """(alpha*, theta*): the minimum altitude over the candidate directions and its direction."""
    if poly.is_empty:
        raise PlanningError("cannot measure the altitude of an empty polygon")
    return edges_min_altitude(ring_edges(poly))
