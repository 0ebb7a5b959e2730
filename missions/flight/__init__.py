"""Flight: PX4 SITL in the loop (`simulate`) and what flight logs show was imaged (`flown`).

- `sitl`: start bounded PX4 SITL instances, one per vehicle, and end them by their PIDs;
- `fly`: switch a PX4 to its mission, arm it and watch it until it has landed;
- `ulog`: what a PX4 flight log (ULog, SITL or real aircraft) says about a survey flight;
- `plandir`: what `swathwing plan` wrote (field, missions, planned figures), in local metres;
- `measure`: imaged area, cross-track error, gaps (shapely, local metres);
- `report`: `simulate` and `flown`, the two calls the CLI makes.
"""

from __future__ import annotations

from typing import Any

from missions.flight.errors import FlightError

__all__ = ["FlightError", "flown", "simulate"]


def __getattr__(name: str) -> Any:
    # `simulate` and `flown` pull in pyulog, pymavlink and shapely: only when asked for
    if name in ("flown", "simulate"):
        from missions.flight import report

        return getattr(report, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
