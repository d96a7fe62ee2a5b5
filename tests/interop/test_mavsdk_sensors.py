"""Sensor and ground-truth streams through both MAVSDK Python APIs (mavsdk_apis.py).

MAVSDK's Telemetry `set_rate_ground_truth`, `set_rate_imu`, `set_rate_scaled_imu`,
`set_rate_raw_gps` and `set_rate_odometry` (PX4's own MAVSDK suite calls the first before
anything else), then the rate each stream delivers, counted from the outside: the items MAVSDK
hands to this test over a window of vehicle time, the clock being a different message (ATTITUDE,
through MAVSDK's `attitude_euler`), so the count does not depend on the streams' own timestamps.
Then the values: the IMU at rest reads about -g on body z, ground truth is where
GLOBAL_POSITION_INT says (at rest and hovering), GPS and odometry agree with it.
"""

from __future__ import annotations

import asyncio
import math

import pytest

from conftest import HOME_AMSL_M, HOME_LAT, HOME_LON, first_match, ne_of, wall_s
from mavsdk_apis import KINDS, chain_step, flight_session

G = 9.81
HOVER_ALT_M = 5.0
# Requested rates (Hz), distinct so a stream answering at another's rate is caught. PX4's suite
# asks for ground truth at 15 Hz.
RATES = {"ground_truth": 15.0, "imu": 40.0, "scaled_imu": 25.0, "raw_gps": 5.0, "odometry": 20.0}
WINDOW_S = 8.0  # vehicle seconds counted
TOLERANCE = 0.10  # the acceptance criterion: within 10 % of the requested rate
PLUGINS = ("telemetry", "action")


@pytest.fixture(scope="module", params=KINDS)
def flight(request, tmp_path_factory):
    with flight_session(request.param, tmp_path_factory, "sensors", PLUGINS) as state:
        state["drone"] = state["api"]
        yield state


@pytest.fixture
def step(flight, request):
    yield from chain_step(flight, request)


def take(drone, loop, name, n, timeout_s, what=None):
    """The next n items of a stream."""
    items = []

    def enough(x):
        items.append(x)
        return len(items) >= n

    loop.run(first_match(drone.stream(name), enough, name), timeout_s, what or f"{n} {name} updates")
    return items


async def count_in_window(drone, names, window_s, settle_s=1.0):
    """Items of each stream delivered while the vehicle clock runs `window_s` seconds, after
    `settle_s` to let the rates take effect. The clock is the latest ATTITUDE timestamp."""
    clock = {"t": None}
    stamps = {n: [] for n in names}

    async def tick():
        async for a in drone.stream("attitude_euler"):
            clock["t"] = a.timestamp_us * 1e-6

    async def consume(name):
        async for _ in drone.stream(name):
            if clock["t"] is not None:
                stamps[name].append(clock["t"])

    tasks = [asyncio.ensure_future(tick())] + [asyncio.ensure_future(consume(n)) for n in names]
    try:
        while clock["t"] is None:
            await asyncio.sleep(0.02)
        start = clock["t"] + settle_s
        end = start + window_s
        while clock["t"] < end + 0.5:
            await asyncio.sleep(0.02)
            for t in tasks:
                if t.done() and t.exception() is not None:
                    raise t.exception()
    finally:
        for t in tasks:
            t.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
    return {n: sum(1 for s in stamps[n] if start <= s < end) for n in names}


def test_connect_and_set_the_rates(step):
    drone, loop = step["drone"], step["loop"]
    loop.run(drone.connect(), 20, "connect")
    for name, hz in RATES.items():
        # Raises (the test fails naming the result) on anything but Success.
        loop.run(getattr(drone.telemetry, f"set_rate_{name}")(hz), 10, f"set_rate_{name}({hz})")


def test_imu_at_rest_reads_minus_g_on_body_z(step):
    drone, loop = step["drone"], step["loop"]
    for name in ("imu", "scaled_imu"):
        samples = take(drone, loop, name, 40, 15)
        z = [s.acceleration_frd.down_m_s2 for s in samples]
        x = [s.acceleration_frd.forward_m_s2 for s in samples]
        # Noise 0.1 m/s^2 per sample (PX4 SIH's level): each within 6 sigma, the mean within 0.05.
        assert all(abs(v + G) < 0.6 for v in z), f"{name} z: {z}"
        assert abs(sum(z) / len(z) + G) < 0.05, f"{name} mean z {sum(z) / len(z)}"
        assert abs(sum(x) / len(x)) < 0.05, f"{name} mean x {sum(x) / len(x)}"
        gyro = [abs(s.angular_velocity_frd.down_rad_s) for s in samples]
        assert max(gyro) < 0.06, f"{name} at rest, gyro noise 0.01 rad/s: {gyro}"
        mag = samples[-1].magnetic_field_frd
        assert mag.forward_gauss > 0.1 and mag.down_gauss > 0.3, f"{name}: Zurich's field, level, nose north: {mag}"
        stamps = [s.timestamp_us for s in samples]
        assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps), f"{name} timestamps {stamps}"


def test_ground_truth_at_rest_is_home_and_global_position(step):
    drone, loop = step["drone"], step["loop"]
    gt = take(drone, loop, "ground_truth", 3, 15)[-1]
    pos = take(drone, loop, "position", 1, 10)[-1]
    assert abs(gt.latitude_deg - HOME_LAT) < 1e-7 and abs(gt.longitude_deg - HOME_LON) < 1e-7, gt
    assert abs(gt.absolute_altitude_m - HOME_AMSL_M) < 0.01, gt
    # GLOBAL_POSITION_INT is the same true state (1e-7 deg and 1 mm quantisation).
    assert abs(gt.latitude_deg - pos.latitude_deg) < 2e-7 and abs(gt.longitude_deg - pos.longitude_deg) < 2e-7
    assert abs(gt.absolute_altitude_m - pos.absolute_altitude_m) < 0.002


def test_take_off_to_hover(step):
    drone, loop = step["drone"], step["loop"]
    loop.run(drone.action.set_takeoff_altitude(HOVER_ALT_M), 10, "set_takeoff_altitude")
    loop.run(drone.action.arm(), 10, "arm")
    loop.run(drone.action.takeoff(), 10, "takeoff")
    loop.run(first_match(drone.stream("position"), lambda p: abs(p.relative_altitude_m - HOVER_ALT_M) < 0.05,
                         "hover"), wall_s(40, 30), f"hovering at {HOVER_ALT_M} +- 0.05 m")


def test_streams_deliver_the_requested_rates(step):
    drone, loop = step["drone"], step["loop"]
    counts = loop.run(count_in_window(drone, list(RATES), WINDOW_S), wall_s(WINDOW_S + 3, 30),
                      f"counting {list(RATES)} over {WINDOW_S} s of vehicle time")
    rates = {n: counts[n] / WINDOW_S for n in RATES}
    print(f"{step['api'].name}: delivered over {WINDOW_S} s of vehicle time (Hz): {rates}")
    off = {n: (rates[n], RATES[n]) for n in RATES if abs(rates[n] - RATES[n]) > TOLERANCE * RATES[n]}
    assert not off, f"delivered vs requested (Hz): {off}; all: {rates}"


def test_ground_truth_gps_and_odometry_agree_in_the_hover(step):
    drone, loop = step["drone"], step["loop"]
    gt = take(drone, loop, "ground_truth", 2, 10)[-1]
    pos = take(drone, loop, "position", 1, 10)[-1]
    # Both are true-state messages (HIL_STATE_QUATERNION, GLOBAL_POSITION_INT), read at different
    # moments; the vehicle flies on its estimate (SIM_NAV_SRC 1, the default), so it wanders by
    # the estimation error, about 7 cm at most in a hover (docs/nav.md): bounded here at 0.2 m.
    n, e = ne_of(gt.latitude_deg, gt.longitude_deg, pos.latitude_deg, pos.longitude_deg)
    assert math.hypot(n, e) < 0.2 and abs(gt.absolute_altitude_m - pos.absolute_altitude_m) < 0.2, (gt, pos)
    assert abs(gt.absolute_altitude_m - (HOME_AMSL_M + HOVER_ALT_M)) < 0.2, gt
    gps = take(drone, loop, "raw_gps", 3, 10)
    for g in gps:
        n, e = ne_of(g.latitude_deg, g.longitude_deg, gt.latitude_deg, gt.longitude_deg)
        # GPS noise 0.025 m per horizontal axis, 0.037 m vertical (stationary 1 sigma), read
        # against a truth sample up to a few hundred ms older while the vehicle moves by its
        # estimation error: 0.3 m bounds.
        assert math.hypot(n, e) < 0.3 and abs(g.absolute_altitude_m - gt.absolute_altitude_m) < 0.3, g
        assert (round(g.hdop, 2), round(g.vdop, 2)) == (0.7, 1.1), g
    od = take(drone, loop, "odometry", 2, 10)[-1]
    assert abs(od.position_body.z_m + HOVER_ALT_M) < 0.1, od
    assert abs(od.q.w) > 0.999, f"level, heading north: {od.q}"
