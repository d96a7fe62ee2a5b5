"""Data-link loss as PX4 handles it, over pymavlink at --speed 10 so the 30 s loss stays short:
a ground station sends HEARTBEATs (MAV_TYPE_GCS) while a mission flies; they stop for 30 s of
vehicle time; COM_DL_LOSS_T (10 s) after the last one the vehicle says "Connection to ground
station lost" and holds (NAV_DLL_ACT = 1); when the heartbeats come back it says "Data link
regained" and the mission resumes where it was, to completion.
"""

from __future__ import annotations

import json
import time

from conftest import HOME_LAT, HOME_LON, MavClient, Sitl, mavlink, offset_latlon
from safety_util import ACCEPTED, ARMED, PX4_HOLD, PX4_MISSION, Heartbeats, set_int, wait_text

SPEED = 10.0


def write_plan(path, points) -> None:
    """A QGC .plan with one SimpleItem per (command, north, east, alt); preloaded with --mission
    (an upload at 10x would have to answer each request within 0.3 s of wall time)."""
    items = []
    for k, (command, n, e, alt) in enumerate(points):
        lat, lon = offset_latlon(n, e)
        items.append({"autoContinue": True, "command": command, "doJumpId": k + 1, "frame": 3,
                      "params": [0, 0, 0, None, lat, lon, alt], "type": "SimpleItem"})
    plan = {"fileType": "Plan", "geoFence": {"circles": [], "polygons": [], "version": 2},
            "groundStation": "QGroundControl",
            "mission": {"cruiseSpeed": 15, "firmwareType": 12, "hoverSpeed": 5, "items": items,
                        "plannedHomePosition": [HOME_LAT, HOME_LON, 488.0], "vehicleType": 2, "version": 2},
            "rallyPoints": {"points": [], "version": 2}, "version": 1}
    path.write_text(json.dumps(plan))


def test_a_30_s_link_loss_in_a_mission_holds_at_com_dl_loss_t_and_the_mission_resumes(tmp_path):
    plan = tmp_path / "dll.plan"
    write_plan(plan, [(mavlink.MAV_CMD_NAV_TAKEOFF, 0.0, 0.0, 10.0), (mavlink.MAV_CMD_NAV_WAYPOINT, 150.0, 0.0, 10.0),
                      (mavlink.MAV_CMD_NAV_WAYPOINT, 150.0, 150.0, 10.0), (mavlink.MAV_CMD_NAV_LAND, 150.0, 150.0, 0.0)])
    sitl = Sitl(tmp_path, "dll", speed=SPEED, extra_args=("--mission", str(plan))).start()
    gcs = MavClient(sitl.gcs_port)
    hb = None
    try:
        gcs.wait_heartbeat(5)
        # At 10x the 50 Hz streams would outrun pymavlink and every timestamp read would be stale:
        # 5 Hz (vehicle time) each for the ones read here, the other fast ones off.
        for msg_id, interval_us in [(30, 200_000), (33, 200_000), (32, 200_000), (31, -1), (83, -1),
                                    (85, -1), (36, -1), (74, -1)]:
            gcs.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, (msg_id, interval_us))
        hb = Heartbeats(gcs, SPEED)
        assert set_int(gcs, "NAV_DLL_ACT", 1) == 1
        assert set_int(gcs, "COM_DL_LOSS_T", 10) == 10
        assert set_int(gcs, "COM_DL_LOSS_T", 2) == 10, "below 5 s: refused"
        assert gcs.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1,)).result == ACCEPTED
        assert gcs.command_long(mavlink.MAV_CMD_MISSION_START, (0, 3)).result == ACCEPTED
        gcs.recv("MISSION_CURRENT", 20, lambda m: m.seq == 1, "heading for waypoint 1")
        # The heartbeats stop (vehicle time from ATTITUDE's time_boot_ms).
        hb.on.clear()
        stop_ms = gcs.recv("ATTITUDE", 5).time_boot_ms
        hold = gcs.recv("HEARTBEAT", 10, lambda m: m.custom_mode == PX4_HOLD, "Hold on the link loss")
        hold_ms = gcs.recv("ATTITUDE", 5).time_boot_ms
        assert 8.0 < (hold_ms - stop_ms) / 1000.0 < 12.5, f"held {(hold_ms - stop_ms) / 1000:.1f} s after the stop"
        wait_text(gcs, "Connection to ground station lost")
        seq_at_loss = gcs.recv("MISSION_CURRENT", 5).seq
        # Still holding until 30 s after the stop, then the link comes back.
        while True:
            m = gcs.recv(["ATTITUDE", "HEARTBEAT"], 10)
            if m.get_type() == "HEARTBEAT":
                assert m.custom_mode == PX4_HOLD, f"left Hold during the loss: {m.custom_mode:#x}"
            elif m.time_boot_ms - stop_ms >= 30_000:
                break
        hb.on.set()
        gcs.recv("HEARTBEAT", 10, lambda m: m.custom_mode == PX4_MISSION, "the mission resumed")
        wait_text(gcs, "Data link regained")
        first = gcs.recv("MISSION_CURRENT", 5).seq
        assert first == seq_at_loss, f"resumed at item {first}, was at {seq_at_loss}"
        # To completion: landed at the last waypoint and disarmed.
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            m = gcs.recv("HEARTBEAT", 10)
            if not m.base_mode & ARMED:
                break
        else:
            raise AssertionError("mission not finished")
        p = gcs.recv("LOCAL_POSITION_NED", 5)
        assert abs(p.x - 150.0) < 2.0 and abs(p.y - 150.0) < 2.0, (p.x, p.y)
    finally:
        if hb is not None:
            hb.close()
        gcs.close()
        sitl.stop()
