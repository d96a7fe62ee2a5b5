"""pymavlink against the real vehicle, as a PX4 SITL script or QGroundControl would talk to it.

Each test gets a fresh vehicle on its own ports; the client listens on the vehicle's GCS remote
port (QGC's role on 14550), so every reply must reach the peer that spoke.
"""

from __future__ import annotations

import math
import struct
import time

from conftest import HOME_AMSL_M, SPEED, mavlink, wall_s

PX4_POSCTL = 3 << 16
PX4_HOLD = (4 << 16) | (3 << 24)
PX4_TAKEOFF = (4 << 16) | (2 << 24)
PX4_LAND = (4 << 16) | (6 << 24)
PX4_OFFBOARD = 6 << 16

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
UNSUPPORTED = mavlink.MAV_RESULT_UNSUPPORTED


def int32_wire(value: int) -> float:
    """PX4 bytewise: the float whose bits are the int's."""
    return struct.unpack("<f", struct.pack("<i", value))[0]


def wire_int32(value: float) -> int:
    return struct.unpack("<i", struct.pack("<f", value))[0]


def f32_bytes(value: float) -> bytes:
    return struct.pack("<f", value)


def arm(gcs) -> None:
    ack = gcs.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1,), target=(1, 0))
    assert ack.result == ACCEPTED, f"arm: {ack.result} {gcs.statustexts[-3:]}"
    gcs.recv("HEARTBEAT", 5, lambda m: m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED, "armed HEARTBEAT")


def take_off(gcs, alt_m: float) -> None:
    echo = gcs.param_set("MIS_TAKEOFF_ALT", alt_m, mavlink.MAV_PARAM_TYPE_REAL32)
    assert echo.param_value == alt_m
    arm(gcs)
    nan = math.nan
    ack = gcs.command_long(mavlink.MAV_CMD_NAV_TAKEOFF, (nan,) * 7, target=(1, 0))
    assert ack.result == ACCEPTED, f"takeoff: {ack.result} {gcs.statustexts[-3:]}"
    gcs.recv("GLOBAL_POSITION_INT", wall_s(alt_m / 0.5 + 10, 30),
             lambda m: abs(m.relative_alt / 1000.0 - alt_m) < 0.3, f"relative altitude {alt_m} +- 0.3 m")


def test_heartbeat_fields(sitl, gcs):
    hb = gcs.wait_heartbeat(5)
    assert hb.get_srcSystem() == 1 and hb.get_srcComponent() == 1
    assert hb.type == mavlink.MAV_TYPE_QUADROTOR
    assert hb.autopilot == mavlink.MAV_AUTOPILOT_PX4
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED, "starts disarmed"
    assert hb.custom_mode & 0xFFFF == 0, f"PX4 custom_mode has zero low 16 bits: 0x{hb.custom_mode:08x}"
    assert hb.system_status == mavlink.MAV_STATE_STANDBY
    assert hb.mavlink_version == 3
    assert hb.get_msgbuf()[0] == 0xFD, "MAVLink 2 frame"
    # Landed at home.
    pos = gcs.recv("GLOBAL_POSITION_INT", 5)
    assert abs(pos.lat * 1e-7 - 47.397742) < 1e-6 and abs(pos.lon * 1e-7 - 8.545594) < 1e-6
    assert abs(pos.alt / 1000.0 - HOME_AMSL_M) < 0.5 and abs(pos.relative_alt) < 200
    ext = gcs.recv("EXTENDED_SYS_STATE", 10)
    assert ext.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND


def test_set_mode_command_and_message(sitl, gcs):
    gcs.wait_heartbeat(5)
    gcs.conn.target_component = 0  # as after a plain wait_heartbeat in a script
    # pymavlink's own PX4 mode helper: DO_SET_MODE with the PX4 main/sub mode. Position is a
    # stick mode: manual control (MANUAL_CONTROL, centred sticks) must be present.
    gcs.mav.manual_control_send(1, 0, 0, 500, 0, 0)
    gcs.conn.set_mode("POSCTL")
    ack = gcs.recv("COMMAND_ACK", 5, lambda m: m.command == mavlink.MAV_CMD_DO_SET_MODE)
    assert ack.result == ACCEPTED
    gcs.recv("HEARTBEAT", 5, lambda m: m.custom_mode == PX4_POSCTL, "HEARTBEAT in POSCTL")
    # QGC's way: the SET_MODE message, no ACK; the next heartbeat shows it.
    gcs.mav.set_mode_send(1, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, PX4_HOLD)
    gcs.recv("HEARTBEAT", 5, lambda m: m.custom_mode == PX4_HOLD, "HEARTBEAT in HOLD after SET_MODE")


def test_arm_takeoff_to_10m_then_hold(sitl, gcs):
    gcs.wait_heartbeat(5)
    take_off(gcs, 10.0)
    ext = gcs.recv("EXTENDED_SYS_STATE", 10, lambda m: m.landed_state == mavlink.MAV_LANDED_STATE_IN_AIR)
    assert ext.landed_state == mavlink.MAV_LANDED_STATE_IN_AIR
    # PX4 goes to Hold after the takeoff; the vehicle then holds 10 m.
    gcs.recv("HEARTBEAT", wall_s(20), lambda m: m.custom_mode == PX4_HOLD, "HOLD after takeoff")
    time.sleep(2.0 / SPEED * 2)
    pos = gcs.recv("LOCAL_POSITION_NED", 5)
    assert abs(pos.z + 10.0) < 0.3 and math.hypot(pos.x, pos.y) < 0.3, (pos.x, pos.y, pos.z)


def test_param_set_real32_and_int32_bytewise(sitl, gcs):
    gcs.wait_heartbeat(5)
    # REAL32 round trip, same bytes and type.
    echo = gcs.param_set("SIM_WIND_RAMP", 7.25, mavlink.MAV_PARAM_TYPE_REAL32)
    assert echo.param_type == mavlink.MAV_PARAM_TYPE_REAL32
    assert f32_bytes(echo.param_value) == f32_bytes(7.25)
    # INT32 travels bytewise: CTL_TYPE=2 is the float with bits 0x00000002 (2.8e-45), not 2.0.
    echo = gcs.param_set("CTL_TYPE", int32_wire(2), mavlink.MAV_PARAM_TYPE_INT32)
    assert echo.param_type == mavlink.MAV_PARAM_TYPE_INT32
    assert wire_int32(echo.param_value) == 2, f"echo bits {f32_bytes(echo.param_value).hex()}"
    assert echo.param_count > 0 and 0 <= echo.param_index < echo.param_count
    read = gcs.param_get("CTL_TYPE")
    assert wire_int32(read.param_value) == 2 and read.param_index == echo.param_index
    # Another INT32 and the SIM_* REAL32s the tools write.
    echo = gcs.param_set("SIM_TURB_SEED", int32_wire(123456), mavlink.MAV_PARAM_TYPE_INT32)
    assert wire_int32(echo.param_value) == 123456
    echo = gcs.param_set("SIM_WIND_N", -12.0, mavlink.MAV_PARAM_TYPE_REAL32)
    assert echo.param_value == -12.0
    # An invalid value is refused: the old value is echoed.
    before = gcs.param_get("SIM_MOT1_EFF").param_value
    echo = gcs.param_set("SIM_MOT1_EFF", 1.5, mavlink.MAV_PARAM_TYPE_REAL32)
    assert echo.param_value == before, f"SIM_MOT1_EFF=1.5 must be refused, got {echo.param_value}"


def test_param_count_constant_and_indices_stable(sitl, gcs):
    gcs.wait_heartbeat(5)
    gcs.mav.param_request_list_send(1, 1)
    seen = {}
    count = None
    deadline = time.monotonic() + 20
    while count is None or len(seen) < count:
        assert time.monotonic() < deadline, f"got {len(seen)} of {count} params"
        m = gcs.recv("PARAM_VALUE", 5)
        assert count is None or m.param_count == count, "param_count changes"
        count = m.param_count
        seen[m.param_index] = m.param_id
    assert sorted(seen) == list(range(count))
    names = set(seen.values())
    for name in ["SIM_WIND_N", "SIM_WIND_E", "SIM_WIND_D", "SIM_WIND_RAMP", "SIM_TURB_EN", "SIM_TURB_W20",
                 "SIM_TURB_SEED", "SIM_DRAG_EN", "SIM_MOT1_EFF", "SIM_MOT2_EFF", "SIM_MOT3_EFF", "SIM_MOT4_EFF",
                 "CTL_TYPE", "MIS_TAKEOFF_ALT", "SYS_FAILURE_EN", "COM_OF_LOSS_T"]:
        assert name in names, f"{name} missing from PARAM_REQUEST_LIST"
    # Re-request by index (QGC does): same name at the same index.
    idx = next(i for i, n in seen.items() if n == "CTL_TYPE")
    gcs.mav.param_request_read_send(1, 1, b"", idx)
    m = gcs.recv("PARAM_VALUE", 5, lambda m: m.param_index == idx)
    assert m.param_id == "CTL_TYPE"


def test_offboard_position_target_3576_moves_vehicle(sitl, gcs):
    gcs.wait_heartbeat(5)
    take_off(gcs, 5.0)
    target = (4.0, -3.0, -6.0)
    mask = 3576  # 0b110111111000: position only, as pymavlink scripts send it
    t_end = time.monotonic() + wall_s(40, 30)
    next_send = 0.0
    mode_ack = None
    reached = None
    while time.monotonic() < t_end:
        now = time.monotonic()
        if now >= next_send:
            gcs.mav.set_position_target_local_ned_send(0, 1, 0, mavlink.MAV_FRAME_LOCAL_NED, mask, *target,
                                                       0, 0, 0, 0, 0, 0, 0, 0)
            next_send = now + 0.05
            if mode_ack is None:
                gcs.mav.command_long_send(1, 0, mavlink.MAV_CMD_DO_SET_MODE, 0, 1, 6, 0, 0, 0, 0, 0)
        m = gcs.conn.recv_match(type=["COMMAND_ACK", "LOCAL_POSITION_NED"], blocking=True, timeout=0.05)
        if m is None:
            continue
        if m.get_type() == "COMMAND_ACK" and m.command == mavlink.MAV_CMD_DO_SET_MODE:
            mode_ack = m.result
            assert mode_ack == ACCEPTED, f"offboard refused with a setpoint stream: {mode_ack}"
        elif m.get_type() == "LOCAL_POSITION_NED" and mode_ack == ACCEPTED:
            err = math.dist((m.x, m.y, m.z), target)
            if err < 0.3:
                reached = m
                break
    assert mode_ack == ACCEPTED, "no ACK for DO_SET_MODE offboard"
    assert reached is not None, "vehicle did not reach the offboard position target within 0.3 m"
    # Still streaming, the vehicle is in Offboard (the next HEARTBEAT can be up to 1 s of vehicle time
    # away, as long as COM_OF_LOSS_T: keep the setpoints coming until it is here).
    hb = None
    t_hb = time.monotonic() + wall_s(3, 5)
    while hb is None and time.monotonic() < t_hb:
        gcs.mav.set_position_target_local_ned_send(0, 1, 0, mavlink.MAV_FRAME_LOCAL_NED, mask, *target,
                                                   0, 0, 0, 0, 0, 0, 0, 0)
        hb = gcs.conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.05)
        if hb is not None and hb.get_srcComponent() != 1:
            hb = None
    assert hb is not None, "no HEARTBEAT while streaming"
    assert hb.custom_mode == PX4_OFFBOARD, f"0x{hb.custom_mode:08x}"
    # Stop streaming: after COM_OF_LOSS_T the vehicle falls back to Hold.
    gcs.recv("HEARTBEAT", wall_s(5), lambda m: m.custom_mode == PX4_HOLD, "HOLD after the setpoint stream stopped")


def test_unknown_commands_answered_unsupported(sitl, gcs):
    gcs.wait_heartbeat(5)
    # An id no dialect knows (the mavlink crate cannot even parse it into an enum).
    ack = gcs.command_long(42424, (1, 2, 3, 4, 5, 6, 7))
    assert ack.result == UNSUPPORTED and ack.command == 42424
    # A real command the vehicle does not implement.
    ack = gcs.command_long(mavlink.MAV_CMD_DO_SET_SERVO, (1, 1500))
    assert ack.result == UNSUPPORTED
    # REQUEST_MESSAGE for a message it does not implement (ESC_INFO 290), at once.
    ack = gcs.command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, (290,))
    assert ack.result == UNSUPPORTED
    # The ACK goes back to the requester, from compid 1.
    assert ack.target_system == 255 and ack.get_srcComponent() == 1
    # REQUEST_MESSAGE for AUTOPILOT_VERSION: ACCEPTED and the message, with MISSION_INT advertised.
    ack = gcs.command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, (mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION,))
    assert ack.result == ACCEPTED
    ver = gcs.recv("AUTOPILOT_VERSION", 5)
    assert ver.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    assert ver.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    # MAVLink FTP is served (the parameters as param.pck, component metadata), and the
    # global-frame and attitude offboard setpoints are taken; FLIGHT_TERMINATION is not.
    assert ver.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_FTP
    assert ver.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
    assert ver.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
    assert not ver.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_FLIGHT_TERMINATION


def test_land_and_auto_disarm(sitl, gcs):
    gcs.wait_heartbeat(5)
    take_off(gcs, 3.0)
    ack = gcs.command_long(mavlink.MAV_CMD_NAV_LAND, (0, 0, 0, math.nan, math.nan, math.nan, math.nan), target=(1, 0))
    assert ack.result == ACCEPTED
    gcs.recv("HEARTBEAT", 5, lambda m: m.custom_mode == PX4_LAND, "HEARTBEAT in LAND")
    gcs.recv("EXTENDED_SYS_STATE", wall_s(30), lambda m: m.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND,
             "ON_GROUND after landing")
    gcs.recv("HEARTBEAT", wall_s(15), lambda m: not m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED,
             "auto-disarm after landing")


def test_sigterm_stops_cleanly(sitl, gcs):
    gcs.wait_heartbeat(5)
    code = sitl.stop(timeout_s=10)
    assert code == 0, f"exit code after SIGTERM: {code} (None = had to be killed)"
