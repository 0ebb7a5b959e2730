"""The flight room's error: one family with the project's MissionError."""

from __future__ import annotations

from missions.errors import MissionError


class FlightError(MissionError):
    """A flight log, a plan directory or a PX4 SITL cannot be used; the message says why."""
