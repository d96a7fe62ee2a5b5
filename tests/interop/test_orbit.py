"""Orbit (MAV_CMD_DO_ORBIT, PX4's POSCTL.ORBIT) driven by real clients, checked from telemetry.

With both MAVSDK Python APIs (mavsdk_apis.py): take off, `action.do_orbit` (COMMAND_INT: radius,
speed, yaw behaviour 0, centre 20 m north of home, absolute altitude). From pymavlink on the GCS
link: the HEARTBEAT shows PX4's Orbit mode (custom_mode 0x01030000, base_mode 17 + armed),
ORBIT_EXECUTION_STATUS carries the orbit, and once on the circle the vehicle stays within 1 m of
the radius, turns clockwise at the commanded v / r within 10 %, and faces the centre. Then
`action.hold()` leaves Orbit (ORBIT_EXECUTION_STATUS stops), and a pymavlink COMMAND_LONG orbit
about the current position (NaN centre and altitude, negative radius) circles counter-clockwise.
"""

from __future__ import annotations

import math

import pytest

from conftest import HOME_AMSL_M, MavClient, mavlink, ne_of, offset_latlon, wall_s
from mavsdk_apis import KINDS, connected_flight_session

PLUGINS = ("telemetry", "action")
PX4_ORBIT = 0x01030000
PX4_HOLD = 0x03040000
ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED


@pytest.fixture(params=KINDS)
def flight(request, tmp_path_factory):
    with connected_flight_session(request.param, tmp_path_factory, "orbit", PLUGINS) as state:
        yield state


async def take_off(api, alt_m: float) -> None:
    async for h in api.stream("health"):
        if h.is_armable and h.is_global_position_ok and h.is_home_position_ok:
            break
    await api.action.set_takeoff_altitude(alt_m)
    await api.action.arm()
    await api.action.takeoff()
    async for p in api.stream("position"):
        if p.relative_altitude_m > alt_m - 0.3:
            return


def wait_mode(gcs: MavClient, custom_mode: int, vehicle_s: float = 5.0):
    return gcs.recv("HEARTBEAT", wall_s(vehicle_s), lambda m: m.custom_mode == custom_mode,
                    f"HEARTBEAT custom_mode {custom_mode:#x}")


def circle_samples(gcs: MavClient, centre: tuple[float, float], radius_m: float, vehicle_s: float):
    """GLOBAL_POSITION_INT samples (t s, north, east, heading rad) over vehicle_s seconds, taken
    once the vehicle has been within 0.5 m of the radius for 2 s (the approach is over)."""
    on_since = None

    def on_circle(m):
        nonlocal on_since
        n, e = ne_of(m.lat * 1e-7, m.lon * 1e-7)
        d = math.hypot(n - centre[0], e - centre[1])
        t = m.time_boot_ms * 1e-3
        if abs(d - radius_m) > 0.5:
            on_since = None
        elif on_since is None:
            on_since = t
        return on_since is not None and t - on_since >= 2.0

    gcs.recv("GLOBAL_POSITION_INT", wall_s(60.0), on_circle, f"on the {radius_m} m circle for 2 s")
    samples = []
    first = None

    def collect(m):
        nonlocal first
        t = m.time_boot_ms * 1e-3
        first = t if first is None else first
        n, e = ne_of(m.lat * 1e-7, m.lon * 1e-7)
        samples.append((t, n, e, math.radians(m.hdg / 100.0)))
        return t - first >= vehicle_s

    gcs.recv("GLOBAL_POSITION_INT", wall_s(vehicle_s + 5.0), collect, f"{vehicle_s} s on the circle")
    return samples


def check_circle(samples, centre, radius_m: float, speed_mps: float, clockwise: bool, face_centre: bool):
    worst_r = 0.0
    worst_yaw = 0.0
    turned = 0.0
    prev = None
    for t, n, e, hdg in samples:
        dn, de = n - centre[0], e - centre[1]
        worst_r = max(worst_r, abs(math.hypot(dn, de) - radius_m))
        bearing = math.atan2(de, dn)  # from the centre, clockwise from north
        if prev is not None:
            turned += (bearing - prev + math.pi) % (2 * math.pi) - math.pi
        prev = bearing
        if face_centre:
            to_centre = math.atan2(-de, -dn)
            worst_yaw = max(worst_yaw, abs((hdg - to_centre + math.pi) % (2 * math.pi) - math.pi))
    duration = samples[-1][0] - samples[0][0]
    rate = turned / duration
    want = (1.0 if clockwise else -1.0) * speed_mps / radius_m
    print(f"orbit r={radius_m} v={speed_mps}: worst radius error {worst_r:.3f} m, rate {rate:.4f} rad/s "
          f"(want {want:.4f}), worst heading error {math.degrees(worst_yaw):.1f} deg")
    assert worst_r < 1.0, f"off the {radius_m} m radius by {worst_r:.2f} m"
    assert abs(rate - want) <= 0.1 * abs(want), f"angular rate {rate:.4f} rad/s, want {want:.4f}"
    if face_centre:
        assert math.degrees(worst_yaw) < 10.0, f"heading off the centre by {math.degrees(worst_yaw):.1f} deg"
    return rate


def test_do_orbit_circles_the_centre_then_hold_and_a_command_long_orbit(flight):
    api, loop, gcs = flight["api"], flight["loop"], flight["gcs"]
    (yaw_behaviour,) = api.types("action", "OrbitYawBehavior")
    loop.run(take_off(api, 10.0), wall_s(30.0), "take off to 10 m")

    centre = (20.0, 0.0)
    lat, lon = offset_latlon(*centre)
    radius_m, speed_mps = 8.0, 2.0
    loop.run(api.action.do_orbit(radius_m, speed_mps, yaw_behaviour.HOLD_FRONT_TO_CIRCLE_CENTER, lat, lon,
                                 HOME_AMSL_M + 10.0), 10, "do_orbit")
    hb = wait_mode(gcs, PX4_ORBIT)
    assert hb.base_mode & ~ARMED == 17 and hb.base_mode & ARMED, f"base_mode {hb.base_mode}"
    st = gcs.recv("ORBIT_EXECUTION_STATUS", wall_s(5.0))
    assert st.radius == pytest.approx(radius_m)
    assert st.frame == mavlink.MAV_FRAME_GLOBAL
    assert abs(st.x - round(lat * 1e7)) <= 1 and abs(st.y - round(lon * 1e7)) <= 1, (st.x, st.y)
    assert st.z == pytest.approx(HOME_AMSL_M + 10.0, abs=0.01)

    samples = circle_samples(gcs, centre, radius_m, 15.0)
    check_circle(samples, centre, radius_m, speed_mps, clockwise=True, face_centre=True)

    # Hold: out of Orbit, no more ORBIT_EXECUTION_STATUS.
    loop.run(api.action.hold(), 10, "hold")
    wait_mode(gcs, PX4_HOLD)
    seen = []
    try:
        gcs.recv(["ORBIT_EXECUTION_STATUS", "HEARTBEAT"], wall_s(3.0),
                 lambda m: seen.append(m.get_type()) and False)
    except AssertionError:
        pass
    assert "HEARTBEAT" in seen and "ORBIT_EXECUTION_STATUS" not in seen[1:], seen

    # COMMAND_LONG: radius -5 (counter-clockwise), 1.5 m/s, centre and altitude NaN: about here.
    here = gcs.recv("GLOBAL_POSITION_INT", wall_s(2.0))
    c2 = ne_of(here.lat * 1e-7, here.lon * 1e-7)
    nan = math.nan
    ack = gcs.command_long(mavlink.MAV_CMD_DO_ORBIT, (-5.0, 1.5, 0.0, nan, nan, nan, nan))
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED, f"{ack.result} {gcs.statustexts[-3:]}"
    wait_mode(gcs, PX4_ORBIT)
    st = gcs.recv("ORBIT_EXECUTION_STATUS", wall_s(5.0))
    assert st.radius == pytest.approx(-5.0)
    assert st.z == pytest.approx(here.alt * 1e-3, abs=0.5)
    samples = circle_samples(gcs, c2, 5.0, 12.0)
    check_circle(samples, c2, 5.0, 1.5, clockwise=False, face_centre=True)
