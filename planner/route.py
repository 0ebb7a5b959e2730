"""The planner's output: transects in flight order and the transitions between them."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from planner.path import Point, Pose, Segment, path_length


@dataclass(frozen=True)
class Transect:
    """One imaging pass, flown straight from `entry` to `exit` with the camera on.

    `lane` is the index of the sweep lane it came from, `cell` the decomposition cell.
    The aircraft is also straight for `lead_in` metres before `entry` and `run_out` after `exit`.
    """

    entry: Point
    exit: Point
    lane: int
    cell: int

    @property
    def length(self) -> float:
        """Imaging length in metres."""
        return math.hypot(self.exit[0] - self.entry[0], self.exit[1] - self.entry[1])

    @property
    def heading(self) -> float:
        """Heading of travel."""
        return math.atan2(self.exit[1] - self.entry[1], self.exit[0] - self.entry[0])

    def reversed(self) -> Transect:
        """The same lane flown the other way."""
        return Transect(self.exit, self.entry, self.lane, self.cell)


@dataclass(frozen=True)
class Route:
    """A vehicle's coverage route.

    `transitions[i]` is the path flown before `transects[i]`: from the start pose (i = 0) or
    from the run-out point of `transects[i-1]` to the lead-in point of `transects[i]`.
    `transitions[-1]` (index len(transects)) goes from the last run-out to `end` (may be empty).
    Lead-in and run-out straights are not part of the transitions.
    """

    start: Pose
    transects: tuple[Transect, ...]
    transitions: tuple[tuple[Segment, ...], ...]
    lead_in: float
    run_out: float
    turn_radius: float
    end: Pose | None = None
    metrics: dict = field(default_factory=dict, compare=False)

    @property
    def imaging_length(self) -> float:
        """Sum of transect lengths."""
        return float(sum(t.length for t in self.transects))

    @property
    def transition_length(self) -> float:
        """Sum of transition lengths (lead-ins and run-outs excluded)."""
        return float(sum(path_length(p) for p in self.transitions))

    @property
    def total_length(self) -> float:
        """Whole route length: transitions, lead-ins, transects and run-outs."""
        n = len(self.transects)
        return self.imaging_length + self.transition_length + n * (self.lead_in + self.run_out)
