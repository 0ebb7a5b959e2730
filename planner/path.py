"""Flight path primitives in the local frame: straight segments and circular arcs.

A path is a tuple of segments, each starting where the previous one ends. Headings are
counter-clockwise from +x (east), in radians.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from planner.tolerance import LENGTH_EPS

Point = tuple[float, float]
Pose = tuple[float, float, float]  # x, y, heading


def as_pose(q: Sequence[float] | np.ndarray) -> Pose:
    """The pose (x, y, heading) of a sequence or array of three numbers, as Python floats."""
    return (float(q[0]), float(q[1]), float(q[2]))


@dataclass(frozen=True)
class Straight:
    """A straight segment from `start` to `end`."""

    start: Point
    end: Point

    @property
    def length(self) -> float:
        """Length in metres."""
        return math.hypot(self.end[0] - self.start[0], self.end[1] - self.start[1])

    @property
    def heading(self) -> float:
        """Heading of travel."""
        return math.atan2(self.end[1] - self.start[1], self.end[0] - self.start[0])

    def sample(self, step: float) -> np.ndarray:
        """Points from start to end (both included) at most `step` apart, shape (k, 2)."""
        n = max(1, math.ceil(self.length / step))
        t = np.linspace(0.0, 1.0, n + 1)[:, None]
        return np.asarray(self.start) + t * (np.asarray(self.end) - np.asarray(self.start))


@dataclass(frozen=True)
class Arc:
    """A circular arc around `center`; `sweep` > 0 turns left (CCW), < 0 turns right."""

    center: Point
    radius: float
    start_angle: float  # polar angle of the start point as seen from the centre
    sweep: float

    @property
    def length(self) -> float:
        """Length in metres."""
        return abs(self.sweep) * self.radius

    def point_at_angle(self, angle: float) -> Point:
        """Point on the circle at polar angle `angle`."""
        return (
            self.center[0] + self.radius * math.cos(angle),
            self.center[1] + self.radius * math.sin(angle),
        )

    @property
    def start(self) -> Point:
        """First point."""
        return self.point_at_angle(self.start_angle)

    @property
    def end(self) -> Point:
        """Last point."""
        return self.point_at_angle(self.start_angle + self.sweep)

    @property
    def start_heading(self) -> float:
        """Heading of travel at the start."""
        return self.start_angle + math.copysign(math.pi / 2, self.sweep)

    @property
    def end_heading(self) -> float:
        """Heading of travel at the end."""
        return self.start_angle + self.sweep + math.copysign(math.pi / 2, self.sweep)

    def sample(self, step: float) -> np.ndarray:
        """Points along the arc (both ends included) at most `step` apart, shape (k, 2)."""
        n = max(1, math.ceil(self.length / step))
        a = self.start_angle + np.linspace(0.0, self.sweep, n + 1)
        return np.column_stack(
            (self.center[0] + self.radius * np.cos(a), self.center[1] + self.radius * np.sin(a))
        )


Segment = Straight | Arc


def path_length(path: tuple[Segment, ...]) -> float:
    """Total length of a path."""
    return float(sum(s.length for s in path))


def sample_path(path: tuple[Segment, ...], step: float = 5.0) -> np.ndarray:
    """The path as a polyline (k, 2) with points at most `step` apart."""
    if not path:
        return np.empty((0, 2))
    parts = [s.sample(step) for s in path if s.length > LENGTH_EPS]
    if not parts:
        return np.asarray([path[0].start], dtype=float)
    return np.vstack([parts[0]] + [p[1:] for p in parts[1:]])
