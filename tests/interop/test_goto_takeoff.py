"""goto and takeoff as PX4 does them, driven the way real clients drive them.

With both MAVSDK Python APIs (mavsdk_apis.py): MAVSDK's goto.py sequence (takeoff(), Hold while
the motors are still spooling up, then goto_location: the Hold must not cancel the takeoff, the
vehicle flies to the target at its altitude), and a goto_location sent while the takeoff is still
climbing (the target wins). With pymavlink: a DO_REPOSITION armed on the ground takes off towards
the target, and the takeoff timing (vehicle time from the command to 2.5 m and to 10 m). Every
outcome is checked from the vehicle's telemetry on the other link (pymavlink on the GCS port).
"""

from __future__ import annotations

import asyncio
import math

import pytest

from conftest import SPEED, HOME_AMSL_M, MavClient, mavlink, ne_of, offset_latlon, wall_s
from mavsdk_apis import KINDS, connected_flight_session, wait_armable

PLUGINS = ("telemetry", "action")


def wait_at(gcs: MavClient, north_m: float, east_m: float, height_m: float, vehicle_s: float, tol_m: float = 1.0):
    """Wait until GLOBAL_POSITION_INT is within tol_m of the point; fail if the vehicle disarms on the way."""
    armed_seen = False

    def cond(m):
        nonlocal armed_seen
        if m.get_type() == "HEARTBEAT":
            # Heartbeats queued from before the arming are skipped.
            armed = bool(m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            assert armed or not armed_seen, f"disarmed on the way ({gcs.statustexts[-5:]})"
            armed_seen |= armed
            return False
        n, e = ne_of(m.lat * 1e-7, m.lon * 1e-7)
        return math.dist((n, e, m.relative_alt * 1e-3), (north_m, east_m, height_m)) < tol_m

    return gcs.recv(["GLOBAL_POSITION_INT", "HEARTBEAT"], wall_s(vehicle_s), cond,
                    f"the vehicle within {tol_m} m of ({north_m}, {east_m}, {height_m})")


@pytest.fixture(params=KINDS)
def flight(request, tmp_path_factory):
    with connected_flight_session(request.param, tmp_path_factory, "goto", PLUGINS) as state:
        yield state


def test_goto_py_hold_in_the_spool_up_keeps_the_takeoff_and_goto_flies_there(flight):
    api, loop, gcs = flight["api"], flight["loop"], flight["gcs"]
    lat, lon = offset_latlon(20.0, 0.0)

    async def goto_py():
        await wait_armable(api)
        await api.action.arm()
        await api.action.takeoff()
        # goto.py sleeps 1 s of wall time on a real-time vehicle; here the vehicle is SPEED
        # times faster, so half a second of vehicle time: the motors are still spooling up.
        await asyncio.sleep(0.5 / SPEED)
        await api.action.hold()
        await api.action.goto_location(lat, lon, HOME_AMSL_M + 10.0, 0.0)

    loop.run(goto_py(), 30, "arm, takeoff, hold, goto_location")
    wait_at(gcs, 20.0, 0.0, 10.0, 40.0)


def test_goto_during_the_takeoff_climb_wins_over_the_takeoff(flight):
    api, loop, gcs = flight["api"], flight["loop"], flight["gcs"]
    lat, lon = offset_latlon(0.0, 15.0)

    async def climb_then_goto():
        await wait_armable(api)
        await api.action.set_takeoff_altitude(10.0)
        await api.action.arm()
        await api.action.takeoff()
        async for p in api.stream("position"):
            if p.relative_altitude_m > 3.0:
                break
        await api.action.goto_location(lat, lon, HOME_AMSL_M + 6.0, 0.0)

    loop.run(climb_then_goto(), wall_s(20.0), "takeoff, climb past 3 m, goto_location")
    # Not up to the takeoff's 10 m first: there at 6 m.
    max_h = 0.0

    def cond(m):
        nonlocal max_h
        max_h = max(max_h, m.relative_alt * 1e-3)
        n, e = ne_of(m.lat * 1e-7, m.lon * 1e-7)
        return math.dist((n, e, m.relative_alt * 1e-3), (0.0, 15.0, 6.0)) < 1.0

    gcs.recv("GLOBAL_POSITION_INT", wall_s(40.0), cond, "the vehicle at the goto target")
    assert max_h < 8.0, f"climbed to {max_h:.1f} m: the takeoff's height won over the target"


def test_reposition_armed_on_the_ground_takes_off_towards_the_target(sitl, gcs):
    gcs.wait_heartbeat()
    gcs.recv("HEARTBEAT", 10, lambda m: True)
    # Arm (pymavlink), then DO_REPOSITION as COMMAND_INT, frame GLOBAL_RELATIVE_ALT_INT.
    for _ in range(50):
        ack = gcs.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1,))
        if ack.result == mavlink.MAV_RESULT_ACCEPTED:
            break
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    lat, lon = offset_latlon(-12.0, 8.0)
    gcs.mav.command_int_send(1, 1, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_CMD_DO_REPOSITION,
                             0, 0, -1, mavlink.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, 0, math.nan,
                             int(lat * 1e7), int(lon * 1e7), 7.0)
    ack = gcs.recv("COMMAND_ACK", 5, lambda m: m.command == mavlink.MAV_CMD_DO_REPOSITION)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    wait_at(gcs, -12.0, 8.0, 7.0, 40.0)


def test_takeoff_timing_to_2_5_m_and_10_m(sitl, gcs):
    """Vehicle time from the takeoff command to 2.5 m and to 10 m (PX4 SITL: about 3 s to 2.5 m)."""
    gcs.wait_heartbeat()
    assert gcs.param_set("MIS_TAKEOFF_ALT", 10.0, mavlink.MAV_PARAM_TYPE_REAL32).param_value == 10.0
    for _ in range(50):
        ack = gcs.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1,))
        if ack.result == mavlink.MAV_RESULT_ACCEPTED:
            break
    t0 = gcs.recv("GLOBAL_POSITION_INT", 5).time_boot_ms
    ack = gcs.command_long(mavlink.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, math.nan, math.nan, math.nan, math.nan))
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    t25 = gcs.recv("GLOBAL_POSITION_INT", wall_s(10), lambda m: m.relative_alt >= 2500).time_boot_ms
    t10 = gcs.recv("GLOBAL_POSITION_INT", wall_s(20), lambda m: m.relative_alt >= 9900).time_boot_ms
    to25, to10 = (t25 - t0) * 1e-3, (t10 - t0) * 1e-3
    print(f"takeoff: 2.5 m after {to25:.2f} s, 9.9 m after {to10:.2f} s (vehicle time)")
    assert to25 < 4.5, f"2.5 m after {to25:.2f} s"
    assert to10 < 10.5, f"9.9 m after {to10:.2f} s"
