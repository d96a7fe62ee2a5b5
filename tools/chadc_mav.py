"""Small pymavlink client for chadc-sitl (or any PX4-style vehicle), shared by tools/inject.py and tools/fly.py.

It owns one MAVLink connection and the request/response exchanges the tools need: waiting for the
vehicle's heartbeat, PARAM_SET/PARAM_REQUEST_READ with PX4's bytewise encoding, COMMAND_LONG and
COMMAND_INT with their COMMAND_ACK, and PX4 custom modes. Every wait has a deadline and ends with a
MavError that says what did not arrive. It never touches the simulation itself: all it knows of the
vehicle is what comes over MAVLink.
"""

from __future__ import annotations

import math
import os
import struct
import sys
import time
from dataclasses import dataclass
from typing import Callable, Iterable, Optional

# Send MAVLink 2 from the first frame (pymavlink otherwise starts in v1 until it hears v2).
os.environ.setdefault("MAVLINK20", "1")

try:
    from pymavlink import mavutil  # noqa: E402
except ImportError:
    # Not in the project's venv: re-run the tool with it if tools/test (or the user) made one.
    _venv_python = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), ".venv", "bin", "python")
    if os.path.exists(_venv_python) and os.path.realpath(sys.prefix) != os.path.realpath(os.path.dirname(os.path.dirname(_venv_python))):
        os.execv(_venv_python, [_venv_python, *sys.argv])
    sys.exit(
        "pymavlink is not installed. Create the project's venv once (tools/test does it), or:\n"
        "  python3 -m venv .venv && .venv/bin/pip install -r tools/requirements.txt"
    )

mavlink = mavutil.mavlink

# Where a ground station listens: the vehicle's GCS link sends here (PX4 SITL convention).
DEFAULT_CONNECT = "udpin:127.0.0.1:14550"

PARAM_INT32 = mavlink.MAV_PARAM_TYPE_INT32  # 6
PARAM_REAL32 = mavlink.MAV_PARAM_TYPE_REAL32  # 9
PARAM_TYPE_NAMES = {PARAM_INT32: "INT32", PARAM_REAL32: "REAL32"}

# PX4 custom_mode = main << 16 | sub << 24 (docs/mavlink.md 3).
PX4_MODES = {
    "POSCTL": (3, 0),
    "HOLD": (4, 3),
    "TAKEOFF": (4, 2),
    "LAND": (4, 6),
    "RTL": (4, 5),
    "MISSION": (4, 4),
    "OFFBOARD": (6, 0),
}

EARTH_RADIUS_M = 6378137.0


class MavError(Exception):
    """A MAVLink exchange failed: timeout, refusal or unexpected answer."""


def px4_custom_mode(main: int, sub: int) -> int:
    return (main << 16) | (sub << 24)


def px4_mode_name(custom_mode: int) -> str:
    for name, (main, sub) in PX4_MODES.items():
        if px4_custom_mode(main, sub) == custom_mode:
            return name
    return f"0x{custom_mode:08x}"


def encode_param(value: float, param_type: int) -> float:
    """The float that carries `value` on the wire. PX4 is bytewise: an INT32 travels as the float with the int's bits."""
    if param_type == PARAM_INT32:
        if not float(value).is_integer():
            raise MavError(f"{value} is not an integer (INT32 parameter)")
        ivalue = int(value)
        if not -(2**31) <= ivalue < 2**31:
            raise MavError(f"{ivalue} does not fit an INT32 parameter")
        raw = struct.pack("<i", ivalue)
        wire = struct.unpack("<f", raw)[0]
        if struct.pack("<f", wire) != raw:
            # A signalling-NaN bit pattern would not survive Python's float conversion.
            raise MavError(f"INT32 {ivalue} cannot be sent bytewise from Python (NaN bit pattern)")
        return wire
    if param_type == PARAM_REAL32:
        return struct.unpack("<f", struct.pack("<f", float(value)))[0]
    raise MavError(f"parameter type {param_type} is not supported (only INT32 and REAL32)")


def decode_param(wire: float, param_type: int) -> float | int:
    """The value a PARAM_VALUE carries, decoding PX4's bytewise INT32."""
    if param_type == PARAM_INT32:
        return struct.unpack("<i", struct.pack("<f", wire))[0]
    return wire


def wire_bytes(wire: float) -> bytes:
    return struct.pack("<f", wire)


def param_id_str(param_id) -> str:
    if isinstance(param_id, bytes):
        param_id = param_id.decode("ascii", errors="replace")
    return param_id.split("\x00", 1)[0]


def result_name(result: int) -> str:
    entry = mavlink.enums["MAV_RESULT"].get(result)
    return entry.name.replace("MAV_RESULT_", "") if entry else str(result)


def offset_latlon(lat_deg: float, lon_deg: float, north_m: float, east_m: float) -> tuple[float, float]:
    """Flat-earth offset, good to centimetres over a few km (the vehicle flies near home)."""
    dlat = math.degrees(north_m / EARTH_RADIUS_M)
    dlon = math.degrees(east_m / (EARTH_RADIUS_M * math.cos(math.radians(lat_deg))))
    return lat_deg + dlat, lon_deg + dlon


def ne_distance_m(lat1: float, lon1: float, lat2: float, lon2: float) -> tuple[float, float]:
    """North and east metres from point 1 to point 2 (flat earth)."""
    north = math.radians(lat2 - lat1) * EARTH_RADIUS_M
    east = math.radians(lon2 - lon1) * EARTH_RADIUS_M * math.cos(math.radians(lat1))
    return north, east


@dataclass
class ParamResult:
    name: str
    asked: float | int
    value: float | int
    param_type: int
    ok: bool  # echoed with the same type and the same bytes as asked

    @property
    def type_name(self) -> str:
        return PARAM_TYPE_NAMES.get(self.param_type, str(self.param_type))


class Vehicle:
    """One MAVLink connection to one vehicle (the first autopilot heard, or the given sysid)."""

    def __init__(
        self,
        url: str = DEFAULT_CONNECT,
        timeout_s: float = 5.0,
        sysid: Optional[int] = None,
        source_system: int = 255,
        source_component: int = 190,
        quiet: bool = False,
    ):
        self.url = url
        self.timeout_s = timeout_s
        self.want_sysid = sysid
        self.quiet = quiet
        self.statustexts: list[str] = []
        self.last_heartbeat = None
        self.conn = mavutil.mavlink_connection(
            url, source_system=source_system, source_component=source_component, dialect="common", autoreconnect=False
        )
        self.target_system = sysid or 0
        self.target_component = 1
        self._next_gcs_heartbeat = 0.0

    def _gcs_heartbeat(self) -> None:
        """Our own 1 Hz GCS heartbeat, as QGC and MAVSDK send; over udpout it also tells the vehicle where we are."""
        now = time.monotonic()
        if now >= self._next_gcs_heartbeat:
            self._next_gcs_heartbeat = now + 1.0
            self.conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE)

    def close(self) -> None:
        try:
            self.conn.close()
        except OSError:
            pass

    def __enter__(self) -> "Vehicle":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def log(self, text: str) -> None:
        if not self.quiet:
            print(text, file=sys.stderr, flush=True)

    # ---------------------------------------------------------------- receiving

    def _from_vehicle(self, msg) -> bool:
        return msg.get_srcSystem() == self.target_system and msg.get_srcComponent() == self.target_component

    def recv(self, types: Iterable[str], timeout_s: float, what: str, cond: Callable = lambda m: True):
        """The next message of one of `types` from the vehicle satisfying `cond`, or MavError after timeout_s."""
        types = list(types)
        listen = types + [t for t in ("STATUSTEXT", "HEARTBEAT") if t not in types]
        deadline = time.monotonic() + timeout_s
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise MavError(f"timed out after {timeout_s:.1f} s waiting for {what} from {self.url}")
            self._gcs_heartbeat()
            msg = self.conn.recv_match(type=listen, blocking=True, timeout=min(remaining, 0.25))
            if msg is None or not self._from_vehicle(msg):
                continue
            mtype = msg.get_type()
            if mtype == "HEARTBEAT":
                self.last_heartbeat = msg
            elif mtype == "STATUSTEXT":
                text = msg.text if isinstance(msg.text, str) else msg.text.decode("ascii", errors="replace")
                text = text.rstrip("\x00")
                self.statustexts.append(text)
                self.log(f"  vehicle says: {text}")
            if mtype in types and cond(msg):
                return msg

    def wait_heartbeat(self, timeout_s: Optional[float] = None):
        """Wait for an autopilot heartbeat (compid 1, not a GCS) and target that vehicle."""
        timeout_s = self.timeout_s if timeout_s is None else timeout_s
        deadline = time.monotonic() + timeout_s
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                who = f"sysid {self.want_sysid}" if self.want_sysid else "any vehicle"
                raise MavError(
                    f"no heartbeat from {who} within {timeout_s:.1f} s on {self.url} "
                    "(is the vehicle running, and does it send to this address? see --connect)"
                )
            self._gcs_heartbeat()
            msg = self.conn.recv_match(type="HEARTBEAT", blocking=True, timeout=min(remaining, 0.25))
            if msg is None or msg.get_srcComponent() != 1 or msg.get_srcSystem() == 0:
                continue
            if msg.type == mavlink.MAV_TYPE_GCS or msg.autopilot == mavlink.MAV_AUTOPILOT_INVALID:
                continue
            if self.want_sysid and msg.get_srcSystem() != self.want_sysid:
                continue
            self.target_system = msg.get_srcSystem()
            self.target_component = msg.get_srcComponent()
            self.last_heartbeat = msg
            return msg

    def heartbeat(self, timeout_s: float = 3.0, cond: Callable = lambda m: True):
        return self.recv(["HEARTBEAT"], timeout_s, "HEARTBEAT", cond)

    @property
    def armed(self) -> bool:
        hb = self.last_heartbeat
        return bool(hb and hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    # ---------------------------------------------------------------- parameters

    def param_get(self, name: str, retries: int = 3) -> ParamResult:
        per_try = max(self.timeout_s / retries, 0.5)
        for _ in range(retries):
            self.conn.mav.param_request_read_send(self.target_system, self.target_component, name.encode(), -1)
            try:
                msg = self.recv(
                    ["PARAM_VALUE"], per_try, f"PARAM_VALUE {name}", lambda m: param_id_str(m.param_id) == name
                )
            except MavError:
                continue
            value = decode_param(msg.param_value, msg.param_type)
            return ParamResult(name, value, value, msg.param_type, True)
        raise MavError(f"parameter {name}: no PARAM_VALUE after {retries} requests (unknown name?)")

    def param_set(self, name: str, value: float, param_type: Optional[int] = None, retries: int = 3) -> ParamResult:
        """PARAM_SET, then wait for the echoed PARAM_VALUE. ok is False when the vehicle kept another value."""
        if len(name) > 16:
            raise MavError(f"parameter name {name!r} is longer than 16 characters")
        if param_type is None:
            param_type = self.param_get(name).param_type
        wire = encode_param(value, param_type)
        asked = decode_param(wire, param_type)
        per_try = max(self.timeout_s / retries, 0.5)
        for _ in range(retries):
            self.conn.mav.param_set_send(self.target_system, self.target_component, name.encode(), wire, param_type)
            try:
                msg = self.recv(
                    ["PARAM_VALUE"], per_try, f"PARAM_VALUE echo of {name}", lambda m: param_id_str(m.param_id) == name
                )
            except MavError:
                continue
            got = decode_param(msg.param_value, msg.param_type)
            ok = msg.param_type == param_type and wire_bytes(msg.param_value) == wire_bytes(wire)
            return ParamResult(name, asked, got, msg.param_type, ok)
        raise MavError(f"parameter {name}: no PARAM_VALUE echo after {retries} PARAM_SETs")

    def param_list(self, idle_s: float = 1.0) -> list[ParamResult]:
        """PARAM_REQUEST_LIST, then collect until every index arrived or the vehicle went quiet for idle_s."""
        self.conn.mav.param_request_list_send(self.target_system, self.target_component)
        seen: dict[int, ParamResult] = {}
        count = None
        deadline = time.monotonic() + max(self.timeout_s, 10.0)
        while count is None or len(seen) < count:
            if time.monotonic() > deadline:
                break
            try:
                msg = self.recv(["PARAM_VALUE"], idle_s if seen else self.timeout_s, "PARAM_VALUE")
            except MavError:
                if not seen:
                    raise
                break
            count = msg.param_count
            value = decode_param(msg.param_value, msg.param_type)
            seen[msg.param_index] = ParamResult(param_id_str(msg.param_id), value, value, msg.param_type, True)
        return [seen[i] for i in sorted(seen)]

    # ---------------------------------------------------------------- commands

    def _wait_ack(self, command: int, timeout_s: float):
        def mine(m):
            return m.command == command and m.target_system in (0, self.conn.source_system)

        while True:
            ack = self.recv(["COMMAND_ACK"], timeout_s, f"COMMAND_ACK for command {command}", mine)
            if ack.result != mavlink.MAV_RESULT_IN_PROGRESS:
                return ack

    def command_long(self, command: int, params=(0, 0, 0, 0, 0, 0, 0), retries: int = 3) -> int:
        """Send COMMAND_LONG (resent with confirmation+1 on silence); return the MAV_RESULT."""
        params = list(params) + [0.0] * (7 - len(params))
        per_try = max(self.timeout_s / retries, 0.5)
        for confirmation in range(retries):
            self.conn.mav.command_long_send(self.target_system, self.target_component, command, confirmation, *params)
            try:
                return self._wait_ack(command, per_try).result
            except MavError:
                continue
        raise MavError(f"command {command}: no COMMAND_ACK after {retries} sends")

    def command_int(self, command: int, frame: int, params=(0, 0, 0, 0), x: int = 0, y: int = 0, z: float = 0.0,
                    retries: int = 3) -> int:
        per_try = max(self.timeout_s / retries, 0.5)
        for _ in range(retries):
            self.conn.mav.command_int_send(
                self.target_system, self.target_component, frame, command, 0, 0, *params, x, y, z
            )
            try:
                return self._wait_ack(command, per_try).result
            except MavError:
                continue
        raise MavError(f"command {command}: no COMMAND_ACK after {retries} sends")

    def require_accepted(self, what: str, result: int) -> None:
        if result != mavlink.MAV_RESULT_ACCEPTED:
            why = f" ({self.statustexts[-1]})" if self.statustexts else ""
            raise MavError(f"{what}: vehicle answered {result_name(result)}{why}")

    def set_mode(self, name: str, timeout_s: float = 5.0) -> None:
        """DO_SET_MODE with PX4 main/sub mode, then wait until the heartbeat shows it."""
        main, sub = PX4_MODES[name]
        flags = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mavlink.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)
        result = self.command_long(mavlink.MAV_CMD_DO_SET_MODE, (flags, main, sub, math.nan, math.nan, math.nan, math.nan))
        self.require_accepted(f"mode {name}", result)
        want = px4_custom_mode(main, sub)
        self.heartbeat(timeout_s, lambda m: m.custom_mode == want)

    def arm(self, arm: bool = True, force: bool = False) -> None:
        result = self.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1 if arm else 0, 21196 if force else 0))
        self.require_accepted("arm" if arm else "disarm", result)
        self.heartbeat(3.0, lambda m: bool(m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED) == arm)
