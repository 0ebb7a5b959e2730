"""The `swathwing` command line: the parser of every sub-command, and the entry point."""

from __future__ import annotations

import argparse
import re
import sys
import traceback
from collections.abc import Sequence
from typing import Any, NoReturn

from geo.errors import InputError
from missions.cli.fly import _add_flown, _add_simulate, _add_standin, _add_upload
from missions.cli.plan import _add_export, _add_inspect, _add_plan, _add_preview
from missions.errors import MissionError
from planner.errors import PlanningError

# Everything a user can cause; the CLI reports these on one line with exit status 2.
USER_ERRORS = (InputError, PlanningError, MissionError)


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (usage stays in --help)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        # Values starting with '-' and a digit are values, not options: a southern latitude
        # (--launch -34.62,146.05,90) or a negative number. No option of ours looks like that.
        self._negative_number_matcher = re.compile(r"^-\.?\d")

    def error(self, message: str) -> NoReturn:
        """Print the error on one line and exit with status 2."""
        self.exit(2, f"swathwing: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every subcommand."""
    ap = _Parser(
        prog="swathwing",
        description="Minimum-turn survey missions for teams of fixed-wing UAVs.",
    )
    ap.add_argument("--debug", action="store_true", help="print tracebacks of internal errors")
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _add_inspect(sub)
    _add_plan(sub)
    _add_preview(sub)
    _add_upload(sub)
    _add_export(sub)
    _add_standin(sub)
    _add_simulate(sub)
    _add_flown(sub)
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the `swathwing` command; returns the exit status."""
    ap = build_parser()
    args = ap.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except USER_ERRORS as e:
        print(f"swathwing: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("swathwing: interrupted", file=sys.stderr)
        return 130
    except Exception as e:  # internal error: short message, traceback only on request
        if args.debug:
            traceback.print_exc()
        print(
            f"swathwing: internal error: {type(e).__name__}: {e} (rerun with --debug for details)",
            file=sys.stderr,
        )
        return 1


if __name__ == "__main__":
    sys.exit(main())
