"""A team over several fields: pieces partition the fields, every vehicle flies some, balance."""

from __future__ import annotations

import math

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from shapely import affinity
from shapely.geometry import MultiPolygon, Point, box
from shapely.geometry.polygon import orient
from test_decompose import star_polygon

from planner.coverage import union_cells
from planner.plan import PlanOptions
from planner.team import fields as team_fields
from planner.team import plan_team_fields

OPTS = PlanOptions(40.0, 30.0)


def assert_pieces_partition(fields, pieces) -> None:
    whole = union_cells(list(fields))
    flat = [p for mine in pieces for p in mine]
    assert union_cells(flat).symmetric_difference(whole).area < 1e-4 * whole.area
    assert abs(sum(p.area for p in flat) - whole.area) < 1e-4 * whole.area


def test_two_like_fields_go_one_to_each_vehicle() -> None:
    west = orient(box(0, 0, 600, 400), 1.0)
    east = affinity.translate(west, 2000, 0)
    starts = [(1300.0, -200.0, 0.0), (1300.0, -150.0, 0.0)]
    tp = plan_team_fields([west, east], starts, OPTS)
    assert sorted(len(mine) for mine in tp.pieces) == [1, 1]
    for mine, route in zip(tp.pieces, tp.routes, strict=True):
        (piece,) = mine
        for t in route.transects:
            mid = Point((t.entry[0] + t.exit[0]) / 2, (t.entry[1] + t.exit[1]) / 2)
            assert piece.buffer(1.0).contains(mid)
    assert tp.balance < 1.05
    assert tp.makespan_m <= tp.initial["makespan_m"] + 1e-6


def test_a_large_field_is_cut_for_a_team_larger_than_the_fields() -> None:
    big = orient(box(0, 0, 1200, 800), 1.0)
    small = affinity.translate(orient(box(0, 0, 300, 300), 1.0), 1600, 0)
    starts = [(-100.0, -100.0, 0.0)] * 3
    tp = plan_team_fields([big, small], starts, OPTS)
    assert all(len(mine) >= 1 for mine in tp.pieces)
    assert_pieces_partition([big, small], tp.pieces)
    assert tp.balance < 1.06  # the big field re-cut so that its third with the small one is less
    # without re-optimisation: the allotment least loaded by estimate, as it is
    fixed = plan_team_fields([big, small], starts, OPTS, reopt=False)
    assert fixed.metrics["routes_planned"] == 2 + 3
    assert fixed.makespan_m == fixed.initial["makespan_m"]
    assert tp.makespan_m <= fixed.makespan_m + 1e-6


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seeds=st.lists(st.integers(0, 2**32 - 1), min_size=2, max_size=3),
    n_holes=st.integers(0, 2),
    vehicles=st.integers(2, 4),
)
def test_pieces_partition_random_fields_and_every_vehicle_flies(
    seeds: list[int], n_holes: int, vehicles: int
) -> None:
    fields = [
        affinity.translate(star_polygon(seed, 8, n_holes), 2500.0 * k, 0.0)
        for k, seed in enumerate(seeds)
    ]
    starts = [(-1200.0, -1200.0, 0.25 * math.pi)] * vehicles
    tp = plan_team_fields(fields, starts, OPTS)
    assert len(tp.pieces) == len(tp.routes) == vehicles
    assert all(mine and route.transects for mine, route in zip(tp.pieces, tp.routes, strict=True))
    assert_pieces_partition(fields, tp.pieces)
    assert tp.makespan_m <= tp.initial["makespan_m"] + 1e-6


def test_routes_in_worker_processes_are_the_routes_in_turn(monkeypatch) -> None:
    big = orient(box(0, 0, 1200, 800), 1.0)
    small = affinity.translate(orient(box(0, 0, 300, 300), 1.0), 1600, 0)
    starts = [(-100.0, -100.0, 0.0)] * 3
    side_by_side = plan_team_fields([big, small], starts, OPTS)
    monkeypatch.setattr(team_fields, "_WORKERS", 0)
    in_turn = plan_team_fields([big, small], starts, OPTS)
    assert [r.total_length for r in in_turn.routes] == [r.total_length for r in side_by_side.routes]
    for a, b in zip(in_turn.pieces, side_by_side.pieces, strict=True):
        assert all(p.equals_exact(q, 0.0) for p, q in zip(a, b, strict=True))
    assert in_turn.metrics == side_by_side.metrics


def test_drawn_cells_over_several_fields() -> None:
    # A north and a south cell across two fields; vehicle 0 launches north of them, 1 south.
    west = orient(box(0, 0, 600, 400), 1.0)
    east = affinity.translate(west, 2000, 0)
    north = MultiPolygon([box(0, 200, 600, 400), box(2000, 200, 2600, 400)])
    south = MultiPolygon([box(0, 0, 600, 200), box(2000, 0, 2600, 200)])
    starts = [(1300.0, 700.0, 0.0), (1300.0, -300.0, 0.0)]

    def flies(pieces, cell) -> bool:
        return union_cells(list(pieces)).symmetric_difference(cell).area < 1e-6

    # pinned: flown as drawn, vehicle 0 the south cell, re-optimised or not
    pinned = plan_team_fields([west, east], starts, OPTS, drawn=[south, north], pinned=True)
    assert flies(pinned.pieces[0], south) and flies(pinned.pieces[1], north)
    assert pinned.makespan_m == pinned.initial["makespan_m"]
    # not pinned: each cell to the vehicle nearer it
    free = plan_team_fields([west, east], starts, OPTS, drawn=[south, north], reopt=False)
    assert flies(free.pieces[0], north) and flies(free.pieces[1], south)
    assert free.makespan_m < pinned.makespan_m
    moved = plan_team_fields([west, east], starts, OPTS, drawn=[south, north])
    assert_pieces_partition([west, east], moved.pieces)
    assert moved.makespan_m <= free.makespan_m + 1e-6
