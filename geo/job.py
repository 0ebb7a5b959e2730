"""What a job's input files describe, in geographic coordinates and in the local frame."""

from __future__ import annotations

from dataclasses import dataclass, field

from shapely.geometry import MultiPolygon, Point, Polygon

from geo.frame import LocalFrame


@dataclass(frozen=True)
class Area:
    """A polygon read from a file: a field (holes = not to be imaged) or a no-fly zone.

    `polygon` is in (lon, lat) degrees with longitudes unwrapped around the job's first vertex
    (continuous across the antimeridian). `where` says where it came from, for messages.
    """

    name: str
    polygon: Polygon
    where: str
    properties: dict = field(default_factory=dict, compare=False)
    # per ring (exterior, then holes): each vertex's index in the file, for error messages
    vertex_indices: tuple = field(default=(), compare=False)
    # where its whole feature came from: the parts of one MultiPolygon share it ("" if alone)
    feature: str = field(default="", compare=False)


@dataclass(frozen=True)
class Launch:
    """A takeoff position (degrees) with an optional heading (degrees clockwise from north)."""

    lon: float
    lat: float
    heading_deg: float | None = None
    id: str | None = None
    where: str = ""


@dataclass(frozen=True)
class Job:
    """Everything the input files say: fields, no-fly zones, launch points, and the team cells
    an operator drew (role "cell": the split of the one field among the vehicles)."""

    fields: tuple[Area, ...]
    nofly: tuple[Area, ...]
    launches: tuple[Launch, ...]
    cells: tuple[Area, ...] = ()


@dataclass(frozen=True)
class LocalLaunch:
    """A launch point in the local frame; heading in radians CCW from +x (east), or None."""

    x: float
    y: float
    heading: float | None
    id: str | None


@dataclass(frozen=True)
class LocalJob:
    """The job in the local metric frame: exteriors CCW, holes CW, metres, x east y north."""

    frame: LocalFrame
    fields: tuple[Polygon, ...]
    field_names: tuple[str, ...]
    field_properties: tuple[dict, ...]
    nofly: tuple[Polygon, ...]
    launches: tuple[LocalLaunch, ...]
    # drawn team cells, clipped to the fields and checked to partition them (`team_cells`; a
    # cell over several fields is a MultiPolygon of its pieces), with their names and, if the
    # file says (property "vehicle"), the vehicle (from 1) of each
    cells: tuple[Polygon | MultiPolygon, ...] = ()
    cell_names: tuple[str, ...] = ()
    cell_vehicles: tuple[int, ...] = ()

    def launch_points(self) -> list[Point]:
        """Launch positions as shapely points."""
        return [Point(p.x, p.y) for p in self.launches]
