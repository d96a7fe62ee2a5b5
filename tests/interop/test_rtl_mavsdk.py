"""Return with rally points and the battery through MAVSDK, with both Python APIs (mavsdk_apis.py):
Telemetry.battery reports the 4S pack (voltage, remaining, current under load);
Action.set_return_to_launch_altitude sets RTL_RETURN_ALT and reads it back; rally points go up with
MissionRaw.upload_rally_points; Action.return_to_launch from 80 m north lands at the rally point 50 m
north (closer than home, RTL_TYPE 0) after climbing to the return altitude. Checked from telemetry.
"""

from __future__ import annotations

import math

import pytest

from conftest import first_match, ne_of, offset_latlon, wall_s
from mavsdk_apis import KINDS, chain_step, flight_session

PLUGINS = ("telemetry", "action", "mission_raw")
RALLY_NE = (50.0, 0.0)
RTL_ALT_M = 18.0


@pytest.fixture(scope="module", params=KINDS)
def flight(request, tmp_path_factory):
    with flight_session(request.param, tmp_path_factory, "rtl", PLUGINS) as state:
        state["api"].use_types("telemetry", "LandedState")
        yield state


@pytest.fixture
def step(flight, request):
    yield from chain_step(flight, request)


def test_connect_and_battery(step):
    api, loop = step["api"], step["loop"]
    loop.run(api.connect(), 20, "connect")
    b = loop.run(first_match(api.stream("battery"), lambda b: b.voltage_v > 1.0, "battery"), 20, "battery")
    assert abs(b.voltage_v - 16.2) < 0.05, b.voltage_v
    assert b.remaining_percent in (100.0, 1.0), b.remaining_percent


def test_return_altitude_and_rally_points(step):
    api, loop = step["api"], step["loop"]
    loop.run(api.action.set_return_to_launch_altitude(RTL_ALT_M), 10, "set RTL altitude")
    got = loop.run(api.action.get_return_to_launch_altitude(), 10, "get RTL altitude")
    assert abs(got - RTL_ALT_M) < 1e-3
    (item,) = api.types("mission_raw", "MissionItem")
    lat, lon = offset_latlon(*RALLY_NE)
    rally = item(seq=0, frame=6, command=5100, current=1, autocontinue=0, param1=0.0, param2=0.0, param3=0.0,
                 param4=0.0, x=int(round(lat * 1e7)), y=int(round(lon * 1e7)), z=0.0, mission_type=2)
    loop.run(api.mission_raw.upload_rally_points([rally]), 20, "upload rally points")


def test_take_off_and_fly_north(step):
    api, loop = step["api"], step["loop"]
    loop.run(api.action.set_takeoff_altitude(8.0), 10, "takeoff altitude")
    loop.run(api.action.arm(), 10, "arm")
    loop.run(api.action.takeoff(), 10, "takeoff")
    loop.run(first_match(api.stream("position"), lambda p: p.relative_altitude_m > 7.7, "8 m"), wall_s(30), "climb")
    lat, lon = offset_latlon(80.0, 0.0)
    loop.run(api.action.goto_location(lat, lon, 488.0 + 8.0, float("nan")), 10, "goto")

    def there(p):
        n, e = ne_of(p.latitude_deg, p.longitude_deg)
        return math.hypot(n - 80.0, e) < 1.0

    loop.run(first_match(api.stream("position"), there, "80 m north"), wall_s(40), "fly north")
    b = loop.run(first_match(api.stream("battery"), lambda b: True, "battery"), 10, "battery in flight")
    assert 12.0 < b.current_battery_a < 25.0, b.current_battery_a
    assert b.voltage_v < 16.15, f"sags under load: {b.voltage_v}"


def test_return_lands_at_the_rally_point(step):
    api, loop = step["api"], step["loop"]
    loop.run(api.action.return_to_launch(), 10, "return_to_launch")
    top = [0.0]

    def landed(p):
        top[0] = max(top[0], p.relative_altitude_m)
        return p.relative_altitude_m < 0.2 and top[0] > 10.0

    p = loop.run(first_match(api.stream("position"), landed, "landed"), wall_s(120, 60), "return and land")
    n, e = ne_of(p.latitude_deg, p.longitude_deg)
    assert math.hypot(n - RALLY_NE[0], e - RALLY_NE[1]) < 1.5, f"landed at ({n:.1f}, {e:.1f})"
    assert abs(top[0] - RTL_ALT_M) < 0.7, f"return altitude {top[0]:.2f} m"
    loop.run(first_match(api.stream("armed"), lambda a: not a, "disarmed"), wall_s(20), "disarm")
