"""Survey camera model, as QGroundControl's camera calculator computes it.

QGC (CameraCalc::_recalcTriggerDistance): GSD = sensor width * distance / (image width * focal
length); the image footprint is image width x image height pixels of that GSD, the image width
across track in landscape and along track in portrait; lane spacing = side footprint * (1 - side
overlap), trigger distance = frontal footprint * (1 - front overlap). Pixels are taken square
(the GSD from the width only), as QGC does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from numbers import Real

from missions.errors import MissionError

DEFAULT_FRONT_OVERLAP = 70.0  # percent; QGC's defaults
DEFAULT_SIDE_OVERLAP = 70.0


def _check_positive(name: str, value: float) -> float:
    if isinstance(value, bool) or not isinstance(value, Real) or not math.isfinite(value):
        raise MissionError(f"{name} must be a number > 0, got {value!r}")
    if value <= 0:
        raise MissionError(f"{name} must be > 0, got {value!r}")
    return float(value)


def _check_overlap(name: str, value: float) -> float:
    if isinstance(value, bool) or not isinstance(value, Real) or not math.isfinite(value):
        raise MissionError(f"{name} must be a percentage in [0, 100), got {value!r}")
    if not 0.0 <= value < 100.0:
        raise MissionError(f"{name} must be a percentage in [0, 100), got {value!r}")
    return float(value)


@dataclass(frozen=True)
class Camera:
    """A nadir survey camera; `landscape` puts the image width across track."""

    name: str
    sensor_width_mm: float
    sensor_height_mm: float
    image_width_px: int
    image_height_px: int
    focal_length_mm: float
    landscape: bool = True

    def __post_init__(self) -> None:
        _check_positive("sensor_width_mm", self.sensor_width_mm)
        _check_positive("sensor_height_mm", self.sensor_height_mm)
        _check_positive("image_width_px", self.image_width_px)
        _check_positive("image_height_px", self.image_height_px)
        _check_positive("focal_length_mm", self.focal_length_mm)

    def gsd_cm(self, altitude_m: float) -> float:
        """Ground sample distance in cm/px at `altitude_m` above ground."""
        altitude_m = _check_positive("altitude", altitude_m)
        return (
            self.sensor_width_mm * altitude_m * 100.0 / (self.image_width_px * self.focal_length_mm)
        )

    def altitude_for(self, gsd_cm: float) -> float:
        """Altitude above ground in metres that gives `gsd_cm` cm/px."""
        gsd_cm = _check_positive("gsd", gsd_cm)
        return self.image_width_px * gsd_cm * self.focal_length_mm / (self.sensor_width_mm * 100.0)

    def footprint_m(self, altitude_m: float) -> tuple[float, float]:
        """Ground footprint of one image (across track, along track) in metres."""
        gsd_m = self.gsd_cm(altitude_m) / 100.0
        wide, tall = self.image_width_px * gsd_m, self.image_height_px * gsd_m
        return (wide, tall) if self.landscape else (tall, wide)

    def plan(
        self,
        *,
        altitude_m: float | None = None,
        gsd_cm: float | None = None,
        front_overlap: float = DEFAULT_FRONT_OVERLAP,
        side_overlap: float = DEFAULT_SIDE_OVERLAP,
    ) -> CameraPlan:
        """Lane spacing and trigger distance for an altitude or a target GSD (give one)."""
        if (altitude_m is None) == (gsd_cm is None):
            raise MissionError("give either altitude or gsd for the camera, not both or neither")
        front = _check_overlap("front overlap", front_overlap)
        side = _check_overlap("side overlap", side_overlap)
        if altitude_m is None:
            altitude_m = self.altitude_for(gsd_cm)
        gsd = self.gsd_cm(altitude_m)
        across, along = self.footprint_m(altitude_m)
        return CameraPlan(
            camera=self.name,
            altitude_m=float(altitude_m),
            gsd_cm=gsd,
            footprint_side_m=across,
            footprint_front_m=along,
            front_overlap=front,
            side_overlap=side,
            lane_spacing_m=across * (100.0 - side) / 100.0,
            trigger_distance_m=along * (100.0 - front) / 100.0,
        )


@dataclass(frozen=True)
class CameraPlan:
    """What a camera at an altitude gives: GSD, footprint, lane spacing, trigger distance."""

    camera: str
    altitude_m: float
    gsd_cm: float
    footprint_side_m: float  # across track
    footprint_front_m: float  # along track
    front_overlap: float  # percent
    side_overlap: float  # percent
    lane_spacing_m: float
    trigger_distance_m: float


def _chord(y: float, a: float, b: float, beta: float) -> float:
    """Length along the track of a footprint (half sizes a along, b across) yawed by beta, at
    lateral offset y: a plateau, then falling linearly to 0 at the rotated corner."""
    c, s = math.cos(beta), math.sin(beta)
    y1, y2 = abs(b * c - a * s), a * s + b * c
    top = 2 * a if s < 1e-12 else min(2 * a / c, 2 * b / s)
    y = abs(y)
    if y <= y1:
        return top
    return 0.0 if y >= y2 else top * (y2 - y) / (y2 - y1)


def crabbed_overlaps(plan: CameraPlan, beta: float) -> tuple[float, float]:
    """(front, side) overlap in percent that a camera fixed to the airframe keeps on the ground
    when the aircraft flies crabbed by `beta` (radians): the footprint yaws by beta, so at a
    lateral offset y consecutive photos share their chord along the track less the trigger
    distance (front, at the seam between lanes), and a lane's photos cover without a gap the
    band where that chord reaches the trigger distance (side: the lane spacing against it)."""
    a, b = plan.footprint_front_m / 2, plan.footprint_side_m / 2
    d, sp = plan.trigger_distance_m, plan.lane_spacing_m
    seam = _chord(sp / 2, a, b, beta)
    front = 100.0 * (1.0 - d / seam) if seam > 0 else -math.inf
    # the band: bisect the offset where the chord falls to d
    lo, hi = 0.0, a + b
    if _chord(0.0, a, b, beta) < d:
        return front, -math.inf
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _chord(mid, a, b, beta) >= d else (lo, mid)
    return front, 100.0 * (1.0 - sp / (2 * lo))


def hold_overlaps(plan: CameraPlan, beta: float) -> CameraPlan:
    """The camera plan with lane spacing and trigger distance narrowed (never widened) until
    the crabbed footprint keeps the overlaps asked for (`crabbed_overlaps`)."""
    out = plan
    for _ in range(100):
        front, side = crabbed_overlaps(out, beta)
        if front >= plan.front_overlap - 1e-6 and side >= plan.side_overlap - 1e-6:
            return out
        a, b = out.footprint_front_m / 2, out.footprint_side_m / 2
        spacing, trigger = out.lane_spacing_m, out.trigger_distance_m
        if side < plan.side_overlap:
            spacing *= 0.99
        if front < plan.front_overlap:
            trigger = min(trigger, (1 - plan.front_overlap / 100) * _chord(spacing / 2, a, b, beta))
        out = replace(out, lane_spacing_m=spacing, trigger_distance_m=trigger)
    return out


# Built-in cameras. Sensor sizes, image sizes and focal lengths from the makers' published
# specifications (cross-checked against QGroundControl's camera list, FirmwarePlugin::cameraList,
# where it has the camera).
PRESETS: dict[str, Camera] = {
    c.name: c
    for c in (
        # Sony DSC-RX100M3 specifications: 1.0-type (13.2 x 8.8 mm) Exmor R, 5472 x 3648 px
        # (3:2, 20 MP), lens f = 8.8-25.7 mm; the wide end, as surveys fly it.
        Camera("sony-rx100-iii", 13.2, 8.8, 5472, 3648, 8.8),
        # Sony ILCE-QX1 specifications: APS-C (23.2 x 15.4 mm) Exmor, 5456 x 3632 px;
        # Sony SEL16F28 lens, 16 mm. Same numbers in QGC's "Sony ILCE-QX1".
        Camera("sony-qx1-16mm", 23.2, 15.4, 5456, 3632, 16.0),
        # Sony ILCE-6000 specifications: APS-C (23.5 x 15.6 mm) Exmor APS HD, 6000 x 4000 px;
        # with the SEL16F28 (16 mm) or SEL20F28 (20 mm) pancake lens. QGC: "Sony a6000 16mm".
        Camera("sony-a6000-16mm", 23.5, 15.6, 6000, 4000, 16.0),
        Camera("sony-a6000-20mm", 23.5, 15.6, 6000, 4000, 20.0),
        # Sony DSC-RX1RM2 specifications: 35 mm full frame (35.9 x 24.0 mm) Exmor R,
        # 7952 x 5304 px (42 MP), fixed ZEISS Sonnar 35 mm F2.
        Camera("sony-rx1r-ii", 35.9, 24.0, 7952, 5304, 35.0),
        # Parrot Sequoia RGB camera: 16 MP, 4608 x 3456 px; sensor 6.17 x 4.63 mm and focal
        # length 4.9 mm as in QGC's "Parrot Sequoia RGB" entry.
        Camera("parrot-sequoia-rgb", 6.17, 4.63, 4608, 3456, 4.9),
        # MicaSense RedEdge-MX spec sheet: 1280 x 960 px per band on a 4.8 x 3.6 mm imager,
        # 5.4 mm focal length (the sheet's 8 cm/px at 120 m follows from these).
        Camera("micasense-rededge-mx", 4.8, 3.6, 1280, 960, 5.4),
        # Ricoh GR II specifications: APS-C (23.7 x 15.7 mm) CMOS, 4928 x 3264 px, 18.3 mm
        # lens. Same numbers in QGC's "Ricoh GR II".
        Camera("ricoh-gr-ii", 23.7, 15.7, 4928, 3264, 18.3),
        # DJI Zenmuse P1 specifications: full frame 35.9 x 24 mm, 8192 x 5460 px (45 MP),
        # DJI DL 35 mm F2.8 LS ASPH lens.
        Camera("dji-zenmuse-p1-35mm", 35.9, 24.0, 8192, 5460, 35.0),
    )
}


def preset(name: str) -> Camera:
    """The built-in camera called `name` (case-insensitive)."""
    key = name.strip().lower()
    if key not in PRESETS:
        raise MissionError(f"unknown camera {name!r}; built-in cameras: {', '.join(PRESETS)}")
    return PRESETS[key]
