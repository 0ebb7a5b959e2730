"""Upload missions to MAVLink autopilots and prove they arrived: one vehicle or a team.

The MAVLink mission protocol (https://mavlink.io/en/services/mission.html) over pymavlink,
MAVLink 2, ``common`` dialect:

- upload: MISSION_COUNT -> the vehicle asks for each item (MISSION_REQUEST_INT, or the legacy
  MISSION_REQUEST) -> we answer with MISSION_ITEM_INT -> MISSION_ACK;
- readback: MISSION_REQUEST_LIST -> MISSION_COUNT -> MISSION_REQUEST_INT per item ->
  MISSION_ITEM_INT -> our MISSION_ACK; the items read back are compared with what was sent, on the
  wire values (params and z as float32, x/y as int32).

A vehicle is known by the sysid of its HEARTBEAT, never by the order of ports or links. A team is
served in parallel: one reader thread per link hands each vehicle's messages to that vehicle's
worker thread. `upload_team` is what the CLI calls; `download` reads one vehicle's mission.
"""

from __future__ import annotations

import contextlib
import queue
import socket
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Literal

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

from missions.errors import MissionError
from missions.item import MISSION_TYPE_FENCE, MISSION_TYPE_MISSION, MissionItem
from missions.link.contract import (
    GCS_COMPID,
    GCS_SYSID,
    INT_FRAME,
    KIND,
    Progress,
    Reporter,
    Ring,
    Timing,
    UploadError,
    UploadResult,
    WireItem,
    command_name,
    fence_items,
    from_wire,
    per_vehicle,
    to_wire,
)
from missions.link.extra import require_mavsdk
from missions.link.readback import compare

HEARTBEAT_PERIOD_S = 1.0
DEFAULT_SERIAL_BAUD = 57600  # SiK telemetry radios

_MISSION_MESSAGES = frozenset(
    {
        "MISSION_REQUEST",
        "MISSION_REQUEST_INT",
        "MISSION_ACK",
        "MISSION_COUNT",
        "MISSION_ITEM",
        "MISSION_ITEM_INT",
        "MISSION_CURRENT",
        "COMMAND_ACK",
        "STATUSTEXT",
    }
)


# ----------------------------------------------------------------------------- links


def _open(url: str) -> Any:
    kw: dict[str, Any] = dict(source_system=GCS_SYSID, source_component=GCS_COMPID)
    # A refused tcp: connection is reported at once, by us: pymavlink's retries sleep a second
    # each and print "Connection refused sleeping" to stdout.
    kw["retries"] = 0
    try:
        if ":" not in url or url.startswith("/dev/") or url.upper().startswith("COM"):
            # Serial: DEVICE or DEVICE,BAUD (MAVProxy's spelling; a colon would read as UDP).
            dev, _, baud = url.partition(",")
            conn = mavutil.mavlink_connection(dev, baud=int(baud or DEFAULT_SERIAL_BAUD), **kw)
        else:
            conn = mavutil.mavlink_connection(url, **kw)
    except (OSError, ValueError) as e:
        raise MissionError(f"cannot open link {url!r}: {e}") from e
    # MAVLink 2 on this connection only: mavutil would take it from the process's environment
    # (MAVLINK20), for every connection and every other user of pymavlink in the process.
    conn.mav = mavlink2.MAVLink(conn, srcSystem=GCS_SYSID, srcComponent=GCS_COMPID)
    conn.mav.robust_parsing = conn.robust_parsing
    return conn


_STREAMS = (mavutil.mavtcp, mavutil.mavtcpin)  # TCP out and in (and mavuds, a mavtcp)
_READ_SIZE = 65536
_CLOSED = object()
"""Put in every inbox of a link the vehicle closed, to wake the vehicle threads waiting there."""


class _Hangup(Exception):
    """The vehicle closed its end of a stream link (the message says which link and how)."""


class Link:
    """One MAVLink connection: our 1 Hz GCS heartbeat, and a reader thread that hands each
    vehicle's mission messages to that vehicle's inbox.

    A TCP link that the vehicle closes (or resets) is over: its reader stops, and `failure`
    says so, which fails the vehicles on it at once instead of at their timeouts.
    """

    heard = threading.Condition()
    """Notified whenever any link hears a new vehicle (to wait for a vehicle on several links)."""

    def __init__(self, url: str) -> None:
        self.url = url
        self._conn = _open(url)
        # mavutil connections are not thread-safe: a udpin link adds each new sender to the set
        # that write() iterates. Receiving and sending take turns (neither blocks under it).
        self._io_lock = threading.Lock()
        self._state = threading.Condition()
        self._vehicles: dict[int, int] = {}  # sysid -> compid of its autopilot
        self._autopilots: dict[int, int] = {}  # sysid -> MAV_AUTOPILOT of its heartbeat
        self._inboxes: dict[int, queue.SimpleQueue[Any]] = {}
        self._failure: str | None = None
        self._stream = isinstance(self._conn, _STREAMS)
        if isinstance(self._conn, mavutil.mavtcp):
            # mavtcp prints to stdout when a send finds the connection reset, and does nothing
            # else without autoreconnect: the reader reports the closed link instead.
            self._conn.handle_disconnect = lambda: None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"mavlink {url}", daemon=True)
        self._thread.start()

    def __enter__(self) -> Link:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Stop the reader and close the connection."""
        self._stop.set()
        if self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        with contextlib.suppress(OSError):
            self._conn.close()

    @property
    def address(self) -> tuple[str, int] | None:
        """The local address of a UDP or TCP link (e.g. the port `udpin:127.0.0.1:0` got)."""
        sock = getattr(self._conn, "port", None)
        try:
            return sock.getsockname() if isinstance(sock, socket.socket) else None
        except OSError:
            return None

    @property
    def failure(self) -> str | None:
        """Why the link is gone ("link tcp:HOST:PORT closed by the vehicle"); None while up."""
        return self._failure

    def autopilot(self, sysid: int) -> int | None:
        """The MAV_AUTOPILOT the heartbeat of `sysid` names (None: not heard)."""
        with self._state:
            return self._autopilots.get(sysid)

    @property
    def vehicles(self) -> dict[int, int]:
        """The vehicles heard so far: sysid -> compid of the autopilot."""
        with self._state:
            return dict(self._vehicles)

    def wait_vehicle(self, sysid: int, timeout_s: float) -> int | None:
        """Wait for the autopilot heartbeat of `sysid`; its compid, or None after `timeout_s`."""
        deadline = time.monotonic() + timeout_s
        with self._state:
            while sysid not in self._vehicles:
                left = deadline - time.monotonic()
                if left <= 0 or self._stop.is_set() or self._failure is not None:
                    return None
                self._state.wait(min(left, 0.1))
            return self._vehicles[sysid]

    def inbox(self, sysid: int) -> queue.SimpleQueue[Any]:
        """The queue that receives the mission messages of `sysid` from now on."""
        with self._state:
            return self._inboxes.setdefault(sysid, queue.SimpleQueue())

    def send(self, msg: Any) -> None:
        """Send one message (thread-safe: vehicles on a shared link send from their threads)."""
        if self._failure is not None:
            return  # closed by the vehicle: nobody to send to
        # Otherwise a dead link shows up as timeouts, reported by the transfer.
        with self._io_lock, contextlib.suppress(OSError):
            self._conn.mav.send(msg)

    def _heartbeat(self) -> None:
        self.send(
            mavlink2.MAVLink_heartbeat_message(
                mavlink2.MAV_TYPE_GCS,
                mavlink2.MAV_AUTOPILOT_INVALID,
                0,
                0,
                mavlink2.MAV_STATE_ACTIVE,
                3,
            )
        )

    def _run(self) -> None:
        # Wait for data (not holding the lock), read what came and decode it: one select and one
        # read per datagram. mavutil's recv_msg, called until it returns None, costs a second
        # (empty) read per datagram and keeps per-message statistics nobody here uses.
        conn = self._conn
        next_hb = 0.0
        while not self._stop.is_set():
            now = time.monotonic()
            if now >= next_hb:
                self._heartbeat()
                next_hb = now + HEARTBEAT_PERIOD_S
            try:
                if not conn.select(min(0.05, next_hb - now)):
                    continue
                with self._io_lock:
                    data = self._recv()
                msgs = self._decode(data) if data else ()
            except _Hangup as e:
                self._hang_up(str(e))
                return
            except (OSError, ValueError):
                if self._stop.is_set():
                    return
                time.sleep(0.05)  # serial unplugged, socket error: keep beating, report timeouts
                continue
            for msg in msgs:
                self._dispatch(msg)

    def _recv(self) -> bytes:
        """What the link has for us; raises _Hangup once the vehicle closed a TCP link.

        A TCP stream is read here and not by pymavlink, which, when the vehicle closes its end,
        prints "EOF on TCP socket" and returns b"" every time again (the socket stays readable:
        a busy loop, writing to stdout).
        """
        sock = getattr(self._conn, "port", None) if self._stream else None
        if not isinstance(sock, socket.socket):
            return self._conn.recv()  # a datagram, a serial line, or tcpin taking its vehicle
        try:
            data = sock.recv(_READ_SIZE)
        except BlockingIOError:
            return b""
        except ConnectionError as e:
            raise _Hangup(f"link {self.url} closed by the vehicle ({e.strerror})") from e
        if not data:
            raise _Hangup(f"link {self.url} closed by the vehicle")
        return data

    def _hang_up(self, failure: str) -> None:
        """The vehicle closed the link: wake everyone waiting on it, with `failure` to report."""
        with self._state:
            self._failure = failure
            boxes = list(self._inboxes.values())
            self._state.notify_all()
        for box in boxes:
            box.put(_CLOSED)
        with Link.heard:
            Link.heard.notify_all()

    def _decode(self, data: bytes) -> list[Any]:
        """The messages completed by these bytes (a partial one stays buffered for the next)."""
        mav = self._conn.mav
        out = []
        msg = mav.parse_char(data)
        # A datagram usually holds one whole message: ask for more only if bytes are left.
        while msg is not None:
            out.append(msg)
            msg = mav.parse_char(b"") if mav.buf_len() else None
        return out

    def _dispatch(self, msg: Any) -> None:
        kind = msg.get_type()
        src = msg.get_srcSystem()
        if kind == "HEARTBEAT":
            # Only autopilots count as vehicles: not GCSs, not cameras or gimbals
            # (MAV_AUTOPILOT_INVALID); not our own echo.
            if (
                msg.type != mavlink2.MAV_TYPE_GCS
                and msg.autopilot != mavlink2.MAV_AUTOPILOT_INVALID
                and src != GCS_SYSID
            ):
                with self._state:
                    new = src not in self._vehicles
                    if new:
                        self._vehicles[src] = msg.get_srcComponent()
                        self._autopilots[src] = msg.autopilot
                        self._state.notify_all()
                if new:
                    with Link.heard:
                        Link.heard.notify_all()
            return
        if kind not in _MISSION_MESSAGES:
            return
        target = getattr(msg, "target_system", 0)
        tcomp = getattr(msg, "target_component", 0)
        if target not in (0, GCS_SYSID) or tcomp not in (0, GCS_COMPID):
            return  # addressed to another ground station
        box = self._inboxes.get(src)
        if box is not None:
            box.put(msg)


# ----------------------------------------------------------------------------- protocol


def _result_name(result: int) -> str:
    entry = mavlink2.enums["MAV_MISSION_RESULT"].get(result)
    return f"{entry.name} ({entry.description.rstrip('.')})" if entry else f"result {result}"


class _Vehicle:
    """The mission protocol with one vehicle (its sysid and autopilot compid) on one link."""

    def __init__(self, link: Link, sysid: int, compid: int, timing: Timing) -> None:
        self.link = link
        self.sysid = sysid
        self.compid = compid
        self.timing = timing
        self._inbox = link.inbox(sysid)
        self.status: str | None = None  # the vehicle's last STATUSTEXT, for error messages
        self.px4 = link.autopilot(sysid) == mavlink2.MAV_AUTOPILOT_PX4

    def _send(self, factory: type, *args: Any) -> None:
        self.link.send(factory(self.sysid, self.compid, *args))

    def _next(self, kinds: frozenset[str], timeout_s: float) -> Any | None:
        deadline = time.monotonic() + timeout_s
        while True:
            if (failure := self.link.failure) is not None:
                raise UploadError(failure)
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            try:
                msg = self._inbox.get(timeout=left)
            except queue.Empty:
                return None
            if msg is _CLOSED:
                continue  # the link's failure is raised above
            kind = msg.get_type()
            if kind == "STATUSTEXT":
                self.status = msg.text
                continue
            if kind in kinds and msg.get_srcComponent() == self.compid:
                return msg

    def _drain(self) -> None:
        # Leftovers of an earlier exchange (duplicates, late answers) must not be read as answers.
        while True:
            try:
                msg = self._inbox.get_nowait()
            except queue.Empty:
                return
            if msg is not _CLOSED and msg.get_type() == "STATUSTEXT":
                self.status = msg.text

    def _timeout(self, what: str) -> UploadError:
        said = f" (vehicle said: {self.status!r})" if self.status else ""
        return UploadError(
            f"timeout: {what}: no answer from the vehicle for {self.timing.give_up_s:g} s{said}"
        )

    def _ask(
        self,
        send: Callable[[], None],
        answer: Callable[[Any], Any | None],
        kinds: frozenset[str],
        what: str,
    ) -> Any:
        """Send, and resend every item_s, until `answer(msg)` returns a value; give up after
        give_up_s without one. `answer` may raise (a NACK)."""
        t = self.timing
        give_up = time.monotonic() + t.give_up_s
        while True:
            send()
            resend = min(time.monotonic() + t.item_s, give_up)
            while (left := resend - time.monotonic()) > 0:
                msg = self._next(kinds, left)
                if msg is not None and (value := answer(msg)) is not None:
                    return value
            if time.monotonic() >= give_up:
                raise self._timeout(what)

    def _nack(self, msg: Any, mtype: int, what: str) -> None:
        if msg.type != mavlink2.MAV_MISSION_ACCEPTED:
            raise UploadError(f"vehicle refused {what}: {_result_name(msg.type)}")

    def clear(self, mtype: int) -> None:
        """MISSION_CLEAR_ALL, confirmed by the vehicle's MISSION_ACK."""
        what = f"to clear its {KIND[mtype]}"

        def answer(msg: Any) -> bool | None:
            if msg.mission_type != mtype:
                return None
            self._nack(msg, mtype, what)
            return True

        self._drain()
        self._ask(
            lambda: self._send(mavlink2.MAVLink_mission_clear_all_message, mtype),
            answer,
            frozenset({"MISSION_ACK"}),
            f"MISSION_CLEAR_ALL ({KIND[mtype]})",
        )

    def upload(self, wire: Sequence[WireItem], report: Callable[[int], None]) -> bool:
        """Send the items; True if the vehicle's final ACK came, False if it was lost after the
        vehicle had asked for every item (the readback decides then)."""
        t = self.timing
        n = len(wire)
        mtype = wire[0].mission_type
        kind = KIND[mtype]
        kinds = frozenset({"MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"})
        self._drain()

        def count() -> None:
            self._send(mavlink2.MAVLink_mission_count_message, n, mtype)

        count()
        start = heard = time.monotonic()
        last_count = start
        sends = [0] * n
        highest = -1  # the highest seq the vehicle asked for
        last = -1  # the last item we sent
        while True:
            now = time.monotonic()
            if highest == n - 1:
                # Waiting for the final ACK: repeat the last item (PX4 acks it again).
                wait = t.item_s
                if now - heard > (t.retries + 1) * t.item_s:
                    return False
            elif highest < 0:
                wait = t.first_s - (now - last_count)
                if wait <= 0:
                    if now - start >= t.give_up_s:
                        raise self._timeout(f"MISSION_COUNT ({n} {kind} items)")
                    count()
                    last_count = now
                    continue
            else:
                if now - heard >= t.give_up_s:
                    raise self._timeout(f"{kind} upload stopped at item {highest + 1} of {n}")
                if now - max(heard, last_count) >= 2 * t.first_s:
                    count()  # the vehicle has likely dropped the transfer: start it again
                    last_count = now
                wait = t.item_s
            msg = self._next(kinds, wait)
            if msg is None:
                if highest == n - 1:
                    self._send_item(wire[n - 1])
                continue
            if msg.mission_type != mtype:
                continue
            if msg.get_type() == "MISSION_ACK":
                if msg.type == mavlink2.MAV_MISSION_ACCEPTED:
                    if highest == n - 1:
                        return True
                    continue  # a late ACK of an earlier exchange (a clear, a duplicate)
                where = (
                    f"at item {last} ({command_name(wire[last].command)})"
                    if last >= 0
                    else f"at MISSION_COUNT ({n} items)"
                )
                raise UploadError(f"vehicle rejected the {kind}: {_result_name(msg.type)} {where}")
            seq = msg.seq
            if not 0 <= seq < n:
                raise UploadError(f"vehicle asked for {kind} item {seq} of a {n}-item upload")
            heard = time.monotonic()
            sends[seq] += 1
            if sends[seq] > 10 * (t.retries + 1):
                raise UploadError(f"vehicle keeps asking for {kind} item {seq}; giving up")
            self._send_item(wire[seq])
            last = seq
            if seq > highest:
                highest = seq
                report(seq + 1)

    def _send_item(self, w: WireItem) -> None:
        self._send(
            mavlink2.MAVLink_mission_item_int_message,
            w.seq,
            w.frame,
            w.command,
            w.current,
            w.autocontinue,
            w.param1,
            w.param2,
            w.param3,
            w.param4,
            w.x,
            w.y,
            w.z,
            w.mission_type,
        )

    def download(self, mtype: int, report: Callable[[int], None]) -> list[WireItem]:
        """Read the vehicle's mission (or fence) item by item."""
        for _ in range(self.timing.retries):
            got = self._download_once(mtype, report)
            if got is not None:
                return got
        # The last try may not restart: it gives up after give_up_s of silence.
        got = self._download_once(mtype, report, last=True)
        assert got is not None
        return got

    def _download_once(
        self, mtype: int, report: Callable[[int], None], last: bool = False
    ) -> list[WireItem] | None:
        """One readback transfer; None if the vehicle fell silent for 2 * first_s mid-transfer
        (it has likely dropped the transfer, as MAVSDK's server does after 5 retries of one item)
        or ended it with a NACK (as PX4 does on a request out of order): the caller starts a new
        one."""
        t = self.timing
        kind = KIND[mtype]
        self._drain()

        def answer(msg: Any) -> Any | None:
            if msg.mission_type != mtype:
                return None
            if msg.get_type() == "MISSION_ACK":
                if msg.type == mavlink2.MAV_MISSION_ACCEPTED:
                    return None  # a late ACK of our own upload
                raise UploadError(f"vehicle refused the {kind} readback: {_result_name(msg.type)}")
            return msg

        try:
            count = self._ask(
                lambda: self._send(mavlink2.MAVLink_mission_request_list_message, mtype),
                answer,
                frozenset({"MISSION_COUNT", "MISSION_ACK"}),
                f"MISSION_REQUEST_LIST ({kind})",
            ).count
        except UploadError:
            # a NACK may be a late answer to a request of an aborted transfer: try again
            if last or self.link.failure is not None:
                raise
            return None
        item_kinds = frozenset({"MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_ACK"})
        out: list[WireItem] = []

        def request(seq: int) -> None:
            self._send(mavlink2.MAVLink_mission_request_int_message, seq, mtype)

        heard = time.monotonic()
        rewind: int | None = None  # where an old item that came in late says the vehicle is
        if count:
            request(0)
        while len(out) < count:
            seq = len(out)
            msg = self._next(item_kinds, t.item_s)
            if msg is None:
                silent = time.monotonic() - heard
                if silent >= t.give_up_s:
                    raise self._timeout(f"{kind} readback stopped at item {seq} of {count}")
                if silent >= 2 * t.first_s and not last:
                    return None
                # A late duplicate of an old request moves MAVSDK's server back to that item,
                # and it then serves only the one after it: an old item that came in late says
                # so, and the vehicle is walked forward again from there. PX4 takes only the
                # item it expects or the one before, and aborts on any other.
                walk = rewind is not None and rewind < seq and not self.px4
                start = rewind if walk and rewind is not None else seq
                for j in range(start, seq + 1):
                    request(j)
                rewind = None
                continue
            if msg.mission_type != mtype:
                continue
            if msg.get_type() == "MISSION_ACK":
                if msg.type != mavlink2.MAV_MISSION_ACCEPTED:
                    # PX4 ends a readback with a NACK when a request comes out of order (a
                    # duplicated or reordered datagram): the transfer is over, start another
                    if not last:
                        return None
                    raise UploadError(
                        f"vehicle refused the {kind} readback: {_result_name(msg.type)} "
                        f"at item {seq}"
                    )
                continue  # a late ACK of our own upload
            heard = time.monotonic()
            if msg.seq == seq:
                out.append(_wire_of(msg, mtype))
                report(seq + 1)
                if seq + 1 < count:
                    request(seq + 1)
            elif msg.seq < seq:
                rewind = msg.seq + 1
        self._send(mavlink2.MAVLink_mission_ack_message, mavlink2.MAV_MISSION_ACCEPTED, mtype)
        return out

    def set_current(self, seq: int = 0) -> None:
        """Make `seq` the current item: MISSION_SET_CURRENT (confirmed by MISSION_CURRENT),
        alternating with MAV_CMD_DO_SET_MISSION_CURRENT for vehicles that only take the command."""
        sent = [0]

        def send() -> None:
            if sent[0] % 2 == 0:
                self._send(mavlink2.MAVLink_mission_set_current_message, seq)
            else:
                self._send(
                    mavlink2.MAVLink_command_long_message,
                    mavlink2.MAV_CMD_DO_SET_MISSION_CURRENT,
                    sent[0] // 2,  # confirmation: counts the resends of the command
                    float(seq),
                    0.0,
                    0.0,
                    0.0,
                    0.0,
                    0.0,
                    0.0,
                )
            sent[0] += 1

        def answer(msg: Any) -> bool | None:
            if msg.get_type() == "MISSION_CURRENT":
                return True if msg.seq == seq else None
            if msg.command != mavlink2.MAV_CMD_DO_SET_MISSION_CURRENT:
                return None
            if msg.result == mavlink2.MAV_RESULT_ACCEPTED:
                return True
            return None  # unsupported or denied: MISSION_SET_CURRENT may still answer

        self._drain()
        self._ask(
            send,
            answer,
            frozenset({"MISSION_CURRENT", "COMMAND_ACK"}),
            f"setting the current item to {seq}",
        )


def _wire_of(msg: Any, mtype: int) -> WireItem:
    x, y = msg.x, msg.y
    if msg.get_type() == "MISSION_ITEM":
        # A vehicle without MISSION_ITEM_INT: float lat/lon, scaled here to compare as degE7.
        scale = 1e7 if msg.frame in INT_FRAME else 1.0
        x, y = round(x * scale), round(y * scale)
    return WireItem(
        seq=msg.seq,
        frame=msg.frame,
        command=msg.command,
        current=msg.current,
        autocontinue=msg.autocontinue,
        param1=msg.param1,
        param2=msg.param2,
        param3=msg.param3,
        param4=msg.param4,
        x=x,
        y=y,
        z=msg.z,
        mission_type=mtype,
    )


# ----------------------------------------------------------------------------- team


def _normalise_fences(
    plans: Mapping[int, Sequence[MissionItem]],
    fence: Mapping[int, Sequence[Ring]] | Sequence[Ring] | None,
) -> dict[int, list[MissionItem]]:
    if fence is None:
        return {}
    if isinstance(fence, Mapping):
        return {s: fence_items(fence[s]) for s in plans if fence.get(s)}
    items = fence_items(fence)
    return {s: items for s in plans} if items else {}


def _check_plans(plans: Mapping[int, Sequence[MissionItem]]) -> dict[int, list[WireItem]]:
    wires = {}
    for sysid, items in plans.items():
        if not 1 <= int(sysid) <= 254:
            raise MissionError(f"sysid {sysid} is not in 1..254")
        if not items:
            raise MissionError(f"vehicle sysid {sysid}: the mission has no items")
        try:
            wires[int(sysid)] = to_wire(items)
        except MissionError as e:
            raise MissionError(f"vehicle sysid {sysid}: {e}") from None
    return wires


def _find(links: Sequence[Link], sysid: int, deadline: float) -> tuple[Link, int] | None:
    """The link that carries `sysid` and its autopilot's compid; None at the deadline, or as
    soon as every link was closed by its vehicle."""
    with Link.heard:
        while True:
            for link in links:
                compid = link.vehicles.get(sysid)
                if compid is not None:
                    return link, compid
            left = deadline - time.monotonic()
            if left <= 0 or all(link.failure is not None for link in links):
                return None
            Link.heard.wait(left)


def _serve(
    sysid: int,
    links: Sequence[Link],
    wire: list[WireItem],
    fence_wire: list[WireItem],
    *,
    clear: bool,
    set_current: bool,
    deadline: float,
    timing: Timing,
    report: Reporter,
) -> UploadResult:
    n, nf = len(wire), len(fence_wire)
    report("connect", 0, 0)
    found = _find(links, sysid, deadline)
    if found is None:
        heard = sorted({s for link in links for s in link.vehicles})
        closed = "".join(f"; {link.failure}" for link in links if link.failure is not None)
        return UploadResult(
            sysid,
            False,
            n,
            0.0,
            f"no heartbeat from sysid {sysid} on any link (heard: "
            f"{', '.join(map(str, heard)) or 'no vehicle'}{closed})",
            nf,
        )
    link, compid = found
    report("connect", 1, 1)
    t0 = time.monotonic()
    v = _Vehicle(link, sysid, compid, timing)
    try:
        if clear:
            v.clear(MISSION_TYPE_MISSION)
            if fence_wire:
                v.clear(MISSION_TYPE_FENCE)
        report("upload", 0)
        v.upload(wire, lambda k: report("upload", k))
        if fence_wire:
            v.upload(fence_wire, lambda k: report("upload", n + k))
        report("verify", 0)
        got = v.download(MISSION_TYPE_MISSION, lambda k: report("verify", k))
        if (err := compare(wire, got, "mission")) is not None:
            raise UploadError(err)
        if fence_wire:
            got = v.download(MISSION_TYPE_FENCE, lambda k: report("verify", n + k))
            if (err := compare(fence_wire, got, "fence")) is not None:
                raise UploadError(err)
        if set_current:
            v.set_current(0)
    except MissionError as e:
        report("failed", 0)
        return UploadResult(sysid, False, n, time.monotonic() - t0, str(e), nf, link.url)
    report("done", n + nf)
    return UploadResult(sysid, True, n, time.monotonic() - t0, None, nf, link.url)


def upload_team(
    plans: Mapping[int, Sequence[MissionItem]],
    urls: Sequence[str | Link],
    *,
    via: Literal["pymavlink", "mavsdk"] = "pymavlink",
    fence: Mapping[int, Sequence[Ring]] | Sequence[Ring] | None = None,
    clear: bool = False,
    set_current: bool = False,
    timeout_s: float = 10.0,
    progress: Progress | None = None,
    timing: Timing | None = None,
) -> list[UploadResult]:
    """Upload each vehicle's mission (sysid -> items) in parallel and read it back; one result
    per vehicle, in sysid order. A vehicle is `ok` only if everything read back equal.

    `urls`: pymavlink connection strings (udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT,
    tcpin:..., DEVICE[,BAUD]) or open `Link`s, shared or one per vehicle; each vehicle is found
    by its heartbeat's sysid on whichever link carries it. `fence`: no-fly polygons ((lat, lon)
    rings), the same for all or per sysid, uploaded as MAV_MISSION_TYPE_FENCE. `clear`:
    MISSION_CLEAR_ALL first; `set_current`: make item 0 current after the readback.
    `timeout_s`: how long to wait for each vehicle's heartbeat (a TCP link its vehicle closes
    fails that vehicle at once, naming the link). `progress`: see `Progress`.
    `timing`: protocol timeouts (for the MAVSDK backend only its give-up time, MAVSDK keeps its
    own timeouts). Raises MissionError for bad input (plans, URLs), never for a vehicle's
    failure: that is in its result.
    """
    if not urls:
        raise MissionError("no connection given")
    wires = _check_plans(plans)
    fences = {
        s: to_wire(items, MISSION_TYPE_FENCE)
        for s, items in _normalise_fences(plans, fence).items()
    }
    sysids = sorted(wires)
    reporters = {s: Reporter(s, len(wires[s]) + len(fences.get(s, [])), progress) for s in sysids}
    if via == "mavsdk":
        require_mavsdk("the MAVSDK backend (--via mavsdk)")
        from missions.link.mavsdk_backend import upload_team_mavsdk

        if any(isinstance(u, Link) for u in urls):
            raise MissionError("the MAVSDK backend takes URLs, not open links")
        return upload_team_mavsdk(
            wires,
            fences,
            [str(u) for u in urls],
            clear=clear,
            set_current=set_current,
            timeout_s=timeout_s,
            reporters=reporters,
            give_up_s=(timing or Timing()).give_up_s,
        )
    if via != "pymavlink":
        raise MissionError(f"unknown upload backend {via!r} (pymavlink or mavsdk)")
    timing = timing or Timing()
    links: list[Link] = []
    opened: list[Link] = []  # ours to close; a caller's Link stays open
    try:
        for u in urls:
            if isinstance(u, Link):
                links.append(u)
            else:
                opened.append(Link(u))
                links.append(opened[-1])
        deadline = time.monotonic() + timeout_s
        return per_vehicle(
            wires,
            lambda s: _serve(
                s,
                links,
                wires[s],
                fences.get(s, []),
                clear=clear,
                set_current=set_current,
                deadline=deadline,
                timing=timing,
                report=reporters[s],
            ),
        )
    finally:
        for link in opened:
            link.close()


def download(
    conn: str | Link,
    sysid: int,
    *,
    mission_type: int = MISSION_TYPE_MISSION,
    via: Literal["pymavlink", "mavsdk"] = "pymavlink",
    timeout_s: float = 10.0,
    timing: Timing | None = None,
) -> list[MissionItem]:
    """The mission (or fence) vehicle `sysid` holds, read over `conn` (a URL or an open Link)."""
    if via == "mavsdk":
        require_mavsdk("the MAVSDK backend (--via mavsdk)")
        from missions.link.mavsdk_backend import download_mavsdk

        if isinstance(conn, Link):
            raise MissionError("the MAVSDK backend takes a URL, not an open link")
        give_up_s = (timing or Timing()).give_up_s
        wire = download_mavsdk(conn, sysid, mission_type, timeout_s, give_up_s)
        return [from_wire(w) for w in wire]
    link = conn if isinstance(conn, Link) else Link(conn)
    try:
        compid = link.wait_vehicle(sysid, timeout_s)
        if compid is None:
            raise UploadError(
                link.failure or f"no heartbeat from sysid {sysid} on {link.url} in {timeout_s:g} s"
            )
        v = _Vehicle(link, sysid, compid, timing or Timing())
        return [from_wire(w) for w in v.download(mission_type, lambda k: None)]
    finally:
        if link is not conn:
            link.close()
