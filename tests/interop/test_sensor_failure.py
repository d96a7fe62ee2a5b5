"""Sensor failures through MAVSDK's Failure plugin, both Python APIs (mavsdk_apis.py), checked from the
other link (pymavlink on the GCS port), as PX4's failsafe suite and MAVSDK's failure_injection example do it.

Each API flies one vehicle through the tests below, in file order: connect with SYS_FAILURE_EN = 1, take
off, GPS OFF mid-flight (accepted; GPS_RAW_INT fix 0, SYS_STATUS GPS health bit cleared, the estimator
loses the position after EKF2_NOAID_TOUT and the vehicle falls back to AUTO.LAND with a "Failsafe
activated" STATUSTEXT, as PX4 does), GPS OK (fix and health back, the position valid again, back to
Hold), the combinations refused as UNSUPPORTED, baro off (height falls back to GNSS, no mode change),
land and disarm. A failing step makes the later steps of that API fail at once; read the first failure.
"""

from __future__ import annotations

import time

import pytest

from conftest import MavClient, first_match, wall_s
from mavsdk_apis import KINDS, chain_step, flight_session

# High enough that the fallback's descent lasts a while (GPS OK is injected while it descends).
TAKEOFF_ALT_M = 25.0
# Waits on the GCS link: under load pymavlink reads the socket seconds behind the vehicle.
GCS_WAIT_S = 30.0
PLUGINS = ("telemetry", "action", "failure", "param")
# SYS_STATUS sensor bits (MAV_SYS_STATUS_SENSOR) and ESTIMATOR_STATUS flags.
SENSOR_GPS = 32
SENSOR_BARO = 8
EST_POS_HORIZ_ABS = 16
EST_CONST_POS_MODE = 128
# HEARTBEAT custom_mode: PX4 main mode << 16 | sub mode << 24.
AUTO_LAND = (4 << 16) | (6 << 24)
AUTO_LOITER = (4 << 16) | (3 << 24)


@pytest.fixture(scope="module", params=KINDS)
def flight(request, tmp_path_factory):
    """One vehicle, one event loop, one MAVSDK connection per API, and pymavlink on the GCS link."""
    with flight_session(request.param, tmp_path_factory, "sensor-failure", PLUGINS) as state:
        drone = state["drone"] = state["api"]
        drone.use_types("telemetry", "FlightMode")
        drone.use_types("failure", "FailureUnit", "FailureType")
        gcs = state["gcs"] = MavClient(state["sitl"].gcs_port)
        try:
            yield state
        finally:
            gcs.close()


@pytest.fixture
def step(flight, request):
    yield from chain_step(flight, request)


def drain(gcs, max_s: float = 1.0) -> None:
    """Read what the GCS socket holds (for at most max_s), keeping its STATUSTEXTs: while MAVSDK waits,
    telemetry at --speed fills the socket buffer and the kernel drops what comes next, texts included."""
    deadline = time.monotonic() + max_s
    while time.monotonic() < deadline:
        m = gcs.conn.recv_match(blocking=False)
        if m is None:
            return
        if m.get_type() == "STATUSTEXT" and m.get_srcComponent() == 1:
            gcs.statustexts.append(m.text)


def wait_text(gcs, fragment: str, timeout_s: float) -> None:
    """A STATUSTEXT containing fragment (seen already since the last drain, or arriving within timeout_s)."""
    if any(fragment in t for t in gcs.statustexts):
        return
    gcs.recv("STATUSTEXT", timeout_s, lambda m: fragment in m.text, f"STATUSTEXT '{fragment}'")


def inject(drone, loop, unit, ftype, what):
    loop.run(drone.failure.inject(getattr(drone.FailureUnit, unit), getattr(drone.FailureType, ftype), 0), 15,
             what)


def test_connect_and_enable_failure_injection(step):
    drone, loop, gcs = step["drone"], step["loop"], step["gcs"]
    loop.run(drone.connect(), 20, "connect")
    gcs.wait_heartbeat(10)
    loop.run(drone.param.set_param_int("SYS_FAILURE_EN", 1), 10, "SYS_FAILURE_EN = 1")
    assert loop.run(drone.param.get_param_int("SYS_FAILURE_EN"), 10, "read SYS_FAILURE_EN") == 1
    loop.run(first_match(drone.stream("health_all_ok"), lambda ok: ok, "health_all_ok"), 20, "health_all_ok True")
    st = gcs.recv("SYS_STATUS", 5)
    assert st.onboard_control_sensors_health & SENSOR_GPS, "GPS healthy before the failure"
    gps = gcs.recv("GPS_RAW_INT", 5)
    assert gps.fix_type == 3 and gps.satellites_visible == 10


def test_takeoff(step):
    drone, loop = step["drone"], step["loop"]
    # Slow descents (the ranges' minimums), so the fallback's landing lasts long enough to restore the GPS.
    loop.run(drone.param.set_param_float("MPC_Z_VEL_MAX_DN", 0.5), 10, "MPC_Z_VEL_MAX_DN = 0.5")
    loop.run(drone.param.set_param_float("MPC_LAND_SPEED", 0.2), 10, "MPC_LAND_SPEED = 0.2")
    loop.run(drone.action.set_takeoff_altitude(TAKEOFF_ALT_M), 10, "set_takeoff_altitude")
    loop.run(drone.action.arm(), 10, "arm")
    loop.run(drone.action.takeoff(), 10, "takeoff")
    loop.run(first_match(drone.stream("position"), lambda p: abs(p.relative_altitude_m - TAKEOFF_ALT_M) < 0.5,
                         "at takeoff altitude"), wall_s(40, 30), f"relative altitude {TAKEOFF_ALT_M} +- 0.5 m")
    loop.run(first_match(drone.stream("flight_mode"), lambda m: m == drone.FlightMode.HOLD, "HOLD"), GCS_WAIT_S,
             "flight mode HOLD after takeoff")


def test_gps_off_mid_flight_falls_back_to_land(step):
    drone, loop, gcs = step["drone"], step["loop"], step["gcs"]
    drain(gcs)
    gcs.statustexts.clear()
    inject(drone, loop, "SENSOR_GPS", "OFF", "inject GPS OFF (must be accepted)")
    # The other link first, read in order from its socket while it is fresh: the texts, no fix, the health
    # bit; dead reckoning for EKF2_NOAID_TOUT (5 s), then the position is invalid and the mode falls back
    # to Land (Descend, shown as AUTO.LAND).
    wait_text(gcs, "Failure injected: gps", GCS_WAIT_S)
    wait_text(gcs, "GPS lost", GCS_WAIT_S)
    gcs.recv("GPS_RAW_INT", GCS_WAIT_S, lambda m: m.fix_type == 0 and m.satellites_visible == 0,
             "GPS_RAW_INT without a fix")
    gcs.recv("SYS_STATUS", GCS_WAIT_S, lambda m: not m.onboard_control_sensors_health & SENSOR_GPS,
             "SYS_STATUS with the GPS health bit cleared")
    assert gcs.recv("SYS_STATUS", 5).onboard_control_sensors_present & SENSOR_GPS, "the GPS is still present"
    gcs.recv("ESTIMATOR_STATUS", GCS_WAIT_S, lambda m: not m.flags & EST_POS_HORIZ_ABS and m.flags & EST_CONST_POS_MODE,
             "ESTIMATOR_STATUS without a horizontal position")
    gcs.recv("HEARTBEAT", GCS_WAIT_S, lambda m: m.custom_mode == AUTO_LAND, "HEARTBEAT in AUTO.LAND")
    wait_text(gcs, "Failsafe activated", GCS_WAIT_S)
    # MAVSDK sees the same, and the vehicle descending.
    loop.run(first_match(drone.stream("flight_mode"), lambda m: m == drone.FlightMode.LAND, "LAND"), GCS_WAIT_S,
             "MAVSDK flight mode LAND")
    pos = loop.run(first_match(drone.stream("position_velocity_ned"), lambda pv: pv.velocity.down_m_s > 0.1,
                               "descending"), GCS_WAIT_S, "descending in the fallback")
    assert pos.position.down_m < -1.0, "still in the air"


def test_gps_ok_restores(step):
    drone, loop, gcs = step["drone"], step["loop"], step["gcs"]
    drain(gcs)
    gcs.statustexts.clear()
    inject(drone, loop, "SENSOR_GPS", "OK", "inject GPS OK")
    # Back to the mode the fallback replaced (PX4's mode fallback clears with its condition), still flying.
    loop.run(first_match(drone.stream("flight_mode"), lambda m: m == drone.FlightMode.HOLD, "HOLD"), GCS_WAIT_S,
             "MAVSDK flight mode HOLD")
    assert loop.run(first_match(drone.stream("in_air"), lambda a: True, "in_air"), 5, "in_air"), "still flying"
    gcs.recv("GPS_RAW_INT", GCS_WAIT_S, lambda m: m.fix_type == 3, "GPS_RAW_INT with a 3D fix again")
    gcs.recv("SYS_STATUS", GCS_WAIT_S, lambda m: m.onboard_control_sensors_health & SENSOR_GPS,
             "SYS_STATUS GPS health bit set again")
    gcs.recv("ESTIMATOR_STATUS", GCS_WAIT_S, lambda m: m.flags & EST_POS_HORIZ_ABS, "ESTIMATOR_STATUS position valid")
    gcs.recv("HEARTBEAT", GCS_WAIT_S, lambda m: m.custom_mode == AUTO_LOITER, "HEARTBEAT back in AUTO.LOITER")
    wait_text(gcs, "GPS regained", GCS_WAIT_S)
    wait_text(gcs, "failsafe cleared", GCS_WAIT_S)


def test_unsupported_combinations(step):
    drone, loop = step["drone"], step["loop"]
    for unit, ftype in [("SENSOR_GPS", "GARBAGE"), ("SENSOR_MAG", "DELAYED"), ("SENSOR_OPTICAL_FLOW", "OFF")]:
        with pytest.raises(drone.errors()) as err:
            inject(drone, loop, unit, ftype, f"inject {unit} {ftype}")
        assert drone.error_result(err.value) == "UNSUPPORTED", (unit, ftype)


def test_baro_off_falls_back_to_gnss_height_and_keeps_the_mode(step):
    drone, loop, gcs = step["drone"], step["loop"], step["gcs"]
    drain(gcs)
    gcs.statustexts.clear()
    loop.run(drone.param.set_param_int("EKF2_HGT_REF", 0), 10, "EKF2_HGT_REF = 0 (barometer)")
    wait_text(gcs, "Height source: barometer", GCS_WAIT_S)
    drain(gcs)
    gcs.statustexts.clear()
    inject(drone, loop, "SENSOR_BARO", "OFF", "inject BARO OFF")
    gcs.recv("SYS_STATUS", GCS_WAIT_S, lambda m: not m.onboard_control_sensors_health & SENSOR_BARO,
             "SYS_STATUS baro health bit cleared")
    wait_text(gcs, "Height source: GNSS", GCS_WAIT_S)
    hb = gcs.recv("HEARTBEAT", 5)
    assert hb.custom_mode == AUTO_LOITER, "a baro loss changes no mode"
    drain(gcs)
    gcs.statustexts.clear()
    inject(drone, loop, "SENSOR_BARO", "OK", "inject BARO OK")
    wait_text(gcs, "Height source: barometer", GCS_WAIT_S)


def test_land_and_disarm(step):
    drone, loop = step["drone"], step["loop"]
    loop.run(drone.param.set_param_float("MPC_Z_VEL_MAX_DN", 1.5), 10, "MPC_Z_VEL_MAX_DN back to 1.5")
    loop.run(drone.param.set_param_float("MPC_LAND_SPEED", 0.7), 10, "MPC_LAND_SPEED back to 0.7")
    loop.run(drone.action.land(), 10, "land")
    loop.run(first_match(drone.stream("armed"), lambda a: not a, "disarmed"), wall_s(120, 60), "disarmed after landing")
