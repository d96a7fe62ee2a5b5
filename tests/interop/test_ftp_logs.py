"""MAVLink FTP, component metadata and the log protocol against the real vehicle, with the clients that use them.

- MAVProxy 1.8 fetches the parameters over FTP (`@PARAM/param.pck?withdefaults=1`) as soon as it sees the vehicle;
  it must be done within 2 s of the first heartbeat, and its values must be the vehicle's (read back over the
  other link).
- MAVSDK (native API): `param.get_all_params` over PARAM_VALUE, an FTP burst download of `param.pck` that agrees
  with it bit for bit, an FTP upload of a one-entry `param.pck` that the other link sees as a PARAM_VALUE, and the
  component metadata (its parameter JSON, QGroundControl's schema) fetched over FTP.
- MAVSDK LogFiles lists the session's tlogs (one per link) after an older one and downloads them byte-identical to
  the files.
"""

from __future__ import annotations

import json
import os
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import Loop, MavClient, Sitl, first_match, mavlink

PCK_MAGIC = 0x671B
PCK_MAGIC_DEFAULTS = 0x671C


def decode_pck(data: bytes):
    """(num, total, {name: (type, raw value bits, default bits or None)}) of a param.pck file."""
    magic, num, total = struct.unpack_from("<HHH", data, 0)
    assert magic in (PCK_MAGIC, PCK_MAGIC_DEFAULTS), f"magic {magic:#x}"
    out, prev, i = {}, "", 6
    while i < len(data):
        if data[i] == 0:
            i += 1
            continue
        ptype, flags = data[i] & 0x0F, data[i] >> 4
        common, name_len = data[i + 1] & 0x0F, (data[i + 1] >> 4) + 1
        assert ptype in (3, 4) and common <= len(prev) and common + name_len <= 16, f"entry at {i}"
        name = prev[:common] + data[i + 2:i + 2 + name_len].decode()
        i += 2 + name_len
        (bits,) = struct.unpack_from("<I", data, i)
        i += 4
        default = None
        if flags & 1:
            (default,) = struct.unpack_from("<I", data, i)
            i += 4
        out[name] = (ptype, bits, default)
        prev = name
    return num, total, out


def one_float_pck(name: str, value: float) -> bytes:
    body = bytes([4, (len(name) - 1) << 4]) + name.encode() + struct.pack("<f", value)
    return struct.pack("<HHH", PCK_MAGIC, 1, 6 + len(body)) + body


def param_count() -> int:
    from conftest import sitl_binary

    out = subprocess.run([str(sitl_binary()), "run", "--print-params"], capture_output=True, text=True, timeout=30)
    return sum(1 for line in out.stdout.splitlines() if line.startswith("| `"))


def test_mavproxy_fetches_the_parameters_over_ftp_within_2_s(tmp_path):
    mavproxy = Path(sys.executable).parent / "mavproxy.py"
    assert mavproxy.is_file(), "MAVProxy is in tools/requirements.txt: the venv must have mavproxy.py"
    # Real time, as PX4 SITL runs: MAVProxy's single Python loop falls behind a faster vehicle's
    # telemetry, and its replies wait behind it.
    s = Sitl(tmp_path, "mavproxy", speed=1.0).start()
    api = MavClient(s.api_port)
    proc = None
    try:
        api.wait_heartbeat(5)
        # Changed before MAVProxy connects: its download must show it.
        api.param_set("SIM_TURB_W20", 21.5, mavlink.MAV_PARAM_TYPE_REAL32)
        # Unread while MAVProxy works, this socket's buffer would fill with telemetry and drop the
        # replies read back below: a fresh socket on the same port reads them.
        api.close()
        proc = subprocess.Popen([sys.executable, str(mavproxy), f"--master=udpin:127.0.0.1:{s.gcs_port}",
                                 "--non-interactive", "--source-system=250"],
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                cwd=tmp_path, text=True, bufsize=1, env={**os.environ, "PYTHONUNBUFFERED": "1"})
        seen, detected, received = [], None, None
        deadline = time.monotonic() + 30
        assert proc.stdout is not None
        while time.monotonic() < deadline and received is None:
            line = proc.stdout.readline()
            if not line:
                break
            seen.append(line.rstrip())
            if "Detected vehicle" in line and detected is None:
                detected = time.monotonic()
            if "parameters (ftp)" in line and line.startswith("Received"):
                received = time.monotonic()
                n = int(line.split()[1])
        assert detected is not None, "MAVProxy never saw the vehicle:\n" + "\n".join(seen[-20:])
        assert received is not None, "MAVProxy did not finish an FTP parameter download:\n" + "\n".join(seen[-20:])
        print(f"MAVProxy: parameters {received - detected:.2f} s after the first heartbeat")
        assert received - detected < 2.0, f"{received - detected:.2f} s"
        assert n == param_count()
        # What MAVProxy saved is the vehicle's state, as the other link reads it.
        saved = {}
        parm = tmp_path / "mav.parm"
        for _ in range(50):
            if parm.is_file() and parm.stat().st_size > 0:
                break
            time.sleep(0.1)
        for line in parm.read_text().splitlines():
            k, v = line.split()[:2]
            saved[k] = float(v)
        assert len(saved) == n
        assert saved["SIM_TURB_W20"] == pytest.approx(21.5)
        assert saved["SYS_FAILURE_EN"] == 1
        api = MavClient(s.api_port)
        api.wait_heartbeat(5)  # pymavlink sends nothing before it has heard the vehicle
        for name in ["MPC_XY_CRUISE", "COM_RC_IN_MODE", "CTL_TYPE"]:
            pv = api.param_get(name, timeout_s=10)
            wire = pv.param_value
            if pv.param_type == mavlink.MAV_PARAM_TYPE_INT32:
                wire = struct.unpack("<i", struct.pack("<f", wire))[0]
            assert saved[name] == pytest.approx(wire), name
    finally:
        if proc is not None:
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
        api.close()
        s.stop()


@pytest.fixture
def mavsdk_session(tmp_path):
    import mavsdk.asyncio as m

    tlog = tmp_path / "logs" / "session.tlog"
    s = Sitl(tmp_path, "ftp-logs", tlog=tlog).start()
    loop = Loop()
    state = {"sitl": s, "loop": loop, "tlog": tlog}

    async def connect():
        drone = m.Mavsdk(m.Configuration.create_with_component_type(m.ComponentType.GROUND_STATION))
        await drone.add_any_connection(f"udpin://0.0.0.0:{s.api_port}")
        system = await drone.first_autopilot(timeout_s=10.0)
        assert system is not None
        return drone, system

    try:
        state["mavsdk"], state["system"] = loop.run(connect(), 20, "connect")
        yield state
    finally:
        state.pop("mavsdk", None)
        loop.close()
        s.stop()


def test_mavsdk_params_over_param_value_and_ftp_agree_and_an_upload_is_seen_on_the_other_link(mavsdk_session, tmp_path):
    from mavsdk.asyncio.plugins.ftp import FtpAsync
    from mavsdk.asyncio.plugins.param import ParamAsync

    loop, system, s = mavsdk_session["loop"], mavsdk_session["system"], mavsdk_session["sitl"]
    param, ftp = ParamAsync(system), FtpAsync(system)
    gcs = MavClient(s.gcs_port)
    try:
        gcs.wait_heartbeat(5)
        loop.run(param.set_param_float("MPC_XY_CRUISE", 7.5), 10, "set MPC_XY_CRUISE")
        # A name the vehicle lacks fails at once (PARAM_ERROR), as on PX4, instead of timing out.
        from mavsdk.plugins.param import ParamError, ParamResult

        async def set_unknown():
            try:
                await param.set_param_int("NO_SUCH_PARAM", 1)
            except ParamError as e:
                return e.result
            return None

        t0 = time.monotonic()
        result = loop.run(set_unknown(), 10, "set an unknown parameter")
        assert result == ParamResult.DOES_NOT_EXIST, result
        assert time.monotonic() - t0 < 1.0, "answered, not timed out"
        all_params = loop.run(param.get_all_params(), 30, "get_all_params")
        expect = {p.name: (3, struct.unpack("<I", struct.pack("<i", p.value))[0]) for p in all_params.int_params}
        expect.update({p.name: (4, struct.unpack("<I", struct.pack("<f", p.value))[0]) for p in all_params.float_params})
        assert len(expect) == param_count()

        async def download(path: str, where: Path):
            where.mkdir()
            async for _ in ftp.download(path, str(where), True):
                pass

        loop.run(download("@PARAM/param.pck?withdefaults=1", tmp_path / "dl"), 30, "FTP download of param.pck")
        data = (tmp_path / "dl" / "param.pck?withdefaults=1").read_bytes()
        num, total, packed = decode_pck(data)
        assert num == total == len(expect)
        assert {k: v[:2] for k, v in packed.items()} == expect
        # Defaults only where the value is not the default: MPC_XY_CRUISE was changed.
        assert packed["MPC_XY_CRUISE"][2] == struct.unpack("<I", struct.pack("<f", 5.0))[0]
        assert packed["CTL_TYPE"][2] is None

        # Upload one entry as PX4's suite does: the file must be called param.pck.
        up = tmp_path / "up"
        up.mkdir()
        (up / "param.pck").write_bytes(one_float_pck("MPC_XY_P", 1.45))

        async def upload():
            async for _ in ftp.upload(str(up / "param.pck"), "@PARAM"):
                pass

        loop.run(upload(), 30, "FTP upload of param.pck")
        assert loop.run(param.get_param_float("MPC_XY_P"), 10, "get MPC_XY_P") == pytest.approx(1.45)
        # The other link is told, as PX4 broadcasts a changed parameter.
        pv = gcs.recv("PARAM_VALUE", 5, lambda m: m.param_id == "MPC_XY_P", "MPC_XY_P broadcast on the GCS link")
        assert pv.param_value == pytest.approx(1.45)
    finally:
        gcs.close()


def test_mavsdk_fetches_the_parameter_metadata_over_ftp(mavsdk_session):
    from mavsdk.asyncio.plugins.component_metadata import ComponentMetadataAsync
    from mavsdk.plugins.component_metadata import MetadataType

    loop, system = mavsdk_session["loop"], mavsdk_session["system"]
    cm = ComponentMetadataAsync(system)

    async def fetch():
        updates = cm.subscribe_metadata_available()
        await cm.request_autopilot_component()
        return await first_match(updates, lambda u: u.type == MetadataType.PARAMETER, "parameter metadata")

    update = loop.run(fetch(), 30, "parameter metadata")
    meta = json.loads(update.json_metadata)
    assert meta["version"] == 1
    by_name = {p["name"]: p for p in meta["parameters"]}
    assert len(by_name) == param_count()
    w20 = by_name["SIM_TURB_W20"]
    assert (w20["type"], w20["units"], w20["default"], w20["group"]) == ("Float", "m/s", 15, "Simulator")
    assert by_name["CTL_TYPE"]["type"] == "Int32"
    assert "does not act on it" in by_name["MAN_KILL_GEST_T"]["longDesc"]


def test_mavsdk_log_files_downloads_the_session_tlog_byte_identical(mavsdk_session, tmp_path):
    from mavsdk.asyncio.plugins.log_files import LogFilesAsync

    loop, system, tlog = mavsdk_session["loop"], mavsdk_session["system"], mavsdk_session["tlog"]
    # An older session's tlog beside this one: listed first.
    old = tlog.parent / "older.tlog"
    old.write_bytes(bytes(range(256)) * 40)
    os.utime(old, (time.time() - 3600, time.time() - 3600))
    logs = LogFilesAsync(system)
    time.sleep(1.0)  # some telemetry in this session's tlog
    entries = loop.run(logs.get_entries(), 20, "LogFiles.get_entries")
    # The older session first, then this session's two (the API link's `-api` tlog sorts first).
    assert [e.id for e in entries] == [0, 1, 2], entries
    assert entries[0].size_bytes == old.stat().st_size
    files = [old, tlog.parent / "session-api.tlog", tlog]

    async def download(entry, path):
        async for _ in logs.download_log_file(entry, str(path)):
            pass

    for entry, file in zip(entries, files):
        if file != old:
            assert entry.size_bytes > 1000, f"{file.name}: flushed before the list"
        local = tmp_path / f"got-{entry.id}.tlog"
        loop.run(download(entry, local), 60, f"download {file.name}")
        got = local.read_bytes()
        assert len(got) == entry.size_bytes
        # This session's tlogs keep growing while they are downloaded: a download is the file's
        # prefix as listed.
        assert file.read_bytes()[:len(got)] == got, file.name
