"""The geofence over pymavlink, checked from the vehicle's telemetry: fence items uploaded with the
mission protocol (type 1: an inclusion circle and an exclusion polygon), a reposition outside the
inclusion refused as PX4's navigator refuses it, FENCE_STATUS streamed, a GF_MAX_HOR_DIST breach
acted on per GF_ACTION = 3 (Hold for COM_FAIL_ACT_T, then Return), and the return flown around
the exclusion polygon that lies between the vehicle and home.
"""

from __future__ import annotations

from conftest import mavlink, wall_s
from safety_util import (
    ACCEPTED, PX4_HOLD, PX4_RTL, arm_and_take_off, local_item, reposition, set_int, set_real,
    track_until_disarmed, upload, wait_near, wait_text)

FENCE = mavlink.MAV_MISSION_TYPE_FENCE
# An exclusion square on the straight line from (50 N, 0) home: north 17..33 m, east -8..8 m.
SQUARE = [(17.0, -8.0), (33.0, -8.0), (33.0, 8.0), (17.0, 8.0)]


def inside_square(n: float, e: float) -> bool:
    return 17.0 < n < 33.0 and -8.0 < e < 8.0


def test_a_breach_returns_around_an_exclusion_and_targets_outside_are_refused(sitl, gcs):
    gcs.wait_heartbeat(5)
    items = [local_item(mavlink.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, 0.0, 0.0, p1=80.0)]
    items += [local_item(mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION, n, e, p1=4.0) for n, e in SQUARE]
    assert upload(gcs, items, FENCE) == mavlink.MAV_MISSION_ACCEPTED
    # FENCE_STATUS is streamed once a fence is in force; nothing breached on the ground.
    st = gcs.recv("FENCE_STATUS", 10)
    assert st.breach_status == 0 and st.breach_count == 0
    assert set_int(gcs, "GF_ACTION", 3) == 3
    assert set_int(gcs, "GF_ACTION", 6) == 3, "out of range: refused"
    arm_and_take_off(gcs, 8.0)
    # Outside the inclusion circle: refused with PX4's text.
    ack = reposition(gcs, 100.0, 0.0, 8.0)
    assert ack.result == mavlink.MAV_RESULT_DENIED
    wait_text(gcs, "Reposition is outside geofence")
    # Around the square to 50 m north (the straight line would cross it).
    for n, e in [(0.0, 30.0), (50.0, 30.0), (50.0, 0.0)]:
        assert reposition(gcs, n, e, 8.0).result == ACCEPTED
        wait_near(gcs, n, e, 8.0, wall_s(40, 30))
    # A distance limit the vehicle is already past: breach, Hold, then Return.
    assert set_real(gcs, "GF_MAX_HOR_DIST", 40.0) == 40.0
    st = gcs.recv("FENCE_STATUS", 5, lambda m: m.breach_status == 1, "FENCE_STATUS breached")
    assert st.breach_count == 1 and st.breach_type == mavlink.FENCE_BREACH_BOUNDARY
    gcs.recv("HEARTBEAT", 5, lambda m: m.custom_mode == PX4_HOLD, "Hold after the breach")
    track = track_until_disarmed(gcs, wall_s(120, 60))
    modes = [p[3] for p in track]
    assert PX4_RTL in modes, "never in Return"
    texts = " | ".join(gcs.statustexts)
    assert "Geofence: maximum distance from home exceeded" in texts, texts
    assert "Failsafe activated: entering Hold for 5 seconds" in texts, texts
    assert "Failsafe activated: switching to Return" in texts, texts
    # Home, never through the exclusion square.
    n, e, alt, _ = track[-1]
    assert abs(n) < 1.5 and abs(e) < 1.5 and alt < 0.3, f"landed at ({n:.1f}, {e:.1f})"
    bad = [p for p in track if inside_square(p[0], p[1])]
    assert not bad, f"inside the exclusion square: {bad[:3]}"
    assert min(abs(p[1]) for p in track if 15.0 < p[0] < 35.0) > 8.0
