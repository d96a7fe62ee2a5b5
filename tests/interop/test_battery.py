"""The battery model over pymavlink, checked from the vehicle's telemetry: BATTERY_STATUS and
SYS_STATUS carry the pack's voltage (BAT1_N_CELLS cells), current and remaining charge, the
voltage sags under the rotors' load, a bad BAT1_* value is refused by name, and a fast-draining
pack (SIM_BAT_DRAIN_F, SIM_BAT_MIN_PCT 0) walks through PX4's levels with COM_LOW_BAT_ACT = 3:
warning at BAT_LOW_THR, Hold then Return at BAT_CRIT_THR, Land at BAT_EMERGEN_THR.
"""

from __future__ import annotations

from conftest import mavlink, wall_s
from safety_util import (
    ACCEPTED, PX4_HOLD, PX4_LAND, PX4_RTL, arm_and_take_off, reposition, set_int, set_real,
    track_until_disarmed, wait_near, wait_text)

TEMPERATURE_UNKNOWN = 32767


def cells(m) -> list[int]:
    return [v for v in m.voltages if v != 65535]


def test_battery_status_and_sys_status_report_the_pack_and_sag_under_load(sitl, gcs):
    gcs.wait_heartbeat(5)
    ack = gcs.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (147, 200_000))
    assert ack.result == ACCEPTED
    b = gcs.recv("BATTERY_STATUS", 10)
    assert b.id == 0 and b.battery_function == mavlink.MAV_BATTERY_FUNCTION_ALL
    assert b.temperature == TEMPERATURE_UNKNOWN
    assert cells(b) == [4050] * 4, f"4S at rest, full: {cells(b)}"
    assert b.battery_remaining == 100 and b.charge_state == mavlink.MAV_BATTERY_CHARGE_STATE_OK
    s = gcs.recv("SYS_STATUS", 5)
    assert abs(s.voltage_battery - 16200) <= 5 and s.battery_remaining == 100
    # Six cells: the voltage follows.
    assert set_int(gcs, "BAT1_N_CELLS", 6) == 6
    b = gcs.recv("BATTERY_STATUS", 5, lambda m: len(cells(m)) == 6, "six cells")
    assert cells(b) == [4050] * 6
    # Empty above full: refused, naming both.
    assert set_real(gcs, "BAT1_V_EMPTY", 4.2) == 3.6
    assert "BAT1_V_EMPTY" in wait_text(gcs, "BAT1_V_CHARGED")
    assert set_int(gcs, "BAT1_N_CELLS", 4) == 4
    arm_and_take_off(gcs, 5.0)
    # Let the arrival's braking pass (3 s of vehicle time): the two messages below are sampled up to
    # 1 s apart, and while the vehicle still decelerates the current moves by more than 3 A in that.
    t0 = gcs.recv("GLOBAL_POSITION_INT", 5).time_boot_ms
    gcs.recv("GLOBAL_POSITION_INT", wall_s(5), lambda m: m.time_boot_ms > t0 + 3000, "3 s of hover")
    b = gcs.recv("BATTERY_STATUS", 5)
    current_a = b.current_battery / 100.0
    assert 12.0 < current_a < 25.0, f"hover current {current_a} A"
    sag_mv = 4 * 4050 - sum(cells(b))
    assert sag_mv > 50, f"the voltage sags under load: {cells(b)}"
    assert 0 < b.time_remaining < 3600, f"time remaining {b.time_remaining} s"
    s = gcs.recv("SYS_STATUS", 5)
    assert abs(s.current_battery / 100.0 - current_a) < 3.0


def test_a_draining_battery_warns_returns_and_lands_per_com_low_bat_act(sitl, gcs):
    gcs.wait_heartbeat(5)
    for name, value in [("BAT1_CAPACITY", 300.0), ("SIM_BAT_MIN_PCT", 0.0), ("BAT_LOW_THR", 0.4),
                        ("BAT_CRIT_THR", 0.25), ("BAT_EMERGEN_THR", 0.05)]:
        assert set_real(gcs, name, value) == value, name
    assert set_int(gcs, "COM_LOW_BAT_ACT", 3) == 3
    assert gcs.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (147, 200_000)).result == ACCEPTED
    arm_and_take_off(gcs, 8.0)
    assert reposition(gcs, 40.0, 0.0, 8.0).result == ACCEPTED
    wait_near(gcs, 40.0, 0.0, 8.0, wall_s(40, 30))
    states, modes = [], []
    track = []
    while True:
        m = gcs.recv(["BATTERY_STATUS", "HEARTBEAT", "GLOBAL_POSITION_INT"], wall_s(120, 60))
        if m.get_type() == "BATTERY_STATUS":
            if not states or states[-1] != m.charge_state:
                states.append(m.charge_state)
        elif m.get_type() == "HEARTBEAT":
            if not modes or modes[-1] != m.custom_mode:
                modes.append(m.custom_mode)
            if not m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED:
                break
        else:
            track.append(m.relative_alt / 1000.0)
    C = mavlink
    assert states[-3:] == [C.MAV_BATTERY_CHARGE_STATE_LOW, C.MAV_BATTERY_CHARGE_STATE_CRITICAL,
                           C.MAV_BATTERY_CHARGE_STATE_EMERGENCY], states
    # Hold (COM_FAIL_ACT_T), Return at critical, Land at emergency.
    tail = [x for x in modes if x in (PX4_HOLD, PX4_RTL, PX4_LAND)]
    assert tail[-3:] == [PX4_HOLD, PX4_RTL, PX4_LAND], [hex(x) for x in modes]
    texts = " | ".join(gcs.statustexts)
    for t in ["Low battery level, return advised", "Critical battery level, land now",
              "Failsafe activated: switching to Return", "Emergency battery level, land immediately",
              "Failsafe activated: switching to Land"]:
        assert t in texts, f"{t!r} not in {texts}"
    assert track and track[-1] < 0.3, "landed"
