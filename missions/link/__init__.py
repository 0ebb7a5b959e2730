"""The MAVLink link: missions to and from autopilots.

- `contract`: the wire values (MISSION_ITEM_INT), results and timeouts both backends keep;
- `readback`: when a mission read back is the one sent (what PX4 keeps of each field);
- `mavlink`: the pymavlink backend (links, the mission protocol, a team in parallel);
- `mavsdk_backend`: the same over MAVSDK's MissionRaw (optional: the `mavsdk` extra, checked
  by `extra.require_mavsdk` before either imports it);
- `standin`: stand-in autopilots (MAVSDK's mission server, storing items as PX4 does) for
  rehearsals and tests; `mavsdk_log`: MAVSDK's process-wide log hook.
"""
