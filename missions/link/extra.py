"""MAVSDK is an optional extra (`pip install 'swathwing[mavsdk]'`): the check before its use.

Planning, the pymavlink upload and the flight tools never import it; the MAVSDK backend
(`--via mavsdk`) and the stand-ins (`swathwing standin`) do, after `require_mavsdk`.
"""

from __future__ import annotations

import importlib

from missions.errors import MissionError

MAVSDK_EXTRA = "pip install 'swathwing[mavsdk]'"


def require_mavsdk(what: str) -> None:
    """Raise a one-line MissionError naming the extra to install if MAVSDK cannot be imported."""
    try:
        importlib.import_module("mavsdk")
    except ImportError:
        raise MissionError(f"{what} needs MAVSDK, an optional extra: {MAVSDK_EXTRA}") from None
