"""Small pymavlink helpers shared by the failsafe, geofence, return and battery tests."""

from __future__ import annotations

import math
import struct
import threading
import time

from conftest import HOME_AMSL_M, MavClient, mavlink, ne_of, offset_latlon, wall_s

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED
PX4_HOLD, PX4_RTL, PX4_LAND, PX4_MISSION = 0x03040000, 0x05040000, 0x06040000, 0x04040000


def int32_wire(value: int) -> float:
    """PX4 bytewise: the float whose bits are the int's."""
    return struct.unpack("<f", struct.pack("<i", value))[0]


def set_int(c: MavClient, name: str, value: int):
    echo = c.param_set(name, int32_wire(value), mavlink.MAV_PARAM_TYPE_INT32)
    return struct.unpack("<i", struct.pack("<f", echo.param_value))[0]


def set_real(c: MavClient, name: str, value: float) -> float:
    """The echoed value, rounded to 6 digits (REAL32 travels; 3.6 comes back as 3.5999999)."""
    return round(c.param_set(name, value, mavlink.MAV_PARAM_TYPE_REAL32).param_value, 6)


def upload(c: MavClient, items: list[tuple], mission_type: int, timeout_s: float = 15.0) -> int:
    """Upload (command, frame, params4, lat, lon, z) items; returns the MISSION_ACK type."""
    c.mav.mission_count_send(1, 1, len(items), mission_type)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        m = c.recv(["MISSION_REQUEST_INT", "MISSION_ACK"], deadline - time.monotonic(),
                   lambda m: m.mission_type == mission_type)
        if m.get_type() == "MISSION_ACK":
            return m.type
        cmd, frame, params, lat, lon, z = items[m.seq]
        c.mav.mission_item_int_send(1, 1, m.seq, frame, cmd, int(m.seq == 0), 1, *params,
                                    int(round(lat * 1e7)), int(round(lon * 1e7)), z, mission_type)
    raise AssertionError("no MISSION_ACK")


def local_item(cmd: int, north_m: float, east_m: float, z: float = 0.0, p1: float = 0.0, frame: int = 3):
    lat, lon = offset_latlon(north_m, east_m)
    return (cmd, frame, (p1, 0.0, 0.0, math.nan), lat, lon, z)


def arm_and_take_off(c: MavClient, alt_m: float) -> None:
    assert set_real(c, "MIS_TAKEOFF_ALT", alt_m) == alt_m
    ack = c.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1,))
    assert ack.result == ACCEPTED, f"arm: {ack.result} {c.statustexts[-3:]}"
    ack = c.command_long(mavlink.MAV_CMD_NAV_TAKEOFF, (math.nan,) * 7)
    assert ack.result == ACCEPTED, f"takeoff: {ack.result}"
    c.recv("GLOBAL_POSITION_INT", wall_s(alt_m / 0.5 + 10, 30),
           lambda m: abs(m.relative_alt / 1000.0 - alt_m) < 0.3, f"relative altitude {alt_m} m")


def reposition(c: MavClient, north_m: float, east_m: float, alt_m: float):
    lat, lon = offset_latlon(north_m, east_m)
    return c.command_long(mavlink.MAV_CMD_DO_REPOSITION, (-1, 1, 0, math.nan, lat, lon, HOME_AMSL_M + alt_m))


def wait_near(c: MavClient, north_m: float, east_m: float, alt_m: float, timeout_s: float, tol_m: float = 1.0):
    def near(m):
        n, e = ne_of(m.lat * 1e-7, m.lon * 1e-7)
        return math.dist((n, e, m.relative_alt / 1000.0), (north_m, east_m, alt_m)) < tol_m
    return c.recv("GLOBAL_POSITION_INT", timeout_s, near, f"position ({north_m}, {east_m}, {alt_m})")


def track_until_disarmed(c: MavClient, timeout_s: float) -> list[tuple]:
    """(north, east, alt, custom_mode) samples from GLOBAL_POSITION_INT until a disarmed HEARTBEAT."""
    track, mode = [], None
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        m = c.recv(["GLOBAL_POSITION_INT", "HEARTBEAT"], deadline - time.monotonic())
        if m.get_type() == "HEARTBEAT":
            mode = m.custom_mode
            if not m.base_mode & ARMED:
                return track
        else:
            n, e = ne_of(m.lat * 1e-7, m.lon * 1e-7)
            track.append((n, e, m.relative_alt / 1000.0, mode))
    raise AssertionError(f"not disarmed within {timeout_s:.0f} s; last {track[-1:]}, texts {c.statustexts[-5:]}")


class Heartbeats:
    """A ground station heartbeat at 1 Hz (vehicle time) from a thread, which can be paused."""

    def __init__(self, c: MavClient, speed: float):
        self.c, self.period = c, 1.0 / speed
        self.on = threading.Event()
        self.on.set()
        self.stop = threading.Event()
        self.lock = threading.Lock()
        self.t = threading.Thread(target=self.run, daemon=True)
        self.t.start()

    def run(self) -> None:
        while not self.stop.wait(self.period):
            if self.on.is_set():
                with self.lock:
                    self.c.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def close(self) -> None:
        self.stop.set()
        self.t.join(5)


def wait_text(c: MavClient, part: str, timeout_s: float = 5.0) -> str:
    """A STATUSTEXT containing `part`, already received or arriving within timeout_s."""
    for t in c.statustexts:
        if part in t:
            return t
    return c.recv("STATUSTEXT", timeout_s, lambda m: part in m.text, f"a STATUSTEXT with {part!r}").text
