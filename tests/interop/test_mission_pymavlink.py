"""The MAVLink mission protocol by hand with pymavlink, and missions flown by MISSION_START.

Upload (MISSION_COUNT, MISSION_REQUEST_INT, MISSION_ITEM_INT, MISSION_ACK), download
(MISSION_REQUEST_LIST, MISSION_COUNT, items bitwise equal incl. NaN params, a legacy
MISSION_REQUEST answered with MISSION_ITEM_INT), a refused upload keeping the old plan, count 0
and MISSION_CLEAR_ALL clearing; then MISSION_START (command 300) flying a list with
MISSION_CURRENT advancing with its mission_state and a MISSION_ITEM_REACHED for every item;
`run --mission` preloading mission/plans/square.plan and flying it; and a plan as QGroundControl
4.x exports it (mission/plans/qgc_export.plan) loaded with --mission and flown to completion.
"""

from __future__ import annotations

import math
import struct
import sys
import time

import pytest

from conftest import REPO, TOOLS, MavClient, Sitl, mavlink, ne_of, offset_latlon, wall_s

sys.path.insert(0, str(TOOLS))
from fly_mission import load_plan  # noqa: E402

MISSION = mavlink.MAV_MISSION_TYPE_MISSION
NAN = float("nan")
GCS = (255, 190)


def f32_bits(v: float) -> int:
    return struct.unpack("<I", struct.pack("<f", v))[0]


def item(seq, command, frame, params, x=0, y=0, z=0.0, autocontinue=1):
    """One MISSION_ITEM_INT as a plain tuple of what travels."""
    return {"seq": seq, "frame": frame, "command": command, "current": int(seq == 0), "autocontinue": autocontinue,
            "params": tuple(params), "x": x, "y": y, "z": z}


def wire(d: dict) -> tuple:
    """Every field that travels; floats by their bits, so NaN compares equal to NaN."""
    return (d["seq"], d["frame"], d["command"], d["current"], d["autocontinue"],
            tuple(f32_bits(p) for p in d["params"]), d["x"], d["y"], f32_bits(d["z"]))


def from_msg(m) -> dict:
    return {"seq": m.seq, "frame": m.frame, "command": m.command, "current": m.current,
            "autocontinue": m.autocontinue, "params": (m.param1, m.param2, m.param3, m.param4),
            "x": m.x, "y": m.y, "z": m.z}


def send_item(c: MavClient, it: dict, mission_type: int = MISSION) -> None:
    c.mav.mission_item_int_send(1, 1, it["seq"], it["frame"], it["command"], it["current"], it["autocontinue"],
                                *it["params"], it["x"], it["y"], it["z"], mission_type)


def upload(c: MavClient, items: list[dict], mission_type: int = MISSION, timeout_s: float = 15.0):
    """Upload by hand; returns (MISSION_ACK, the seqs the vehicle asked for). Fails on a legacy MISSION_REQUEST."""
    c.mav.mission_count_send(1, 1, len(items), mission_type)
    asked = []
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        m = c.recv(["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], deadline - time.monotonic())
        assert m.mission_type == mission_type, f"{m.get_type()} echoes mission_type"
        assert (m.target_system, m.target_component) == GCS, f"{m.get_type()} addressed to the uploader"
        if m.get_type() == "MISSION_ACK":
            return m, asked
        assert m.get_type() == "MISSION_REQUEST_INT", "the vehicle must ask with MISSION_REQUEST_INT"
        asked.append(m.seq)
        send_item(c, items[m.seq], mission_type)
    raise AssertionError(f"no MISSION_ACK within {timeout_s} s (asked {asked})")


def download(c: MavClient, mission_type: int = MISSION, legacy=()) -> list[dict]:
    """Download by hand: items by MISSION_REQUEST_INT, or by the legacy MISSION_REQUEST for seqs in `legacy`."""
    # Asked again if the answer does not come, as ground stations do: a client that has not read
    # its socket for a while (a subprocess ran) has a full receive buffer, and the kernel drops the
    # MISSION_COUNT that arrives before the backlog is drained.
    for attempt in range(3):
        c.mav.mission_request_list_send(1, 1, mission_type)
        try:
            count = c.recv("MISSION_COUNT", 2, lambda m: m.mission_type == mission_type).count
            break
        except AssertionError:
            if attempt == 2:
                raise
    items = []
    for seq in range(count):
        for attempt in range(5):
            if seq in legacy:
                c.mav.mission_request_send(1, 1, seq, mission_type)
            else:
                c.mav.mission_request_int_send(1, 1, seq, mission_type)
            try:
                m = c.recv(["MISSION_ITEM_INT", "MISSION_ITEM"], 1.0, lambda m, s=seq: m.seq == s)
            except AssertionError:
                continue
            assert m.get_type() == "MISSION_ITEM_INT", f"seq {seq} answered with {m.get_type()}"
            assert m.mission_type == mission_type
            items.append(from_msg(m))
            break
        else:
            raise AssertionError(f"item {seq} never arrived")
    c.mav.mission_ack_send(1, 1, mavlink.MAV_MISSION_ACCEPTED, mission_type)
    return items


def arm_and_start(c: MavClient, last_seq: int) -> None:
    ack = c.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1,))
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED, f"arm: {ack.result}"
    ack = c.command_long(mavlink.MAV_CMD_MISSION_START, (0, last_seq))
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED, f"MISSION_START: {ack.result}"


def fly_to_completion(c: MavClient, count: int, timeout_s: float) -> dict:
    """Follow MISSION_CURRENT / MISSION_ITEM_REACHED / positions until COMPLETE and the disarm."""
    seen = {"current": [], "reached": [], "track": [], "texts": []}
    deadline = time.monotonic() + timeout_s
    complete = False
    while time.monotonic() < deadline:
        m = c.recv(["MISSION_CURRENT", "MISSION_ITEM_REACHED", "GLOBAL_POSITION_INT", "HEARTBEAT", "STATUSTEXT"],
                   deadline - time.monotonic())
        t = m.get_type()
        if t == "MISSION_CURRENT":
            assert m.total == count, f"MISSION_CURRENT.total {m.total}"
            key = (m.seq, m.mission_state)
            if not seen["current"] or seen["current"][-1] != key:
                seen["current"].append(key)
            complete |= m.mission_state == mavlink.MISSION_STATE_COMPLETE
        elif t == "MISSION_ITEM_REACHED":
            if not seen["reached"] or seen["reached"][-1] != m.seq:
                seen["reached"].append(m.seq)
        elif t == "GLOBAL_POSITION_INT":
            n, e = ne_of(m.lat * 1e-7, m.lon * 1e-7)
            seen["track"].append((n, e, m.relative_alt * 1e-3))
        elif t == "STATUSTEXT":
            seen["texts"].append(m.text)
        elif t == "HEARTBEAT" and complete and not m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED:
            return seen
    raise AssertionError(f"not complete and disarmed within {timeout_s:.0f} s: current {seen['current']}, "
                         f"reached {seen['reached']}")


def assert_progress_in_order(seen: dict, count: int) -> None:
    assert seen["reached"] == list(range(count)), f"MISSION_ITEM_REACHED {seen['reached']}"
    states = [s for _, s in seen["current"]]
    seqs = [q for q, s in seen["current"] if s == mavlink.MISSION_STATE_ACTIVE]
    assert seqs == sorted(seqs) and seqs[0] == 0, f"MISSION_CURRENT while ACTIVE {seen['current']}"
    assert states[-1] == mavlink.MISSION_STATE_COMPLETE, f"states {seen['current']}"
    assert mavlink.MISSION_STATE_ACTIVE in states


def closest_m(track, n, e, up) -> float:
    return min(math.dist(p, (n, e, up)) for p in track)


# ------------------------------------------------------------------ the protocol by hand

def ll_e7(n, e):
    lat, lon = offset_latlon(n, e)
    return round(lat * 1e7), round(lon * 1e7)


def hand_plan() -> list[dict]:
    F = mavlink
    return [
        item(0, F.MAV_CMD_NAV_TAKEOFF, F.MAV_FRAME_GLOBAL_RELATIVE_ALT, (0, 0, 0, NAN), *ll_e7(0, 0), 8.0),
        item(1, F.MAV_CMD_DO_CHANGE_SPEED, F.MAV_FRAME_MISSION, (1, 6, -1, 0), 0, 0, NAN),
        item(2, F.MAV_CMD_NAV_WAYPOINT, F.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, (0, 1.0, 0, NAN), *ll_e7(20, 0), 8.0),
        item(3, F.MAV_CMD_NAV_LOITER_TIME, F.MAV_FRAME_GLOBAL_RELATIVE_ALT, (1.5, 0, 0, NAN), *ll_e7(20, 15), 8.0),
        item(4, F.MAV_CMD_NAV_WAYPOINT, F.MAV_FRAME_GLOBAL, (0, 1.0, 0, 45.0), *ll_e7(5, 15), 488.0 + 10.0),
        item(5, F.MAV_CMD_NAV_RETURN_TO_LAUNCH, F.MAV_FRAME_MISSION, (0, 0, 0, 0), 0, 0, 0.0),
    ]


def test_upload_download_refuse_and_clear_by_hand(gcs):
    gcs.wait_heartbeat()
    plan = hand_plan()
    ack, asked = upload(gcs, plan)
    assert ack.type == mavlink.MAV_MISSION_ACCEPTED
    assert asked == list(range(len(plan))), "each item requested once, in order"
    # Download: equal bit for bit (NaN params and z included); seqs 1 and 4 by the legacy MISSION_REQUEST.
    got = download(gcs, legacy=(1, 4))
    assert [wire(g) for g in got] == [wire(p) for p in plan]
    # The vehicle reports the stored mission as not started.
    cur = gcs.recv("MISSION_CURRENT", 5)
    assert (cur.seq, cur.total, cur.mission_state) == (0, len(plan), mavlink.MISSION_STATE_NOT_STARTED)

    # An item in a frame the vehicle cannot fly (LOCAL_NED) is refused with the precise result, and the
    # stored mission stays as it was.
    bad = [item(0, mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_FRAME_LOCAL_NED, (0, 0, 0, 0), 10000, 0, -5.0)]
    ack, _ = upload(gcs, bad)
    assert ack.type == mavlink.MAV_MISSION_UNSUPPORTED_FRAME
    assert [wire(g) for g in download(gcs)] == [wire(p) for p in plan]

    # A DO_JUMP to itself is an invalid param1.
    jump = [plan[0], item(1, mavlink.MAV_CMD_DO_JUMP, mavlink.MAV_FRAME_MISSION, (1, 2, 0, 0))]
    ack, _ = upload(gcs, jump)
    assert ack.type == mavlink.MAV_MISSION_INVALID_PARAM1

    # Count 0 clears (ACK at once, nothing requested), and the vehicle then reports no mission.
    ack, asked = upload(gcs, [])
    assert ack.type == mavlink.MAV_MISSION_ACCEPTED and asked == []
    assert download(gcs) == []
    gcs.recv("MISSION_CURRENT", 5, lambda m: m.mission_state == mavlink.MISSION_STATE_NO_MISSION,
             "MISSION_CURRENT NO_MISSION")

    # MISSION_CLEAR_ALL clears too.
    upload(gcs, plan)
    gcs.mav.mission_clear_all_send(1, 1, MISSION)
    ack = gcs.recv("MISSION_ACK", 5)
    assert ack.type == mavlink.MAV_MISSION_ACCEPTED and ack.mission_type == MISSION
    assert download(gcs) == []


def test_mission_start_flies_the_hand_made_mission(gcs):
    gcs.wait_heartbeat()
    plan = hand_plan()
    ack, _ = upload(gcs, plan)
    assert ack.type == mavlink.MAV_MISSION_ACCEPTED
    arm_and_start(gcs, len(plan) - 1)
    seen = fly_to_completion(gcs, len(plan), wall_s(120, 60))
    assert_progress_in_order(seen, len(plan))
    track = seen["track"]
    # Within each waypoint's acceptance radius (1 m; the loiter's default), at the commanded heights.
    assert closest_m(track, 0, 0, 8) < 0.5, "takeoff to 8 m above home"
    assert closest_m(track, 20, 0, 8) < 1.0
    assert closest_m(track, 20, 15, 8) < 1.0
    assert closest_m(track, 5, 15, 10) < 1.0, "AMSL waypoint 498 m = 10 m above home"
    n, e, up = track[-1]
    assert math.hypot(n, e) < 1.0 and abs(up) < 0.2, f"RTL landed at home, not {n:.2f} {e:.2f} {up:.2f}"


# ------------------------------------------------------------------ plan files preloaded with --mission

@pytest.fixture
def planned(tmp_path, request):
    """A vehicle started with `run --mission <plan>` (the plan named by the test's parameter)."""
    path = REPO / "mission" / "plans" / request.param
    s = Sitl(tmp_path, request.node.name[:40], extra_args=["--mission", str(path)]).start()
    c = MavClient(s.gcs_port)
    yield c, path
    c.close()
    s.stop()


@pytest.mark.parametrize("planned", ["square.plan"], indirect=True)
def test_run_mission_preloads_and_flies_the_square(planned):
    c, path = planned
    c.wait_heartbeat()
    expected = load_plan(path)["mission"]
    got = download(c)
    assert len(got) == len(expected) == 6
    for g, e in zip(got, expected):
        assert (g["frame"], g["command"], g["x"], g["y"]) == (e.frame, e.command, e.x, e.y)
        assert [f32_bits(v) for v in g["params"]] == [f32_bits(v) for v in e.params]
        assert f32_bits(g["z"]) == f32_bits(e.z)
    arm_and_start(c, len(got) - 1)
    seen = fly_to_completion(c, len(got), wall_s(150, 60))
    assert_progress_in_order(seen, len(got))
    # The four corners, 10 m up. They have no hold time, so the vehicle flies through them at PX4's
    # corner speed and counts each reached inside NAV_ACC_RAD (2 m), as PX4 does; the track (sampled
    # at the position stream's rate) passes each within that radius.
    for g in got[1:5]:
        n, e = ne_of(g["x"] * 1e-7, g["y"] * 1e-7)
        assert closest_m(seen["track"], n, e, 10.0) < 2.0, f"corner {n:.1f} N {e:.1f} E"
    n, e, up = seen["track"][-1]
    assert math.hypot(n, e) < 1.0 and abs(up) < 0.2, "RTL lands at home"


@pytest.mark.parametrize("planned", ["qgc_export.plan"], indirect=True)
def test_qgc_exported_plan_loads_and_flies_to_completion(planned):
    c, path = planned
    c.wait_heartbeat()
    got = download(c)
    expected = load_plan(path)["mission"]
    assert [(g["command"], g["frame"]) for g in got] == [(e.command, e.frame) for e in expected]
    assert [(g["command"], g["frame"]) for g in got] == [(22, 3), (178, 2), (16, 3), (16, 3), (115, 2), (19, 3),
                                                         (16, 0), (20, 2)]
    assert math.isnan(got[0]["params"][3]), "QGC's null yaw arrives as NaN"
    assert got[6]["z"] == 500.0, "AltitudeMode 2 (absolute): frame 0, z AMSL"
    arm_and_start(c, len(got) - 1)
    seen = fly_to_completion(c, len(got), wall_s(150, 60))
    assert_progress_in_order(seen, len(got))
    track = seen["track"]
    assert closest_m(track, 35, 0, 12) < 1.0 and closest_m(track, 35, 25, 12) < 1.0
    assert closest_m(track, 0, 25, 12) < 1.0, "loiter point"
    assert closest_m(track, -10, 10, 12) < 1.0, "AMSL 500 m waypoint = 12 m above the 488 m home"
    assert not [t for t in seen["texts"] if "not supported" in t], f"every item flown: {seen['texts']}"
    n, e, up = track[-1]
    assert math.hypot(n, e) < 1.0 and abs(up) < 0.2, "RTL lands at home"
