"""Planner benchmark: ours (min-turn) against the single-direction baseline on every bench field.

    .venv/bin/python tests/bench/bench_planner.py [FIELDS_DIR] [--json OUT.json] [--convex-only]
                                                  [--speed] [--check [--write-reference]]

--check (run by `make test`): the short regression set. CHECK_FIELDS are planned with min-turn
and held to the figures in reference.json beside this file: exit status 1, with one line per
field, where the coverage is below 99.5 %, the transects more than the reference's or the path
more than 0.5 % longer. Runtimes are printed against the reference's, never judged (a shared
machine's timing drifts). --write-reference rewrites reference.json from this run (after a
change that makes the plans better, or changes the bench fields).

Prints per field: transects (lanes as flown), path length, coverage, MSA, runtime, for both
strategies, the ratio ours / baseline, and for AC300 / VM25 fields our MSA against Agarwal &
Akella's published final decompositions (anchors.csv beside the fields). The baseline keeps its
lanes inside the field; ours fly across gaps outside it where that saves a transect
(PlanOptions.bridge); "nobr" is ours with --no-bridge, every transect inside the field too.

Then issue #3's speed bar: every field of the thesis's size (at most 30 vertices counting its
holes', at most 200 transects flown) plans with min-turn in at most 1 s, judged on the median
of 3 runs; the slowest fields are listed first, with a probe of the machine before and after
(one fixed job alone and as one of two at once: the planner's worker process gains only when
the second core is free). --speed runs that part alone.

Then issue #3's bar "path length on convex fields within 1.25x of (area / d + the Dubins lower
bound of the turns)", on the convex fields: the bench fields whose field polygon is convex (its
convex hull's area equals its area to CONVEX_TOL relative), without holes and without no-fly
zones, examples/farm-convex.geojson (skipped when byte-identical to a bench field) and the
synthetic convex fields of `synthetic_fields`. For each, from our (min-turn) route:

- path length: the coverage path, `Route.total_length` as the planner reports it less the
  transit from the launch pose to the first lane's lead-in: the transects, every transition
  (Dubins paths between lanes) and every lane's lead-in and run-out straight (PlanOptions
  defaults, LEAD_IN_M each). The route has no end pose, so there is no transit back. The bound has
  no launch term, and a launch point far enough away would fail any planner, so the bar is
  judged on the coverage path ("ratio"); the ratio with the transit from the start pose (100 m
  south-west of the field's bounding box, heading east, as in the table above; 141 m from a
  rectangle's corner, 307 m from the 40 ha hexagon) is printed beside it ("ratio+tr").
- lower bound: area / d (imaging length needed to sweep the area at spacing d) + (transects - 1)
  x U(d, R), U the shortest radius-R Dubins path from (0, 0, heading 0) to (0, d, heading pi):
  one reversal onto the next lane, computed with planner.dubins. U = pi R + d - 2R for d >= 2R;
  for d < 2R the turn needs a wider loop and U is much longer (225 m at d = 50, R = 40). It is a
  lower bound per turn only for adjacent lanes: for d < 2R a tour that skips lanes (flies lane
  i, then i + 2 or i + 3) pays less per turn than U, which the planner's tour does.
- PASS if the largest ratio (coverage path) is <= PATH_BAR.

The breakdown columns say where the excess goes: img = imaging length / (area / d) (a whole
number of lanes; lanes run the full projection of their strip, so past slanted edges), ends = lead-ins + run-outs (km,
2 x LEAD_IN_M per lane: a flyability requirement), turn = mean transition between transects / U, skip =
transitions that do not join neighbouring lanes (lanes ranked by their offset across the lane
direction). An excess of the transitions over U comes from lane ends staggered along the lanes
(slanted edges) and from lanes closer than d (a cell's lanes tile its width evenly, spacing at
most d, so d' < 2R can force loop turns where d >= 2R would not).

In --json, convex fields' rows carry "path_bound" with these figures; the example and the
synthetic fields are appended as rows like the bench ones (both strategies), the synthetic ones
with "synthetic": true. --convex-only runs the convex fields alone (both tables).
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import math
import multiprocessing
import statistics
import sys
import time
from pathlib import Path

import numpy as np
from shapely.affinity import rotate
from shapely.geometry import LineString, Polygon
from shapely.geometry.polygon import orient

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from geo.read import load  # noqa: E402
from planner.dubins import dubins_pair_lengths  # noqa: E402
from planner.path import path_length  # noqa: E402
from planner.plan import PlanOptions, plan_coverage  # noqa: E402
from planner.route import Route  # noqa: E402
from planner.sweep import PLAIN_RULES  # noqa: E402
from planner.sweep.baseline import _main_cost  # noqa: E402
from planner.sweep.holes import _Holes  # noqa: E402

DEFAULT_FIELDS = ROOT.parent / "shared" / "bench" / "fields"
EXAMPLE_CONVEX = ROOT / "examples" / "farm-convex.geojson"
PATH_BAR = 1.25  # issue #3: path length on convex fields within this factor of the bound
# issue #3: fields of the thesis's size (at most SPEED_VERTICES vertices, SPEED_LANES lanes) plan
# in at most SPEED_BAR seconds; judged on the median of SPEED_RUNS runs (this machine's timing
# drifts by tens of per cent between runs)
SPEED_BAR = 1.0
SPEED_VERTICES = 30
SPEED_LANES = 200
SPEED_RUNS = 3
CONVEX_TOL = 1e-6  # relative: convex hull area == area


def is_convex(fields: list[Polygon], nofly: tuple | list) -> bool:
    """One field, convex (hull area equals area), no holes, no no-fly zones."""
    if len(fields) != 1 or nofly:
        return False
    f = fields[0]
    return not f.interiors and abs(f.convex_hull.area - f.area) <= CONVEX_TOL * f.area


def uturn_length(spacing: float, radius: float) -> float:
    """Shortest Dubins path (0, 0, heading 0) -> (0, spacing, heading pi): onto the next lane."""
    q0 = np.array([[0.0, 0.0, 0.0]])
    q1 = np.array([[0.0, spacing, math.pi]])
    return float(dubins_pair_lengths(q0, q1, radius)[0])


def path_bound(field: Polygon, opts: PlanOptions, route: Route) -> dict:
    """Route length against area / d + turns x U(d, R), with where the excess goes."""
    d, r = opts.spacing, opts.turn_radius
    ts = route.transects
    n = len(ts)
    turns = max(0, n - 1)
    u = uturn_length(d, r)
    bound = field.area / d + turns * u
    transit = path_length(route.transitions[0])
    length = route.total_length - transit
    between = sum(path_length(p) for p in route.transitions[1:n])
    # Lanes ranked by their offset across the first one (to 1 cm: collinear pieces share a
    # rank); a transition between ranks that differ by more than one skips lanes.
    skips = 0
    if n > 1:
        h = ts[0].heading
        normal = np.array([-math.sin(h), math.cos(h)])
        off = np.round([float(np.dot(np.add(t.entry, t.exit) / 2, normal)) for t in ts], 2)
        rank = np.searchsorted(np.unique(off), off)
        skips = int(np.count_nonzero(np.abs(np.diff(rank)) != 1))
    return {
        "area_m2": round(field.area, 1),
        "spacing_m": d,
        "radius_m": r,
        "transects": n,
        "turns": turns,
        "uturn_m": round(u, 2),
        "length_m": round(length, 1),  # the coverage path: without the launch transit
        "transit_m": round(transit, 1),
        "bound_m": round(bound, 1),
        "ratio": round(length / bound, 4),
        "ratio_with_transit": round((length + transit) / bound, 4),
        "imaging_m": round(route.imaging_length, 1),
        "imaging_over_area_d": round(route.imaging_length / (field.area / d), 4),
        # imaging flown outside the field: lanes run their strip's full projection
        "past_edges_m": round(
            route.imaging_length
            - sum(LineString([t.entry, t.exit]).intersection(field).length for t in ts),
            1,
        ),
        "lead_run_m": round(n * (route.lead_in + route.run_out), 1),
        "turns_m": round(between, 1),
        "turn_over_uturn": round(between / (turns * u), 4) if turns else None,
        "skips": skips,
    }


def run_field(path: Path) -> dict:
    """Both strategies on one field, from the field's south-west corner."""
    job = load([path])
    row = run_job(path.stem, list(job.fields), job.nofly, job.field_properties[0])
    row["vertices"] = sum(len(r.coords) - 1 for f in job.fields for r in (f.exterior, *f.interiors))
    return row


def _probe_work(_: object = None) -> float:
    """A fixed CPU-bound job (lane counts of one field in 360 directions); its seconds."""
    field = Polygon([(0, 0), (900, 0), (900, 500), (500, 500), (500, 250), (0, 250)])
    holes = _Holes(field)
    t0 = time.perf_counter()
    for k in range(360):
        _main_cost(field, k * math.pi / 360.0, 20.0, holes, PLAIN_RULES)
    return time.perf_counter() - t0


def core_probe() -> tuple[float, float]:
    """Seconds of the probe job alone, and the slower of two copies run at once (forked): on a
    machine whose second core is free the two are close; twice the first, it gives nothing."""
    _probe_work()
    alone = statistics.median(_probe_work() for _ in range(3))
    with multiprocessing.get_context("fork").Pool(2) as pool:
        both = max(pool.map(_probe_work, range(2)))
    return alone, both


def print_speed_bar(paths: list[Path]) -> None:
    """Issue #3's speed bar: the min-turn plan of each thesis-size field, median of runs."""
    print()
    print(
        f"speed bar: fields with <= {SPEED_VERTICES} vertices and <= {SPEED_LANES} lanes plan "
        f"in <= {SPEED_BAR:g} s (min-turn, median of {SPEED_RUNS} runs)"
    )
    alone, both = core_probe()
    print(
        f"  machine now: a probe job {alone:.3f} s alone, {both:.3f} s as one of two at once "
        "(the planner's worker gains only where the two are close)"
    )
    times = []
    for path in paths:
        job = load([path])
        vertices = sum(len(r.coords) - 1 for f in job.fields for r in (f.exterior, *f.interiors))
        if vertices > SPEED_VERTICES:
            continue
        props = job.field_properties[0]
        opts = PlanOptions(props["lane_spacing_m"], props["turn_radius_m"])
        minx, miny = job.fields[0].bounds[:2]
        runs = []
        for _ in range(SPEED_RUNS):
            t0 = time.perf_counter()
            _, route = plan_coverage(
                list(job.fields), (minx - 100.0, miny - 100.0, 0.0), opts, nofly=job.nofly
            )
            runs.append(time.perf_counter() - t0)
        if len(route.transects) <= SPEED_LANES:
            times.append((statistics.median(runs), max(runs), path.stem, vertices))
    for med, worst, name, vertices in sorted(times, reverse=True):
        print(f"  {name:34} {vertices:4d} vertices  median {med:5.2f} s  max {worst:5.2f} s")
    worst = max(t[0] for t in times) if times else 0.0
    over = sum(t[0] > SPEED_BAR for t in times)
    verdict = "PASS" if over == 0 else "FAIL"
    print(f"  {len(times)} fields, slowest median {worst:.2f} s, {over} over the bar: {verdict}")
    alone, both = core_probe()
    print(f"  machine after: the probe {alone:.3f} s alone, {both:.3f} s as one of two at once")


def run_job(name: str, fields: list[Polygon], nofly: tuple | list, props: dict) -> dict:
    """Both strategies on fields, from 100 m south-west of the first one's bounding box."""
    minx, miny = fields[0].bounds[:2]
    start = (minx - 100.0, miny - 100.0, 0.0)
    row: dict = {"field": name}
    for variant in ("min-turn", "boustrophedon", "min-turn-no-bridge"):
        strategy = variant.removesuffix("-no-bridge")
        opts = PlanOptions(
            props["lane_spacing_m"],
            props["turn_radius_m"],
            strategy=strategy,
            bridge=not variant.endswith("-no-bridge"),
        )
        t0 = time.perf_counter()
        cover, route = plan_coverage(fields, start, opts, nofly=nofly)
        m = route.metrics
        row[variant] = {
            "transects": len(route.transects),
            "cells": len(cover.cells),
            "msa_m": round(cover.msa, 1),
            "length_m": round(route.total_length, 1),
            "coverage": round(m["coverage_fraction"], 5),
            "over_holes_m": round(m["lane_length_over_holes_m"], 3),
            "runtime_s": round(time.perf_counter() - t0, 3),
        }
        if variant == "min-turn" and is_convex(fields, nofly):
            row["path_bound"] = path_bound(fields[0], opts, route)
    row["ratio"] = row["min-turn"]["transects"] / row["boustrophedon"]["transects"]
    row["ratio_no_bridge"] = (
        row["min-turn-no-bridge"]["transects"] / row["boustrophedon"]["transects"]
    )
    return row


# --check: a few fields of every kind (holes, a no-fly zone, a spiral, a comb, AC300, VM25),
# about 10 s in all; the figures they must keep are in REFERENCE
CHECK_FIELDS = (
    "thesis-spiral",
    "thesis-comb-holes",
    "thesis-hexagon-two-holes",
    "farm-150ha-u-two-holes",
    "vm25-03",
    "ac300-ac5-0000",
)
REFERENCE = Path(__file__).with_name("reference.json")
CHECK_COVERAGE = 0.995  # DESIGN.md: >= 99.5 % of the field imaged
CHECK_LENGTH_TOL = 0.005  # path length at most 0.5 % over the reference


def min_turn_figures(path: Path) -> dict:
    """The min-turn plan of one bench field (as in the table): transects, path, coverage."""
    job = load([path])
    props = job.field_properties[0]
    minx, miny = job.fields[0].bounds[:2]
    opts = PlanOptions(props["lane_spacing_m"], props["turn_radius_m"])
    t0 = time.perf_counter()
    _, route = plan_coverage(
        list(job.fields), (minx - 100.0, miny - 100.0, 0.0), opts, nofly=job.nofly
    )
    return {
        "sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
        "transects": len(route.transects),
        "length_m": round(route.total_length, 1),
        "coverage": round(route.metrics["coverage_fraction"], 5),
        "runtime_s": round(time.perf_counter() - t0, 3),
    }


def regressions(name: str, got: dict, ref: dict | None) -> list[str]:
    """What makes this field's plan worse than its reference (empty: none)."""
    if ref is None:
        return ["no reference figures (run --check --write-reference)"]
    if got["sha256"] != ref["sha256"]:
        return ["the field file differs from the one the reference was made on"]
    bad = []
    if got["coverage"] < CHECK_COVERAGE:
        bad.append(f"coverage {100 * got['coverage']:.2f} % < {100 * CHECK_COVERAGE:g} %")
    if got["transects"] > ref["transects"]:
        bad.append(f"{got['transects']} transects > reference {ref['transects']}")
    if got["length_m"] > ref["length_m"] * (1.0 + CHECK_LENGTH_TOL):
        over = 100.0 * (got["length_m"] / ref["length_m"] - 1.0)
        bad.append(
            f"path {got['length_m'] / 1000:.3f} km, {over:.2f} % over reference "
            f"{ref['length_m'] / 1000:.3f} km (> {100 * CHECK_LENGTH_TOL:g} %)"
        )
    return bad


def check(folder: Path, write: bool) -> int:
    """Plan CHECK_FIELDS and hold them to REFERENCE; 1 if any regressed."""
    t0 = time.perf_counter()
    missing = [n for n in CHECK_FIELDS if not (folder / f"{n}.geojson").is_file()]
    if missing:
        print(f"bench check: error: {', '.join(missing)} not found in {folder}", file=sys.stderr)
        return 1
    reference = json.loads(REFERENCE.read_text()) if REFERENCE.exists() and not write else {}
    print(
        f"bench check: {len(CHECK_FIELDS)} fields (min-turn) against {REFERENCE.relative_to(ROOT)}"
    )
    print(
        f"  {'field':26} {'transects':>9} {'ref':>4} {'path km':>8} {'ref':>8} {'coverage':>8} "
        f"{'t s':>6} {'t/ref':>6}"
    )
    rows, failures = {}, []
    for name in CHECK_FIELDS:
        got = min_turn_figures(folder / f"{name}.geojson")
        rows[name] = got
        ref = reference.get(name)
        if write:
            ref = got
        r = ref or {}
        ratio = got["runtime_s"] / r["runtime_s"] if r.get("runtime_s") else float("nan")
        print(
            f"  {name:26} {got['transects']:9d} {r.get('transects', 0):4d} "
            f"{got['length_m'] / 1000:8.3f} {r.get('length_m', 0.0) / 1000:8.3f} "
            f"{got['coverage']:8.4f} {got['runtime_s']:6.2f} {ratio:6.2f}"
        )
        failures += [
            f"bench check: {name}: {'; '.join(b)}" for b in [regressions(name, got, ref)] if b
        ]
    if write:
        REFERENCE.write_text(json.dumps(rows, indent=1) + "\n")
        print(f"bench check: reference written to {REFERENCE.relative_to(ROOT)}")
    for line in failures:
        print(line)
    print(
        f"bench check: {len(CHECK_FIELDS)} fields, {len(failures)} regressed "
        f"({time.perf_counter() - t0:.1f} s; runtimes are printed, not judged)"
    )
    return 1 if failures else 0


def synthetic_fields() -> list[tuple[str, Polygon, float, float]]:
    """Deterministic convex fields (name, polygon, spacing d, radius R), 20-300 ha.

    Rectangles of aspect 1-6 at several orientations, two regular hexagons and a scalene
    triangle; d >= 2R (the turn is a half circle and a straight) and d < 2R (a wider loop).
    """

    def rect(w: float, h: float, deg: float) -> Polygon:
        return rotate(Polygon([(0, 0), (w, 0), (w, h), (0, h)]), deg, origin=(0, 0))

    def hexagon(area: float, deg: float) -> Polygon:
        side = math.sqrt(2 * area / (3 * math.sqrt(3)))
        a = [math.radians(deg + 60 * k) for k in range(6)]
        return Polygon([(side * math.cos(t), side * math.sin(t)) for t in a])

    out = [
        ("syn-rect-1x1-0deg-25ha", rect(500, 500, 0), 40.0, 30.0),
        ("syn-rect-2x1-30deg-98ha", rect(1400, 700, 30), 60.0, 30.0),
        ("syn-rect-3x1-135deg-20ha", rect(780, 260, 135), 40.0, 50.0),
        ("syn-rect-4x1-63deg-196ha", rect(2800, 700, 63), 50.0, 45.0),
        ("syn-rect-6x1-90deg-294ha", rect(4200, 700, 90), 60.0, 60.0),
        ("syn-rect-1.5x1-17deg-294ha", rect(2100, 1400, 17), 60.0, 28.0),
        ("syn-hexagon-150ha-10deg", hexagon(1.5e6, 10), 50.0, 40.0),
        ("syn-hexagon-40ha-0deg", hexagon(4e5, 0), 60.0, 28.0),
        ("syn-triangle-77ha", Polygon([(0, 0), (1400, 0), (450, 1100)]), 45.0, 35.0),
    ]
    return [(name, orient(poly, 1.0), d, r) for name, poly, d, r in out]


def print_path_bound(rows: list[dict]) -> None:
    """The issue #3 table over the rows that carry path_bound figures, and the verdict."""
    sel = [r for r in rows if "path_bound" in r]
    print()
    print(
        f"path length / (area/d + turns x U(d,R)) on convex fields (issue #3, bar {PATH_BAR}); "
        "coverage path (len, ratio) without the launch transit, ratio+tr with it"
    )
    print(
        f"{'field':34} {'ha':>6} {'d':>4} {'R':>4} {'lanes':>5} {'turns':>5} {'U m':>6} "
        f"{'len km':>7} {'bnd km':>7} {'ratio':>6} {'rat+tr':>6} {'img':>6} {'ends km':>7} "
        f"{'turn':>6} {'skip':>4}"
    )
    for r in sel:
        p = r["path_bound"]
        turn = f"{p['turn_over_uturn']:6.3f}" if p["turn_over_uturn"] is not None else f"{'':>6}"
        print(
            f"{r['field']:34} {p['area_m2'] / 1e4:6.1f} {p['spacing_m']:4.0f} "
            f"{p['radius_m']:4.0f} {p['transects']:5d} {p['turns']:5d} {p['uturn_m']:6.1f} "
            f"{p['length_m'] / 1000:7.2f} {p['bound_m'] / 1000:7.2f} {p['ratio']:6.3f} "
            f"{p['ratio_with_transit']:6.3f} {p['imaging_over_area_d']:6.3f} "
            f"{p['lead_run_m'] / 1000:7.2f} {turn} {p['skips']:4d}"
        )
    if not sel:
        print("no convex field")
        return
    ratios = [r["path_bound"]["ratio"] for r in sel]
    with_tr = [r["path_bound"]["ratio_with_transit"] for r in sel]
    print(
        f"path/bound over {len(sel)} convex fields: max {max(ratios):.3f}, mean "
        f"{statistics.mean(ratios):.3f}; with the launch transit: max {max(with_tr):.3f}, "
        f"mean {statistics.mean(with_tr):.3f}"
    )
    verdict = "PASS" if max(ratios) <= PATH_BAR else "FAIL"
    over = sum(x > PATH_BAR for x in with_tr)
    print(
        f"{verdict}: coverage path within {PATH_BAR}x of the bound on every convex field "
        f"(with the launch transit: {len(with_tr) - over} of {len(with_tr)})"
    )


def main() -> int:
    """Run every field and print the table."""
    ap = argparse.ArgumentParser()
    ap.add_argument("fields", nargs="?", default=str(DEFAULT_FIELDS))
    ap.add_argument("--json", help="also write the rows to this file")
    ap.add_argument(
        "--convex-only", action="store_true", help="only the convex fields (issue #3's bar)"
    )
    ap.add_argument("--speed", action="store_true", help="only the speed bar (issue #3)")
    ap.add_argument(
        "--check",
        action="store_true",
        help="only the short regression set against reference.json; exit 1 on a regression",
    )
    ap.add_argument(
        "--write-reference", action="store_true", help="with --check: rewrite reference.json"
    )
    args = ap.parse_args()
    folder = Path(args.fields)
    if args.check or args.write_reference:
        return check(folder, args.write_reference)
    if args.speed:
        print_speed_bar(sorted(folder.glob("*.geojson")))
        return 0
    anchors = {}
    anchor_file = folder.parent / "anchors.csv"
    if anchor_file.exists():
        for r in csv.DictReader(anchor_file.open()):
            anchors[r["field"]] = float(r["msa_final_units"]) * float(r["metres_per_unit"])
    paths = sorted(folder.glob("*.geojson"))
    if args.convex_only:
        paths = [p for p in paths if is_convex(list((job := load([p])).fields), job.nofly)]
    rows = [run_field(p) for p in paths]
    head = (
        f"{'field':34} {'ours':>5} {'base':>5} {'ratio':>6} {'nobr':>5} {'cov':>7} {'bcov':>7} "
        f"{'len km':>7} {'blen km':>7} {'cells':>5} {'t s':>6} {'bt s':>6} {'msa/AA':>7}"
    )
    print(head)
    for r in rows:
        o, b = r["min-turn"], r["boustrophedon"]
        aa = anchors.get(r["field"])
        r["msa_vs_anchor"] = o["msa_m"] / aa if aa else None
        print(
            f"{r['field']:34} {o['transects']:5d} {b['transects']:5d} {r['ratio']:6.3f} "
            f"{r['min-turn-no-bridge']['transects']:5d} "
            f"{o['coverage']:7.4f} {b['coverage']:7.4f} {o['length_m'] / 1000:7.2f} "
            f"{b['length_m'] / 1000:7.2f} {o['cells']:5d} {o['runtime_s']:6.2f} "
            f"{b['runtime_s']:6.2f} " + (f"{r['msa_vs_anchor']:7.3f}" if aa else f"{'':>7}")
        )

    def mean_ratio(prefixes: tuple[str, ...], key: str = "ratio") -> float:
        sel = [r[key] for r in rows if r["field"].startswith(prefixes)]
        return statistics.mean(sel) if sel else float("nan")

    msa = [r["msa_vs_anchor"] for r in rows if r.get("msa_vs_anchor")]
    print()
    print(f"transects ours/baseline, thesis+vm25 mean: {mean_ratio(('thesis', 'vm25')):.3f}")
    print(f"transects ours/baseline, ac300 mean:       {mean_ratio(('ac300',)):.3f}")
    print(f"transects ours/baseline, farm mean:        {mean_ratio(('farm',)):.3f}")
    nobr = {k: mean_ratio(k, "ratio_no_bridge") for k in (("thesis", "vm25"), ("ac300",))}
    print(
        "with --no-bridge (transects inside the field, 'nobr'): thesis+vm25 "
        f"{nobr[('thesis', 'vm25')]:.3f}, ac300 {nobr[('ac300',)]:.3f}"
    )
    print(f"worst ratio: {max(r['ratio'] for r in rows):.3f}")
    print(f"min coverage ours: {min(r['min-turn']['coverage'] for r in rows):.4f}")
    print(f"lane length over holes, max: {max(r['min-turn']['over_holes_m'] for r in rows)} m")
    if msa:
        print(f"MSA ours / Agarwal-Akella final, mean over {len(msa)}: {statistics.mean(msa):.3f}")
    print(f"max runtime ours: {max(r['min-turn']['runtime_s'] for r in rows):.2f} s")
    print_speed_bar(paths)

    # issue #3: the convex bench fields, the example (unless a copy of one) and synthetic ones
    extra: list[dict] = []
    seen = {hashlib.sha256(p.read_bytes()).digest() for p in paths}
    if EXAMPLE_CONVEX.exists() and hashlib.sha256(EXAMPLE_CONVEX.read_bytes()).digest() not in seen:
        extra.append(run_field(EXAMPLE_CONVEX))
        extra[-1]["field"] = "examples/" + EXAMPLE_CONVEX.stem
    for name, poly, d, r in synthetic_fields():
        props = {"lane_spacing_m": d, "turn_radius_m": r}
        extra.append(run_job(name, [poly], (), props))
        extra[-1]["synthetic"] = True
    for r in extra:
        r["msa_vs_anchor"] = None
    print_path_bound(rows + extra)
    if args.json:
        Path(args.json).write_text(json.dumps(rows + extra, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
