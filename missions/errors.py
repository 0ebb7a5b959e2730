"""Errors a user can cause while building or writing missions."""


class MissionError(ValueError):
    """A mission cannot be built or written; the message says why."""
