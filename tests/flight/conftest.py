"""Fixtures of the flight tests: the PX4 SITL build, and one short simulated flight."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from flight_helpers import FIRST_INSTANCE, plan_small, px4_build

import missions.upload


@pytest.fixture(scope="session")
def px4() -> Path:
    """The PX4 SITL build; skips the test without one."""
    root = px4_build()
    if root is None:
        pytest.skip("no PX4 SITL build ($SWATHWING_PX4 or ../shared/px4-sitl)")
    return root


@pytest.fixture(scope="session")
def lenient_readback() -> Iterator[None]:
    """WORKAROUND, to be dropped once main's upload fix is merged: PX4 keeps NAV_TAKEOFF
    param1 as 0 (15 sent), and upload's readback still compares it. Only that one difference
    is let through."""
    real = missions.upload.compare

    def compare(sent, got, what="mission"):  # noqa: ANN001, ANN202
        err = real(sent, got, what)
        if err and err.endswith("item 0 (NAV_TAKEOFF): param1 sent 15.0, read 0.0"):
            return None
        return err

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(missions.upload, "compare", compare)
        yield


@pytest.fixture(scope="session")
def small_flight(px4: Path, lenient_readback: None, tmp_path_factory) -> tuple[Path, dict]:  # noqa: ANN001
    """The small field flown once in PX4 SITL, 5 m/s wind from the west: (plan dir, report)."""
    from missions.flight import simulate

    out = plan_small(tmp_path_factory.mktemp("flight") / "small")
    report = simulate(
        out, px4=px4, wind=(5.0, 270.0), speed_factor=12, first_instance=FIRST_INSTANCE
    )
    return out, report
