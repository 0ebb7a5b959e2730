"""PX4 SITL instances for simulated flights: bounded, on loopback, each in a fresh directory.

One PX4 v1.16 SITL process per vehicle (the SIH fixed-wing, no external simulator), started
under ``timeout -s INT -k 10 SECONDS`` in a working directory of its own (parameters persist
there), with its home at the mission's launch point, a steady wind (PX4_SIH_WIND_N/E, the air's
velocity) and the camera trigger on; ended by its PID. Instance i has MAVLink system id i + 1.

Ports (PX4's ``px4-rc.mavlink``): the API link of instance i listens on 127.0.0.1:14580+i and
sends to 14540+i, but only for i <= 9: from instance 10 on, every instance sends to 14549. PX4
answers the address a ground station first writes from, so the harness writes from
127.0.0.1:14540+i before anyone listens (`fly.VehicleLink`): then ``udpin:127.0.0.1:14540+i``
is the link of instance i for every i.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import socket
import subprocess
import tempfile
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from missions.flight.errors import FlightError

READY = "Ready for takeoff!"
LOG_CLOSED = "closed logfile"
API_PORT = 14540  # where the harness listens for instance i: 14540 + i
PX4_API_PORT = 14580  # where instance i listens: 14580 + i
# every UDP port instance i binds (px4-rc.mavlink: GCS, API, payload, gimbal, SIH display),
# and ours
_PORT_BASES = (API_PORT, PX4_API_PORT, 18570, 14280, 13030, 19450)
AIRFRAME = {
    "PX4_SIM_MODEL": "sihsim_airplane",
    "PX4_SIMULATOR": "sihsim",
    "PX4_SYS_AUTOSTART": "10041",
}
PARAMS = {
    # the camera trigger (distance mode, MAVLink interface): without it no photo is taken
    "TRIG_MODE": "4",
    "TRIG_INTERFACE": "3",
    # no estimator replay topics (the SITL's own profile, 131, writes 0.5 GB per 1000 s of
    # flight). Not 1 (default topics only): a `param set` to a parameter's built-in default is
    # overridden by the startup script's `param set-default` that follows; 129 adds the small
    # vision/avoidance set. SDLOG_MODE stays the SITL's 1: from boot to the first disarm,
    # then one log per flight.
    "SDLOG_PROFILE": "129",
}


def repo_root() -> Path:
    """The repository this package sits in."""
    return Path(__file__).resolve().parents[2]


def find_px4(px4: str | os.PathLike[str] | None = None) -> Path:
    """The PX4 SITL build to use: `px4`, else $SWATHWING_PX4, else ../shared/px4-sitl beside
    the repository. FlightError if it has no bin/px4 and etc/init.d-posix/rcS."""
    given = px4 if px4 is not None else os.environ.get("SWATHWING_PX4")
    root = Path(given) if given else repo_root() / ".." / "shared" / "px4-sitl"
    root = root.resolve()
    where = "--px4" if px4 is not None else "$SWATHWING_PX4" if given else "the default"
    if (
        not (root / "bin" / "px4").is_file()
        or not (root / "etc" / "init.d-posix" / "rcS").is_file()
    ):
        raise FlightError(f"{root} ({where}): not a PX4 SITL build (no bin/px4 and etc/)")
    return root


def _bin_dir(root: Path, scratch: Path) -> Path:
    """A bin directory where every bin/px4-NAME is a link to px4, as the startup script needs.

    A copy of the build that flattened its symbolic links has small text files there instead
    (../shared/px4-sitl/README.md); then a directory of links is made in `scratch`.
    """
    bin_dir = root / "bin"
    names = [p.name for p in bin_dir.iterdir() if p.name.startswith("px4-")]
    if all((bin_dir / n).is_symlink() or n == "px4-alias.sh" for n in names):
        return bin_dir
    out = scratch / "bin"
    out.mkdir()
    # the real binary under its own name: PX4 finds its module links beside argv[0]
    (out / "px4").symlink_to(bin_dir / "px4")
    for n in names:
        if n == "px4-alias.sh":
            shutil.copy2(bin_dir / n, out / n)
        else:
            (out / n).symlink_to("px4")
    return out


def busy_ports(index: int) -> list[int]:
    """The loopback UDP ports instance `index` needs that something else holds."""
    busy = []
    for base in _PORT_BASES:
        port = base + index
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                busy.append(port)
    return busy


@dataclass
class Instance:
    """One running PX4: its instance number, system id, working directory and process."""

    index: int
    workdir: Path
    process: subprocess.Popen
    output: Path  # PX4's console output (stdout and stderr)
    started: float = field(default_factory=time.monotonic)

    @property
    def sysid(self) -> int:
        """MAVLink system id (PX4 SITL: instance + 1)."""
        return self.index + 1

    @property
    def api_port(self) -> int:
        """Our end of its API link (loopback)."""
        return API_PORT + self.index

    @property
    def px4_port(self) -> int:
        """Its end of the API link (loopback)."""
        return PX4_API_PORT + self.index

    @property
    def url(self) -> str:
        """pymavlink connection string of its API link."""
        return f"udpin:127.0.0.1:{self.api_port}"

    def console(self, offset: int = 0) -> str:
        """PX4's console output from byte `offset` on."""
        try:
            with open(self.output, "rb") as f:
                f.seek(offset)
                return f.read().decode("utf-8", "replace")
        except OSError:
            return ""

    def console_size(self) -> int:
        """Bytes of console output so far (an offset for `console`)."""
        try:
            return self.output.stat().st_size
        except OSError:
            return 0

    def logs(self) -> set[Path]:
        """The flight logs in its working directory (log/<date>/<time>.ulg)."""
        return set((self.workdir / "log").glob("*/*.ulg"))

    def alive(self) -> bool:
        """True while its process runs."""
        return self.process.poll() is None

    def stop(self, wait_s: float = 10.0) -> None:
        """End it by its PID: SIGINT (PX4 shuts down and closes its log), then SIGKILL."""
        p = self.process
        if p.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(p.pid, signal.SIGINT)  # `timeout` passes it on to PX4
            try:
                p.wait(wait_s)
            except subprocess.TimeoutExpired:
                # its own process group (start_new_session): timeout and PX4, nothing else
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(p.pid, signal.SIGKILL)
                p.wait(5.0)


class Sitl:
    """PX4 SITL instances `first`, `first + 1`, ... (one per home), as a context manager.

    ``with Sitl(homes, px4=..., wind_ne=(n, e), speed_factor=12, timeout_s=900) as sitl:`` starts
    them (all at once) and waits until each prints "Ready for takeoff!"; on leaving, every
    instance is ended by its PID and its working directory removed (copy logs out first).
    """

    def __init__(
        self,
        homes: Sequence[tuple[float, float, float]],
        *,
        px4: str | os.PathLike[str] | None = None,
        first: int = 0,
        wind_ne: tuple[float, float] = (0.0, 0.0),
        speed_factor: float = 12.0,
        timeout_s: float = 1800.0,
        params: Mapping[str, str | float | int] | None = None,
        ready_s: float = 60.0,
    ) -> None:
        if not homes:
            raise FlightError("no vehicle to simulate")
        if first < 0 or first + len(homes) > 100:
            raise FlightError(f"PX4 instances {first}..{first + len(homes) - 1}: not in 0..99")
        if not speed_factor > 0:
            raise FlightError(f"speed factor {speed_factor!r}: must be > 0")
        self.root = find_px4(px4)
        self.homes = list(homes)
        self.first = first
        self.wind_ne = wind_ne
        self.speed_factor = speed_factor
        self.timeout_s = timeout_s
        self.params = {**PARAMS, **{k: str(v) for k, v in (params or {}).items()}}
        self.ready_s = ready_s
        self.instances: list[Instance] = []
        self._scratch: Path | None = None

    def __enter__(self) -> Sitl:
        for k in range(len(self.homes)):
            busy = busy_ports(self.first + k)
            if busy:
                raise FlightError(
                    f"PX4 instance {self.first + k}: UDP port {busy[0]} on 127.0.0.1 is in use "
                    "(another PX4 or ground station?): choose other instance numbers"
                )
        self._scratch = Path(tempfile.mkdtemp(prefix="swathwing-px4-"))
        try:
            bin_dir = _bin_dir(self.root, self._scratch)
            for k, home in enumerate(self.homes):
                self.instances.append(self._start(bin_dir, self.first + k, home))
            self._wait_ready()
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        for inst in self.instances:
            inst.stop()
        for inst in self.instances:
            shutil.rmtree(inst.workdir, ignore_errors=True)
        if self._scratch is not None:
            shutil.rmtree(self._scratch, ignore_errors=True)
            self._scratch = None

    def _start(self, bin_dir: Path, index: int, home: tuple[float, float, float]) -> Instance:
        workdir = Path(tempfile.mkdtemp(prefix=f"swathwing-px4-{index}-"))
        env = {k: v for k, v in os.environ.items() if not k.startswith("PX4_")}
        env.update(AIRFRAME)
        env.update(
            PX4_SIM_SPEED_FACTOR=f"{self.speed_factor:g}",
            PX4_HOME_LAT=f"{home[0]:.8f}",
            PX4_HOME_LON=f"{home[1]:.8f}",
            PX4_HOME_ALT=f"{home[2]:.2f}",
            PX4_SIH_WIND_N=f"{self.wind_ne[0]:.3f}",
            PX4_SIH_WIND_E=f"{self.wind_ne[1]:.3f}",
        )
        env.update({f"PX4_PARAM_{k}": v for k, v in self.params.items()})
        output = workdir / "px4.out"
        cmd = [
            "timeout",
            "-s",
            "INT",
            "-k",
            "10",
            f"{max(1, round(self.timeout_s))}",
            str(bin_dir / "px4"),
            "-i",
            str(index),
            "-d",
            str(self.root / "etc"),
            "-w",
            str(workdir),
        ]
        with open(output, "wb") as out:
            proc = subprocess.Popen(
                cmd,
                cwd=workdir,
                env=env,
                stdin=subprocess.DEVNULL,
                stdout=out,
                stderr=subprocess.STDOUT,
                start_new_session=True,  # its own process group: ended as one, never by name
            )
        return Instance(index, workdir, proc, output)

    def _wait_ready(self) -> None:
        deadline = time.monotonic() + self.ready_s
        waiting = list(self.instances)
        while waiting:
            for inst in list(waiting):
                text = inst.console()
                if READY in text:
                    waiting.remove(inst)
                elif not inst.alive():
                    tail = " | ".join(text.strip().splitlines()[-3:])
                    raise FlightError(
                        f"PX4 instance {inst.index} exited ({inst.process.returncode}) before "
                        f"it was ready: {tail}"
                    )
            if waiting and time.monotonic() > deadline:
                raise FlightError(
                    f"PX4 instance {waiting[0].index} not ready after {self.ready_s:g} s "
                    f"(no {READY!r} in {waiting[0].output})"
                )
            time.sleep(0.1)
