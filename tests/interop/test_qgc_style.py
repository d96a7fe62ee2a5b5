"""A QGroundControl-style session at the protocol level, instances, and the tlog read by pymavlink.

QGC listens on the GCS port, changes modes with the SET_MODE message, downloads parameters,
requests the mission list, takes off before arming (p7 AMSL) and then arms.
"""

from __future__ import annotations

import datetime
import math
import re
import struct
import subprocess
import sys
from pathlib import Path

from conftest import HOME_AMSL_M, MavClient, Sitl, mavlink, wall_s
from test_pymavlink import PX4_TAKEOFF, arm


def test_mission_list_request_answered(sitl, gcs):
    gcs.wait_heartbeat(5)
    gcs.mav.mission_request_list_send(1, 1, mavlink.MAV_MISSION_TYPE_MISSION)
    count = gcs.recv("MISSION_COUNT", 5)
    assert count.count == 0 and count.mission_type == mavlink.MAV_MISSION_TYPE_MISSION
    assert count.target_system == 255


def test_qgc_takeoff_before_arming_with_amsl_altitude(sitl, gcs):
    gcs.wait_heartbeat(5)
    nan = math.nan
    # QGC's Takeoff button: NAV_TAKEOFF while disarmed, p1=-1, p7 = AMSL (home + 6 m); then it arms.
    ack = gcs.command_long(mavlink.MAV_CMD_NAV_TAKEOFF, (-1, 0, 0, nan, nan, nan, HOME_AMSL_M + 6.0))
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED, f"takeoff while disarmed: {ack.result}"
    gcs.recv("HEARTBEAT", 5, lambda m: m.custom_mode == PX4_TAKEOFF, "HEARTBEAT in TAKEOFF")
    arm(gcs)
    gcs.recv("GLOBAL_POSITION_INT", wall_s(20, 20), lambda m: abs(m.relative_alt / 1000.0 - 6.0) < 0.3,
             "relative altitude 6 +- 0.3 m")


def test_instance_offsets_the_system_id(tmp_path):
    s = Sitl(tmp_path, "instance-2", extra_args=["--instance", "2"]).start()
    c = MavClient(s.gcs_port)
    try:
        hb = c.wait_heartbeat(5)
        assert hb.get_srcSystem() == 3 and hb.get_srcComponent() == 1
        c.mav.param_request_read_send(3, 1, b"MAV_SYS_ID", -1)
        m = c.recv("PARAM_VALUE", 5, lambda m: m.param_id == "MAV_SYS_ID")
        assert m.param_type == mavlink.MAV_PARAM_TYPE_INT32
        assert struct.unpack("<i", struct.pack("<f", m.param_value))[0] == 3
        # Commands addressed to sysid 1 are not for this vehicle; to sysid 3 they are.
        c.mav.command_long_send(3, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0)
        ack = c.recv("COMMAND_ACK", 5, lambda m: m.command == mavlink.MAV_CMD_REQUEST_MESSAGE)
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED and ack.get_srcSystem() == 3
    finally:
        c.close()
        s.stop()


def test_tlog_read_end_to_end_by_mavlogdump_after_sigterm(tmp_path):
    tlog = tmp_path / "flight.tlog"
    s = Sitl(tmp_path, "tlog", tlog=tlog).start()
    c = MavClient(s.gcs_port)
    try:
        c.wait_heartbeat(5)
        c.param_get("CTL_TYPE")  # one frame in, one out, both logged
        c.recv("GLOBAL_POSITION_INT", 5)
    finally:
        c.close()
        code = s.stop()
    assert code == 0, f"exit code after SIGTERM: {code}"
    assert tlog.stat().st_size > 0
    dump = Path(sys.executable).parent / "mavlogdump.py"
    r = subprocess.run([sys.executable, str(dump), str(tlog)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    # Lines read "2026-12-13 11:24:47.30: HEARTBEAT {...}": the record timestamps are Unix time.
    lines = [line for line in r.stdout.splitlines() if ": " in line]
    kinds = {line.split(": ", 1)[1].split(" ", 1)[0] for line in lines}
    first = datetime.datetime.strptime(lines[0].split(": ", 1)[0], "%Y-%m-%d %H:%M:%S.%f")
    assert abs((datetime.datetime.now() - first).total_seconds()) < 2 * 86400, f"tlog time {first} is not now"
    assert len(lines) > 20, f"only {len(lines)} messages in the tlog"
    for kind in ["HEARTBEAT", "GLOBAL_POSITION_INT", "PARAM_VALUE", "PARAM_REQUEST_READ"]:
        assert kind in kinds, f"{kind} missing from the tlog dump ({sorted(kinds)[:20]})"
    assert "BAD_DATA" not in kinds, "the tlog has frames mavlogdump could not parse"


def test_one_tlog_per_link_and_mavlogdump_counts_no_lost_frame(tmp_path):
    """Each link has its own tlog (`--tlog PATH` for the GCS link, PATH with `-api` for the API
    link), so each file holds one sequence of the vehicle's frames and mavlogdump's loss counter
    stays 0 on a clean run (both links in one file looked like thousands of lost packets)."""
    tlog = tmp_path / "clean.tlog"
    api_tlog = tmp_path / "clean-api.tlog"
    s = Sitl(tmp_path, "clean-tlog", tlog=tlog).start()
    gcs = MavClient(s.gcs_port)
    api = MavClient(s.api_port, source_system=245, source_component=190)
    try:
        gcs.wait_heartbeat(5)
        api.wait_heartbeat(5)
        gcs.param_get("CTL_TYPE")
        api.param_set("MIS_TAKEOFF_ALT", 4.0, mavlink.MAV_PARAM_TYPE_REAL32)
        gcs.recv("PARAM_VALUE", 5, lambda m: m.param_id == "MIS_TAKEOFF_ALT", "the echo on the GCS link")
        # A refused command: its reason goes to both links.
        ack = api.command_long(mavlink.MAV_CMD_DO_SET_MODE, (1, 6, 0))
        assert ack.result == mavlink.MAV_RESULT_DENIED
        gcs.recv("STATUSTEXT", 5, what="the refusal's STATUSTEXT on the GCS link")
        gcs.recv("GLOBAL_POSITION_INT", 5)
    finally:
        gcs.close()
        api.close()
        code = s.stop()
    assert code == 0, f"exit code after SIGTERM: {code}"
    dump = Path(sys.executable).parent / "mavlogdump.py"
    for path, client in [(tlog, 255), (api_tlog, 245)]:
        r = subprocess.run([sys.executable, str(dump), "--show-loss", "--show-source", str(path)],
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stderr[-2000:]
        # pymavlink's tlog reader indexes the file first and keeps the sequence numbers it saw
        # there, so it reports a bogus loss at the first frame of each source, whatever the file
        # holds; every other loss it reports is real.
        sources: set[tuple[int, int]] = set()
        first_of_source = False
        lost, frames = [], 0
        for line in r.stdout.splitlines():
            if line.startswith("lost "):
                if not first_of_source:
                    lost.append(line)
                continue
            src = re.search(r"srcSystem=(\d+) srcComponent=(\d+)$", line)
            if src is None:
                continue
            frames += 1
            key = (int(src.group(1)), int(src.group(2)))
            first_of_source = key not in sources
            sources.add(key)
        assert not lost, f"{path.name}: mavlogdump reports lost frames: {lost[:5]}"
        assert frames > 100, f"{path.name}: only {frames} frames"
        assert {sysid for sysid, _ in sources} == {1, client}, f"{path.name}: frames from {sources}"
