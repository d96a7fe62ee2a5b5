"""Hardening (issue 13) against the real binary: MAVLink 2 signing with pymavlink's own signing,
a tlog on a full 64 kB filesystem, and hostile traffic (tools/hostile.py) while a ground station
and an API client are attached. Every outcome is read from the vehicle's telemetry or its files.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import socket
import subprocess
import sys
import select
import struct
import threading
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from conftest import TOOLS, Loop, MavClient, Sitl, first_match, free_tcp_port, mavlink, sitl_binary, wall_s

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
PX4_LAND = (4 << 16) | (6 << 24)
KEY = bytes(range(1, 33))
# Linux's SO_TIMESTAMPNS (also the control message's type); Python's socket module lacks the name.
SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", 35)


def armed(hb) -> bool:
    return bool(hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)


def signed_client(port: int) -> MavClient:
    c = MavClient(port)
    # pymavlink refuses unsigned frames once signing is set up (no allow_unsigned_callback):
    # every frame this client accepts from the vehicle carries a valid signature.
    c.conn.setup_signing(KEY, sign_outgoing=True)
    return c


def test_signing_pymavlink_flies_with_the_key_and_unsigned_commands_are_refused(tmp_path):
    key_file = tmp_path / "signing.key"
    key_file.write_bytes(KEY)
    start_ts = int((time.time() - 1_420_070_400) * 1e5)
    # Real time: a signing pymavlink client (SHA-256 in Python per frame) keeps up with the streams.
    sitl = Sitl(tmp_path, "signing", speed=1, extra_args=["--signing-key", str(key_file)]).start()
    unsigned = MavClient(sitl.api_port)
    signed = signed_client(sitl.gcs_port)
    try:
        hb = signed.wait_heartbeat(10)
        assert not armed(hb)
        # The signed client verifies our frames (its signing state counts good ones).
        assert signed.conn.mav.signing.goodsig_count > 0
        # Unsigned ARM, PARAM_SET, COMMAND_INT: no answer, nothing changes.
        unsigned.wait_heartbeat(10)
        unsigned.mav.command_long_send(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        unsigned.mav.param_set_send(1, 1, b"MIS_TAKEOFF_ALT", 7.25, mavlink.MAV_PARAM_TYPE_REAL32)
        unsigned.mav.command_int_send(1, 1, 0, mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 0, 0, 5.0)
        with pytest.raises(AssertionError):
            unsigned.recv("COMMAND_ACK", 2.0)
        value = signed.param_get("MIS_TAKEOFF_ALT")
        assert abs(value.param_value - 7.25) > 1e-3, "the unsigned PARAM_SET was applied"
        assert not armed(signed.wait_heartbeat(5)), "the unsigned ARM was obeyed"
        # A frame signed with another key is refused too.
        other = mavutil.mavlink_connection(f"udpout:127.0.0.1:{sitl.api_local_port}", source_system=254,
                                           source_component=190, dialect="common")
        other.setup_signing(bytes(32 * [0x55]), sign_outgoing=True)
        other.mav.command_long_send(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        time.sleep(0.5)
        assert not armed(signed.wait_heartbeat(5))
        other.close()
        # The signed client flies a full takeoff and landing.
        assert signed.param_set("MIS_TAKEOFF_ALT", 3.0, mavlink.MAV_PARAM_TYPE_REAL32).param_value == 3.0
        ack = signed.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1,))
        assert ack.result == ACCEPTED, signed.statustexts[-3:]
        nan = math.nan
        ack = signed.command_long(mavlink.MAV_CMD_NAV_TAKEOFF, (nan,) * 7)
        assert ack.result == ACCEPTED, signed.statustexts[-3:]
        signed.recv("GLOBAL_POSITION_INT", wall_s(20, 30), lambda m: abs(m.relative_alt / 1000.0 - 3.0) < 0.3,
                    "3 m after takeoff")
        ack = signed.command_long(mavlink.MAV_CMD_NAV_LAND, (0, 0, 0, nan, nan, nan, nan))
        assert ack.result == ACCEPTED
        signed.recv("HEARTBEAT", wall_s(40, 30), lambda m: not armed(m), "disarmed after landing")
        assert signed.conn.mav.signing.badsig_count == 0
    finally:
        unsigned.close()
        signed.close()
        code = sitl.stop()
    assert code == 0
    log = sitl.log_path.read_text(errors="replace")
    refused = re.search(r"API link: rx .*signing: \d+ accepted, (\d+) unsigned, (\d+) bad signature", log)
    assert refused and int(refused.group(1)) >= 3 and int(refused.group(2)) >= 1, log[-2000:]
    # The key and its last timestamp were written back (PX4's layout: 32 + 8 bytes), the
    # timestamp later than the clock at start (the signing clock runs on vehicle time).
    saved = key_file.read_bytes()
    assert len(saved) == 40 and saved[:32] == KEY
    ts = int.from_bytes(saved[32:], "little")
    assert ts > start_ts, (ts, start_ts)


def test_setup_signing_from_a_gcs_turns_signing_on(tmp_path):
    sitl = Sitl(tmp_path, "setup_signing", speed=1).start()
    gcs = MavClient(sitl.gcs_port)
    try:
        gcs.wait_heartbeat(10)
        ts = int((time.time() - 1_420_070_400) * 1e5)
        gcs.mav.setup_signing_send(1, 1, KEY, ts)
        time.sleep(0.3)
        # From now on the vehicle signs: an unsigned client's ARM is refused...
        gcs.mav.command_long_send(1, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        with pytest.raises(AssertionError):
            gcs.recv("COMMAND_ACK", 2.0)
        # ...and a client with the key is answered.
        gcs.conn.setup_signing(KEY, sign_outgoing=True)
        hb = gcs.wait_heartbeat(5)
        assert hb is not None and gcs.conn.mav.signing.goodsig_count > 0
        ack = gcs.command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, (mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION,))
        assert ack.result == ACCEPTED
    finally:
        gcs.close()
        sitl.stop()


def _can_mount_tmpfs() -> bool:
    if not shutil.which("unshare"):
        return False
    r = subprocess.run(["unshare", "-rm", "sh", "-c", "mount -t tmpfs -o size=64k tmpfs /mnt 2>/dev/null || "
                        "mount -t tmpfs -o size=64k tmpfs /tmp"], capture_output=True, timeout=10)
    return r.returncode == 0


def test_a_full_disk_sends_statustext_critical_and_the_tlog_stays_whole(tmp_path):
    if not _can_mount_tmpfs():
        pytest.skip("no user+mount namespaces here (unshare -rm): cannot make a 64 kB filesystem")
    mnt = tmp_path / "small"
    mnt.mkdir()
    out = tmp_path / "copy.tlog"
    sitl = Sitl(tmp_path, "fulldisk", tlog=mnt / "t.tlog", extra_args=["--duration", "40"])
    # The vehicle runs inside its own mount namespace with a 64 kB tmpfs for its tlogs; the
    # shell copies the file out when the vehicle has exited (the mount ends with the namespace).
    script = (f'mount -t tmpfs -o size=64k tmpfs "{mnt}" || exit 9; '
              f'"$0" "$@"; code=$?; cp "{mnt}/t.tlog" "{out}"; exit $code')
    sitl.args = ["unshare", "-rm", "sh", "-c", script, *sitl.args]
    # Listening before the start: the disk fills within the first second.
    gcs = MavClient(sitl.gcs_port)
    sitl.start()
    try:
        text = gcs.recv("STATUSTEXT", wall_s(40, 30), lambda m: "tlog write failed" in m.text,
                        "STATUSTEXT about the tlog")
        assert text.severity == mavlink.MAV_SEVERITY_CRITICAL
        deadline = time.monotonic() + wall_s(45, 30)
        while sitl.proc is not None and sitl.proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.2)
    finally:
        gcs.close()
        code = sitl.stop()
    assert code == 0, sitl.log_tail()
    log = sitl.log_path.read_text(errors="replace")
    assert "logging stopped" in log and "lost" in log, log[-2000:]
    assert out.is_file() and 0 < out.stat().st_size <= 64 * 1024
    dump = shutil.which("mavlogdump.py", path=str(Path(sys.executable).parent)) or shutil.which("mavlogdump.py")
    assert dump, "mavlogdump.py not found"
    r = subprocess.run([sys.executable, dump, "--show-types", str(out)], capture_output=True, text=True, timeout=60)
    r2 = subprocess.run([sys.executable, dump, str(out)], capture_output=True, text=True, timeout=60)
    assert r2.returncode == 0
    assert "BAD_DATA" not in r2.stdout, [l for l in r2.stdout.splitlines() if "BAD_DATA" in l][:5]
    assert "HEARTBEAT" in r.stdout


def _frames(data: bytes):
    """(system, component, message id, payload) of each MAVLink 2 frame in a datagram of the vehicle's."""
    i = 0
    while i + 12 <= len(data):
        if data[i] != 0xFD:
            i += 1
            continue
        n = data[i + 1]
        end = i + 12 + n + (13 if data[i + 2] & 1 else 0)
        yield data[i + 5], data[i + 6], int.from_bytes(data[i + 7:i + 10], "little"), data[i + 10:i + 10 + n]
        i = end


def _heartbeat_gaps(client: MavClient, stop: threading.Event, gaps: dict, alts: list, t_end: float):
    """Heartbeat gaps at the client's socket: by the kernel's arrival time of each datagram
    (SO_TIMESTAMPNS: what the vehicle delivered, whatever this Python thread's scheduling) and by
    when this thread saw it."""
    sock = client.conn.port
    sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
    last_k = last_a = None
    while not stop.is_set() and time.monotonic() < t_end:
        if not select.select([sock], [], [], 0.2)[0]:
            continue
        try:
            data, anc, _, _ = sock.recvmsg(65535, socket.CMSG_SPACE(16))
        except BlockingIOError:
            continue
        now = time.monotonic()
        kt = None
        for level, kind, d in anc:
            if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS:
                sec, ns = struct.unpack("qq", d[:16])
                kt = sec + ns * 1e-9
        for sysid, compid, msgid, payload in _frames(data):
            if (sysid, compid) != (1, 1):
                continue
            if msgid == 0:
                if last_k is not None and kt is not None:
                    gaps["kernel"].append(kt - last_k)
                if last_a is not None:
                    gaps["app"].append(now - last_a)
                last_k, last_a = kt, now
            elif msgid == 33:
                p = payload.ljust(28, b"\0")
                alts.append(struct.unpack_from("<i", p, 16)[0] / 1000.0)


def _udp_counters() -> dict[str, int]:
    """The kernel's UDP receive-error counters and the loopback backlog drops (all sockets)."""
    out = {}
    with open("/proc/net/snmp") as f:
        lines = [l.split() for l in f if l.startswith("Udp:")]
    for k, v in zip(lines[0][1:], lines[1][1:]):
        if k in ("InErrors", "RcvbufErrors", "SndbufErrors"):
            out[k] = int(v)
    with open("/proc/net/softnet_stat") as f:
        out["backlog_drops"] = sum(int(l.split()[1], 16) for l in f)
    return out


def _socket_drops(port: int) -> int:
    """Datagrams the kernel dropped for the UDP socket bound to 127.0.0.1:port (its buffer full)."""
    with open("/proc/net/udp") as f:
        for line in f.readlines()[1:]:
            cols = line.split()
            if int(cols[1].split(":")[1], 16) == port:
                return int(cols[-1])
    return -1


def test_hostile_traffic_leaves_the_ground_station_its_heartbeat_and_the_hover(tmp_path):
    sitl = Sitl(tmp_path, "hostile", speed=1, extra_args=["--stats"]).start()
    gcs = MavClient(sitl.gcs_port)
    api = MavClient(sitl.api_port, source_system=245, source_component=190)
    msrv = None
    for c in (gcs, api):
        # A Python client on a loaded machine: room for the streams while its thread waits.
        c.conn.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
    try:
        gcs.wait_heartbeat(10)
        api.wait_heartbeat(10)
        gcs.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        api.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        assert gcs.param_set("MIS_TAKEOFF_ALT", 5.0, mavlink.MAV_PARAM_TYPE_REAL32).param_value == 5.0
        assert gcs.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1,)).result == ACCEPTED
        nan = math.nan
        assert gcs.command_long(mavlink.MAV_CMD_NAV_TAKEOFF, (nan,) * 7).result == ACCEPTED
        gcs.recv("GLOBAL_POSITION_INT", 30, lambda m: abs(m.relative_alt / 1000.0 - 5.0) < 0.05, "hovering at 5 m")
        # A MAVSDK client too (mavsdk_server, as MAVSDK apps run it), connecting out to the API
        # link's local port: a peer of its own beside the pymavlink API client.
        import mavsdk_grpc

        server = os.path.join(os.path.dirname(mavsdk_grpc.__file__), "bin", "mavsdk_server")
        grpc_port = free_tcp_port()
        msrv_log_path = tmp_path / "mavsdk_server.log"
        msrv_log = open(msrv_log_path, "wb")
        msrv = subprocess.Popen([server, "-p", str(grpc_port), f"udpout://127.0.0.1:{sitl.api_local_port}"],
                                stdout=msrv_log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                start_new_session=True)
        time.sleep(3.0)
        attack_s = float(os.environ.get("CHADC_HOSTILE_S", "12"))
        rate = float(os.environ.get("CHADC_HOSTILE_RATE", "4000"))
        stop = threading.Event()
        gaps: dict[str, list[float]] = {"kernel": [], "app": []}
        alts: list[float] = []
        api_gaps: dict[str, list[float]] = {"kernel": [], "app": []}
        udp0 = _udp_counters()
        api_alts: list[float] = []
        t_end = time.monotonic() + attack_s + 3
        watchers = [threading.Thread(target=_heartbeat_gaps, args=(gcs, stop, gaps, alts, t_end)),
                    threading.Thread(target=_heartbeat_gaps, args=(api, stop, api_gaps, api_alts, t_end))]
        for w in watchers:
            w.start()

        def keepalive():
            # Both clients keep speaking at 1 Hz, as QGC and MAVSDK do.
            while not stop.is_set() and time.monotonic() < t_end:
                for c in (gcs, api):
                    c.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                stop.wait(1.0)

        ka = threading.Thread(target=keepalive)
        ka.start()
        ports = ["--port", str(sitl.gcs_local_port), "--port", str(sitl.api_local_port)]
        # CHADC_HOSTILE_RATE=0: the start-byte junk alone.
        hostile = subprocess.Popen([sys.executable, str(TOOLS / "hostile.py"), *ports,
                                    "--count", str(max(1, int(rate * attack_s))), "--rate", str(max(rate, 1)),
                                    "--duration", str(attack_s if rate > 0 else 0)],
                                   stdout=subprocess.PIPE, text=True)
        junk = subprocess.Popen([sys.executable, str(TOOLS / "hostile.py"), *ports, "--kinds", "startbytes",
                                 "--rate", "40", "--count", str(int(40 * attack_s)), "--duration", str(attack_s)],
                                stdout=subprocess.PIPE, text=True)
        h_out, _ = hostile.communicate(timeout=attack_s + 60)
        j_out, _ = junk.communicate(timeout=attack_s + 60)
        time.sleep(2.0)
        stop.set()
        for t in (*watchers, ka):
            t.join(timeout=10)
        udp1 = _udp_counters()
        drops = {"vehicle GCS": _socket_drops(sitl.gcs_local_port), "vehicle API": _socket_drops(sitl.api_local_port),
                 "GCS client": _socket_drops(sitl.gcs_port), "API client": _socket_drops(sitl.api_port)}
        print("datagrams dropped by the kernel on full socket buffers:", drops)
        print(h_out, j_out)
        print("loopback UDP counters during the attack:", {k: udp1[k] - udp0[k] for k in udp0})
        print(f"heartbeat gap max at arrival: GCS {max(gaps['kernel'], default=0):.3f} s, "
              f"API {max(api_gaps['kernel'], default=0):.3f} s; as the Python threads saw them: "
              f"GCS {max(gaps['app'], default=0):.3f} s, API {max(api_gaps['app'], default=0):.3f} s")
        assert drops["GCS client"] == 0 and drops["API client"] == 0, drops
        assert gaps["kernel"] and api_gaps["kernel"], "no heartbeats during the attack"
        assert max(gaps["kernel"]) < 1.5, f"GCS heartbeat gap {max(gaps['kernel']):.2f} s"
        assert max(api_gaps["kernel"]) < 1.5, f"API heartbeat gap {max(api_gaps['kernel']):.2f} s"
        assert alts and max(abs(a - 5.0) for a in alts) < 0.5, (min(alts), max(alts))
        # MAVSDK kept the vehicle through the attack (it logs a heartbeat timeout after 3 s
        # without one) and still reads its telemetry.
        from mavsdk_grpc import System

        async def mavsdk_check():
            system = System(mavsdk_server_address="127.0.0.1", port=grpc_port)
            await system.connect()
            await first_match(system.core.connection_state(), lambda c: c.is_connected, "is_connected")
            return await first_match(system.telemetry.position(), lambda p: True, "a position")

        loop = Loop()
        try:
            pos = loop.run(mavsdk_check(), 20, "MAVSDK after the attack")
        finally:
            loop.close()
            msrv.terminate()
            msrv.wait(timeout=10)
            msrv_log.close()
        msrv_text = msrv_log_path.read_text(errors="replace")
        print("mavsdk_server:", "\n".join(msrv_text.splitlines()[-8:]))
        assert abs(pos.relative_altitude_m - 5.0) < 0.5, pos
        assert not re.search(r"timed out|timeout|disconnected", msrv_text, re.I), msrv_text[-2000:]
        assert armed(gcs.wait_heartbeat(5))
        with open(f"/proc/{sitl.proc.pid}/status") as f:
            hwm_kb = next(int(line.split()[1]) for line in f if line.startswith("VmHWM"))
        assert hwm_kb < 20 * 1024, f"peak RSS {hwm_kb} kB"
        print(f"GCS heartbeat gap max {max(gaps['kernel']):.3f} s, API {max(api_gaps['kernel']):.3f} s; "
              f"altitude {min(alts):.3f}..{max(alts):.3f} m; peak RSS {hwm_kb} kB")
    finally:
        if msrv is not None and msrv.poll() is None:
            msrv.terminate()
            msrv.wait(timeout=10)
        gcs.close()
        api.close()
        code = sitl.stop()
    assert code == 0
    log = sitl.log_path.read_text(errors="replace")
    print("\n".join(l for l in log.splitlines() if "link:" in l or "stats:" in l or "rx " in l)[-4000:])
    assert "panicked" not in log
    assert "schedule restarted" not in log, log[-3000:]
    # The exit statistics count the refusals by reason.
    assert "incompat_flags=" in log and "bad_length=" in log, log[-3000:]
