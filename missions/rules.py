"""One home for the rules every mission is held to and the defaults quoted everywhere.

The builder (`missions.aircraft.vehicle.MissionSettings`), the checker (`missions.build.check`),
the CLI's options and help, the preview and the README quote these names; a rule changed here
changes everywhere. The planner keeps its own geometric defaults (`planner.plan`): the lead-in
and run-out are re-exported from there, not written twice.
"""

from __future__ import annotations

from planner.plan import LEAD_IN_M

# ----------------------------------------------------------------------------- rules (DESIGN.md)

COVERAGE_MIN = 0.995
"""Imaging legs widened by half the lane spacing cover at least this fraction of the field
(outside the no-fly zones over it, where there are some)."""

TRACKING_ERROR_M = 0.24
"""What PX4's tracking error takes off each side of an imaged strip, on average (m): the plan's
predicted as-flown figure (`predicted_imaged_fraction`) narrows every strip by this much on
both sides. PX4 v1.16 (SITL) wanders +-1-2.9 m across every imaging leg, 0.85 m RMS in calm
air, so adjacent strips that only touch open thin seams (80-85 % of what a flight loses with
strips one spacing wide; the field's edges along the lanes most of the rest). Fitted on one
flight (farm-u-pond, spacing 50 m, calm: photos 99.21 %, geometry 99.91 %); off the photos'
figure by at most 0.16 % on 13 others (the farm again, in 5 m/s from N, E, S, W, at 48 m
spacing, with other turns and lead-ins: 99.08-99.29 %; the 8.8 ha test field, five flights),
by 0.18 and 0.31 % on a team of two there.
A steady crosswind shifts every leg 1-1.5 m downwind, which it does not model (0.33 % off on
the test field in 5 m/s from N): planning for wind is another matter."""

MAX_ITEMS = 500
"""Mission size most PX4 boards are built with (1000 on CubeOrange / Pixhawk 6X/6C, 10000 in
SITL): a mission of more items is flown in sorties."""

# ----------------------------------------------------------------------------- defaults

ALTITUDE_M = 120.0  # survey altitude above home
AIRSPEED_MS = 15.0  # survey airspeed (PX4's FW_AIRSPD_TRIM)
BANK_DEG = 30.0  # bank limit of the turns the planner plans
SWITCH_TIME_S = 2.2
"""PX4 switches past a waypoint on a straight continuation this long before reaching it, at
the ground speed flown: NPFG's switch distance is its track-error bound (ground speed x
NPFG_PERIOD x NPFG_DAMPING) x NPFG_SW_DST_MLT = 2.24 s with PX4 v1.16's defaults (10 s, 0.7,
0.32). Measured in SITL (8.8 ha field, 5 transects per flight): 30.4 m at 13.8 m/s in calm air,
12.2-12.9 m at 5.3-5.8 m/s upwind and 47.6-49.1 m at 21.7-21.9 m/s downwind in 8 m/s of wind:
2.17-2.24 s."""
SWITCH_DISTANCE_M = 25.0
"""The switch distance calm-air missions are built with (px4-facts.md: 24-25 m at 14 m/s; 30 m
measured since, SWITCH_TIME_S), and the shortest lane the camera switches on and off in."""
TURN_STEP_DEG = 60.0  # arcs become circumscribed polygons, one vertex per this much turn
TAKEOFF_PITCH_DEG = 15.0  # NAV_TAKEOFF param1 (QGC's fixed-wing default; PX4 keeps none)
TAKEOFF_CLIMB_DEG = 10.0  # the climb angle that places the takeoff waypoint
LOITER_RADIUS_M = 80.0  # the landing pattern's NAV_LOITER_TO_ALT orbit
APPROACH_ALTITUDE_M = 30.0  # altitude of that orbit, where the final glide starts
GLIDE_SLOPE_DEG = 5.0  # final approach; at most PX4's FW_LND_ANG (+0.1) or PX4 refuses

# ----------------------------------------------------------------------------- terrain (--dem)

TERRAIN_TOLERANCE_M = 10.0
"""With a DEM, the straight line between two waypoints stays within this much of the height
above the ground it is meant to fly (the band [h - tol, h + tol]); where it would leave it a
waypoint is added (QGroundControl's terrain following drops points within 10 m too)."""

TERRAIN_STEP_M = 30.0
"""The ground under every leg is sampled at the DEM's resolution, at least every this many
metres (QGroundControl samples about every 30 m)."""

CLIMB_RATE_MS = 3.0
"""Climb rate the altitude profile plans for (PX4's FW_T_CLMB_R_SP default, the rate TECS
climbs at in missions): a gradient of rate / survey airspeed (0.2 at 15 m/s)."""

SINK_RATE_MS = 2.0
"""Sink rate the altitude profile plans for (PX4's FW_T_SINK_R_SP default)."""

LANDING_SLOPE_MAX_DEG = 3.0
"""Steepest ground a landing is planned on, along and across the landing run: PX4 takes the
NAV_LAND altitude for the ground (without a distance sensor), and SITL touched down about 46 m
past the land point; at 3 degrees the ground there is 2.4 m off."""

LANDING_RUN_M = 60.0
"""Length of the landing run past the NAV_LAND point whose ground slope is checked."""

# How PX4 v1.16 flies the phases that are not level cruise (missions.build.timing), measured in
# SITL (SIH airplane, calm air, takeoff and landing at 120 m / 30 m approach altitude):
TAKEOFF_CLIMB_RATE_MS = 4.2  # takeoff to 120 m in 28.8 s (FW_T_CLMB_MAX 5 m/s less the ground roll)
CLIMB_ANGLE_DEG = 25.0  # ... 257 m out along the line to the takeoff item
LANDING_SINK_RATE_MS = 1.8  # the landing orbit sinks 90 m to the approach altitude at 1.55-2.2 m/s
LANDING_AIRSPEED_MS = 10.4  # final glide and roll-out: 407 m in 39.3 s
LANDING_ROLLOUT_M = 46.0  # touchdown and roll-out past the NAV_LAND point

__all__ = [
    "ALTITUDE_M",
    "AIRSPEED_MS",
    "APPROACH_ALTITUDE_M",
    "BANK_DEG",
    "CLIMB_ANGLE_DEG",
    "CLIMB_RATE_MS",
    "COVERAGE_MIN",
    "GLIDE_SLOPE_DEG",
    "LANDING_AIRSPEED_MS",
    "LANDING_ROLLOUT_M",
    "LANDING_RUN_M",
    "LANDING_SINK_RATE_MS",
    "LANDING_SLOPE_MAX_DEG",
    "LEAD_IN_M",
    "LOITER_RADIUS_M",
    "MAX_ITEMS",
    "SINK_RATE_MS",
    "SWITCH_DISTANCE_M",
    "SWITCH_TIME_S",
    "TAKEOFF_CLIMB_DEG",
    "TAKEOFF_CLIMB_RATE_MS",
    "TAKEOFF_PITCH_DEG",
    "TERRAIN_STEP_M",
    "TERRAIN_TOLERANCE_M",
    "TRACKING_ERROR_M",
    "TURN_STEP_DEG",
]
