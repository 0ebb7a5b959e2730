"""MAVSDK's log: the one place in the package that installs its process-wide log hook."""

from __future__ import annotations

import threading
from collections.abc import Sequence

from mavsdk import LogLevel, log_subscribe

_log_lock = threading.Lock()  # taken by the hook, so never while calling into MAVSDK
_install_lock = threading.Lock()
_keeps: list[list[str]] = []
_hidden: set[str] = set()
_hooked = False


def _log_hook(level: LogLevel, message: str, file: str | None, line: int) -> bool:
    """MAVSDK's log callback (from any thread): True stops MAVSDK printing the line itself."""
    if level < LogLevel.WARN:
        return True
    with _log_lock:
        for keep in _keeps:
            keep.append(f"{level.name}: {message}")
            del keep[:-200]
        return bool(_keeps) or message.startswith(tuple(_hidden))


def quiet_mavsdk(keep: list[str] | None = None, *, hide: Sequence[str] = ()) -> None:
    """Stop MAVSDK's own printing of its debug and info lines, process-wide.

    MAVSDK has one log hook per process: this is the one place that installs it (once), and
    every call adds to what it does, undoing nothing an earlier call asked for, so callers do
    not override each other (the stand-ins, the MAVSDK upload backend, the tests).

    Warnings and errors are still printed by MAVSDK, but not those that start with one of the
    `hide` prefixes. With `keep`, none is printed: each is appended to `keep` instead (its last
    200 kept), e.g. for a test to show when it fails. Several lists may keep them, each gets
    every line; passing the same list again changes nothing.
    """
    global _hooked
    with _log_lock:
        if keep is not None and all(k is not keep for k in _keeps):
            _keeps.append(keep)
        _hidden.update(hide)
    with _install_lock:
        if not _hooked:
            log_subscribe(_log_hook)
            _hooked = True
