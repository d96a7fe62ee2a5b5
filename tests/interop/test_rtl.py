"""Return as PX4 flies it, checked from the vehicle's own telemetry over pymavlink: rally
points uploaded with the mission protocol (type 2), RTL_TYPE 0 choosing the closest of home and
the rally points, the climb to RTL_RETURN_ALT, the wait at RTL_DESCEND_ALT for RTL_LAND_DELAY,
the landing at the rally point; RTL_TYPE 5 with none (home); and a bad value refused by name.
"""

from __future__ import annotations

from conftest import mavlink, wall_s
from safety_util import (
    ACCEPTED, PX4_RTL, arm_and_take_off, local_item, reposition, set_int, set_real, track_until_disarmed,
    upload, wait_near, wait_text)

RALLY = mavlink.MAV_MISSION_TYPE_RALLY


def test_rtl_type_0_returns_to_the_closest_rally_point_at_the_return_altitude(sitl, gcs):
    gcs.wait_heartbeat(5)
    assert set_int(gcs, "RTL_TYPE", 0) == 0
    assert set_real(gcs, "RTL_RETURN_ALT", 15.0) == 15.0
    assert set_real(gcs, "RTL_DESCEND_ALT", 6.0) == 6.0
    assert set_real(gcs, "RTL_LAND_DELAY", 3.0) == 3.0
    # Two rally points: 60 m north (closer to where the return starts than home) and 150 m south.
    ack = upload(gcs, [local_item(mavlink.MAV_CMD_NAV_RALLY_POINT, 60.0, 0.0),
                       local_item(mavlink.MAV_CMD_NAV_RALLY_POINT, -150.0, 0.0)], RALLY)
    assert ack == mavlink.MAV_MISSION_ACCEPTED
    arm_and_take_off(gcs, 8.0)
    assert reposition(gcs, 90.0, 10.0, 8.0).result == ACCEPTED
    wait_near(gcs, 90.0, 10.0, 8.0, wall_s(60, 30))
    ack = gcs.command_long(mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH)
    assert ack.result == ACCEPTED
    track = track_until_disarmed(gcs, wall_s(150, 60))
    in_rtl = [p for p in track if p[3] == PX4_RTL]
    assert in_rtl, "the heartbeat never showed Return"
    top = max(p[2] for p in in_rtl)
    assert abs(top - 15.0) < 0.7, f"return altitude {top:.2f} m, RTL_RETURN_ALT 15"
    n, e, alt, _ = track[-1]
    assert abs(n - 60.0) < 1.5 and abs(e) < 1.5 and alt < 0.3, f"landed at ({n:.1f}, {e:.1f}, {alt:.2f})"
    # It waited at RTL_DESCEND_ALT over the rally point before the landing (3 s at 25 Hz and more).
    at_descend = [p for p in in_rtl if abs(p[2] - 6.0) < 0.3 and abs(p[0] - 60.0) < 1.0]
    assert len(at_descend) > 40, f"{len(at_descend)} samples at 6 m over the rally point"
    texts = " | ".join(gcs.statustexts)
    assert "RTL: start return to a rally point" in texts and "RTL: land at destination" in texts, texts


def test_rtl_type_5_without_rally_points_goes_home_and_bad_values_are_refused(sitl, gcs):
    gcs.wait_heartbeat(5)
    assert set_int(gcs, "RTL_TYPE", 5) == 5
    # Out of range: refused, the old value echoed, and the refusal names the parameter.
    assert set_int(gcs, "RTL_TYPE", 7) == 5
    assert set_real(gcs, "RTL_DESCEND_ALT", 1.0) == 10.0
    wait_text(gcs, "RTL_DESCEND_ALT")
    assert set_real(gcs, "RTL_RETURN_ALT", 12.0) == 12.0
    arm_and_take_off(gcs, 5.0)
    assert reposition(gcs, -40.0, 30.0, 5.0).result == ACCEPTED
    wait_near(gcs, -40.0, 30.0, 5.0, wall_s(40, 30))
    assert gcs.command_long(mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH).result == ACCEPTED
    track = track_until_disarmed(gcs, wall_s(120, 60))
    n, e, alt, _ = track[-1]
    assert abs(n) < 1.5 and abs(e) < 1.5, f"landed at ({n:.1f}, {e:.1f}), not home"
    assert "RTL: start return to home" in " | ".join(gcs.statustexts)
