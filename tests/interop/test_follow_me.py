"""Follow-me (AUTO.FOLLOW_TARGET) against the real vehicle: MAVSDK's FollowMe plugin with both
Python APIs following a target that moves north at 2 m/s, and pymavlink with FOLLOW_TARGET,
DO_SET_MODE and the FLW_TGT_* parameters (mode requirements, a velocity-only stream, the follow
angle, the stream's loss). Reports and commands go on the API link; what the vehicle does is read
on the GCS link.
"""

from __future__ import annotations

import asyncio
import math
import threading
import time

import pytest

from conftest import HOME_AMSL_M, SPEED, Loop, MavClient, Sitl, mavlink, offset_latlon, wall_s
from mavsdk_apis import KINDS, GrpcApi, NativeApi, chain_step

PX4_FOLLOW = (4 << 16) | (8 << 24)
PX4_HOLD = (4 << 16) | (3 << 24)
ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
SPEED_MPS = 2.0
FOLLOW_HEIGHT_M = 10.0
FOLLOW_DISTANCE_M = 8.0


def drain(client: MavClient) -> None:
    """Drop what the socket buffered while another client ran."""
    for _ in range(20000):  # bounded
        if client.conn.recv_match(blocking=False) is None:
            break


def newest(client: MavClient, mtype: str, timeout_s: float = 5.0, cond=lambda m: True, what=None):
    """The newest `mtype` (the socket buffers while another client runs), then the first matching one."""
    drain(client)
    return client.recv(mtype, timeout_s, cond, what)


def vehicle_s(client: MavClient) -> float:
    """The vehicle's time (s since boot, ATTITUDE.time_boot_ms): the test's clock, so that a busy
    host, which slows the vehicle below its speed factor, changes nothing."""
    return newest(client, "ATTITUDE").time_boot_ms * 1e-3


def sleep_vehicle(client: MavClient, seconds: float) -> None:
    """Block until `seconds` of vehicle time have passed (bounded in wall time)."""
    t0 = vehicle_s(client)
    deadline = time.monotonic() + wall_s(seconds, 5.0)
    while vehicle_s(client) - t0 < seconds:
        assert time.monotonic() < deadline, f"{seconds} s of vehicle time did not pass"
        time.sleep(0.02)


class GcsMonitor:
    """Reads the GCS link in a thread and keeps the newest HEARTBEAT, LOCAL_POSITION_NED and ATTITUDE,
    so that the MAVSDK event loop never waits on pymavlink and the test's clock is the vehicle's
    (ATTITUDE.time_boot_ms): a busy host, which slows the vehicle below its speed factor, changes
    nothing."""

    TYPES = ["HEARTBEAT", "LOCAL_POSITION_NED", "ATTITUDE"]

    def __init__(self, client: MavClient):
        self.client = client
        self.latest: dict = {}
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        deadline = time.monotonic() + 600  # bounded
        while not self._stop.is_set() and time.monotonic() < deadline:
            m = self.client.conn.recv_match(type=self.TYPES, blocking=True, timeout=0.1)
            if m is not None and m.get_srcComponent() == 1:
                with self._lock:
                    self.latest[m.get_type()] = m

    def get(self, mtype: str):
        with self._lock:
            return self.latest.get(mtype)

    def vehicle_s(self) -> float:
        att = self.get("ATTITUDE")
        return att.time_boot_ms * 1e-3 if att is not None else 0.0

    def wait(self, mtype: str, cond, timeout_s: float, what: str):
        """The newest `mtype` once it satisfies cond (AssertionError after timeout_s wall seconds)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            m = self.get(mtype)
            if m is not None and cond(m):
                return m
            time.sleep(0.01)
        raise AssertionError(f"no {what} within {timeout_s:.1f} s (last: {self.get(mtype)})")

    async def wait_vehicle(self, seconds: float) -> None:
        """Let `seconds` of vehicle time pass (bounded in wall time)."""
        t0 = self.vehicle_s()
        deadline = time.monotonic() + wall_s(seconds, 5.0)
        while self.vehicle_s() - t0 < seconds:
            assert time.monotonic() < deadline, f"{seconds} s of vehicle time did not pass"
            await asyncio.sleep(0.01)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)


# ------------------------------------------------------------------ MAVSDK FollowMe, both APIs


# The MAVSDK flights run the vehicle at most 2x: at 4x on a loaded 2-core host the vehicle falls behind
# its speed factor in bursts and MAVSDK's follow-me session with it (the target app here paces itself
# on the vehicle's clock, but MAVSDK's own timers are on the wall clock).
MAVSDK_SPEED = min(SPEED, 2.0)


@pytest.fixture(scope="module", params=KINDS)
def flight(request, tmp_path_factory):
    name = f"follow-{request.param}"
    workdir = tmp_path_factory.mktemp(name)
    sitl = Sitl(workdir, name, speed=MAVSDK_SPEED).start()
    loop = Loop()
    api = None
    gcs = mon = None
    try:
        api = (NativeApi if request.param == "native" else GrpcApi)(sitl, workdir, ("telemetry", "action", "follow_me"))
        gcs = MavClient(sitl.gcs_port)
        mon = GcsMonitor(gcs)
        yield {"api": api, "loop": loop, "sitl": sitl, "failed": None, "gcs": gcs, "mon": mon}
    finally:
        if mon is not None:
            mon.close()
        if gcs is not None:
            gcs.close()
        if api is not None:
            api.close()
        loop.close()
        sitl.stop()


@pytest.fixture
def step(flight, request):
    yield from chain_step(flight, request)


def test_mavsdk_take_off_and_start_follow_me(step):
    drone, loop, mon = step["api"], step["loop"], step["mon"]
    loop.run(drone.connect(), 20, "connect")
    mon.wait("HEARTBEAT", lambda m: True, 10, "HEARTBEAT")
    loop.run(drone.action.set_takeoff_altitude(FOLLOW_HEIGHT_M), 10, "set_takeoff_altitude")
    loop.run(drone.action.arm(), 10, "arm")
    loop.run(drone.action.takeoff(), 10, "takeoff")
    mon.wait("LOCAL_POSITION_NED", lambda m: -m.z > FOLLOW_HEIGHT_M - 0.5, wall_s(20, 30), "at 10 m")
    mon.wait("HEARTBEAT", lambda m: m.custom_mode == PX4_HOLD, wall_s(10), "Hold after the takeoff")
    Config, TargetLocation = drone.types("follow_me", "Config", "TargetLocation")
    step["TargetLocation"] = TargetLocation
    config = Config(follow_height_m=FOLLOW_HEIGHT_M, follow_distance_m=FOLLOW_DISTANCE_M, responsiveness=0.1,
                    altitude_mode=Config.FollowAltitudeMode.CONSTANT, max_tangential_vel_m_s=5.0,
                    follow_angle_deg=180.0)
    loop.run(drone.follow_me.set_config(config), 10, "set_config")
    loop.run(drone.follow_me.start(), 10, "follow_me start")
    hb = mon.wait("HEARTBEAT", lambda m: m.custom_mode == PX4_FOLLOW, 5, "HEARTBEAT AUTO.FOLLOW_TARGET")
    # PX4's base mode for Follow Target: custom | stabilize (no AUTO/GUIDED flags), armed.
    assert hb.base_mode == 1 | 16 | 128, hb.base_mode


def test_mavsdk_follows_a_target_moving_north_from_behind(step):
    drone, loop, mon, TargetLocation = step["api"], step["loop"], step["mon"], step["TargetLocation"]
    p = mon.get("LOCAL_POSITION_NED")
    start_n, start_e = p.x, p.y
    t0 = mon.vehicle_s()

    def target_n() -> float:
        # The target walks north at 2 m/s of vehicle time from under the vehicle.
        return start_n + SPEED_MPS * (mon.vehicle_s() - t0)

    async def walk(seconds: float):
        # The target app: a new location every vehicle second (MAVSDK sends each at once).
        for _ in range(int(seconds * 20)):  # bounded
            if mon.vehicle_s() - t0 >= seconds:
                return
            lat, lon = offset_latlon(target_n(), start_e)
            await drone.follow_me.set_target_location(TargetLocation(
                latitude_deg=lat, longitude_deg=lon, absolute_altitude_m=HOME_AMSL_M,
                velocity_x_m_s=SPEED_MPS, velocity_y_m_s=0.0, velocity_z_m_s=0.0))
            await mon.wait_vehicle(1.0)

    loop.run(walk(40.0), wall_s(40, 30), "target walking 40 s")
    p = mon.get("LOCAL_POSITION_NED")
    behind = target_n() - p.x
    # Behind the target by the follow distance (the estimator predicts between the reports).
    assert abs(behind - FOLLOW_DISTANCE_M) < 3.0, f"{behind:.1f} m behind the target, want {FOLLOW_DISTANCE_M}"
    assert abs(p.y - start_e) < 1.5, f"{p.y - start_e:.1f} m off the target's track"
    assert abs(-p.z - FOLLOW_HEIGHT_M) < 1.0, f"height {-p.z:.1f} m"
    assert abs(p.vx - SPEED_MPS) < 0.5 and abs(p.vy) < 0.5, (p.vx, p.vy)
    att = mon.get("ATTITUDE")
    assert abs(math.degrees(att.yaw)) < 10.0, f"heading {math.degrees(att.yaw):.1f} deg, want north (at the target)"
    step["hold_n"] = p.x


def test_mavsdk_stop_holds_then_land(step):
    drone, loop, mon = step["api"], step["loop"], step["mon"]
    # MAVSDK repeats the last location at 1 Hz (wall) while the mode is on: stop() leaves the
    # mode (Hold), and the vehicle comes to rest.
    loop.run(drone.follow_me.stop(), 10, "follow_me stop")
    mon.wait("HEARTBEAT", lambda m: m.custom_mode == PX4_HOLD, 5, "HEARTBEAT HOLD after stop")
    loop.run(mon.wait_vehicle(6.0), wall_s(6), "holding")
    p = mon.get("LOCAL_POSITION_NED")
    assert math.hypot(p.vx, p.vy) < 0.3, (p.vx, p.vy)
    loop.run(drone.action.land(), 10, "land")
    mon.wait("HEARTBEAT", lambda m: not m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED, wall_s(60),
             "disarmed after landing")


# ------------------------------------------------------------------ pymavlink: FOLLOW_TARGET itself


def follow_target(client: MavClient, t_ms: int, north_m: float, east_m: float, alt_amsl_m: float,
                  vel=(math.nan, math.nan, math.nan), lat_lon=None):
    lat, lon = lat_lon if lat_lon is not None else offset_latlon(north_m, east_m)
    client.mav.follow_target_send(t_ms, 1, int(round(lat * 1e7)), int(round(lon * 1e7)), alt_amsl_m, list(vel),
                                  [math.nan] * 3, [1.0, math.nan, math.nan, math.nan], [math.nan] * 3,
                                  [math.nan] * 3, 0)


def command(client: MavClient, cmd: int, params):
    """COMMAND_LONG and its ACK (what the socket buffered before is dropped first)."""
    drain(client)
    return client.command_long(cmd, params, target=(1, 1), timeout_s=3.0)


def set_mode_follow(client: MavClient):
    return command(client, mavlink.MAV_CMD_DO_SET_MODE, (1, 4, 8))


def param_set_float(client: MavClient, name: str, value: float):
    drain(client)
    echo = client.param_set(name, value, mavlink.MAV_PARAM_TYPE_REAL32)
    assert abs(echo.param_value - value) < 1e-4, (name, echo.param_value)


def test_pymavlink_follow_target_stream(sitl):
    api, gcs = MavClient(sitl.api_port), MavClient(sitl.gcs_port)
    try:
        api.wait_heartbeat(10)
        gcs.wait_heartbeat(10)
        # FLW_TGT_ALT_M is INT32 (MAVSDK sets it with set_param_int), the rest REAL32.
        alt_m = api.param_get("FLW_TGT_ALT_M")
        assert alt_m.param_type == mavlink.MAV_PARAM_TYPE_INT32
        assert api.param_get("FLW_TGT_DST").param_type == mavlink.MAV_PARAM_TYPE_REAL32
        drain(api)
        refused = api.param_set("FLW_TGT_HT", 5.0, mavlink.MAV_PARAM_TYPE_REAL32)
        assert abs(refused.param_value - 8.0) < 1e-6, "FLW_TGT_HT below PX4's minimum 8 m is refused"
        # Follow Me can be selected on the ground, but it is no mode to arm in (PX4's "prevent arming").
        assert set_mode_follow(api).result == ACCEPTED
        newest(gcs, "HEARTBEAT", 5, lambda m: m.custom_mode == PX4_FOLLOW, "HEARTBEAT FOLLOW on the ground")
        ack = command(api, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1,))
        assert ack.result == mavlink.MAV_RESULT_DENIED, ack
        # Take off in Hold, then follow a stationary target 20 m north, from its right (90 deg).
        assert command(api, mavlink.MAV_CMD_DO_SET_MODE, (1, 4, 3)).result == ACCEPTED
        assert command(api, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1,)).result == ACCEPTED
        assert command(api, mavlink.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, math.nan, math.nan, math.nan, HOME_AMSL_M + 10.0)).result == ACCEPTED
        newest(gcs, "HEARTBEAT", wall_s(25, 30), lambda m: m.custom_mode == PX4_HOLD and m.base_mode & 128,
               "Hold after the takeoff")
        newest(gcs, "LOCAL_POSITION_NED", wall_s(10), lambda m: -m.z > 9.0, "at 10 m")
        param_set_float(api, "FLW_TGT_FA", 90.0)
        param_set_float(api, "FLW_TGT_HT", 12.0)
        assert set_mode_follow(api).result == ACCEPTED
        # Velocity only (MAVSDK sends an unset latitude as INT32_MIN): nothing to follow, it holds.
        here = newest(gcs, "LOCAL_POSITION_NED")
        for i in range(8):
            api.mav.follow_target_send(i * 1000, 2, -(2 ** 31), -(2 ** 31), math.nan, [2.0, 1.0, 0.5],
                                       [math.nan] * 3, [1.0, math.nan, math.nan, math.nan], [math.nan] * 3,
                                       [math.nan] * 3, 0)
            sleep_vehicle(gcs, 1.0)
        p = newest(gcs, "LOCAL_POSITION_NED")
        assert math.hypot(p.x - here.x, p.y - here.y) < 1.0 and abs(p.z - here.z) < 1.0, \
            ("moved on a velocity-only stream", here, p)
        # A stationary target 20 m north of home; the follow angle 90 is measured from north
        # (its course before it moves): the vehicle goes 8 m east of it, 12 m up.
        for i in range(30):
            follow_target(api, 10_000 + i * 1000, 20.0, 0.0, HOME_AMSL_M)
            sleep_vehicle(gcs, 1.0)
        p = newest(gcs, "LOCAL_POSITION_NED")
        assert abs(p.x - 20.0) < 1.5 and abs(p.y - FOLLOW_DISTANCE_M) < 1.5, (p.x, p.y)
        assert abs(-p.z - 12.0) < 1.0, -p.z
        att = newest(gcs, "ATTITUDE")
        assert abs(math.degrees(att.yaw) + 90.0) < 10.0, f"heading {math.degrees(att.yaw):.0f} deg, want -90 (west)"
        # The stream stops: the vehicle stays in Follow Me where it is (the target's last position).
        sleep_vehicle(gcs, 10.0)
        hb = newest(gcs, "HEARTBEAT")
        assert hb.custom_mode == PX4_FOLLOW, hex(hb.custom_mode)
        q = newest(gcs, "LOCAL_POSITION_NED")
        assert math.hypot(q.x - p.x, q.y - p.y) < 1.0 and math.hypot(q.vx, q.vy) < 0.3, (p, q)
        assert command(api, mavlink.MAV_CMD_NAV_LAND, (0, 0, 0, math.nan, math.nan, math.nan, math.nan)).result == ACCEPTED
        newest(gcs, "HEARTBEAT", wall_s(60), lambda m: not m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED,
               "disarmed after landing")
    finally:
        api.close()
        gcs.close()

