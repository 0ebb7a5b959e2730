"""Fixtures shared by the test modules."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from hypothesis import settings
from mavsdk import ComponentType, Configuration, Mavsdk
from mavsdk.plugins.mission_raw import MissionRaw
from pymavlink.dialects.v20 import common as mavlink2

# The property tests draw the same random fields on every run (derandomized, no example
# database): a run on a clean checkout is reproducible, and CI fails only on a change.
# `make fuzz` draws new ones (pytest --hypothesis-profile=fuzz).
settings.register_profile("ci", derandomize=True, database=None)
settings.register_profile("fuzz", derandomize=False, database=None, print_blob=True)
settings.load_profile("ci")


@pytest.fixture(scope="session")
def mission_raw() -> Iterator[MissionRaw]:
    """MAVSDK's mission_raw plugin on a system known only from one heartbeat on raw://."""
    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        assert mavsdk.add_any_connection("raw://").name == "SUCCESS"
        # MAVSDK answers the heartbeat; with no link behind raw:// those bytes go nowhere.
        mavsdk.subscribe_raw_bytes_to_be_sent(lambda data: None)
        link = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
        heartbeat = mavlink2.MAVLink_heartbeat_message(
            mavlink2.MAV_TYPE_FIXED_WING,
            mavlink2.MAV_AUTOPILOT_PX4,
            0,
            0,
            mavlink2.MAV_STATE_STANDBY,
            3,
        )
        mavsdk.pass_received_raw_bytes(bytes(heartbeat.pack(link)))
        system = mavsdk.first_autopilot(5.0)  # bounded: returns None after 5 s
        assert system is not None, "MAVSDK did not see the heartbeat fed through raw://"
        yield MissionRaw(system)
    finally:
        mavsdk.destroy()
