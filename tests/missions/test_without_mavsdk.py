"""MAVSDK is an optional extra: without it `plan` works and its users say what to install.

Each run is a process of its own with `sys.modules["mavsdk"] = None` set before the CLI is
imported, so that any import of mavsdk fails there as if it were not installed.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "tests" / "data"
HIDDEN = (
    "import sys; sys.modules['mavsdk'] = None; "
    "from missions.cli.main import main; sys.exit(main(sys.argv[1:]))"
)
EXTRA = "pip install 'swathwing[mavsdk]'"


def without_mavsdk(*args: object) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", HIDDEN, *map(str, args)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )


def test_plan_and_upload_without_mavsdk(tmp_path: Path) -> None:
    out = tmp_path / "out"
    r = without_mavsdk("plan", DATA / "thesis-spiral.geojson", "-o", out, "--no-preview")
    assert r.returncode == 0, r.stderr
    assert (out / "vehicle-1.plan").is_file()
    r = without_mavsdk(
        "upload", out, "--connect", "udpin:127.0.0.1:14999", "--via", "mavsdk", "--timeout", "1"
    )
    assert r.returncode == 2
    assert r.stdout == ""
    assert r.stderr == (
        f"swathwing: error: the MAVSDK backend (--via mavsdk) needs MAVSDK, an optional extra: "
        f"{EXTRA}\n"
    )


def test_standin_without_mavsdk() -> None:
    r = without_mavsdk("standin", "--for", "1")
    assert r.returncode == 2
    assert r.stderr == (
        "swathwing: error: swathwing standin (MAVSDK's mission server) needs MAVSDK, an "
        f"optional extra: {EXTRA}\n"
    )


def test_planning_path_imports_no_mavsdk() -> None:
    # with MAVSDK installed: the CLI, planning and the pymavlink backend leave it unimported
    code = (
        "import sys, missions.cli.main, missions.job, missions.link.mavlink, missions.flight; "
        "print('mavsdk' in sys.modules)"
    )
    r = subprocess.run(
        [sys.executable, "-c", code],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    assert r.stdout.strip() == "False", r.stderr
