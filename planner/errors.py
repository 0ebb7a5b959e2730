"""Errors a user can cause in planning (impossible settings, unplannable geometry)."""


class PlanningError(ValueError):
    """A plan cannot be made with these settings; the message says which and why."""


class UnreachableLane(PlanningError):
    """No transition reaches some lane without entering a no-fly zone."""
