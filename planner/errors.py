"""Errors a user can cause in planning (impossible settings, unplannable geometry)."""


class PlanningError(ValueError):
    """A plan cannot be made with these settings; the message says which and why."""


class UnreachableLane(PlanningError):
    """No transition reaches some lane without entering a no-fly zone; `lanes`: the indices of
    the lanes that cannot be flown either way (empty if none alone is to blame)."""

    def __init__(self, message: str, lanes: tuple[int, ...] = ()) -> None:
        super().__init__(message)
        self.lanes = lanes
