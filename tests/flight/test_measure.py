"""The imaging measures on synthetic photos and tracks with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from shapely.geometry import LineString, Polygon, box

from missions.flight import measure
from missions.flight.report import wind_ne


def _line_of_photos(xs: np.ndarray, y: float) -> np.ndarray:
    return np.column_stack((xs, np.full(len(xs), y)))


def test_a_line_of_photos_images_its_rectangle() -> None:
    field = box(0, 0, 100, 50)
    photos = _line_of_photos(np.arange(5.0, 100.0, 10.0), 25.0)  # trigger 10 m
    lines = measure.photo_lines(photos, 10.0)
    assert len(lines) == 1
    assert lines[0].length == pytest.approx(100.0)  # 90 m of photos + 5 m at both ends
    imaged = measure.footprint(lines, 50.0)
    assert measure.imaged_fraction(imaged, field) == pytest.approx(1.0)
    assert measure.gaps(field, imaged) == []


def test_missing_photos_leave_a_gap() -> None:
    field = box(0, 0, 100, 50)
    xs = np.array([x for x in np.arange(5.0, 100.0, 10.0) if x not in (45.0, 55.0)])
    photos = _line_of_photos(xs, 25.0)
    runs = measure.photo_runs(photos, 10.0)
    assert [len(r) for r in runs] == [4, 4]  # 30 m apart > 1.6 trigger distances
    imaged = measure.footprint(measure.photo_lines(photos, 10.0), 50.0)
    # runs 5..35 and 65..95, each extended by 5 m: 40..60 is left
    assert measure.imaged_fraction(imaged, field) == pytest.approx(0.8)
    holes = measure.gaps(field, imaged)
    assert len(holes) == 1
    assert holes[0].area == pytest.approx(20.0 * 50.0)
    assert holes[0].symmetric_difference(box(40, 0, 60, 50)).area == pytest.approx(0, abs=1e-6)


def test_photos_within_1_6_trigger_distances_are_one_run() -> None:
    photos = _line_of_photos(np.array([0.0, 10.0, 26.0, 42.1]), 0.0)
    assert [len(r) for r in measure.photo_runs(photos, 10.0)] == [3, 1]


def test_a_lone_photo_lies_along_its_heading() -> None:
    (line,) = measure.photo_lines(np.array([[0.0, 0.0]]), 10.0, headings=[math.pi / 2])
    assert line.length == pytest.approx(10.0)
    assert line.bounds == pytest.approx((0.0, -5.0, 0.0, 5.0))


def test_a_seam_between_strips_closes_with_the_tolerant_strip() -> None:
    field = box(0, 0, 100, 100)
    xs = np.arange(5.0, 100.0, 10.0)
    # lanes 50 m apart, the second flown 2 m off: a 2 m seam between strips that only touch
    photos = np.vstack((_line_of_photos(xs, 25.0), _line_of_photos(xs, 77.0)))
    lines = measure.photo_lines(photos, 10.0)
    assert len(lines) == 2  # the jump between the lanes splits the runs
    exact = measure.footprint(lines, 50.0)
    assert measure.imaged_fraction(exact, field) == pytest.approx(0.98)
    wide = measure.footprint(lines, 55.0)
    assert measure.imaged_fraction(wide, field) == pytest.approx(1.0)


def test_area_excludes_what_is_not_to_be_imaged() -> None:
    hole = box(40, 10, 60, 40)
    field = Polygon(box(0, 0, 100, 50).exterior.coords, [hole.exterior.coords[::-1]])
    imaged = box(0, 0, 50, 50)  # holds 10 x 30 m of the hole
    assert measure.imaged_fraction(imaged, field) == pytest.approx((2500 - 300) / (5000 - 600))


def test_cross_track_is_measured_across_the_leg_even_past_its_ends() -> None:
    legs = [LineString([(0, 0), (100, 0)])]
    pts = np.array([[50.0, 3.0], [-20.0, -2.0], [110.0, 1.5]])
    assert measure.cross_track(pts, legs) == pytest.approx([3.0, 2.0, 1.5])


def test_track_pieces_follow_the_camera_intervals() -> None:
    t = np.arange(0.0, 11.0)
    xy = np.column_stack((t * 10.0, np.zeros_like(t)))
    pieces = measure.split_by_time(t, xy, [(1.5, 4.0), (8.0, 20.0)])
    assert [p.length for p in pieces] == pytest.approx([25.0, 20.0])
    assert measure.points_in(t, [(1.5, 4.0)]).sum() == 3


def test_wind_from_the_west_blows_east() -> None:
    n, e = wind_ne(8.0, 270.0)
    assert (n, e) == pytest.approx((0.0, 8.0), abs=1e-9)
    n, e = wind_ne(5.0, 0.0)  # from the north: towards the south
    assert (n, e) == pytest.approx((-5.0, 0.0), abs=1e-9)


def test_legs_going_straight_on_join_into_one_transect() -> None:
    legs = [
        LineString([(0, 0), (25, 0)]),
        LineString([(25, 0), (400, 0)]),  # straight on: the same transect
        LineString([(400, 50), (0, 50)]),  # the next lane, the other way
        LineString([(0, 50), (-10, 60)]),  # a bend: a transect of its own
    ]
    lines = measure.transects(legs)
    assert [list(ln.coords) for ln in lines] == [
        [(0, 0), (400, 0)],
        [(400, 50), (0, 50)],
        [(0, 50), (-10, 60)],
    ]


def test_transect_errors_at_the_first_metre_and_over_the_leg() -> None:
    line = LineString([(0, 0), (200, 0)])
    s = np.arange(-100.0, 260.0, 0.5)
    # left of the line by 3 m at its start, decaying to 0; 1.5 m right at 150 m
    c = 3.0 * np.exp(-np.clip(s, 0, None) / 40.0) - 1.5 * np.exp(-(((s - 150) / 10) ** 2))
    t = s / 14.0
    (e,) = measure.transect_errors(t, np.column_stack((s, c)), [line])
    assert e is not None
    assert e["xte_first_m"] == pytest.approx(3.0 * math.exp(-1 / 40.0), abs=1e-3)
    assert e["xte_max_m"] == pytest.approx(3.0 * math.exp(-1 / 40.0), abs=1e-2)
    assert e["t_first_s"] == pytest.approx(1 / 14.0)
    # flown the other way, to the right of it: signs follow the direction of flight
    (back,) = measure.transect_errors(t, np.column_stack((200 - s, -c)), [line])
    assert back is None  # not flown from its start to its end
    rev = LineString([(200, 0), (0, 0)])
    (e2,) = measure.transect_errors(t, np.column_stack((200 - s, -c)), [rev])
    assert e2 is not None and e2["xte_first_m"] == pytest.approx(e["xte_first_m"], abs=1e-3)


def test_a_transect_never_flown_has_no_errors() -> None:
    line = LineString([(0, 0), (200, 0)])
    s = np.arange(0.0, 200.0, 1.0)
    far = np.column_stack((s, np.full(len(s), 40.0)))  # the next lane, 40 m away
    assert measure.transect_errors(s / 14.0, far, [line]) == [None]
    half = np.column_stack((s[:100], np.zeros(100)))  # stops half way
    assert measure.transect_errors(s[:100] / 14.0, half, [line]) == [None]


def test_photo_ends_measure_each_legs_first_and_last_photo() -> None:
    legs = [LineString([(0.0, 0.0), (100.0, 0.0)]), LineString([(130.0, 0.0), (230.0, 0.0)])]
    photos = np.array(
        [(2.0, 0.5), (35.0, 0.0), (68.0, -0.3), (101.0, 0.0)]  # 2 m late, 1 m past the end
        + [(126.0, 0.0), (160.0, 0.0), (190.0, 1.0), (220.0, 0.0)]  # 4 m early, 10 m short
        + [(50.0, 40.0)]  # another lane's photo: too far off the line
    )
    ends = measure.photo_ends(photos, legs, 25.0)
    # each photo goes to its nearest leg: 101 to the first, 126 to the second across the gap
    assert ends[0] == pytest.approx([2.0, -1.0])
    assert ends[1] == pytest.approx([-4.0, 10.0])
    assert np.isnan(measure.photo_ends(photos[:0], legs, 25.0)).all()


def test_photo_ends_leave_a_crossing_legs_photos_to_it() -> None:
    """A photo taken flying north at the start of an east-going leg belongs to the northward
    leg it was taken on, when the headings are known."""
    east = LineString([(0.0, 0.0), (100.0, 0.0)])
    north = LineString([(0.6, -100.0), (0.6, 0.3)])
    photos = np.array([(0.5, 0.05), (30.0, 0.0), (98.0, 0.0), (0.6, -50.0)])
    headings = np.array([math.pi / 2, 0.0, 0.0, math.pi / 2])
    blind = measure.photo_ends(photos, [east, north], 25.0)
    assert blind[0][0] == pytest.approx(0.5)  # the crossing leg's photo taken for the start
    seen = measure.photo_ends(photos, [east, north], 25.0, headings)
    assert seen[0] == pytest.approx([30.0, 2.0])
    assert seen[1][1] == pytest.approx(0.25)
