"""Sticks over MANUAL_CONTROL, as QGroundControl's virtual joystick or a gamepad sends them, against
the real vehicle: PX4's stick modes need manual control, Position and Altitude fly forward on the
sticks, RC_CHANNELS shows the sticks, and losing the stream is PX4's RC-loss failsafe.

The gamepad streams MANUAL_CONTROL at 50 Hz (wall) on the GCS link from its own thread (PX4's
suite streams at 50 Hz; the loss timeout COM_RC_LOSS_T is 0.5 s of vehicle time). Commands go
and telemetry is read on the other link (the API port), so what is checked is what the vehicle
does, not what the sending link echoes. The MAVSDK part flies both Python APIs with their
ManualControl plugin and checks on the GCS link with pymavlink.
"""

from __future__ import annotations

import asyncio
import math
import threading
import time

import pytest

from conftest import MavClient, mavlink, wall_s
from mavsdk_apis import KINDS, chain_step, flight_session

PX4_POSCTL = 3 << 16
PX4_ALTCTL = 2 << 16
PX4_STABILIZED = 7 << 16
PX4_HOLD = (4 << 16) | (3 << 24)
PX4_RTL = (4 << 16) | (5 << 24)
ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
TEMPORARILY_REJECTED = mavlink.MAV_RESULT_TEMPORARILY_REJECTED


class Gamepad:
    """MANUAL_CONTROL at 50 Hz from a thread: x pitch, y roll, z throttle 0..1, r yaw (MAVSDK's
    scaling, times 1000 on the wire)."""

    def __init__(self, client: MavClient):
        self.client = client
        self.sticks = (0.0, 0.0, 0.5, 0.0)
        self.buttons = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> "Gamepad":
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()
        return self

    def _run(self) -> None:
        deadline = time.monotonic() + 600  # bounded
        while not self._stop.is_set() and time.monotonic() < deadline:
            x, y, z, r = self.sticks
            self.client.mav.manual_control_send(1, int(x * 1000), int(y * 1000), int(z * 1000), int(r * 1000),
                                                self.buttons)
            time.sleep(0.02)

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
            self._thread = None


# Streams these tests do not read, turned off so that pymavlink keeps up at the speed factor.
UNREAD = (31, 33, 105, 331, 83, 85, 36, 250, 251, 231, 26, 29, 24, 74, 141, 230)


def quiet(client: MavClient) -> None:
    for mid in UNREAD:
        client.mav.command_long_send(1, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, mid, -1, 0, 0, 0, 0, 0)
    time.sleep(0.1)  # their ACKs are not needed: fewer streams only make reading faster


@pytest.fixture
def links(sitl):
    """The gamepad's link (GCS port, QGC's role) and the link commands and telemetry use (API port)."""
    gcs = MavClient(sitl.gcs_port)
    api = MavClient(sitl.api_port, source_system=254)
    pad = Gamepad(gcs)
    # Wait for both links to be up (the vehicle sends to both from the start).
    gcs.wait_heartbeat(10)
    api.wait_heartbeat(10)
    quiet(gcs)
    quiet(api)
    time.sleep(0.2)
    yield pad, api
    pad.stop()
    gcs.close()
    api.close()


def command(api: MavClient, cmd: int, params):
    """COMMAND_LONG as MAVSDK sends it: resent after 1 s without an ACK, 3 times."""
    for attempt in range(4):
        try:
            return api.command_long(cmd, params, target=(1, 1), timeout_s=1.0)
        except AssertionError:
            if attempt == 3:
                raise


def set_mode(api: MavClient, custom_mode: int):
    main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
    return command(api, mavlink.MAV_CMD_DO_SET_MODE, (1, main, sub))


def wait_mode(api: MavClient, custom_mode: int, timeout_s: float):
    return api.recv("HEARTBEAT", timeout_s, lambda m: m.custom_mode == custom_mode, f"HEARTBEAT 0x{custom_mode:08x}")


def arm(api: MavClient) -> None:
    ack = command(api, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1,))
    assert ack.result == ACCEPTED, f"arm: {ack.result} {api.statustexts[-3:]}"


def drain(client: MavClient) -> None:
    """Drop what the socket buffered, keeping the texts (the next message read is current)."""
    for _ in range(20000):  # bounded
        m = client.conn.recv_match(blocking=False)
        if m is None:
            break
        if m.get_type() == "STATUSTEXT":
            client.statustexts.append(m.text)


def local(api: MavClient):
    drain(api)
    return api.recv("LOCAL_POSITION_NED", 5)


def climb_to(pad: Gamepad, api: MavClient, height_m: float, timeout_vehicle_s: float = 20.0):
    pad.sticks = (0.0, 0.0, 1.0, 0.0)
    api.recv("LOCAL_POSITION_NED", wall_s(timeout_vehicle_s), lambda m: -m.z > height_m, f"above {height_m} m")
    pad.sticks = (0.0, 0.0, 0.5, 0.0)


def vehicle_sleep(api: MavClient, sitl, seconds: float) -> None:
    """Let `seconds` of vehicle time pass, by the vehicle's clock (a loaded machine runs it slower
    than the speed factor says); the gamepad thread keeps streaming."""
    t0 = local(api).time_boot_ms
    api.recv("LOCAL_POSITION_NED", wall_s(seconds), lambda m: m.time_boot_ms >= t0 + seconds * 1000,
             f"{seconds} s of vehicle time")


def test_stick_modes_need_manual_control_then_arm_with_it(sitl, links):
    pad, api = links
    for mode in (PX4_POSCTL, PX4_ALTCTL, PX4_STABILIZED):
        ack = set_mode(api, mode)
        assert ack.result == TEMPORARILY_REJECTED, f"0x{mode:08x} without sticks: {ack.result}"
    assert any("no manual control" in t for t in api.statustexts), api.statustexts[-3:]
    pad.start()
    api.recv("STATUSTEXT", wall_s(5), lambda m: "Manual control regained" in m.text, "Manual control regained")
    # (Not the last refused one first: a repeat within 3 s is a resend, answered as before.)
    for mode in (PX4_ALTCTL, PX4_STABILIZED, PX4_POSCTL):
        ack = set_mode(api, mode)
        assert ack.result == ACCEPTED, f"0x{mode:08x} with sticks: {ack.result} {api.statustexts[-3:]}"
        hb = wait_mode(api, mode, 5)
        assert hb.base_mode & mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
    arm(api)
    api.recv("HEARTBEAT", 5, lambda m: m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED, "armed in Position")
    # RC_CHANNELS on the other link shows the gamepad: roll, pitch, throttle, yaw, buttons.
    pad.sticks, pad.buttons = (0.5, -1.0, 0.25, 0.2), 0b101
    rc = api.recv("RC_CHANNELS", wall_s(5),
                  lambda m: m.chan2_raw == 1750 and m.chan1_raw == 1000 and m.chan3_raw == 1250, "RC_CHANNELS")
    assert rc.chan4_raw == 1600 and rc.chancount == 16 and rc.rssi == 255
    assert (rc.chan5_raw, rc.chan6_raw, rc.chan7_raw) == (2000, 1000, 2000)


def test_position_mode_gamepad_session_flies_forward_and_holds(sitl, links):
    pad, api = links
    pad.start()
    time.sleep(0.3)
    assert set_mode(api, PX4_POSCTL).result == ACCEPTED
    arm(api)
    # Centred throttle on the ground: no takeoff.
    vehicle_sleep(api, sitl, 1.0)
    assert -local(api).z < 0.1
    climb_to(pad, api, 5.0)
    # Centre: the vehicle brakes (within about 2.5 m) and holds the altitude.
    vehicle_sleep(api, sitl, 6.0)
    z0 = -local(api).z
    vehicle_sleep(api, sitl, 2.0)
    assert abs(-local(api).z - z0) < 0.3, "Position holds the altitude at centre throttle"
    # Pitch forward (half stick): north, at the shaped speed, level.
    pad.sticks = (0.5, 0.0, 0.5, 0.0)
    vehicle_sleep(api, sitl, 4.0)
    p = local(api)
    u = (0.5 - 0.1) / 0.9
    want = 10.0 * (0.4 * u + 0.6 * u ** 3)  # MPC_VEL_MANUAL, MPC_HOLD_DZ, MPC_XY_MAN_EXPO
    assert abs(p.vx - want) < 0.3 and abs(p.vy) < 0.3, f"forward at {p.vx:.2f} m/s, expected {want:.2f}"
    assert p.x > 5.0 and abs(-p.z - z0) < 0.5, (p.x, p.z)
    # Centre: brake and hold the position.
    pad.sticks = (0.0, 0.0, 0.5, 0.0)
    vehicle_sleep(api, sitl, 6.0)
    a = local(api)
    vehicle_sleep(api, sitl, 2.0)
    b = local(api)
    assert math.hypot(b.vx, b.vy) < 0.2 and math.hypot(b.x - a.x, b.y - a.y) < 0.3, (a.x, b.x)
    # Yaw right: heading turns clockwise.
    drain(api)
    h0 = api.recv("ATTITUDE", 5).yaw
    pad.sticks = (0.0, 0.0, 0.5, 0.5)
    vehicle_sleep(api, sitl, 1.0)
    pad.sticks = (0.0, 0.0, 0.5, 0.0)
    vehicle_sleep(api, sitl, 3.0)  # the heading reference's smoothing
    drain(api)
    h1 = api.recv("ATTITUDE", 5).yaw
    assert math.remainder(h1 - h0, 2 * math.pi) > 0.3, (h0, h1)
    # Throttle down: descend, land, disarm (COM_DISARM_LAND).
    pad.sticks = (0.0, 0.0, 0.0, 0.0)
    api.recv("HEARTBEAT", wall_s(30), lambda m: not m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED, "disarmed")
    assert math.hypot(local(api).x, local(api).y) > 5.0


def test_altitude_mode_flies_forward_on_the_tilt(sitl, links):
    pad, api = links
    pad.start()
    time.sleep(0.3)
    assert set_mode(api, PX4_ALTCTL).result == ACCEPTED
    arm(api)
    climb_to(pad, api, 5.0)
    vehicle_sleep(api, sitl, 3.0)
    z0 = -local(api).z
    vehicle_sleep(api, sitl, 2.0)
    assert abs(-local(api).z - z0) < 0.5, "Altitude holds the height at centre throttle"
    # Full forward stick: the vehicle tilts to MPC_MAN_TILT_MAX (35 deg) and accelerates north.
    pad.sticks = (1.0, 0.0, 0.5, 0.0)
    att = api.recv("ATTITUDE", wall_s(5), lambda m: m.pitch < math.radians(-30), "pitched forward")
    assert abs(att.roll) < math.radians(3)
    vehicle_sleep(api, sitl, 2.0)
    p = local(api)
    assert p.vx > 3.0 and p.x > 3.0 and abs(-p.z - z0) < 1.5, (p.x, p.vx, p.z)
    # Centre: level again (no position hold in Altitude).
    pad.sticks = (0.0, 0.0, 0.5, 0.0)
    att = api.recv("ATTITUDE", wall_s(5), lambda m: abs(m.pitch) < math.radians(2), "level")
    pad.sticks = (0.0, 0.0, 0.0, 0.0)
    api.recv("HEARTBEAT", wall_s(40), lambda m: not m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED, "disarmed")


def test_rc_loss_holds_then_returns_as_nav_rcl_act_says(sitl, links):
    pad, api = links
    ack = api.param_set("COM_FAIL_ACT_T", 3.0, mavlink.MAV_PARAM_TYPE_REAL32)
    assert ack.param_value == 3.0
    pad.start()
    time.sleep(0.3)
    assert set_mode(api, PX4_POSCTL).result == ACCEPTED
    arm(api)
    climb_to(pad, api, 5.0)
    vehicle_sleep(api, sitl, 1.0)
    pad.stop()
    t_lost = time.monotonic()
    api.recv("STATUSTEXT", wall_s(3), lambda m: m.text == "Manual control lost", "Manual control lost")
    hold = api.recv("STATUSTEXT", wall_s(3), lambda m: "entering Hold for 3 seconds" in m.text, "Hold text")
    assert hold.severity == mavlink.MAV_SEVERITY_CRITICAL
    wait_mode(api, PX4_HOLD, 3)
    wait_mode(api, PX4_RTL, wall_s(6))
    elapsed_vehicle_s = (time.monotonic() - t_lost) * sitl.speed
    assert 3.0 < elapsed_vehicle_s < 6.5, f"Return {elapsed_vehicle_s:.1f} s (vehicle) after the last sticks"
    # Back to the sticks: regained; the vehicle stays in Return until the pilot switches.
    pad.start()
    api.recv("STATUSTEXT", wall_s(3), lambda m: m.text == "Manual control regained", "regained")
    assert set_mode(api, PX4_POSCTL).result == ACCEPTED
    wait_mode(api, PX4_POSCTL, 5)


def test_rc_loss_is_ignored_in_an_excepted_mode(sitl, links):
    pad, api = links
    # COM_RCL_EXCEPT bit 1: Hold and the auto modes.
    ack = api.param_set("COM_RCL_EXCEPT", struct_int(2), mavlink.MAV_PARAM_TYPE_INT32)
    assert ack.param_type == mavlink.MAV_PARAM_TYPE_INT32
    pad.start()
    time.sleep(0.3)
    assert set_mode(api, PX4_POSCTL).result == ACCEPTED
    arm(api)
    climb_to(pad, api, 4.0)
    assert set_mode(api, PX4_HOLD).result == ACCEPTED
    pad.stop()
    api.recv("STATUSTEXT", wall_s(3), lambda m: m.text == "Manual control lost", "Manual control lost")
    vehicle_sleep(api, sitl, 8.0)
    drain(api)
    hb = api.recv("HEARTBEAT", 5)
    assert hb.custom_mode == PX4_HOLD, f"still Hold: 0x{hb.custom_mode:08x} {api.statustexts[-4:]}"
    assert not any("Failsafe" in t for t in api.statustexts), api.statustexts[-4:]


def struct_int(v: int) -> float:
    import struct

    return struct.unpack("<f", struct.pack("<i", v))[0]


# ------------------------------------------------------------------ MAVSDK ManualControl, both APIs


@pytest.fixture(scope="module", params=KINDS)
def flight(request, tmp_path_factory):
    with flight_session(request.param, tmp_path_factory, "manual", ("telemetry", "action", "manual_control")) as st:
        st["gcs"] = MavClient(st["sitl"].gcs_port)
        st["sticks"] = [0.0, 0.0, 0.5, 0.0]
        try:
            yield st
        finally:
            st["gcs"].close()


@pytest.fixture
def step(flight, request):
    yield from chain_step(flight, request)


async def stream_sticks(drone, sticks) -> None:
    """What a gamepad app does with MAVSDK: set_manual_control_input at 50 Hz (as PX4's suite),
    forever."""
    while True:
        await drone.manual_control.set_manual_control_input(*sticks)
        await asyncio.sleep(0.02)


async def vehicle_wait(st, seconds: float) -> None:
    """Let about `seconds` of vehicle time pass (wall time over the speed factor; the event loop's
    stick / setpoint streams keep going meanwhile)."""
    await asyncio.sleep(seconds / st["sitl"].speed)


def gcs_local(st, timeout_s: float = 5.0):
    """The newest LOCAL_POSITION_NED on the GCS link (its socket buffered while MAVSDK ran)."""
    gcs = st["gcs"]
    for _ in range(20000):  # bounded drain
        if gcs.conn.recv_match(blocking=False) is None:
            break
    return gcs.recv("LOCAL_POSITION_NED", timeout_s)


def test_mavsdk_connect_and_start_position_control(step):
    drone, loop, sitl = step["api"], step["loop"], step["sitl"]
    loop.run(drone.connect(), 20, "connect")
    step["gcs"].wait_heartbeat(10)
    # Between the event loop's runs (reading the GCS link) the sticks pause: on a loaded test
    # machine that can exceed 0.5 s of vehicle time, so the loss timeout is 2 s here.
    echo = step["gcs"].param_set("COM_RC_LOSS_T", 2.0, mavlink.MAV_PARAM_TYPE_REAL32)
    assert echo.param_value == 2.0
    quiet(step["gcs"])
    # start_position_control() refuses before any input (MAVSDK's own check), then works.
    with pytest.raises(drone.errors()):
        loop.run(drone.manual_control.start_position_control(), 10, "start_position_control without input")
    loop.run(drone.manual_control.set_manual_control_input(0.0, 0.0, 0.5, 0.0), 5, "first input")
    step["task"] = loop.loop.create_task(stream_sticks(drone, step["sticks"]))
    loop.run(vehicle_wait(step, 0.5), 30, "sticks flowing")
    loop.run(drone.manual_control.start_position_control(), 10, "start_position_control")
    (mode,) = drone.types("telemetry", "FlightMode")
    loop.run(first_mode(drone, mode.POSCTL), 10, "flight mode POSCTL")


async def first_mode(drone, want):
    async for m in drone.stream("flight_mode"):
        if m == want:
            return m


def test_mavsdk_position_mode_climbs_and_flies_forward(step):
    drone, loop, sitl, sticks = step["api"], step["loop"], step["sitl"], step["sticks"]
    loop.run(drone.action.arm(), 10, "arm")
    sticks[2] = 1.0
    loop.run(vehicle_wait(step, 5.0), 30, "climb")
    sticks[2] = 0.5
    loop.run(vehicle_wait(step, 2.0), 30, "settle")
    p = gcs_local(step)
    assert -p.z > 4.0, f"climbed to {-p.z:.1f} m"
    z0 = -p.z
    sticks[0] = 0.5
    loop.run(vehicle_wait(step, 5.0), 30, "forward")
    p = gcs_local(step)
    assert p.x > 6.0 and p.vx > 2.0 and abs(-p.z - z0) < 0.6, (p.x, p.vx, p.z)
    sticks[0] = 0.0
    loop.run(vehicle_wait(step, 5.0), 30, "brake")
    p = gcs_local(step)
    assert math.hypot(p.vx, p.vy) < 0.3, (p.vx, p.vy)


def test_mavsdk_altitude_mode_flies_forward_and_lands(step):
    drone, loop, sitl, sticks = step["api"], step["loop"], step["sitl"], step["sticks"]
    loop.run(drone.manual_control.start_altitude_control(), 10, "start_altitude_control")
    (mode,) = drone.types("telemetry", "FlightMode")
    loop.run(first_mode(drone, mode.ALTCTL), 10, "flight mode ALTCTL")
    x0 = gcs_local(step).x
    sticks[0] = 0.5
    loop.run(vehicle_wait(step, 4.0), 30, "forward on the tilt")
    p = gcs_local(step)
    assert p.x - x0 > 3.0 and p.vx > 1.0, (p.x, x0, p.vx)
    sticks[0] = 0.0
    sticks[2] = 0.0
    loop.run(first_match_armed(drone, False), wall_s(40), "landed and disarmed")


async def first_match_armed(drone, want: bool):
    async for a in drone.stream("armed"):
        if a == want:
            return a
