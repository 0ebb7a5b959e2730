"""Terrain following: altitudes above mean sea level that keep a height above the ground.

PX4 v1.16 refuses the terrain frames (MAV_FRAME_GLOBAL_TERRAIN_ALT, 10/11) in missions, so the
planner works the altitudes out itself and sends them AMSL (frame 0 / 5). PX4's fixed-wing
controller holds the altitude setpoint on the straight line between two waypoints (its first
order hold), so what the aircraft flies between two waypoints is that line; the profile is
built so that the line stays in the band:

1. Every leg is sampled at the DEM's resolution, at most every `rules.TERRAIN_STEP_M`; the
   wanted altitude at a sample is the ground plus the height the leg is flown at (interpolated
   between its two waypoints' heights).
2. Climb and sink limits (gradients: the vehicle's climb and sink rates over the survey
   airspeed) are applied by raising samples, never lowering them: a sample before rising
   ground is raised so that the climb starts early, one after falling ground so that the
   descent is not steeper than the sink limit (two running maxima, exact).
3. Between two waypoints of the mission, waypoints are added at samples where the straight
   line from the last waypoint would leave the band [wanted - tol, wanted + tol] (a greedy
   furthest-reach over the samples, vectorised per added point). Added points lie on the leg,
   so transects stay straight in plan view; none is added inside a turn's fillet or within
   the switch distance before a waypoint whose items PX4 runs early (the camera items).

Any chord between points of the raised profile keeps its gradient within the limits (a chord's
slope is the mean of the slopes it spans).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from geo.frame import LocalFrame
from missions import rules
from missions.aircraft.vehicle import MIN_TAKEOFF_ALT_M
from missions.terrain.dem import Dem, Ground, TerrainError

_EPS = 1e-6
# Along a leg, the local -> DEM transform is taken at points this far apart and interpolated
# between (a 200 m chord of the local frame strays well under a millimetre in a UTM or
# geographic DEM's coordinates).
_KNOT_M = 200.0


@dataclass(frozen=True)
class Terrain:
    """Terrain following settings: the DEM, the band's tolerance and the vertical limits.

    `on(frame)` binds it to a job's local frame (the mission builder needs `ground`)."""

    dem: Dem = field(compare=False)
    tolerance_m: float = rules.TERRAIN_TOLERANCE_M
    climb_rate_ms: float = rules.CLIMB_RATE_MS
    sink_rate_ms: float = rules.SINK_RATE_MS
    max_landing_slope_deg: float = rules.LANDING_SLOPE_MAX_DEG
    ground: Ground | None = field(default=None, compare=False, repr=False)
    _takeoffs: dict = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self) -> None:
        for name in ("tolerance_m", "climb_rate_ms", "sink_rate_ms", "max_landing_slope_deg"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise TerrainError(f"terrain {name} must be a number > 0, got {v!r}")

    def on(self, frame: LocalFrame) -> Terrain:
        """These settings bound to a job's local frame."""
        return replace(self, ground=Ground(self.dem, frame), _takeoffs={})

    @property
    def step_m(self) -> float:
        """Sampling step along legs: the DEM's resolution, at most rules.TERRAIN_STEP_M."""
        return min(self.dem.resolution_m, rules.TERRAIN_STEP_M)

    def gradients(self, airspeed_ms: float) -> tuple[float, float]:
        """(climb, sink) gradients at the survey airspeed."""
        return self.climb_rate_ms / airspeed_ms, self.sink_rate_ms / airspeed_ms

    def _ground(self) -> Ground:
        if self.ground is None:
            raise TerrainError("terrain settings not bound to a job's frame (Terrain.on)")
        return self.ground

    # -- takeoff and landing --------------------------------------------------------------

    def takeoff(
        self, launch: tuple[float, float, float], clearance_m: float, climb_deg: float
    ) -> tuple[float, float, float]:
        """(distance ahead, takeoff item altitude AMSL, launch ground) for a climb at
        `climb_deg` from the launch point's ground to `clearance_m` above the ground ahead.

        The takeoff item stands where the climb first reaches the clearance above the ground
        under it; TerrainError if the ground ahead rises into the climb."""
        key = (tuple(launch), clearance_m, climb_deg)
        if key not in self._takeoffs:
            self._takeoffs[key] = self._takeoff(launch, clearance_m, climb_deg)
        return self._takeoffs[key]

    def _takeoff(
        self, launch: tuple[float, float, float], clearance_m: float, climb_deg: float
    ) -> tuple[float, float, float]:
        g = self._ground()
        x0, y0, hd = launch
        tan = math.tan(math.radians(climb_deg))
        nominal = clearance_m / tan
        step = self.step_m
        # from the PX4 minimum up: the ground is read only as far ahead as the climb needs
        for reach_m in (1.25 * nominal, 2.5 * nominal, 4.0 * nominal):
            s = np.arange(0.0, reach_m + step, step)
            ground = g.heights(
                x0 + s * math.cos(hd),
                y0 + s * math.sin(hd),
                "the takeoff climb ahead of the launch",
            )
            line = ground[0] + s * tan
            # PX4 refuses a takeoff item less than NAV_ACC_RAD + 1 m above home
            reach = (line >= ground + clearance_m - _EPS) & (s * tan > MIN_TAKEOFF_ALT_M + 1.0)
            if reach.any():
                break
        else:
            raise TerrainError(
                f"takeoff: the ground ahead of the launch point rises as fast as the "
                f"{climb_deg:g} deg climb for {s[-1]:.0f} m: launch elsewhere or into another "
                "heading"
            )
        k = int(np.argmax(reach))
        under = np.flatnonzero(line[1 : k + 1] < ground[1 : k + 1] - _EPS)
        if len(under):
            j = int(under[0]) + 1
            raise TerrainError(
                f"takeoff: the ground {s[j]:.0f} m ahead of the launch point rises above the "
                f"{climb_deg:g} deg climb: launch elsewhere or into another heading"
            )
        return float(s[k]), float(line[k]), float(ground[0])

    def landing(
        self,
        land: tuple[float, float],
        heading: float,
        centre: tuple[float, float],
        radius: float,
        exit_point: tuple[float, float],
        approach_m: float,
    ) -> tuple[float, float]:
        """(land point ground, orbit altitude AMSL) of a landing pattern; TerrainError if the
        landing run is steeper than allowed, or the orbit or the glide come too near the ground."""
        g = self._ground()
        step = self.step_m
        tol = self.tolerance_m
        g_land = g.height(land[0], land[1], "the land point")
        u = np.array([math.cos(heading), math.sin(heading)])
        n = np.array([-u[1], u[0]])
        # the landing run, along and across
        run = np.arange(0.0, rules.LANDING_RUN_M + step / 2, max(step, 5.0))
        p = np.asarray(land) + run[:, None] * u
        along = g.heights(p[:, 0], p[:, 1], "the landing run")
        half = 15.0
        across_s = np.array([-half, 0.0, half])
        q = np.asarray(land) + across_s[:, None] * n
        across = g.heights(q[:, 0], q[:, 1], "the landing run")
        slope_along = float(np.max(np.abs(np.diff(along)) / np.diff(run))) if len(run) > 1 else 0.0
        slope_across = float(abs(across[2] - across[0]) / (2 * half))
        worst = math.degrees(math.atan(max(slope_along, slope_across)))
        if worst > self.max_landing_slope_deg + 1e-9:
            lon, lat = g.frame.to_geo(np.array([land[0]]), np.array([land[1]]))
            raise TerrainError(
                f"landing at {float(lat[0]):.6f}, {float(lon[0]):.6f}: the ground slopes "
                f"{math.degrees(math.atan(slope_along)):.1f} deg along the landing run and "
                f"{math.degrees(math.atan(slope_across)):.1f} deg across it, steeper than the "
                f"aircraft lands on ({self.max_landing_slope_deg:g} deg): give another --landing"
            )
        z_orbit = g_land + approach_m
        # the orbit, flown down to the approach altitude
        k = max(16, math.ceil(2 * math.pi * radius / step))
        a = np.linspace(0.0, 2 * math.pi, k, endpoint=False)
        ring = g.heights(
            centre[0] + radius * np.cos(a), centre[1] + radius * np.sin(a), "the landing orbit"
        )
        if z_orbit - ring.max() < approach_m - tol - _EPS:
            raise TerrainError(
                f"landing: the orbit at {approach_m:g} m above the land point passes "
                f"{z_orbit - ring.max():.1f} m above the ground (the band allows "
                f"{approach_m - tol:g} m): give another --landing"
            )
        # the final glide from the orbit's exit to the land point
        length = math.dist(exit_point, land)
        s = np.linspace(0.0, length, max(2, math.ceil(length / step) + 1))
        f = s / length if length > 0 else s
        pts = np.asarray(exit_point) + f[:, None] * (np.asarray(land) - np.asarray(exit_point))
        ground = g.heights(pts[:, 0], pts[:, 1], "the final approach")
        line = z_orbit + f * (g_land - z_orbit)
        wanted = approach_m * (1 - f)
        floor = np.maximum(wanted - tol, 0.0)
        low = np.flatnonzero(line - ground < floor - 0.5)
        if len(low):
            j = int(low[0])
            glide = math.degrees(math.atan2(approach_m, length))
            raise TerrainError(
                f"landing: the ground {length - s[j]:.0f} m before the land point rises to "
                f"{line[j] - ground[j]:.1f} m under the {glide:.1f} deg glide path: give another "
                "--landing"
            )
        return g_land, z_orbit


@dataclass(frozen=True)
class Profile:
    """Altitudes (AMSL) for a chain of waypoints and the waypoints added between them, and
    how the straight lines between them fly: against the wanted height (ground + height; off
    by more than the tolerance only where the climb or sink limit raised the profile) and
    against the rate-limited profile (the band)."""

    alts: np.ndarray  # per given vertex
    added: tuple[tuple[int, float, float, float], ...]  # (leg k: after vertex k, x, y, alt)
    worst_error_m: float  # largest |flown - wanted| height above ground along the legs
    worst_band_m: float  # largest |flown - profile|: within the tolerance where it holds
    lowest_m: float  # lowest flown - wanted (negative: below the wanted height)
    climb: float  # steepest climb gradient flown
    sink: float  # steepest sink gradient flown


def _samples(points: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Samples along the polyline: positions (k, 2), distance along, and the leg of each; the
    vertices are samples (their indices: `vertex_index`)."""
    legs = np.diff(points, axis=0)
    length = np.hypot(legs[:, 0], legs[:, 1])
    m = np.maximum(1, np.ceil(length / step)).astype(np.intp)
    starts = np.concatenate(([0], np.cumsum(m)[:-1]))
    leg = np.repeat(np.arange(len(legs)), m)
    f = (np.arange(int(m.sum())) - starts[leg]) / m[leg]
    xy = points[leg] + f[:, None] * legs[leg]
    along = np.concatenate(([0.0], np.cumsum(length)))
    s = along[leg] + f * length[leg]
    return (
        np.vstack((xy, points[-1:])),
        np.concatenate((s, along[-1:])),
        np.concatenate((f, [1.0])),
    )


def follow(
    points: np.ndarray,
    heights: np.ndarray,
    fixed: np.ndarray,
    keep_from: np.ndarray,
    keep_to: np.ndarray,
    terrain: Terrain,
    airspeed_ms: float,
) -> Profile:
    """The altitude profile of a chain of waypoints (local metres, from the takeoff item on).

    `heights` are the heights above the ground each vertex is flown at (the legs between
    interpolate them); `fixed` the AMSL altitude of a vertex that must not change (the takeoff
    item) or NaN. On leg k no point is added within `keep_from[k]` metres of its start or
    `keep_to[k]` of its end. TerrainError where the climb limit would need a fixed vertex
    raised."""
    g = terrain._ground()
    pts = np.asarray(points, dtype=float)
    n = len(pts)
    if n < 2:
        z0 = np.where(np.isnan(fixed), 0.0, fixed)
        return Profile(np.asarray(z0, dtype=float), (), 0.0, 0.0, 0.0, 0.0, 0.0)
    xy, s, f = _samples(pts, terrain.step_m)
    legs = np.diff(pts, axis=0)
    length = np.hypot(legs[:, 0], legs[:, 1])
    m = np.maximum(1, np.ceil(length / terrain.step_m)).astype(np.intp)
    vi = np.concatenate(([0], np.cumsum(m)))
    leg = np.concatenate((np.repeat(np.arange(n - 1), m), [n - 2]))
    h = heights[leg] * (1 - f) + heights[leg + 1] * f
    # DEM coordinates transformed every _KNOT_M along the legs (and at every vertex) only
    knots = np.unique(np.concatenate((vi, np.flatnonzero(np.diff(np.floor(s / _KNOT_M))) + 1)))
    ground = g.heights_along(xy[:, 0], xy[:, 1], s, knots, "the mission's path")
    wanted = ground + h
    z = wanted.copy()
    fixed_at = np.flatnonzero(~np.isnan(fixed))
    z[vi[fixed_at]] = fixed[fixed_at]
    climb, sink = terrain.gradients(airspeed_ms)
    z = np.maximum.accumulate((z - climb * s)[::-1])[::-1] + climb * s
    z = np.maximum.accumulate(z + sink * s) - sink * s
    for k in fixed_at:
        if z[vi[k]] > fixed[k] + 1e-3:
            j = int(np.argmax(wanted - climb * s))
            lon, lat = g.frame.to_geo(xy[j : j + 1, 0], xy[j : j + 1, 1])
            raise TerrainError(
                f"the ground rises faster than the aircraft climbs ({100 * climb:.0f} % at "
                f"{terrain.climb_rate_ms:g} m/s and {airspeed_ms:g} m/s) between the takeoff and "
                f"{float(lat[0]):.6f}, {float(lon[0]):.6f}: launch nearer the high ground, or "
                "give a higher --transit-altitude"
            )
    tol = terrain.tolerance_m
    local = s - s[vi[leg]]  # distance along each sample's own leg
    allowed = (local >= keep_from[leg] - _EPS) & (length[leg] - local >= keep_to[leg] - _EPS)
    kept = []
    for k in range(n - 1):
        a, end = int(vi[k]), int(vi[k + 1])
        while a < end:
            js = np.arange(a + 1, end + 1)
            ds = s[js] - s[a]
            lo = np.maximum.accumulate((z[js] - tol - z[a]) / ds)
            hi = np.minimum.accumulate((z[js] + tol - z[a]) / ds)
            slope = (z[js] - z[a]) / ds
            ok = (slope >= lo - _EPS) & (slope <= hi + _EPS)
            if ok[-1]:
                break
            cand = ok & allowed[js]
            if cand.any():
                nxt = int(js[np.flatnonzero(cand)[-1]])
            elif allowed[js[:-1]].any():
                nxt = int(js[np.flatnonzero(allowed[js[:-1]])[0]])  # the band cannot hold here
            else:
                break
            kept.append((k, nxt))
            a = nxt
    added = tuple((k, float(xy[j, 0]), float(xy[j, 1]), float(z[j])) for k, j in kept)
    # what is flown: the straight lines between the waypoints kept
    knots = np.sort(np.concatenate((vi, np.array([j for _, j in kept], dtype=np.intp))))
    flown = np.interp(s, s[knots], z[knots])
    err = flown - wanted
    dz = np.diff(z[knots])
    dd = np.maximum(np.diff(s[knots]), _EPS)
    grad = dz / dd
    return Profile(
        z[vi],
        added,
        float(np.max(np.abs(err))),
        float(np.max(np.abs(flown - z))),
        float(np.min(err)),
        float(max(0.0, grad.max())),
        float(max(0.0, -grad.min())),
    )
