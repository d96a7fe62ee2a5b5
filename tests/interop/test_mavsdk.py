"""MAVSDK against the real vehicle, through both Python APIs (mavsdk_apis.py), as a PX4 SITL test would fly it.

Each API flies one vehicle through the tests below, in file order:
connect and health, failure injection on the ground, arm and take off, goto_location, hold,
offboard position, land. A failing step makes the later steps of that API fail too; the first
failure is the one to read.
"""

from __future__ import annotations

import math
import time

import pytest

from conftest import HOME_AMSL_M, HOME_LAT, HOME_LON, first_match, ne_of, offset_latlon, wall_s
from mavsdk_apis import KINDS, chain_step, flight_session

TAKEOFF_ALT_M = 10.0
GOTO_NE_M = (15.0, 10.0)
OFFBOARD_NED_M = (5.0, -5.0, -12.0)
PLUGINS = ("telemetry", "action", "offboard", "failure")


@pytest.fixture(scope="module", params=KINDS)
def flight(request, tmp_path_factory):
    """One vehicle, one event loop and one MAVSDK connection per API, shared by this module's tests in order."""
    with flight_session(request.param, tmp_path_factory, "mavsdk", PLUGINS) as state:
        drone = state["drone"] = state["api"]
        drone.use_types("telemetry", "FlightMode", "LandedState")
        drone.use_types("failure", "FailureUnit", "FailureType")
        drone.use_types("offboard", "PositionNedYaw")
        yield state


@pytest.fixture
def step(flight, request):
    yield from chain_step(flight, request)


def pos_stream_until(drone, loop, cond, timeout_s, what):
    return loop.run(first_match(drone.stream("position"), cond, what), timeout_s, what)


def test_connect_and_health_all_ok(step):
    drone, loop = step["drone"], step["loop"]
    loop.run(drone.connect(), 20, "connect")
    loop.run(first_match(drone.stream("health_all_ok"), lambda ok: ok, "health_all_ok"), 10, "health_all_ok True")
    home = loop.run(first_match(drone.stream("home"), lambda h: True, "home"), 10, "home position")
    assert abs(home.latitude_deg - HOME_LAT) < 1e-6 and abs(home.longitude_deg - HOME_LON) < 1e-6
    assert abs(home.absolute_altitude_m - HOME_AMSL_M) < 0.5
    armed = loop.run(first_match(drone.stream("armed"), lambda a: True, "armed"), 5, "armed state")
    assert armed is False
    landed = loop.run(first_match(drone.stream("landed_state"), lambda s: True, "landed"), 10, "landed state")
    assert landed == drone.LandedState.ON_GROUND


def test_failure_motor_off_ok_and_unsupported(step):
    drone, loop = step["drone"], step["loop"]
    # On the ground: MOTOR OFF / OK for rotor 1 are ACCEPTED (Success, no exception).
    loop.run(drone.failure.inject(drone.FailureUnit.SYSTEM_MOTOR, drone.FailureType.OFF, 1), 15, "inject motor 1 OFF")
    loop.run(drone.failure.inject(drone.FailureUnit.SYSTEM_MOTOR, drone.FailureType.OK, 1), 15, "inject motor 1 OK")
    # Combinations the vehicle does not simulate are UNSUPPORTED, as PX4 answers (GPS OFF is simulated:
    # test_sensor_failure.py).
    with pytest.raises(drone.errors()) as err:
        loop.run(drone.failure.inject(drone.FailureUnit.SENSOR_GPS, drone.FailureType.GARBAGE, 0), 15,
                 "inject GPS GARBAGE")
    assert drone.error_result(err.value) == "UNSUPPORTED"


def test_arm_and_takeoff(step):
    drone, loop = step["drone"], step["loop"]
    loop.run(drone.action.set_takeoff_altitude(TAKEOFF_ALT_M), 10, "set_takeoff_altitude")
    loop.run(drone.action.arm(), 10, "arm")
    loop.run(first_match(drone.stream("armed"), lambda a: a, "armed"), 5, "armed True")
    loop.run(drone.action.takeoff(), 10, "takeoff")
    pos = pos_stream_until(drone, loop, lambda p: abs(p.relative_altitude_m - TAKEOFF_ALT_M) < 0.3,
                           wall_s(40, 30), f"relative altitude {TAKEOFF_ALT_M} +- 0.3 m")
    assert abs(pos.absolute_altitude_m - (HOME_AMSL_M + TAKEOFF_ALT_M)) < 0.5
    loop.run(first_match(drone.stream("in_air"), lambda a: a, "in_air"), 10, "in_air True")
    loop.run(first_match(drone.stream("landed_state"), lambda s: s == drone.LandedState.IN_AIR, "IN_AIR"), 10,
             "landed state IN_AIR")


def test_goto_location(step):
    drone, loop = step["drone"], step["loop"]
    lat, lon = offset_latlon(*GOTO_NE_M)
    loop.run(drone.action.goto_location(lat, lon, HOME_AMSL_M + TAKEOFF_ALT_M, 0.0), 10, "goto_location")

    def arrived(pv):
        p, v = pv.position, pv.velocity
        err = math.dist((p.north_m, p.east_m, p.down_m), (GOTO_NE_M[0], GOTO_NE_M[1], -TAKEOFF_ALT_M))
        return err < 0.3 and math.hypot(v.north_m_s, v.east_m_s, v.down_m_s) < 0.2

    # Arrived and stopped there (so the Hold that follows starts from rest).
    loop.run(first_match(drone.stream("position_velocity_ned"), arrived, "goto target"), wall_s(60, 30),
             f"at {GOTO_NE_M} m N/E, {TAKEOFF_ALT_M} m up, within 0.3 m and below 0.2 m/s")
    pos = loop.run(first_match(drone.stream("position"), lambda p: True, "position"), 5, "position")
    n, e = ne_of(pos.latitude_deg, pos.longitude_deg)
    assert math.hypot(n - GOTO_NE_M[0], e - GOTO_NE_M[1]) < 0.3, "global position agrees with the local one"


def test_hold(step):
    drone, loop = step["drone"], step["loop"]
    loop.run(drone.action.hold(), 10, "hold")
    loop.run(first_match(drone.stream("flight_mode"), lambda m: m == drone.FlightMode.HOLD, "HOLD"), 10,
             "flight mode HOLD")
    start = loop.run(first_match(drone.stream("position"), lambda p: True, "position"), 5, "position")
    t_end = time.monotonic() + 8.0 / step["sitl"].speed + 1.0
    worst = 0.0

    def drifted(p):
        nonlocal worst
        n0, e0 = ne_of(start.latitude_deg, start.longitude_deg)
        n, e = ne_of(p.latitude_deg, p.longitude_deg)
        worst = max(worst, math.hypot(n - n0, e - e0), abs(p.relative_altitude_m - start.relative_altitude_m))
        return time.monotonic() >= t_end

    pos_stream_until(drone, loop, drifted, 20, "holding")
    assert worst < 0.3, f"drifted {worst:.3f} m in Hold"


def test_offboard_position(step):
    drone, loop = step["drone"], step["loop"]
    n, e, d = OFFBOARD_NED_M
    loop.run(drone.offboard.set_position_ned(drone.PositionNedYaw(n, e, d, 0.0)), 10, "set_position_ned")
    loop.run(drone.offboard.start(), 10, "offboard start")
    loop.run(first_match(drone.stream("flight_mode"), lambda m: m == drone.FlightMode.OFFBOARD, "OFFBOARD"), 10,
             "flight mode OFFBOARD")

    def there(pv):
        p = pv.position
        return math.dist((p.north_m, p.east_m, p.down_m), OFFBOARD_NED_M) < 0.3

    loop.run(first_match(drone.stream("position_velocity_ned"), there, "offboard target"), wall_s(60, 30),
             f"offboard position {OFFBOARD_NED_M} within 0.3 m")
    loop.run(drone.offboard.stop(), 10, "offboard stop")
    loop.run(first_match(drone.stream("flight_mode"), lambda m: m == drone.FlightMode.HOLD, "HOLD"), 10,
             "flight mode HOLD after offboard stop")


def test_land_on_ground_disarmed(step):
    drone, loop = step["drone"], step["loop"]
    loop.run(drone.action.land(), 10, "land")
    loop.run(first_match(drone.stream("landed_state"), lambda s: s == drone.LandedState.ON_GROUND, "ON_GROUND"),
             wall_s(60, 30), "landed state ON_GROUND")
    loop.run(first_match(drone.stream("armed"), lambda a: not a, "disarmed"), wall_s(20, 15), "auto-disarm")
    pos = loop.run(first_match(drone.stream("position"), lambda p: True, "position"), 5, "position")
    assert abs(pos.relative_altitude_m) < 0.2
