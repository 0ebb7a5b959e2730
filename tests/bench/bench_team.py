"""Team planning benchmark: the three bars of the team-planning issue, on the bench fields.

    .venv/bin/python tests/bench/bench_team.py [FIELDS_DIR] [--json OUT.json] [--only NAME]

(1) Thesis-like: 4 vehicles launched at the four corners of each thesis-* and farm-* field's
    bounding box (offset 100 m outward on both axes), re-optimised (`plan_team`) against the same
    initial split flown as it is (`reopt=False`): the longest mission's reduction and the range of
    mission lengths' reduction, averaged over the fields (bars: >= 28 % and >= 84 %). "even" is
    what perfect balance of the initial split's total work would give (1 - mean / longest): the
    initial split is area-balanced, the thesis's were drawn by hand. The range against the
    longest mission, before and after, is printed beside the thesis's own (its Tables 5.1-5.2).
(1b) Drawn split: the same vehicles and fields, starting from a split drawn without regard to
    the launch points, as the thesis's hand-drawn ones were: the area-balanced strips in sweep
    order, pinned to the vehicles in corner order (SW, SE, NE, NW; `pinned`, as a drawn cell's
    `vehicle` property does). Re-optimised (pinned) against flown as drawn; same two reductions.
(2) Balance: N = 2..5 vehicles all launched from the south-west bounding-box corner offset 100 m:
    longest / mean mission length (bar: <= 1.10 on every field and N).
(4) Several fields: groups of 2-3 bench fields laid side by side 500 m apart, N = 2..4 vehicles
    from the south-west corner (`plan_team_fields`): balance, the longest mission against the
    first allotment flown as it is, and the time.
(3) Speed: 4 vehicles (corners) on farm-150ha-u-two-holes, whole `plan_team` call (bar: <= 10 s).

Lengths are route.total_length of the single-vehicle planner's route per cell (transit from the
launch point included, no return leg).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from geo.read import load  # noqa: E402
from planner.plan import PlanOptions  # noqa: E402
from planner.team import initial_split, plan_team  # noqa: E402
from planner.team.fields import plan_team_fields  # noqa: E402

DEFAULT_FIELDS = ROOT.parent / "shared" / "bench" / "fields"
OFFSET = 100.0
SPEED_FIELD = "farm-150ha-u-two-holes"
# (range, longest) of the tour lengths of the thesis's five shapes, before and after its
# re-optimisation (Table 5.2 ranges, Table 5.1 longest tours)
THESIS_OLD = [(14.5, 30.7), (157.4, 187.6), (142.5, 184.6), (122.4, 184.1), (89.8, 162.9)]
THESIS_NEW = [(3.4, 26.0), (3.0, 115.4), (28.5, 125.9), (22.6, 132.7), (14.5, 117.1)]


def corners(bounds: tuple[float, float, float, float]) -> list[tuple[float, float, float]]:
    """The four bounding-box corners offset outward, SW, SE, NE, NW, heading east."""
    minx, miny, maxx, maxy = bounds
    return [
        (minx - OFFSET, miny - OFFSET, 0.0),
        (maxx + OFFSET, miny - OFFSET, 0.0),
        (maxx + OFFSET, maxy + OFFSET, 0.0),
        (minx - OFFSET, maxy + OFFSET, 0.0),
    ]


def lengths(tp) -> list[float]:
    """Mission lengths of a team plan, per vehicle."""
    return [r.total_length for r in tp.routes]


def thesis_like(path: Path, drawn: bool = False) -> dict:
    """Experiment (1) on one field; (1b) if `drawn`."""
    job = load([path])
    field, props = job.fields[0], job.field_properties[0]
    opts = PlanOptions(props["lane_spacing_m"], props["turn_radius_m"])
    starts = corners(field.bounds)
    kw: dict = {"nofly": job.nofly}
    if drawn:
        kw |= {"initial": initial_split(field, len(starts), opts.spacing), "pinned": True}
    t0 = time.perf_counter()
    base = plan_team(field, starts, opts, reopt=False, **kw)
    t_base = time.perf_counter() - t0
    t0 = time.perf_counter()
    opt = plan_team(field, starts, opts, **kw)
    t_opt = time.perf_counter() - t0
    lb, lo = lengths(base), lengths(opt)
    rb, ro = max(lb) - min(lb), max(lo) - min(lo)
    return {
        "field": path.stem,
        "base_makespan_m": max(lb),
        "opt_makespan_m": max(lo),
        "makespan_gain": 1.0 - max(lo) / max(lb),
        "base_range_m": rb,
        "opt_range_m": ro,
        "range_gain": 1.0 - ro / rb if rb > 0 else 0.0,
        "base_max_chi": base.max_chi,
        "opt_max_chi": opt.max_chi,
        "base_range_chi": base.range_chi,
        "opt_range_chi": opt.range_chi,
        "opt_balance": opt.balance,
        # perfect balance at the same total work would shorten the longest mission this much
        "even_gain": 1.0 - 1.0 / base.balance,
        "initial_matches_no_reopt": abs(opt.initial["makespan_m"] - max(lb)) < 1e-6,
        "base_s": t_base,
        "opt_s": t_opt,
        "routes_planned": opt.metrics.get("routes_planned"),
    }


def balance(path: Path, n: int) -> dict:
    """Experiment (2) on one field and team size."""
    job = load([path])
    field, props = job.fields[0], job.field_properties[0]
    opts = PlanOptions(props["lane_spacing_m"], props["turn_radius_m"])
    minx, miny = field.bounds[:2]
    starts = [(minx - OFFSET, miny - OFFSET, 0.0)] * n
    t0 = time.perf_counter()
    tp = plan_team(field, starts, opts, nofly=job.nofly)
    return {
        "field": path.stem,
        "n": n,
        "initial_balance": tp.initial["balance"],
        "balance": tp.balance,
        "makespan_m": tp.makespan_m,
        "initial_makespan_m": tp.initial["makespan_m"],
        "runtime_s": time.perf_counter() - t0,
    }


GROUPS = [
    ("farm-60ha-convex", "thesis-x-shape"),
    ("farm-150ha-u-two-holes", "farm-60ha-convex"),
    ("thesis-spiral", "thesis-zigzag", "thesis-double-notch"),
    ("thesis-comb-holes", "farm-60ha-convex", "thesis-rect-two-holes"),
]


def several_fields(fields_dir: Path) -> list[dict]:
    """Experiment (4): its table and summary; the rows."""
    from shapely import affinity

    print(f"{'fields':70} {'N':>2} {'mk0 m':>8} {'mk m':>8} {'gain':>6} {'bal':>6} {'t s':>5}")
    rows = []
    for group in GROUPS:
        polys, x = [], 0.0
        for name in group:
            job = load([fields_dir / f"{name}.geojson"])
            f = job.fields[0]
            polys.append(affinity.translate(f, x - f.bounds[0], -f.bounds[1]))
            x += f.bounds[2] - f.bounds[0] + 500.0
        props = load([fields_dir / f"{group[0]}.geojson"]).field_properties[0]
        opts = PlanOptions(props["lane_spacing_m"], props["turn_radius_m"])
        for n in range(2, 5):
            starts = [(-OFFSET, -OFFSET, 0.0)] * n
            t0 = time.perf_counter()
            tp = plan_team_fields(polys, starts, opts)
            t = time.perf_counter() - t0
            gain = 1.0 - tp.makespan_m / tp.initial["makespan_m"]
            rows.append(
                {
                    "fields": list(group),
                    "n": n,
                    "balance": tp.balance,
                    "gain": gain,
                    "makespan_m": tp.makespan_m,
                    "initial": tp.initial,
                    "runtime_s": t,
                }
            )
            print(
                f"{' + '.join(group):70} {n:2d} {tp.initial['makespan_m']:8.0f} "
                f"{tp.makespan_m:8.0f} {100 * gain:5.1f}% {tp.balance:6.3f} {t:5.1f}",
                flush=True,
            )
    worst = max(rows, key=lambda r: r["balance"])
    mean = statistics.mean(r["balance"] for r in rows)
    print(
        f"balance: mean {mean:.3f}, worst {worst['balance']:.3f} ({' + '.join(worst['fields'])}, "
        f"N={worst['n']}); max runtime {max(r['runtime_s'] for r in rows):.1f} s"
    )
    return rows


def corners_experiment(paths: list[Path], drawn: bool) -> list[dict]:
    """Experiment (1), or (1b) if `drawn`: its table and mean reductions; the rows."""
    print(
        f"{'field':30} {'mk0 m':>8} {'mk m':>8} {'gain':>6} {'even':>6} "
        f"{'rng0 m':>7} {'rng m':>7} {'gain':>6} {'maxχ0':>8} {'maxχ':>8} "
        f"{'rngχ0':>7} {'rngχ':>6} {'bal':>5} {'t s':>5}"
    )
    rows = []
    for p in paths:
        r = thesis_like(p, drawn)
        rows.append(r)
        print(
            f"{r['field']:30} {r['base_makespan_m']:8.0f} {r['opt_makespan_m']:8.0f} "
            f"{100 * r['makespan_gain']:5.1f}% {100 * r['even_gain']:5.1f}% "
            f"{r['base_range_m']:7.0f} {r['opt_range_m']:7.0f} "
            f"{100 * r['range_gain']:5.1f}% {r['base_max_chi']:8.0f} {r['opt_max_chi']:8.0f} "
            f"{r['base_range_chi']:7.0f} {r['opt_range_chi']:6.0f} {r['opt_balance']:5.3f} "
            f"{r['opt_s']:5.1f}",
            flush=True,
        )
    gain = statistics.mean(r["makespan_gain"] for r in rows)
    rgain = statistics.mean(r["range_gain"] for r in rows)
    even = statistics.mean(r["even_gain"] for r in rows)
    print(f"mean longest-mission reduction: {100 * gain:.1f} % (bar >= 28 %)")
    print(f"  (balancing the initial split's work perfectly would give {100 * even:.1f} %)")
    print(f"mean range reduction:           {100 * rgain:.1f} % (bar >= 84 %)")
    # the same ranges against the longest mission, beside the thesis's (Tables 5.1 and 5.2,
    # tour lengths, old -> new): its hand-drawn initial splits started far less even
    ends = statistics.mean(r["opt_range_m"] / r["opt_makespan_m"] for r in rows)
    starts = statistics.mean(r["base_range_m"] / r["base_makespan_m"] for r in rows)
    thesis_ends = statistics.mean(rng / mk for rng, mk in THESIS_NEW)
    thesis_starts = statistics.mean(rng / mk for rng, mk in THESIS_OLD)
    print(
        f"range / longest mission, mean:  {starts:.3f} -> {ends:.3f} "
        f"(the thesis's: {thesis_starts:.3f} -> {thesis_ends:.3f})"
    )
    print(f"initial split == reopt=False:   {all(r['initial_matches_no_reopt'] for r in rows)}")
    return rows


def main() -> int:
    """Run the experiments and print their tables and the bars."""
    ap = argparse.ArgumentParser()
    ap.add_argument("fields", nargs="?", default=str(DEFAULT_FIELDS))
    ap.add_argument("--json", help="also write the rows to this file")
    ap.add_argument("--only", default="", help="only fields whose name contains this")
    ap.add_argument("--skip", default="", help="experiments to skip, e.g. 2 or 1b2 (b: 1b)")
    args = ap.parse_args()
    paths = [
        p
        for p in sorted(Path(args.fields).glob("*.geojson"))
        if p.stem.startswith(("thesis", "farm")) and args.only in p.stem
    ]
    out: dict = {}
    if "1" not in args.skip:
        print("(1) thesis-like: 4 vehicles at the corners, reopt against reopt=False")
        rows = corners_experiment(paths, drawn=False)
        out["thesis_like"] = rows
        speed = [r for r in rows if r["field"] == SPEED_FIELD]
        if speed:
            t = speed[0]["opt_s"]
            print(f"(3) speed, 4 vehicles on {SPEED_FIELD}: {t:.1f} s (bar <= 10 s)")
            out["speed_s"] = t
    if "b" not in args.skip:
        print()
        print("(1b) drawn split: the strips pinned to the corners' vehicles in sweep order")
        out["drawn"] = corners_experiment(paths, drawn=True)
    if "2" not in args.skip:
        print()
        print("(2) balance (longest / mean), all vehicles from the SW corner")
        print(f"{'field':30} " + " ".join(f"{'N=' + str(n):>13}" for n in range(2, 6)))
        rows = []
        for p in paths:
            line = []
            for n in range(2, 6):
                r = balance(p, n)
                rows.append(r)
                mark = "" if r["balance"] <= 1.10 else "!"
                line.append(f"{r['initial_balance']:5.3f}>{r['balance']:5.3f}{mark:1}")
            print(f"{p.stem:30} " + " ".join(f"{x:>13}" for x in line), flush=True)
        worst = max(rows, key=lambda r: r["balance"])
        passed = sum(r["balance"] <= 1.10 for r in rows)
        mean = statistics.mean(r["balance"] for r in rows)
        print(
            f"balance <= 1.10: {passed} of {len(rows)}; worst {worst['balance']:.3f} "
            f"({worst['field']}, N={worst['n']}); mean {mean:.3f}"
        )
        print(f"max runtime: {max(r['runtime_s'] for r in rows):.1f} s")
        out["balance"] = rows
    if "4" not in args.skip:
        print()
        print("(4) several fields side by side, N = 2..4 from the south-west corner")
        out["several_fields"] = several_fields(Path(args.fields))
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
