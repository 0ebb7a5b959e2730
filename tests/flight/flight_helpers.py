"""Helpers of the flight tests: where the PX4 SITL build and the small test field are."""

from __future__ import annotations

import os
from pathlib import Path

from missions.cli.main import main as swathwing

REPO = Path(__file__).resolve().parents[2]
DATA = REPO / "tests" / "data" / "flight-small"
# PX4 instances 20-29 are this suite's (others on the machine use lower numbers);
# $SWATHWING_TEST_INSTANCE moves them (a machine shared with other suites)
FIRST_INSTANCE = int(os.environ.get("SWATHWING_TEST_INSTANCE", "20"))


def px4_build() -> Path | None:
    """$SWATHWING_PX4, else ../shared/px4-sitl beside the repository; None if neither is one."""
    given = os.environ.get("SWATHWING_PX4")
    root = Path(given) if given else REPO / ".." / "shared" / "px4-sitl"
    return root if (root / "bin" / "px4").is_file() else None


def plan_small(out: Path, *more: str) -> Path:
    """The small test field (8.8 ha, 5 lanes) planned by swathwing's CLI into `out` (`more`:
    further options)."""
    args = ["plan", str(DATA / "field.geojson"), "-o", str(out), "--no-preview"]
    code = swathwing([*args, "--spacing", "50", "--turn-radius", "45", *more])
    assert code == 0
    return out
