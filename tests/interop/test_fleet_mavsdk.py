"""`chadc-sitl run --vehicles N` flown by MAVSDK (mavsdk 4.x), as a PX4 multi-vehicle SITL is.

One process runs N vehicles; vehicle i sends its API link to its own port (the base + i here, as
14540 + i in PX4's scheme) and answers there as system id 1 + i. A sample of them is flown, one
MAVSDK instance each, all at once: connect, arm, take off to 5 m, land, disarm; meanwhile the
vehicles not flown stay on the ground and disarmed (seen on the shared GCS link with pymavlink).
"""

from __future__ import annotations

import asyncio
import socket
import subprocess
import time

import pytest

from conftest import _ACTIVE, SPEED, Loop, MavClient, mavlink, sitl_binary, wall_s

N = 6
SAMPLE = (0, 2, 5)
ALT_M = 5.0


def free_run(n: int) -> int:
    """A port P with P .. P+n-1 all free right now."""
    for _ in range(200):
        socks = []
        try:
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.bind(("127.0.0.1", 0))
            socks.append(s)
            base = s.getsockname()[1]
            if base + n >= 65000:
                continue
            for k in range(1, n):
                t = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(t)
                t.bind(("127.0.0.1", base + k))
            return base
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
    raise RuntimeError(f"no run of {n} free UDP ports")


class Fleet:
    name = "fleet"

    def __init__(self, workdir):
        self.gcs_port = free_run(1)
        self.gcs_local, self.api_local, self.api_remote = free_run(N), free_run(N), free_run(N)
        self.log_path = workdir / "fleet.log"
        self.args = [
            str(sitl_binary()), "run", "--vehicles", str(N), "--no-tlog", "--speed", f"{SPEED:g}",
            "--gcs-remote", f"127.0.0.1:{self.gcs_port}",
            "--gcs-local", f"127.0.0.1:{self.gcs_local}",
            "--api-local", f"127.0.0.1:{self.api_local}",
            "--api-remote", f"127.0.0.1:{self.api_remote}",
        ]
        self._log = open(self.log_path, "wb")
        self.proc = subprocess.Popen(self.args, stdout=self._log, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL, start_new_session=True)
        _ACTIVE.append(self)
        time.sleep(0.3)
        assert self.proc.poll() is None, self.log_tail()

    def log_tail(self, lines: int = 60) -> str:
        return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-lines:])

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)
        self._log.close()
        if self in _ACTIVE:
            _ACTIVE.remove(self)


@pytest.fixture
def fleet(tmp_path):
    f = Fleet(tmp_path)
    yield f
    f.stop()


async def fly(i: int, port: int) -> dict:
    """One MAVSDK on vehicle i's API port: arm, take off to ALT_M, land; what it saw."""
    import mavsdk.asyncio as m
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

    sdk = m.Mavsdk(m.Configuration.create_with_component_type(m.ComponentType.GROUND_STATION))
    await sdk.add_any_connection(f"udpin://0.0.0.0:{port}")
    system = await sdk.first_autopilot(timeout_s=10.0)
    assert system is not None, f"vehicle {i}: no autopilot on {port}"
    seen = {"sysid": await system.get_system_id(), "top_m": 0.0}
    action, telemetry = ActionAsync(system), TelemetryAsync(system)

    async def altitude_reaches(cond):
        async for p in telemetry.subscribe_position():
            seen["top_m"] = max(seen["top_m"], p.relative_altitude_m)
            if cond(p.relative_altitude_m):
                return

    try:
        await action.set_takeoff_altitude(ALT_M)
        await action.arm()
        await action.takeoff()
        await altitude_reaches(lambda h: h > ALT_M - 0.3)
        await action.land()
        async for armed in telemetry.subscribe_armed():
            if not armed:
                break
        async for p in telemetry.subscribe_position():
            seen["landed_m"] = p.relative_altitude_m
            break
    finally:
        action.destroy()
        telemetry.destroy()
        sdk.destroy()
    return seen


def test_sampled_vehicles_fly_on_their_own_ports_and_the_others_stay_down(fleet):
    loop = Loop()
    gcs = MavClient(fleet.gcs_port)
    try:
        # Every vehicle's heartbeat reaches the one GCS port.
        sysids = set()
        deadline = time.monotonic() + 10
        while len(sysids) < N and time.monotonic() < deadline:
            hb = gcs.conn.recv_match(type="HEARTBEAT", blocking=True, timeout=1)
            if hb is not None:
                sysids.add(hb.get_srcSystem())
        assert sysids == set(range(1, N + 1))

        async def all_flights():
            return await asyncio.gather(*(fly(i, fleet.api_remote + i) for i in SAMPLE))

        results = loop.run(all_flights(), wall_s(60, 60), "sampled flights")
        for i, r in zip(SAMPLE, results):
            assert r["sysid"] == 1 + i, f"vehicle {i}: {r}"
            assert r["top_m"] >= ALT_M - 0.3, f"vehicle {i}: {r}"
            assert r["landed_m"] < 0.5, f"vehicle {i}: {r}"
        # The others never armed: their latest heartbeats say disarmed.
        others = {1 + i for i in range(N) if i not in SAMPLE}
        latest = {}
        deadline = time.monotonic() + 5
        while set(latest) != others and time.monotonic() < deadline:
            hb = gcs.conn.recv_match(type="HEARTBEAT", blocking=True, timeout=1)
            if hb is not None and hb.get_srcSystem() in others:
                latest[hb.get_srcSystem()] = bool(hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        assert latest == {s: False for s in others}
    finally:
        gcs.close()
        loop.close()
