"""Planner benchmark: ours (min-turn) against the single-direction baseline on every bench field.

    .venv/bin/python tests/bench/bench_planner.py [FIELDS_DIR] [--json OUT.json]

Prints per field: transects (lanes as flown), path length, coverage, MSA, runtime, for both
strategies, the ratio ours / baseline, and for AC300 / VM25 fields our MSA against Agarwal &
Akella's published final decompositions (anchors.csv beside the fields).
"""

from __future__ import annotations

import argparse
import csv
import json
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from geo.read import load  # noqa: E402
from planner.plan import PlanOptions, plan_coverage  # noqa: E402

DEFAULT_FIELDS = ROOT.parent / "shared" / "bench" / "fields"


def run_field(path: Path) -> dict:
    """Both strategies on one field, from the field's south-west corner."""
    job = load([path])
    props = job.field_properties[0]
    minx, miny = job.fields[0].bounds[:2]
    start = (minx - 100.0, miny - 100.0, 0.0)
    row: dict = {"field": path.stem}
    for strategy in ("min-turn", "boustrophedon"):
        opts = PlanOptions(props["lane_spacing_m"], props["turn_radius_m"], strategy=strategy)
        t0 = time.perf_counter()
        cover, route = plan_coverage(job.fields, start, opts, nofly=job.nofly)
        m = route.metrics
        row[strategy] = {
            "transects": len(route.transects),
            "cells": len(cover.cells),
            "msa_m": round(cover.msa, 1),
            "length_m": round(route.total_length, 1),
            "coverage": round(m["coverage_fraction"], 5),
            "over_holes_m": round(m["lane_length_over_holes_m"], 3),
            "runtime_s": round(time.perf_counter() - t0, 3),
        }
    row["ratio"] = row["min-turn"]["transects"] / row["boustrophedon"]["transects"]
    return row


def main() -> int:
    """Run every field and print the table."""
    ap = argparse.ArgumentParser()
    ap.add_argument("fields", nargs="?", default=str(DEFAULT_FIELDS))
    ap.add_argument("--json", help="also write the rows to this file")
    args = ap.parse_args()
    folder = Path(args.fields)
    anchors = {}
    anchor_file = folder.parent / "anchors.csv"
    if anchor_file.exists():
        for r in csv.DictReader(anchor_file.open()):
            anchors[r["field"]] = float(r["msa_final_units"]) * float(r["metres_per_unit"])
    rows = [run_field(p) for p in sorted(folder.glob("*.geojson"))]
    head = (
        f"{'field':34} {'ours':>5} {'base':>5} {'ratio':>6} {'cov':>7} {'bcov':>7} "
        f"{'len km':>7} {'blen km':>7} {'cells':>5} {'t s':>6} {'bt s':>6} {'msa/AA':>7}"
    )
    print(head)
    for r in rows:
        o, b = r["min-turn"], r["boustrophedon"]
        aa = anchors.get(r["field"])
        r["msa_vs_anchor"] = o["msa_m"] / aa if aa else None
        print(
            f"{r['field']:34} {o['transects']:5d} {b['transects']:5d} {r['ratio']:6.3f} "
            f"{o['coverage']:7.4f} {b['coverage']:7.4f} {o['length_m'] / 1000:7.2f} "
            f"{b['length_m'] / 1000:7.2f} {o['cells']:5d} {o['runtime_s']:6.2f} "
            f"{b['runtime_s']:6.2f} " + (f"{r['msa_vs_anchor']:7.3f}" if aa else f"{'':>7}")
        )

    def mean_ratio(prefixes: tuple[str, ...]) -> float:
        sel = [r["ratio"] for r in rows if r["field"].startswith(prefixes)]
        return statistics.mean(sel) if sel else float("nan")

    msa = [r["msa_vs_anchor"] for r in rows if r.get("msa_vs_anchor")]
    print()
    print(f"transects ours/baseline, thesis+vm25 mean: {mean_ratio(('thesis', 'vm25')):.3f}")
    print(f"transects ours/baseline, ac300 mean:       {mean_ratio(('ac300',)):.3f}")
    print(f"transects ours/baseline, farm mean:        {mean_ratio(('farm',)):.3f}")
    print(f"worst ratio: {max(r['ratio'] for r in rows):.3f}")
    print(f"min coverage ours: {min(r['min-turn']['coverage'] for r in rows):.4f}")
    print(f"lane length over holes, max: {max(r['min-turn']['over_holes_m'] for r in rows)} m")
    if msa:
        print(f"MSA ours / Agarwal-Akella final, mean over {len(msa)}: {statistics.mean(msa):.3f}")
    print(f"max runtime ours: {max(r['min-turn']['runtime_s'] for r in rows):.2f} s")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
