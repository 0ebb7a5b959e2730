import json
import os
import subprocess
import sys
from pathlib import Path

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
