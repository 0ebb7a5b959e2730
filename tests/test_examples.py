"""The READMEs' commands, run as written: examples/README.md's walkthrough, in order.

Every line of a ```sh block is a command, run from a scratch directory that holds the
repository's examples/ (so what the walkthrough writes lands there). A line ending in `&` starts
a background process (the stand-in vehicles), stopped at the end. A line ending in
`# exits N` must exit with N and write nothing; every other command must exit 0. A ```text
block right after a ```sh block holds lines the block's last command must print.
"""

from __future__ import annotations

import re
import shlex
import signal
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
BLOCK = re.compile(r"```(sh|text)\n(.*?)```", re.S)
EXITS = re.compile(r"\s+#\s*exits (\d+)$")


def walkthrough(md: Path) -> list[tuple[str, list[str]]]:
    """(command line, lines it must print) for every command in the file's sh blocks."""
    steps: list[tuple[str, list[str]]] = []
    for kind, body in BLOCK.findall(md.read_text()):
        lines = [ln for ln in body.splitlines() if ln.strip()]
        if kind == "sh":
            steps += [(ln, []) for ln in lines]
        elif steps:
            steps[-1][1].extend(lines)
    return steps


def argv(line: str) -> list[str]:
    """The command line's words, with `.venv/bin/` pointing at the interpreter running pytest."""
    words = shlex.split(line, comments=True)
    if words and words[0].startswith(".venv/bin/"):
        words[0] = str(BIN / words[0].removeprefix(".venv/bin/"))
    return words


def test_walkthrough_has_every_step() -> None:
    commands = " ".join(line for line, _ in walkthrough(ROOT / "examples" / "README.md"))
    for sub in ("inspect", "plan", "preview", "export", "standin", "upload"):
        assert f"swathwing {sub} " in commands


def test_examples_walkthrough_runs_as_written(tmp_path: Path) -> None:
    (tmp_path / "examples").symlink_to(ROOT / "examples")
    background: list[subprocess.Popen] = []
    try:
        for line, expected in walkthrough(ROOT / "examples" / "README.md"):
            if line.rstrip().endswith("&"):
                background.append(
                    subprocess.Popen(
                        argv(line.rstrip()[:-1]),
                        cwd=tmp_path,
                        stdout=subprocess.PIPE,
                        stderr=subprocess.STDOUT,
                        text=True,
                    )
                )
                continue
            m = EXITS.search(line)
            status = int(m.group(1)) if m else 0
            before = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
            r = subprocess.run(
                argv(line), cwd=tmp_path, capture_output=True, text=True, timeout=120
            )
            assert r.returncode == status, f"{line}\n{r.stdout}\n{r.stderr}"
            if status:
                assert sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*")) == before
                assert r.stderr.count("\n") == 1, r.stderr
            for want in expected:
                assert want in r.stdout + r.stderr, f"{line}: no '{want}' in\n{r.stdout}{r.stderr}"
            if "upload" in argv(line)[1:2]:
                assert r.stdout.count("verified") == 3, r.stdout
    finally:
        for proc in background:
            proc.send_signal(signal.SIGTERM)
        outputs = [proc.communicate(timeout=30)[0] for proc in background]
    # the stand-in vehicles saw each mission arrive
    (standin,) = outputs
    for sysid in (1, 2, 3):
        assert f"sysid {sysid}: received mission" in standin, standin
    assert (tmp_path / "out-team" / "preview.html").is_file()
    assert (tmp_path / "out-farm" / "vehicle-1.kml").is_file()
