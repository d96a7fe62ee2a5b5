"""Offboard attitude and body-rate setpoints (SET_ATTITUDE_TARGET) against the real vehicle: MAVSDK's
set_attitude / set_attitude_rate with both Python APIs, and pymavlink with PX4's type_mask handling
and the stream's loss. Setpoints go on the API link; what the vehicle does is read on the GCS link.
"""

from __future__ import annotations

import asyncio
import math
import threading
import time

import pytest

from conftest import MavClient, mavlink, wall_s
from mavsdk_apis import KINDS, chain_step, flight_session

PX4_OFFBOARD = 6 << 16
PX4_HOLD = (4 << 16) | (3 << 24)
ACCEPTED = mavlink.MAV_RESULT_ACCEPTED


def command(client: MavClient, cmd: int, params):
    """COMMAND_LONG as MAVSDK sends it: resent after 1 s without an ACK, 3 times."""
    for attempt in range(4):
        try:
            return client.command_long(cmd, params, target=(1, 1), timeout_s=1.0)
        except AssertionError:
            if attempt == 3:
                raise


def newest(client: MavClient, mtype: str, timeout_s: float = 5.0, cond=lambda m: True, what=None):
    """The newest `mtype` (the socket buffers while another client runs), then the first matching one."""
    for _ in range(20000):  # bounded drain
        if client.conn.recv_match(blocking=False) is None:
            break
    return client.recv(mtype, timeout_s, cond, what)


# ------------------------------------------------------------------ MAVSDK, both APIs


@pytest.fixture(scope="module", params=KINDS)
def flight(request, tmp_path_factory):
    with flight_session(request.param, tmp_path_factory, "offatt", ("telemetry", "action", "offboard")) as st:
        st["gcs"] = MavClient(st["sitl"].gcs_port)
        try:
            yield st
        finally:
            st["gcs"].close()


@pytest.fixture
def step(flight, request):
    yield from chain_step(flight, request)


async def vehicle_wait(st, seconds: float) -> None:
    """Let about `seconds` of vehicle time pass (wall time over the speed factor; the event loop's
    stick / setpoint streams keep going meanwhile)."""
    await asyncio.sleep(seconds / st["sitl"].speed)


def test_start_offboard_with_an_attitude_stream_and_climb(step):
    drone, loop, sitl, gcs = step["api"], step["loop"], step["sitl"], step["gcs"]
    loop.run(drone.connect(), 20, "connect")
    gcs.wait_heartbeat(10)
    (Attitude,) = drone.types("offboard", "Attitude")
    step["Attitude"] = Attitude
    # PX4's own test: level at zero thrust, start offboard, arm, climb on thrust.
    loop.run(drone.offboard.set_attitude(Attitude(0.0, 0.0, 0.0, 0.0)), 5, "set_attitude level")
    loop.run(drone.offboard.start(), 10, "offboard start with an attitude stream")
    newest(gcs, "HEARTBEAT", 5, lambda m: m.custom_mode == PX4_OFFBOARD, "HEARTBEAT OFFBOARD")
    loop.run(drone.action.arm(), 10, "arm")
    loop.run(drone.offboard.set_attitude(Attitude(0.0, 0.0, 0.0, 0.7)), 5, "set_attitude climb")
    newest(gcs, "LOCAL_POSITION_NED", wall_s(15, 40), lambda m: -m.z > 5.0, "above 5 m on thrust 0.7")


def test_set_attitude_pitch_forward(step):
    drone, loop, sitl, gcs, Attitude = step["api"], step["loop"], step["sitl"], step["gcs"], step["Attitude"]
    # Pitch -20 deg (nose down) at a thrust that about holds the height (hover is 0.5).
    loop.run(drone.offboard.set_attitude(Attitude(0.0, -20.0, 0.0, 0.53)), 5, "set_attitude forward")
    loop.run(vehicle_wait(step, 2.0), 30, "pitching")
    att = newest(gcs, "ATTITUDE")
    # ATTITUDE is the true attitude; the controller holds the commanded one on its estimate
    # (SIM_NAV_SRC 1), whose tilt is off by up to 1 deg while the acceleration sets in
    # (tests/vehicle_nav.rs measures it headless).
    assert abs(math.degrees(att.pitch) + 20.0) < 2.0 and abs(math.degrees(att.roll)) < 2.0, \
        (math.degrees(att.roll), math.degrees(att.pitch))
    p = newest(gcs, "LOCAL_POSITION_NED")
    assert p.vx > 1.0, f"flying north at {p.vx:.2f} m/s"
    tgt = newest(gcs, "ATTITUDE_TARGET")
    assert tgt.type_mask & 128 == 0, "ATTITUDE_TARGET carries the attitude flown"
    # Roll right 15 deg, heading 90 deg (east).
    loop.run(drone.offboard.set_attitude(Attitude(15.0, 0.0, 90.0, 0.55)), 5, "set_attitude roll/yaw")
    loop.run(vehicle_wait(step, 4.0), 30, "rolling and turning")
    att = newest(gcs, "ATTITUDE")
    assert abs(math.degrees(att.roll) - 15.0) < 2.0 and abs(math.degrees(att.yaw) - 90.0) < 3.0, \
        (math.degrees(att.roll), math.degrees(att.yaw))


def test_set_attitude_rate_yaws_at_the_commanded_rate(step):
    drone, loop, sitl, gcs = step["api"], step["loop"], step["sitl"], step["gcs"]
    (AttitudeRate,) = drone.types("offboard", "AttitudeRate")
    loop.run(drone.offboard.set_attitude(step["Attitude"](0.0, 0.0, 90.0, 0.5)), 5, "level")
    loop.run(vehicle_wait(step, 2.0), 30, "level out")
    loop.run(drone.offboard.set_attitude_rate(AttitudeRate(0.0, 0.0, 30.0, 0.5)), 5, "set_attitude_rate yaw 30")
    loop.run(vehicle_wait(step, 1.5), 30, "yawing")
    att = newest(gcs, "ATTITUDE")
    assert abs(math.degrees(att.yawspeed) - 30.0) < 3.0, f"yaw rate {math.degrees(att.yawspeed):.1f} deg/s"
    assert abs(math.degrees(att.rollspeed)) < 3.0 and abs(math.degrees(att.pitchspeed)) < 3.0
    tgt = newest(gcs, "ATTITUDE_TARGET")
    assert tgt.type_mask & 128, "rates only: the attitude is ignored"
    assert abs(math.degrees(tgt.body_yaw_rate) - 30.0) < 0.5


def test_stop_offboard_holds_then_land(step):
    drone, loop, gcs = step["api"], step["loop"], step["gcs"]
    loop.run(drone.offboard.stop(), 10, "offboard stop")
    newest(gcs, "HEARTBEAT", 5, lambda m: m.custom_mode == PX4_HOLD, "HEARTBEAT HOLD")
    # Hold from an attitude-level flight: the position reference restarts at the vehicle.
    loop.run(vehicle_wait(step, 4.0), 30, "holding")
    p = newest(gcs, "LOCAL_POSITION_NED")
    assert math.hypot(p.vx, p.vy, p.vz) < 0.5, (p.vx, p.vy, p.vz)
    loop.run(drone.action.land(), 10, "land")
    newest(gcs, "HEARTBEAT", wall_s(60), lambda m: not m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED,
           "disarmed after landing")


# ------------------------------------------------------------------ pymavlink: type_mask and loss


class AttitudeStream:
    """SET_ATTITUDE_TARGET at 50 Hz from a thread."""

    def __init__(self, client: MavClient):
        self.client = client
        self.setpoint = (7, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def start(self) -> "AttitudeStream":
        self._thread.start()
        return self

    def _run(self) -> None:
        deadline = time.monotonic() + 300
        while not self._stop.is_set() and time.monotonic() < deadline:
            mask, q, rates, thrust = self.setpoint
            self.client.mav.set_attitude_target_send(0, 1, 1, mask, q, *rates, thrust)
            time.sleep(0.02)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)


def test_pymavlink_attitude_type_mask_and_stream_loss(sitl):
    api = MavClient(sitl.api_port)
    gcs = MavClient(sitl.gcs_port)
    stream = AttitudeStream(api)
    try:
        api.wait_heartbeat(10)
        gcs.wait_heartbeat(10)
        # Offboard is refused without a stream, taken with an attitude stream.
        ack = command(api, mavlink.MAV_CMD_DO_SET_MODE, (1, 6, 0))
        assert ack.result != ACCEPTED
        stream.start()
        time.sleep(0.2)
        # (Not the refused request again first: a repeat within 3 s is a resend, answered as before.)
        ack = command(api, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1,))
        assert ack.result == ACCEPTED
        ack = command(api, mavlink.MAV_CMD_DO_SET_MODE, (1, 6, 0))
        assert ack.result == ACCEPTED, ack.result
        # Climb: bits 0-2 (rates ignored), thrust 0.7.
        stream.setpoint = (7, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.7)
        gcs.recv("LOCAL_POSITION_NED", wall_s(15, 40), lambda m: -m.z > 4.0, "above 4 m")
        # ATTITUDE_IGNORE (128): body rates, yaw 0.5 rad/s FRD (clockwise), thrust at hover.
        q = (1.0, 0.0, 0.0, 0.0)
        stream.setpoint = (128, q, (0.0, 0.0, 0.5), 0.5)
        time.sleep(1.0 / sitl.speed)
        att = newest(gcs, "ATTITUDE")
        assert abs(att.yawspeed - 0.5) < 0.05, att.yawspeed
        # Attitude with the yaw rate as feed-forward (bits 0, 1 set, 2 clear), THROTTLE_IGNORE (64):
        # level, heading north, the thrust held at hover.
        stream.setpoint = (3 | 64, q, (0.0, 0.0, 0.0), 0.9)
        time.sleep(2.0 / sitl.speed)
        att = newest(gcs, "ATTITUDE")
        assert abs(att.yaw) < math.radians(3) and abs(att.yawspeed) < 0.05, (att.yaw, att.yawspeed)
        # Stop the stream: COM_OF_LOSS_T later the offboard-loss failsafe takes the vehicle out of
        # Offboard (COM_OBL_RC_ACT; without manual control it holds) and it stops in the air.
        stream.stop()
        hb = gcs.recv("HEARTBEAT", wall_s(5), lambda m: m.custom_mode != PX4_OFFBOARD, "HEARTBEAT not OFFBOARD")
        assert hb.custom_mode in (PX4_HOLD, (4 << 16) | (6 << 24)), f"0x{hb.custom_mode:08x} {gcs.statustexts[-3:]}"
        # It was still climbing at about 4 m/s (the stream's attitude phases climb to ~25 m): Hold
        # brakes within MPC_ACC_DOWN_MAX, measured 4-5 s to a stop; allow 8 s of vehicle time.
        p = gcs.recv(
            "LOCAL_POSITION_NED",
            wall_s(8),
            lambda m: math.hypot(m.vx, m.vy, m.vz) < 0.5,
            "stopped in Hold",
        )
        assert -p.z > 2.0, (p.vx, p.vy, p.vz, p.z)
    finally:
        stream._stop.set()
        api.close()
        gcs.close()
