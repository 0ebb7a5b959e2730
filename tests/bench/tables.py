"""The bench tables (issue 18): per field set the planner's figures, the team's, the latency.

    .venv/bin/python tests/bench/tables.py [FIELDS_DIR] [--ci] [--write] [--json OUT.json]

`make bench` runs it whole; `.ci/run` (`make test`) runs `--ci`, a subset of about a minute.
Three tables, each against the figures committed in tables.json beside this file (the last
`--write`), then the verdict:

- planner: per field set (thesis, farm, ac300, vm25; `--ci`: thesis and farm) the min-turn plan
  from 100 m south-west of the field: survey path / LB (median and worst; survey path = from the
  first imaging leg's start to the last one's end, turns, lead-ins and run-outs between them
  included; LB = field area / lane spacing), transects, coverage (lowest), planning time
  (median and slowest).
- team: N vehicles (4 at the bounding box's corners of the thesis and farm fields; 4 launched
  together 100 m south-west of bench_large.py's 1000 ha fields with 20 holes, seeds 7-9, `--ci`:
  7) against one vehicle from the first launch point: balance (longest / mean route), makespan /
  (single / N), time and time / single. Issue 18's bars: balance <= 1.10 on every case; on the
  large fields makespan <= 1.10 x single / N and time <= 3 x single (medians); farm-150 with 4
  vehicles in <= 3 s.
- latency: `swathwing plan FIELD -o DIR --quiet` wall time, interpreter start and every default
  output included, median of 10 (`--ci`: 5) runs, on the slowest thesis field.

Noise: a fixed CPU-bound job (bench_planner's probe) runs before each table and after the last;
its runs' spread (slowest / fastest - 1) is this run's timing noise, and its median against the
one of the run that committed a figure (kept with it: `probe_s`) says how fast the machine is
now. Exit status 1 on a regression beyond noise:
- quality figures are deterministic (the same inputs give the same plans): a field's survey
  path longer by more than QUALITY_TOL, more transects, coverage below 99.5 % or lower, a team
  case's balance or makespan / (single / N) worse by more than QUALITY_TOL;
- times: a set's or a case's time (and the latency) over the committed one by more than
  max(TIME_FLOOR, 3 x noise), after scaling by the machine's speed now against then.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_large import large_field  # noqa: E402
from bench_planner import _probe_work  # noqa: E402
from bench_team import corners  # noqa: E402

from geo.read import load  # noqa: E402
from planner.path import path_length  # noqa: E402
from planner.plan import PlanOptions, plan_coverage  # noqa: E402
from planner.route import Route  # noqa: E402
from planner.team import plan_team  # noqa: E402

DEFAULT_FIELDS = ROOT.parent / "shared" / "bench" / "fields"
BASELINE = Path(__file__).with_name("tables.json")
SETS = ("thesis", "farm", "ac300", "vm25")
CI_SETS = ("thesis", "farm")
# team cases: bench fields with 4 vehicles at the bounding box's corners, and the large fields
TEAM_FIELDS = (
    "farm-150ha-u-two-holes",
    "farm-60ha-convex",
    "thesis-comb-holes",
    "thesis-double-notch",
    "thesis-hexagon-two-holes",
    "thesis-rect-two-holes",
    "thesis-spiral",
    "thesis-two-notches-two-holes",
    "thesis-x-shape",
    "thesis-zigzag",
)
CI_TEAM_FIELDS = ("farm-150ha-u-two-holes", "thesis-hexagon-two-holes", "thesis-double-notch")
# bench_large.large_field(20, seed): about 1000 ha (1093 ha, seed 7) with 20 holes
LARGE = ("large-20-holes-seed-7", "large-20-holes-seed-8", "large-20-holes-seed-9")
TEAM_CASES, CI_TEAM_CASES = (*TEAM_FIELDS, *LARGE), (*CI_TEAM_FIELDS, LARGE[0])
LARGE_SPACING, LARGE_RADIUS = 25.0, 40.0
LATENCY_FIELD = "thesis-comb-holes"
LATENCY_RUNS, CI_LATENCY_RUNS = 10, 5
PROBE_RUNS = 5
QUALITY_TOL = 0.005
COVERAGE_MIN = 0.995
TIME_FLOOR = 0.30
# issue 18's bars, printed beside the figures
BAR_LATENCY_S = 1.0
BAR_BALANCE = 1.10
BAR_MAKESPAN = 1.10
BAR_TEAM_RATIO = 3.0
BAR_FARM_TEAM_S = 3.0


def survey_path(route: Route) -> float:
    """From the first imaging leg's start to the last one's end (the launch transit, the first
    lead-in, the last run-out and the way to the end pose left out)."""
    n = len(route.transects)
    if n == 0:
        return 0.0
    between = sum(path_length(p) for p in route.transitions[1:n])
    return route.imaging_length + between + (n - 1) * (route.lead_in + route.run_out)


def probe() -> dict:
    """The probe job's runs now: median seconds and spread (slowest / fastest - 1)."""
    runs = sorted(_probe_work() for _ in range(PROBE_RUNS))
    return {"median_s": statistics.median(runs), "spread": runs[-1] / runs[0] - 1.0}


def plan_field(path: Path) -> dict:
    """One field's min-turn plan (as bench_planner plans it): the figures of the table."""
    job = load([path])
    props = job.field_properties[0]
    opts = PlanOptions(props["lane_spacing_m"], props["turn_radius_m"])
    minx, miny = job.fields[0].bounds[:2]
    t0 = time.perf_counter()
    _, route = plan_coverage(
        list(job.fields), (minx - 100.0, miny - 100.0, 0.0), opts, nofly=job.nofly
    )
    dt = time.perf_counter() - t0
    area = sum(f.area for f in job.fields)
    return {
        "survey_m": round(survey_path(route), 1),
        "lb_m": round(area / opts.spacing, 1),
        "transects": len(route.transects),
        "coverage": round(route.metrics["coverage_fraction"], 5),
        "time_s": round(dt, 3),
    }


def team_case(name: str, folder: Path) -> dict:
    """A team case against one vehicle from its first launch point."""
    if name in LARGE:
        field, nofly = large_field(20, int(name.rsplit("-", 1)[1])), ()
        opts = PlanOptions(LARGE_SPACING, LARGE_RADIUS, min_lane_length=25.0)
        minx, miny = field.bounds[:2]
        starts = [(minx - 100.0, miny - 100.0, 0.0)] * 4
    else:
        job = load([folder / f"{name}.geojson"])
        field, nofly, props = job.fields[0], job.nofly, job.field_properties[0]
        opts = PlanOptions(props["lane_spacing_m"], props["turn_radius_m"])
        starts = corners(field.bounds)
    t0 = time.perf_counter()
    _, single = plan_coverage([field], starts[0], opts, nofly=nofly)
    t_single = time.perf_counter() - t0
    t0 = time.perf_counter()
    tp = plan_team(field, starts, opts, nofly=nofly)
    t_team = time.perf_counter() - t0
    n = len(starts)
    return {
        "vehicles": n,
        "balance": round(tp.balance, 4),
        "makespan_m": round(tp.makespan_m, 1),
        "single_m": round(single.total_length, 1),
        "makespan_ratio": round(tp.makespan_m / (single.total_length / n), 4),
        "single_s": round(t_single, 3),
        "time_s": round(t_team, 3),
        "routes": tp.metrics["routes_planned"],
    }


def latency(field: Path, runs: int) -> dict:
    """`swathwing plan` wall times (this tree's code: run as a module from the repository)."""
    times = []
    with tempfile.TemporaryDirectory() as tmp:
        # bytecode cached as a user's installation has it, kept out of the tree; the first
        # run writes it (and warms the file cache) and is not counted
        env = {k: x for k, x in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
        env["PYTHONPYCACHEPREFIX"] = str(Path(tmp) / "pycache")
        for k in range(runs + 1):
            out = Path(tmp) / "out"
            shutil.rmtree(out, ignore_errors=True)
            argv = [sys.executable, "-m", "missions.cli.main", "plan", str(field), "-o", str(out)]
            t0 = time.perf_counter()
            r = subprocess.run(
                [*argv, "--quiet"], cwd=ROOT, env=env, capture_output=True, text=True
            )
            dt = time.perf_counter() - t0
            if r.returncode != 0:
                raise SystemExit(f"bench tables: plan failed: {r.stderr.strip()}")
            if k:  # the first run warms the file cache (and writes bytecode)
                times.append(dt)
    times.sort()
    return {
        "median_s": round(statistics.median(times), 3),
        "min_s": round(times[0], 3),
        "max_s": round(times[-1], 3),
        "runs": runs,
    }


def _set_of(name: str) -> str:
    return name.split("-")[0]


def _median(xs: list[float]) -> float:
    return statistics.median(xs) if xs else math.nan


class _Verdict:
    """Regressions found against the committed figures; times judged at the end of the run,
    at the machine's speed and noise measured over the whole run."""

    def __init__(self, ref: dict) -> None:
        self.ref = ref
        self.lines: list[str] = []
        self.probes: list[dict] = []
        self.times: list[tuple[str, float, float]] = []

    @property
    def probe_s(self) -> float:
        """The probe's median over this run so far."""
        return statistics.median(p["median_s"] for p in self.probes)

    def speed(self, then: float | None) -> float:
        """The machine's speed now against a run whose probe took `then` (> 1: slower now)."""
        return self.probe_s / then if then else 1.0

    @property
    def noise(self) -> float:
        """This run's timing noise: the largest spread of the probe's runs."""
        return max(p["spread"] for p in self.probes)

    @property
    def time_tol(self) -> float:
        return max(TIME_FLOOR, 3.0 * self.noise)

    def quality(
        self, what: str, got: float, ref: float | None, higher_is_worse: bool = True
    ) -> None:
        if ref is None:
            return
        worse = got > ref * (1 + QUALITY_TOL) if higher_is_worse else got < ref - QUALITY_TOL / 10
        if worse:
            self.lines.append(f"{what}: {got:g} against {ref:g} committed")

    def time(self, what: str, got: float, ref: float | None, then: float | None) -> str:
        """Records a time to judge at the end (`then`: the probe of the run that committed
        `ref`); the ratio now / then at the machine's speed so far."""
        if not ref:
            return "     -"
        self.times.append((what, got, ref, then))
        return f"{got / (ref * self.speed(then)):6.2f}"

    def judge_times(self) -> None:
        for what, got, ref, then in self.times:
            ratio = got / (ref * self.speed(then))
            if ratio > 1.0 + self.time_tol:
                self.lines.append(
                    f"{what}: {got:.2f} s, {ratio:.2f}x the committed {ref:.2f} s at this "
                    f"machine's speed (tolerance {1 + self.time_tol:.2f}x)"
                )


def planner_table(folder: Path, sets: tuple[str, ...], v: _Verdict, out: dict) -> None:
    """The planner table: one row per field set."""
    ref = v.ref.get("fields", {})
    fields = out.setdefault("fields", {})
    for path in sorted(folder.glob("*.geojson")):
        if _set_of(path.stem) in sets:
            fields[path.stem] = plan_field(path)
    print(
        f"{'planner (min-turn)':18} {'fields':>6} {'path/LB':>8} {'worst':>6} {'transects':>9} "
        f"{'coverage':>8} {'t med s':>7} {'t max s':>7} {'t/ref':>6}"
    )
    for s in sets:
        rows = {k: r for k, r in fields.items() if _set_of(k) == s}
        if not rows:
            continue
        ratios = [r["survey_m"] / r["lb_m"] for r in rows.values()]
        times = [r["time_s"] for r in rows.values()]
        ref_times = [ref[k]["time_s"] for k in rows if k in ref]
        probes = {ref[k].get("probe_s") for k in rows if k in ref}
        t_ratio = v.time(
            f"planner {s}: total time",
            sum(times),
            sum(ref_times) if len(ref_times) == len(rows) and len(probes) == 1 else None,
            probes.pop() if len(probes) == 1 else None,
        )
        print(
            f"{s:18} {len(rows):6d} {_median(ratios):8.3f} {max(ratios):6.3f} "
            f"{sum(r['transects'] for r in rows.values()):9d} "
            f"{min(r['coverage'] for r in rows.values()):8.4f} {_median(times):7.2f} "
            f"{max(times):7.2f} {t_ratio}"
        )
        for k, r in rows.items():
            g = ref.get(k)
            if r["coverage"] < COVERAGE_MIN:
                v.lines.append(f"{k}: coverage {r['coverage']:.4f} < {COVERAGE_MIN}")
            if g is None:
                continue
            v.quality(f"{k}: survey path m", r["survey_m"], g["survey_m"])
            if r["transects"] > g["transects"]:
                v.lines.append(f"{k}: {r['transects']} transects > {g['transects']} committed")
            v.quality(f"{k}: coverage", r["coverage"], g["coverage"], higher_is_worse=False)


def team_table(folder: Path, names: tuple[str, ...], v: _Verdict, out: dict) -> None:
    """The team table: one row per case, then the medians."""
    ref = v.ref.get("team", {})
    team = out.setdefault("team", {})
    print(
        f"{'team':30} {'N':>2} {'balance':>7} {'mk/(1/N)':>8} {'t s':>6} {'t/1':>5} "
        f"{'routes':>6} {'t/ref':>6}"
    )
    for name in names:
        r = team[name] = team_case(name, folder)
        g = ref.get(name, {})
        t_ratio = v.time(f"team {name}: time", r["time_s"], g.get("time_s"), g.get("probe_s"))
        print(
            f"{name:30} {r['vehicles']:2d} {r['balance']:7.4f} {r['makespan_ratio']:8.4f} "
            f"{r['time_s']:6.1f} {r['time_s'] / r['single_s']:5.1f} {r['routes']:6d} {t_ratio}",
            flush=True,
        )
        v.quality(f"team {name}: balance", r["balance"], g.get("balance"))
        v.quality(
            f"team {name}: makespan / (single / N)", r["makespan_ratio"], g.get("makespan_ratio")
        )
    rows = [team[n] for n in names]
    bal = [r["balance"] for r in rows]
    print(f"{'every case, worst balance':30} {'':2} {max(bal):7.4f}")
    bars = [f"balance <= {BAR_BALANCE} on every case: {_pass(max(bal) <= BAR_BALANCE)}"]
    large = [team[n] for n in names if n in LARGE]
    if large:
        mk = _median([r["makespan_ratio"] for r in large])
        ratio = _median([r["time_s"] / r["single_s"] for r in large])
        print(
            f"{'large fields, median':30} {'':2} {_median([r['balance'] for r in large]):7.4f} "
            f"{mk:8.4f} {'':6} {ratio:5.1f}"
        )
        bars.append(f"large: makespan <= {BAR_MAKESPAN}x single/N (median) {_pass(mk <= 1.10)}")
        bars.append(f"large: time <= {BAR_TEAM_RATIO:g}x single (median) {_pass(ratio <= 3.0)}")
    farm = team.get("farm-150ha-u-two-holes")
    if farm:
        bars.append(
            f"farm-150 x4 <= {BAR_FARM_TEAM_S:g} s: {farm['time_s']:.1f} s "
            f"{_pass(farm['time_s'] <= BAR_FARM_TEAM_S)}"
        )
    print("bars: " + "; ".join(bars))


def _pass(ok: bool) -> str:
    return "PASS" if ok else "FAIL"


def latency_table(folder: Path, runs: int, v: _Verdict, out: dict) -> None:
    """The latency row."""
    r = out["latency"] = latency(folder / f"{LATENCY_FIELD}.geojson", runs)
    g = v.ref.get("latency", {})
    t_ratio = v.time("latency", r["median_s"], g.get("median_s"), g.get("probe_s"))
    print(
        f"latency: swathwing plan {LATENCY_FIELD} (default outputs): median {r['median_s']:.3f} s "
        f"of {runs} (min {r['min_s']:.3f}, max {r['max_s']:.3f}), t/ref {t_ratio.strip()}, "
        f"bar <= {BAR_LATENCY_S:g} s: {_pass(r['median_s'] <= BAR_LATENCY_S)}"
    )


def main() -> int:
    """Print the tables, compare them with tables.json; 1 on a regression."""
    ap = argparse.ArgumentParser()
    ap.add_argument("fields", nargs="?", default=str(DEFAULT_FIELDS))
    ap.add_argument("--ci", action="store_true", help="the subset run by make test")
    ap.add_argument("--write", action="store_true", help="commit this run's figures")
    ap.add_argument("--json", help="also write this run's figures here")
    args = ap.parse_args()
    folder = Path(args.fields)
    t0 = time.perf_counter()
    ref = json.loads(BASELINE.read_text()) if BASELINE.exists() else {}
    v = _Verdict(ref)
    v.probes.append(probe())
    out: dict = {}
    print(f"bench tables{' (--ci subset)' if args.ci else ''}: against {BASELINE.name}")
    planner_table(folder, CI_SETS if args.ci else SETS, v, out)
    print()
    v.probes.append(probe())
    team_table(folder, CI_TEAM_CASES if args.ci else TEAM_CASES, v, out)
    print()
    v.probes.append(probe())
    latency_table(folder, CI_LATENCY_RUNS if args.ci else LATENCY_RUNS, v, out)
    v.probes.append(probe())
    v.judge_times()
    noise = round(v.noise, 4)
    print(
        f"noise: probe job {v.probe_s:.3f} s (median of {len(v.probes)} x {PROBE_RUNS} runs), "
        f"spread up to {100 * noise:.1f} % -> time tolerance {100 * v.time_tol:.0f} %; "
        f"machine speed against the committed runs': "
        + ", ".join(f"{v.speed(t):.2f}x" for t in sorted({t for *_, t in v.times if t}))
    )
    # every figure keeps the probe of the run that made it: a --ci --write leaves the rest as
    # they were, timed at their own run's speed
    stamp = {"probe_s": round(v.probe_s, 4), "noise": noise}
    for section in ("fields", "team"):
        for entry in out.get(section, {}).values():
            entry.update(stamp)
    out["latency"].update(stamp)
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
    if args.write:
        merged = {k: ref.get(k, {}) | out.get(k, {}) for k in ("fields", "team")}
        merged["latency"] = out["latency"]
        BASELINE.write_text(json.dumps(merged, indent=1, sort_keys=True) + "\n")
        print(f"bench tables: figures written to {BASELINE.relative_to(ROOT)}")
    for line in v.lines:
        print(f"bench tables: regression: {line}")
    print(
        f"bench tables: {len(v.lines)} regressions ({time.perf_counter() - t0:.0f} s)"
        + ("" if ref else "; no committed figures yet (run with --write)")
    )
    return 1 if v.lines and not args.write else 0


if __name__ == "__main__":
    sys.exit(main())
