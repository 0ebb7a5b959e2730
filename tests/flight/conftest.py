"""Fixtures of the flight tests: the PX4 SITL build, and one short simulated flight."""

from __future__ import annotations

from pathlib import Path

import pytest
from flight_helpers import FIRST_INSTANCE, plan_small, px4_build


@pytest.fixture(scope="session")
def px4() -> Path:
    """The PX4 SITL build; skips the test without one."""
    root = px4_build()
    if root is None:
        pytest.skip("no PX4 SITL build ($SWATHWING_PX4 or ../shared/px4-sitl)")
    return root


@pytest.fixture(scope="session")
def small_flight(px4: Path, tmp_path_factory) -> tuple[Path, dict]:  # noqa: ANN001
    """The small field flown once in PX4 SITL, 5 m/s wind from the west: (plan dir, report)."""
    from missions.flight import simulate

    out = plan_small(tmp_path_factory.mktemp("flight") / "small")
    report = simulate(
        out, px4=px4, wind=(5.0, 270.0), speed_factor=12, first_instance=FIRST_INSTANCE
    )
    return out, report
