import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

DATA = Path(__file__).resolve().parent / "data"
EXE = Path(sys.executable).with_name("swathwing")


def run(*args, cwd=None):
    return subprocess.run(
        [str(EXE), *map(str, args)], capture_output=True, text=True, timeout=120, cwd=cwd
    )


def test_inspect_json_reports_every_field():
    r = run("inspect", DATA / "farm-150ha-u-two-holes.geojson", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert set(out["frame"]) == {"lat0", "lon0"}
    (f,) = out["fields"]
    assert abs(f["area_m2"] - 1503850.0) < 1503850.0 * 1e-3
    assert f["holes"] == 2 and len(f["nofly"]) == 1 and len(f["launch"]) == 3
    assert {"name", "area_m2", "perimeter_m", "vertices", "holes", "nofly", "launch"} <= set(f)
    # planner figures at the field's own lane spacing (50 m)
    assert f["lane_spacing_m"] == 50.0 and f["cells"] >= 1
    assert f["sum_min_altitude_m"] <= f["min_altitude_m"] + 0.01
    assert f["lanes_estimate"] == -(-f["min_altitude_m"] // 50)


def test_inspect_text():
    r = run("inspect", DATA / "thesis-spiral.geojson")
    assert r.returncode == 0, r.stderr
    assert "84.50 ha" in r.stdout and "frame centre" in r.stdout


def test_bad_input_is_one_line_exit_2_and_writes_nothing(tmp_path):
    bad = tmp_path / "bad.geojson"
    bad.write_text(
        json.dumps(
            {"type": "Polygon", "coordinates": [[[7, 45], [7.01, 45.01], [7.01, 45], [7, 45.01]]]}
        )
    )
    before = set(os.listdir(tmp_path))
    r = run("inspect", bad, cwd=tmp_path)
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and "self-intersection" in r.stderr and str(bad) in r.stderr
    assert set(os.listdir(tmp_path)) == before


def test_plan_writes_every_file(tmp_path):
    out = tmp_path / "out"
    r = run("plan", DATA / "thesis-spiral.geojson", "-o", out, "--json")
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted(
        [
            "vehicle-1.plan",
            "vehicle-1.waypoints",
            "plan.geojson",
            "plan.kml",
            "summary.json",
        ]
    )
    assert info["coverage_fraction"] >= 0.995 and info["vehicles"][0]["transects"] > 0
    assert info == json.loads((out / "summary.json").read_text())


def test_plan_draws_the_preview_on_request_only(tmp_path):
    out = tmp_path / "out"
    r = run("plan", DATA / "thesis-spiral.geojson", "-o", out, "--preview", "--quiet")
    assert r.returncode == 0, r.stderr
    assert (out / "preview.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# What `plan` must not import (issue 18, latency): the uploaders, flight logs, the browser test
# driver and the PNG preview are loaded by the commands that use them.
HEAVY = ("matplotlib", "mavsdk", "pyulog", "selenium", "PIL", "grpc")


def test_plan_imports_nothing_it_does_not_use(tmp_path):
    code = (
        "import sys\n"
        "from missions.cli.main import main\n"
        f"assert main(['plan', {str(DATA / 'thesis-spiral.geojson')!r}, '-o', "
        f"{str(tmp_path / 'out')!r}, '--quiet']) == 0\n"
        f"print(sorted({{m.split('.')[0] for m in sys.modules}} & set({HEAVY!r})))\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().splitlines()[-1] == "[]"


def test_no_bridge_keeps_transects_inside_the_field(tmp_path):
    # The spiral's inner channel (outside the field) is narrow enough to fly across.
    flown = {}
    for extra in ([], ["--no-bridge"]):
        out = tmp_path / ("clipped" if extra else "bridged")
        r = run("plan", DATA / "thesis-spiral.geojson", "-o", out, "--json", "--quiet", *extra)
        assert r.returncode == 0, r.stderr
        flown[bool(extra)] = json.loads(r.stdout)
    bridged, clipped = flown[False], flown[True]
    assert clipped["bridge_m"] == 0.0 and bridged["bridge_m"] > 0.0
    assert bridged["vehicles"][0]["transects"] < clipped["vehicles"][0]["transects"]
    assert min(bridged["coverage_fraction"], clipped["coverage_fraction"]) >= 0.995
    assert bridged["hole_imaging_m"] == clipped["hole_imaging_m"] == 0.0


BAD_PLAN = {
    "negative spacing": (["--spacing", "-5"], "argument --spacing: must be a number > 0, got -5"),
    "zero turn radius": (["--turn-radius", "0"], "argument --turn-radius: must be a number > 0"),
    "bank too steep": (["--airspeed", "15", "--bank", "80"], "bank must be in (0, 60]"),
    "unknown camera": (["--camera", "nikon-z9"], "nikon-z9"),
    "gsd without camera": (["--gsd", "2"], "need --camera"),
    "bad launch": (["--launch", "95,7"], "latitude 95 is out of range"),
    "landing without heading": (["--landing", "-0.5,36.8"], "give LAT,LON,HEADING"),
    "two landings, one vehicle": (
        ["--landing", "-0.5,36.8,0", "--landing", "-0.5,36.81,0"],
        "2 landing points for 1 vehicle: give one for all of them or one per vehicle",
    ),
    "launch text": (["--launch", "north"], "expected LAT,LON[,HEADING]"),
    "too few items": (["--max-items", "5"], "max_items = 5 is too small"),
    "zero vehicles": (["--vehicles", "0"], "argument --vehicles: must be an integer >= 1"),
    "negative altitude step": (["--altitude-step", "-10"], "argument --altitude-step: must be"),
    "unknown option": (["--colour", "red"], "unrecognized arguments: --colour red"),
    "bad strategy": (["--strategy", "spiral"], "argument --strategy: invalid choice"),
    "low altitude": (["--altitude", "5"], "takeoff_altitude_m"),
    "overlap": (["--camera", "sony-rx1r-ii", "--side-overlap", "100"], "side overlap"),
}


def test_bad_plan_options_exit_2_and_write_nothing(tmp_path):
    for case, (args, message) in BAD_PLAN.items():
        out = tmp_path / case.replace(" ", "-")
        r = run("plan", DATA / "thesis-spiral.geojson", "-o", out, *args)
        assert r.returncode == 2, (case, r.stderr)
        assert message in r.stderr, (case, r.stderr)
        assert r.stderr.count("\n") == 1, (case, r.stderr)
        assert not out.exists(), case


def test_failed_plan_leaves_an_existing_output_dir_as_it_was(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    r = run("plan", DATA / "thesis-spiral.geojson", "-o", out, "--max-items", "5")
    assert r.returncode == 2
    assert sorted(p.name for p in out.iterdir()) == ["keep.txt"]


def test_export_round_trip_and_drawings(tmp_path):
    out = tmp_path / "out"
    assert run("plan", DATA / "thesis-spiral.geojson", "-o", out).returncode == 0
    plan = out / "vehicle-1.plan"
    wp = tmp_path / "m.waypoints"
    back = tmp_path / "m.plan"
    assert run("export", plan, "--to", "waypoints", "-o", wp).returncode == 0
    assert run("export", wp, "--to", "plan", "-o", back).returncode == 0
    items = json.loads(plan.read_text())["mission"]["items"]
    assert json.loads(back.read_text())["mission"]["items"] == items
    for fmt in ("kml", "geojson"):
        r = run("export", plan, "--to", fmt, "-o", tmp_path / f"m.{fmt}")
        assert r.returncode == 0, r.stderr
    gj = json.loads((tmp_path / "m.geojson").read_text())
    assert {f["properties"]["role"] for f in gj["features"]} == {"path", "imaging"}


def test_export_errors(tmp_path):
    bad = tmp_path / "m.txt"
    bad.write_text("x")
    r = run("export", bad, "--to", "kml")
    assert r.returncode == 2 and "unknown mission file type '.txt'" in r.stderr
    r = run("export", tmp_path / "none.plan", "--to", "kml")
    assert r.returncode == 2 and r.stderr.count("\n") == 1
    assert not list(tmp_path.glob("*.kml"))


def _plan_in_process(args, capsys, monkeypatch, tty):
    from missions.cli.main import main

    capsys.readouterr()
    monkeypatch.setattr(sys.stderr, "isatty", lambda: tty)
    status = main(["plan", *map(str, args)])
    return status, capsys.readouterr()


def test_missions_that_break_the_checks_are_not_written(tmp_path, capsys, monkeypatch):
    # a planner fault (as the GEOS union that lost a team cell: 54 % coverage) is refused on
    # one line, exit 1, nothing written, rather than flown
    import missions.job as run_module

    real = run_module.check_missions

    def short(*args, **kwargs):
        report = real(*args, **kwargs)
        return {**report, "coverage_fraction": 0.5363}

    monkeypatch.setattr(run_module, "check_missions", short)
    out = tmp_path / "out"
    status, got = _plan_in_process(
        [DATA / "thesis-spiral.geojson", "-o", out], capsys, monkeypatch, False
    )
    assert status == 1
    assert got.err.count("\n") == 1 and "coverage 0.5363 < 0.995" in got.err
    assert "nothing written" in got.err and not out.exists()


def test_a_nofly_zone_over_part_of_the_field(tmp_path):
    # ground under a no-fly zone is not imaged; what lane ends pulled back from it (run-out and
    # turn) leave is patched with lanes along the zone's edge, a turn radius off it (99.30 % of
    # the rest; 96.99 % without)
    field = [[7.0, 45.0], [7.01, 45.0], [7.01, 45.006], [7.0, 45.006], [7.0, 45.0]]
    zone = [[7.008, 44.999], [7.012, 44.999], [7.012, 45.002], [7.008, 45.002], [7.008, 44.999]]
    features = [
        {"properties": {"role": "field"}, "coords": field},
        {"properties": {"role": "nofly"}, "coords": zone},
    ]
    path = tmp_path / "f.geojson"
    path.write_text(
        json.dumps(
            {
                "type": "FeatureCollection",
                "features": [
                    {
                        "type": "Feature",
                        "properties": f["properties"],
                        "geometry": {"type": "Polygon", "coordinates": [f["coords"]]},
                    }
                    for f in features
                ],
            }
        )
    )
    r = run("plan", path, "-o", tmp_path / "out", "--spacing", "40", "--turn-radius", "30")
    assert r.returncode == 0, r.stderr
    info = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert 0.066 < info["nofly_field_fraction"] < 0.067  # 0.002 x 0.002 of 0.01 x 0.006 degrees
    assert info["coverage_fraction"] < 0.99 <= info["coverage_outside_nofly_fraction"]
    assert info["nofly_m"] == 0.0
    assert "no-fly zones cover 6.6" in r.stdout


def test_plan_progress_line_only_on_a_terminal_and_not_with_quiet(tmp_path, capsys, monkeypatch):
    field = DATA / "thesis-spiral.geojson"
    status, out = _plan_in_process([field, "-o", tmp_path / "a"], capsys, monkeypatch, True)
    assert status == 0, out.err
    assert "planning [" in out.err and "decomposition" in out.err and "tour" in out.err
    assert out.err.endswith("\x1b[0J")  # erased before the summary is printed
    assert "\x1b" not in out.out
    for args, tty in (([], False), (["--quiet"], True)):
        status, out = _plan_in_process(
            [field, "-o", tmp_path / "b", *args], capsys, monkeypatch, tty
        )
        assert status == 0 and out.err == "", out.err


def test_progress_shows_every_step_however_quick(capsys):
    from missions.cli.common import _Bars

    bars = _Bars(["planning"], True)
    bars("planning", "decomposition", 0, 6)
    bars(
        "planning", "tour", 0, 3
    )  # within 0.1 s of the last line: a new step is drawn all the same
    bars("planning", "missions", 0, 1)
    err = capsys.readouterr().err
    assert "decomposition 0/6" in err and "tour 0/3" in err and "missions 0/1" in err


def test_plan_prints_a_table_per_vehicle_and_team_figures(tmp_path):
    r = run("plan", DATA / "farm-60ha-convex.geojson", "-o", tmp_path, "--vehicles", "2")
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    head = next(
        i for i, ln in enumerate(lines) if ln.split()[:3] == ["vehicle", "transects", "turns"]
    )
    assert lines[head].split() == [
        "vehicle",
        "transects",
        "turns",
        "km",
        "min",
        "photos",
        "items",
        "files",
    ]
    rows = [ln.split() for ln in lines[head + 1 : head + 4]]
    assert [r[0] for r in rows] == ["1", "2", "total"]
    info = json.loads((tmp_path / "summary.json").read_text())
    for row, v in zip(rows, info["vehicles"], strict=False):
        assert int(row[1]) == v["transects"] and int(row[6]) == v["items"] and row[7] == v["plan"]
    assert int(rows[2][1]) == sum(v["transects"] for v in info["vehicles"])
    assert f"balance {info['balance']:.3f}" in r.stdout
    assert info["split"]["makespan_m"] <= info["initial"]["makespan_m"] + 1e-6
    assert info["bridge_m"] == 0.0  # a team cell's lanes never bridge a neighbour's cell
    # one launch point: both land there, on one orbit, and the operator is told
    assert info["vehicles"][0]["landing"] == info["vehicles"][1]["landing"]
    assert "vehicles 1, 2 land at one point" in r.stdout


def test_a_landing_point_per_vehicle(tmp_path):
    given = [(52.0955, 5.5925, 90.0), (52.0955, 5.6080, 270.0)]
    r = run(
        "plan",
        DATA / "farm-60ha-convex.geojson",
        "-o",
        tmp_path,
        "--vehicles",
        "2",
        *(a for lat, lon, hd in given for a in ("--landing", f"{lat},{lon},{hd}")),
    )
    assert r.returncode == 0, r.stderr
    assert "land at one point" not in r.stdout
    info = json.loads((tmp_path / "summary.json").read_text())
    for v, (lat, lon, _) in zip(info["vehicles"], given, strict=True):
        assert v["landing"] == {"lat": lat, "lon": lon}
        plan = json.loads((tmp_path / v["plan"]).read_text())
        land = [it for it in plan["mission"]["items"] if it["command"] == 21]
        assert len(land) == 1 and land[0]["params"][4:6] == pytest.approx([lat, lon], abs=1e-7)


def test_every_subcommand_help_has_examples_that_parse():
    import argparse
    import shlex

    from missions.cli.main import build_parser

    ap = build_parser()
    (subs,) = [a for a in ap._actions if isinstance(a, argparse._SubParsersAction)]
    for name, sub in subs.choices.items():
        lines = [ln.strip() for ln in sub.format_help().split("examples:\n")[1].splitlines()]
        examples = [ln for ln in lines if ln.startswith("swathwing ")]
        assert examples, name
        for ln in examples:
            args = ap.parse_args(shlex.split(ln)[1:])  # argparse exits on a bad example
            assert args.command == name


def test_drawn_team_cells_set_the_team_size(tmp_path):
    examples = DATA.parents[1] / "examples"
    field, cells = examples / "riverina-team.geojson", examples / "riverina-cells.geojson"
    out = tmp_path / "out"
    r = run("plan", field, cells, "-o", out, "--no-reopt", "--no-preview", "--json")
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    assert [v["id"] for v in info["vehicles"]] == [1, 2, 3]
    assert info["initial_split"].startswith("3 cells drawn in the field file")
    # --no-reopt flies the drawn split: the routes are the initial split's
    assert info["split"] == info["initial"]
    r = run("inspect", field, cells)
    assert r.returncode == 0, r.stderr
    assert "team cell 'west paddock': " in r.stdout and ", for vehicle 1" in r.stdout
    shown = json.loads(run("inspect", field, cells, "--json").stdout)["cells"]
    assert [c["vehicle"] for c in shown] == [1, 2, 3]
    assert abs(sum(c["area_ha"] for c in shown) - 617.3) < 0.5
    bad = tmp_path / "bad"
    r = run("plan", field, cells, "-o", bad, "--vehicles", "2")
    assert r.returncode == 2 and r.stderr.count("\n") == 1
    assert "draws 3 team cells for 2 vehicles" in r.stderr and not bad.exists()


def test_a_team_plan_writes_its_split_to_edit_and_plan_again(tmp_path):
    field = DATA / "farm-60ha-convex.geojson"
    first, again = tmp_path / "first", tmp_path / "again"
    r = run("plan", field, "-o", first, "--vehicles", "2", "--no-preview", "--json")
    assert r.returncode == 0, r.stderr
    a = json.loads(r.stdout)
    cells = json.loads((first / "cells.geojson").read_text())["features"]
    assert [(f["properties"]["role"], f["properties"]["vehicle"]) for f in cells] == [
        ("cell", 1),
        ("cell", 2),
    ]
    # given back as drawn cells and flown as drawn: the same missions
    r = run("plan", field, first / "cells.geojson", "-o", again, "--no-reopt", "--json")
    assert r.returncode == 0, r.stderr
    b = json.loads(r.stdout)
    assert b["initial_split"].startswith("2 cells drawn")
    for u, v in zip(a["vehicles"], b["vehicles"], strict=True):
        # cells.geojson's lon/lat move the lanes by up to 0.4 m, a turn by a few metres
        # (4 m of 9.8 km with the 10 m lead-in): within 0.1 %, item for item
        assert abs(u["path_length_m"] - v["path_length_m"]) < 1e-3 * u["path_length_m"]
        assert u["items"] == v["items"]
    # a single vehicle's plan has no team split to write
    r = run("plan", field, "-o", tmp_path / "one", "--no-preview")
    assert r.returncode == 0 and not (tmp_path / "one" / "cells.geojson").exists()


def test_simulate_px4_param_errors(tmp_path, capsys):
    from missions.cli.main import main

    for bad, says in (
        ("NPFG_PERIOD", "expected NAME=VALUE"),
        ("NPFG PERIOD=5", "expected NAME=VALUE"),
        ("NPFG_PERIOD=fast", "the value must be a number"),
        ("NPFG_PERIOD=nan", "finite"),
    ):
        capsys.readouterr()
        with pytest.raises(SystemExit) as exit_:
            main(["simulate", str(tmp_path), "--px4-param", bad])
        err = capsys.readouterr().err
        assert exit_.value.code == 2 and says in err and err.count("\n") == 1, err
        assert not list(tmp_path.iterdir())
