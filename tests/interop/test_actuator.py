"""MAV_CMD_DO_SET_ACTUATOR (187) and PWM_MAIN_FUNCn, as PX4 does them, driven by real clients.

An output routed to "Peripheral via Actuator Set N" (PWM_MAIN_FUNCn = 300 + N) reads
1000 + (v + 1) / 2 * 1000 us once actuator N is set to v (-1..1) and the vehicle is armed, and
900 us (disarmed) before that. pymavlink sends the command as COMMAND_LONG (params 1..6 floats,
NaN = unchanged) and as COMMAND_INT (actuators 5 and 6 in x / y scaled by 1e7, INT32_MAX =
unchanged); both MAVSDK Python APIs route outputs with Param, set an actuator with
Action.set_actuator and fly a MissionRaw mission with a DO_SET_ACTUATOR item. Every outcome is
read from SERVO_OUTPUT_RAW on the GCS link (pymavlink) and, for MAVSDK, also from its own
ACTUATOR_OUTPUT_STATUS telemetry.
"""

from __future__ import annotations

import math

import pytest

from conftest import MavClient, mavlink, offset_latlon, wall_s
from mavsdk_apis import KINDS, connected_flight_session, wait_armable
from safety_util import ACCEPTED, set_int, set_real

INT32_MAX = 2**31 - 1
PLUGINS = ("telemetry", "action", "param", "mission_raw")


def pwm_of(v: float) -> float:
    return 1000.0 + (v + 1.0) / 2.0 * 1000.0


def servos(m) -> list[int]:
    return [getattr(m, f"servo{i}_raw") for i in range(1, 9)]


def wait_servos(gcs: MavClient, want: dict[int, float], vehicle_s: float = 5.0):
    """Wait until SERVO_OUTPUT_RAW output n (1-based) reads want[n] (within 1 us) for every n."""
    last = []

    def cond(m):
        last[:] = servos(m)
        return all(abs(last[n - 1] - us) <= 1.0 for n, us in want.items())

    try:
        return gcs.recv("SERVO_OUTPUT_RAW", wall_s(vehicle_s), cond, f"outputs {want}")
    except AssertionError as e:
        raise AssertionError(f"{e}; last outputs {last}") from None


def test_command_long_and_command_int_set_the_routed_outputs(sitl, gcs):
    gcs.wait_heartbeat()
    # Route actuators 5 and 6 of set 0 to outputs 5 and 6; no auto-disarm on the ground.
    assert set_int(gcs, "PWM_MAIN_FUNC5", 305) == 305
    assert set_int(gcs, "PWM_MAIN_FUNC6", 306) == 306
    assert set_real(gcs, "COM_DISARM_PRFLT", -1.0) == -1.0
    # Disarmed: the routed outputs read 900, the motors 900, outputs 7-8 (disabled) 0.
    wait_servos(gcs, {1: 900, 4: 900, 5: 900, 6: 900, 7: 0, 8: 0})
    ack = None
    for _ in range(50):
        ack = gcs.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1,))
        if ack.result == ACCEPTED:
            break
    assert ack is not None and ack.result == ACCEPTED

    # COMMAND_INT: actuator 5 = 0.5 in x, actuator 6 unset (INT32_MAX): it stays disarmed-valued.
    nan = math.nan
    gcs.mav.command_int_send(1, 1, mavlink.MAV_FRAME_MISSION, mavlink.MAV_CMD_DO_SET_ACTUATOR, 0, 0,
                             nan, nan, nan, nan, round(0.5 * 1e7), INT32_MAX, 0.0)
    ack = gcs.recv("COMMAND_ACK", 5, lambda m: m.command == mavlink.MAV_CMD_DO_SET_ACTUATOR)
    assert ack.result == ACCEPTED
    wait_servos(gcs, {5: pwm_of(0.5), 6: 900})

    # COMMAND_LONG: actuator 6 = -0.6, actuator 5 NaN (unchanged).
    ack = gcs.command_long(mavlink.MAV_CMD_DO_SET_ACTUATOR, (nan, nan, nan, nan, nan, -0.6, 0.0))
    assert ack.result == ACCEPTED
    m = wait_servos(gcs, {5: pwm_of(0.5), 6: pwm_of(-0.6)})
    assert 900 < m.servo1_raw <= 1100, f"motor 1 idles armed on the ground: {servos(m)}"

    # Set index 1 does not exist: DENIED, the outputs unchanged.
    ack = gcs.command_long(mavlink.MAV_CMD_DO_SET_ACTUATOR, (1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0))
    assert ack.result == mavlink.MAV_RESULT_DENIED
    wait_servos(gcs, {5: pwm_of(0.5), 6: pwm_of(-0.6)})

    # Disarmed again: back to 900.
    ack = gcs.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (0,))
    assert ack.result == ACCEPTED
    wait_servos(gcs, {5: 900, 6: 900})


@pytest.fixture(params=KINDS)
def flight(request, tmp_path_factory):
    with connected_flight_session(request.param, tmp_path_factory, "actuator", PLUGINS) as state:
        yield state


async def mavsdk_output(api, index: int, us: float) -> list[float]:
    """MAVSDK's ACTUATOR_OUTPUT_STATUS until output index (0-based) reads us."""
    async for s in api.stream("actuator_output_status"):
        if len(s.actuator) > index and abs(s.actuator[index] - us) <= 1.0:
            return list(s.actuator)


def test_mavsdk_set_actuator_and_a_mission_item_drive_the_outputs(flight):
    api, loop, gcs = flight["api"], flight["loop"], flight["gcs"]
    (item,) = api.types("mission_raw", "MissionItem")

    def raw(seq, command, frame, x, y, z, p=(0.0, 0.0, 0.0, 0.0), current=0):
        return item(seq=seq, frame=frame, command=command, current=current, autocontinue=1, param1=p[0],
                    param2=p[1], param3=p[2], param4=p[3], x=x, y=y, z=z, mission_type=0)

    def at(seq, command, north_m, z, current=0):
        lat, lon = offset_latlon(north_m, 0.0)
        return raw(seq, command, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, round(lat * 1e7), round(lon * 1e7),
                   z, current=current)

    nan = math.nan
    mission = [
        at(0, mavlink.MAV_CMD_NAV_TAKEOFF, 0.0, 5.0, current=1),
        at(1, mavlink.MAV_CMD_NAV_WAYPOINT, 6.0, 5.0),
        # Actuator 5 = 0.25 (x scaled by 1e7), 6 unset, 1..4 NaN.
        raw(2, mavlink.MAV_CMD_DO_SET_ACTUATOR, mavlink.MAV_FRAME_MISSION, round(0.25 * 1e7), INT32_MAX, 0.0,
            p=(nan, nan, nan, nan)),
        at(3, mavlink.MAV_CMD_NAV_WAYPOINT, 0.0, 5.0),
        at(4, mavlink.MAV_CMD_NAV_LAND, 0.0, 0.0),
    ]

    async def setup_and_set():
        await wait_armable(api)
        await api.param.set_param_int("PWM_MAIN_FUNC5", 305)
        await api.param.set_param_int("PWM_MAIN_FUNC6", 302)
        await api.telemetry.set_rate_actuator_output_status(20.0)
        await api.mission_raw.upload_mission(mission)
        await api.action.arm()
        # MAVSDK's set_actuator(index 1-based, value): actuator 2 of set 0 (COMMAND_LONG p2).
        await api.action.set_actuator(2, -0.5)
        return await mavsdk_output(api, 5, pwm_of(-0.5))

    outputs = loop.run(setup_and_set(), 60, "route outputs, upload, arm, set_actuator")
    assert abs(outputs[4] - 900.0) <= 1.0, f"actuator 5 not yet set: {outputs}"
    wait_servos(gcs, {5: 900, 6: pwm_of(-0.5)})

    async def fly():
        await api.mission_raw.start_mission()
        return await mavsdk_output(api, 4, pwm_of(0.25))

    outputs = loop.run(fly(), wall_s(40.0, 30), "the mission's DO_SET_ACTUATOR")
    assert abs(outputs[5] - pwm_of(-0.5)) <= 1.0, f"actuator 2 unchanged by the item: {outputs}"
    m = wait_servos(gcs, {5: pwm_of(0.25), 6: pwm_of(-0.5)})
    assert all(1000 <= s <= 2000 for s in servos(m)[:4]), f"motors flying: {servos(m)}"
    # The item went by waypoint 1 (6 m north) before the return leg.
    cur = gcs.recv("MISSION_CURRENT", wall_s(5.0), lambda m: True)
    assert cur.seq >= 3, f"mission at {cur.seq}"
