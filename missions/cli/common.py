"""What the sub-commands share: argument types, help layout, progress bars."""

from __future__ import annotations

import argparse
import math
import re
import sys
import time
from collections.abc import Sequence

from geo.errors import InputError
from geo.validate import check_coordinate


def _latlon(text: str, what: str, heading: bool) -> tuple[float, float, float | None]:
    parts = text.split(",")
    if len(parts) not in ((2, 3) if heading else (2,)):
        form = "LAT,LON[,HEADING]" if heading else "LAT,LON"
        raise InputError(f"{what} '{text}': expected {form} in degrees")
    try:
        vals = [float(v) for v in parts]
    except ValueError:
        raise InputError(f"{what} '{text}': not numbers") from None
    check_coordinate(vals[1], vals[0], f"{what} '{text}'")
    return vals[0], vals[1], vals[2] if len(vals) == 3 else None


class _Bars:
    """Progress lines on stderr, one per row (a vehicle, or the planning job), redrawn in place.

    Silent when stderr is not a terminal or with --quiet; redraws at most every 0.1 s except
    when a step starts or completes (a quick step is still shown).
    """

    def __init__(self, rows: Sequence[str], enabled: bool) -> None:
        self.rows = {r: "waiting" for r in rows}
        self.stages = {r: "" for r in rows}
        self.enabled = enabled
        self.drawn = 0
        self.last = 0.0

    def __call__(self, row: str, stage: str, done: int, total: int) -> None:
        """Show `done` of `total` units of `stage` on `row` (total 0: unknown)."""
        if not self.enabled:
            return
        now = time.monotonic()
        if now - self.last < 0.1 and done != total and stage == self.stages.get(row):
            return
        self.last = now
        self.stages[row] = stage
        width = 30
        fill = int(width * done / total) if total else (width if stage == "done" else 0)
        count = f" {done}/{total}" if total else ""
        self.rows[row] = f"[{'#' * fill}{'.' * (width - fill)}] {stage}{count}"
        self._draw()

    def _draw(self) -> None:
        if self.drawn:
            sys.stderr.write(f"\x1b[{self.drawn}F")
        for r, line in self.rows.items():
            sys.stderr.write(f"\x1b[2K{r} {line}\n")
        sys.stderr.flush()
        self.drawn = len(self.rows)

    def clear(self) -> None:
        """Erase the lines drawn so far."""
        if self.enabled and self.drawn:
            sys.stderr.write(f"\x1b[{self.drawn}F\x1b[0J")
            sys.stderr.flush()
            self.drawn = 0


class _Help(argparse.ArgumentDefaultsHelpFormatter):
    """Shows a default only where the help text does not already say it."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if action.default in (None, False, []) or "default" in text or "(" in text:
            return text
        return super()._get_help_string(action) or text

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        if text.startswith("examples:"):  # one command per line, as typed
            return "".join(indent + line for line in text.splitlines(keepends=True))
        return super()._fill_text(text, width, indent)


def _examples(*lines: str) -> str:
    return "examples:\n" + "".join(f"  swathwing {ln}\n" for ln in lines)


def _number(text: str, *, strict: bool) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a number") from None
    if not (math.isfinite(v) and (v > 0 if strict else v >= 0)):
        raise argparse.ArgumentTypeError(
            f"must be a number {'>' if strict else '>='} 0, got {text}"
        )
    return v


def _wind(text: str) -> tuple[float, float]:
    """--wind SPEED/FROM_DEG of simulate: (m/s, degrees true it blows from)."""
    speed, sep, frm = text.partition("/")
    try:
        w = (float(speed), float(frm) if sep else 0.0)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}': expected SPEED/FROM_DEG, e.g. 5/270") from None
    if not (math.isfinite(w[0]) and 0.0 <= w[0] < 30.0 and math.isfinite(w[1])):
        raise argparse.ArgumentTypeError(f"'{text}': wind speed must be 0 to 30 m/s")
    if w[0] > 0.0 and not sep:
        raise argparse.ArgumentTypeError(f"'{text}': give the direction it blows from: SPEED/DEG")
    return w


def _px4_param(text: str) -> tuple[str, str]:
    """--px4-param NAME=VALUE of simulate: a PX4 parameter (name upper-cased) and its value."""
    name, sep, value = text.partition("=")
    name, value = name.strip().upper(), value.strip()
    if not sep or not re.fullmatch(r"[A-Z][A-Z0-9_]{0,15}", name):
        raise argparse.ArgumentTypeError(
            f"'{text}': expected NAME=VALUE with a PX4 parameter name (at most 16 characters: "
            "letters, digits, _), e.g. NPFG_PERIOD=5"
        )
    try:
        number = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}': the value must be a number") from None
    if not math.isfinite(number):
        raise argparse.ArgumentTypeError(f"'{text}': the value must be a finite number")
    return name, value


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100.0 * x:.2f} %"


def _num(x: float | None, fmt: str = ".0f") -> str:
    return "-" if x is None else format(x, fmt)


def _positive(text: str) -> float:
    """A number > 0 (argparse type)."""
    return _number(text, strict=True)


def _non_negative(text: str) -> float:
    """A number >= 0 (argparse type)."""
    return _number(text, strict=False)


def _count(text: str) -> int:
    """An integer >= 1 (argparse type)."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not an integer") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text}")
    return v
