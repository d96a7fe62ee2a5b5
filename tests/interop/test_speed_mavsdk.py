"""A MAVSDK mission against a vehicle 200 times faster than real time, with both Python APIs.

Issue 11's acceptance: take off, four waypoints, land (MAVSDK's Mission plugin, as at speed 1 in
test_mission_mavsdk.py) against `run --speed 200` (CHADC_FAST_SPEED), with the same checks:
upload, progress to 4/4 and is_mission_finished, every acceptance radius passed and every leg flown
at its speed (MAVSDK's position stream), download equals upload, land and disarm. A pymavlink
client on the other link (GCS) records the vehicle's GLOBAL_POSITION_INT and HEARTBEAT stream
during the flight and checks the same flight from it, on vehicle time (`time_boot_ms`): takeoff
to 10 m, each waypoint within its radius, armed during the flight and disarmed on the ground at
the end. The real-time factor the vehicle reached with the client attached is printed (-s shows
it; the README quotes it); it is not asserted (a benchmark, not a test).

Nothing here waits in vehicle time on the client's side: the client's timeouts are wall seconds
(MAVSDK's own, and the bounds below), which a faster vehicle only makes easier to meet. There is
no pause/resume step: pausing "half-way along a leg" is a race between the client's reaction
(tens of wall milliseconds) and a leg that lasts 75 ms of wall time at speed 200.
"""

from __future__ import annotations

import asyncio
import math
import os
import socket
import threading
import time

import pytest

from conftest import Loop, Sitl, first_match, mavlink, ne_of, offset_latlon
from mavsdk_apis import KINDS, GrpcApi, NativeApi, chain_step

FAST = float(os.environ.get("CHADC_FAST_SPEED", "200"))
ALT_M = 10.0
ACCEPT_M = 1.0
HOLD_S = 1.0
WAYPOINTS = [(60.0, 0.0, 6.0), (60.0, 60.0, 9.0), (0.0, 60.0, 4.0), (0.0, 0.0, 7.0)]
PLUGINS = ("telemetry", "action", "mission", "mission_raw")


class RawRecorder:
    """Every datagram the vehicle sends to the GCS link's remote port, with its wall arrival time.

    A thread only receives (the work a client does at 200x is parsing, which happens after the
    flight, with pymavlink, for the messages checked).
    """

    def __init__(self, port: int):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        self.sock.bind(("127.0.0.1", port))
        self.sock.settimeout(0.2)
        self.datagrams: list[tuple[float, bytes]] = []
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self):
        while not self.stop.is_set():
            try:
                data = self.sock.recv(65536)
            except socket.timeout:
                continue
            except OSError:
                return
            self.datagrams.append((time.monotonic(), data))

    def close(self):
        self.stop.set()
        self.thread.join(timeout=5)
        self.sock.close()

    def messages(self, ids: set[int]):
        """(wall s, pymavlink message) for the frames with these message ids, in order."""
        mav = mavlink.MAVLink(None)
        out = []
        for t, d in self.datagrams:
            i = 0
            while i + 12 <= len(d):
                if d[i] != 0xFD:  # the vehicle sends MAVLink 2 only
                    break
                n = 12 + d[i + 1] + (13 if d[i + 2] & 1 else 0)
                msgid = d[i + 7] | d[i + 8] << 8 | d[i + 9] << 16
                if msgid in ids:
                    try:
                        out.append((t, mav.decode(bytearray(d[i:i + n]))))
                    except Exception as e:  # noqa: BLE001  (a frame pymavlink refuses fails the check below)
                        out.append((t, e))
                i += n
        return out


@pytest.fixture(scope="module", params=KINDS)
def flight(request, tmp_path_factory):
    """One vehicle at speed FAST, its GCS-link recorder, one MAVSDK API, one event loop."""
    kind = request.param
    workdir = tmp_path_factory.mktemp(f"speed-{kind}")
    sitl = Sitl(workdir, f"speed-{kind}", speed=FAST)
    recorder = RawRecorder(sitl.gcs_port)
    sitl.start()
    loop = Loop()
    api = None
    try:
        api = (NativeApi if kind == "native" else GrpcApi)(sitl, workdir, PLUGINS)
        api.use_types("telemetry", "FlightMode")
        yield {"api": api, "loop": loop, "sitl": sitl, "failed": None, "recorder": recorder,
               "track": [], "progress": [], "plan": None, "kind": kind}
    finally:
        recorder.close()
        if api is not None:
            api.close()
        loop.close()
        sitl.stop()


@pytest.fixture
def step(flight, request):
    yield from chain_step(flight, request)


async def record_progress(api, progress: list) -> None:
    async for p in api.stream("mission_progress", "mission"):
        progress.append((p.current, p.total))


async def record_track(api, track: list) -> None:
    async for pv in api.stream("position_velocity_ned"):
        p, v = pv.position, pv.velocity
        track.append((p.north_m, p.east_m, -p.down_m, math.hypot(v.north_m_s, v.east_m_s)))


async def until(cond, poll_s: float = 0.01):
    while not cond():
        await asyncio.sleep(poll_s)
    return True


def test_connect_and_upload(step):
    api, loop = step["api"], step["loop"]
    loop.run(api.connect(), 20, "connect")
    loop.run(first_match(api.stream("health_all_ok"), lambda ok: ok, "health_all_ok"), 10, "health_all_ok True")
    loop.run(first_match(api.stream("home"), lambda h: True, "home"), 10, "home position")
    items = []
    for n, e, speed in WAYPOINTS:
        lat, lon = offset_latlon(n, e)
        items.append(api.mission_item(lat, lon, ALT_M, speed, ACCEPT_M, HOLD_S))
    plan = api.mission_plan(items)
    loop.run(api.mission.upload_mission(plan), 15, "upload_mission")
    step["plan"] = plan
    raw = loop.run(api.mission_raw.download_mission(), 15, "mission_raw download")
    assert len(raw) == 12 and [r.seq for r in raw] == list(range(12)), "MAVSDK's 12 wire items stored"


def test_arm_start_and_fly_to_four_of_four(step):
    api, loop = step["api"], step["loop"]
    progress = step["progress"]
    step["recorders"] = [loop.loop.create_task(record_track(api, step["track"])),
                         loop.loop.create_task(record_progress(api, progress))]
    step["wall0"] = time.monotonic()
    loop.run(api.action.arm(), 10, "arm")
    loop.run(api.mission.start_mission(), 10, "start_mission")
    loop.run(until(lambda: progress and progress[-1] == (4, 4)), 60, "progress 4/4")
    currents = [c for c, _ in progress]
    assert currents == sorted(currents) and {1, 2, 3, 4} <= set(currents), f"progress {progress}"

    async def finished():
        while not await api.mission.is_mission_finished():
            await asyncio.sleep(0.02)
        return True

    assert loop.run(finished(), 15, "is_mission_finished True")
    loop.run(first_match(api.stream("flight_mode"), lambda m: m == api.FlightMode.HOLD, "HOLD"), 10,
             "flight mode HOLD after the mission")


def test_passed_within_each_acceptance_radius_at_each_speed(step):
    track = step["track"]
    assert len(track) > 100, f"only {len(track)} positions recorded"
    i = 0
    arrivals = []
    for k, (n, e, _) in enumerate(WAYPOINTS):
        best = math.inf
        while i < len(track):
            d = math.dist(track[i][:3], (n, e, ALT_M))
            best = min(best, d)
            i += 1
            if d <= ACCEPT_M:
                break
        assert best <= ACCEPT_M, f"waypoint {k} ({n}, {e}, {ALT_M}): closest {best:.2f} m > {ACCEPT_M} m"
        arrivals.append(i)
    for k in range(3):
        top = max(p[3] for p in track[arrivals[k]:arrivals[k + 1]])
        want = WAYPOINTS[k][2]
        assert abs(top - want) < 0.5, f"leg {k + 1}->{k + 2}: top speed {top:.2f} m/s, commanded {want} m/s"


def test_download_equals_upload(step):
    api, loop = step["api"], step["loop"]
    got = loop.run(api.mission.download_mission(), 15, "download_mission")
    want = step["plan"]
    assert len(got.mission_items) == len(want.mission_items)
    for k, (g, w) in enumerate(zip(got.mission_items, want.mission_items)):
        assert abs(g.latitude_deg - w.latitude_deg) <= 1e-7 and abs(g.longitude_deg - w.longitude_deg) <= 1e-7, k
        for field in ("relative_altitude_m", "speed_m_s", "loiter_time_s", "acceptance_radius_m"):
            assert abs(getattr(g, field) - getattr(w, field)) <= 1e-5, f"item {k} {field}"


def test_land_and_disarm(step):
    api, loop = step["api"], step["loop"]
    for task in step["recorders"]:
        task.cancel()
    loop.run(api.action.land(), 10, "land")
    loop.run(first_match(api.stream("armed"), lambda a: not a, "disarmed"), 30, "landed and disarmed")
    step["wall1"] = time.monotonic()
    pos = loop.run(first_match(api.stream("position"), lambda p: True, "position"), 5, "position")
    n, e = ne_of(pos.latitude_deg, pos.longitude_deg)
    assert math.hypot(n, e) < 1.0 and abs(pos.relative_altitude_m) < 0.2, "landed below the last waypoint"


def test_the_other_link_saw_the_same_flight_on_vehicle_time(step):
    """pymavlink decodes the GCS link's GLOBAL_POSITION_INT and HEARTBEAT of the whole flight."""
    time.sleep(0.2)
    msgs = step["recorder"].messages({0, 33})
    bad = [m for _, m in msgs if isinstance(m, Exception)]
    assert not bad, f"pymavlink refused {len(bad)} frames: {bad[:3]}"
    pos = [(t, m) for t, m in msgs if m.get_type() == "GLOBAL_POSITION_INT" and m.get_srcSystem() == 1]
    hb = [(t, m) for t, m in msgs if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1]
    assert len(pos) > 100 and len(hb) > 10, f"{len(pos)} positions, {len(hb)} heartbeats"
    # Vehicle time runs forward in the stream.
    boot = [m.time_boot_ms for _, m in pos]
    assert boot == sorted(boot), "time_boot_ms never goes back"
    # The flight: up to 10 m, each waypoint within its radius in order, down again.
    track = [(*ne_of(m.lat * 1e-7, m.lon * 1e-7), m.relative_alt * 1e-3) for _, m in pos]
    assert max(p[2] for p in track) > ALT_M - 0.5, "took off to the mission altitude"
    i = 0
    for k, (n, e, _) in enumerate(WAYPOINTS):
        best = math.inf
        while i < len(track):
            d = math.dist(track[i], (n, e, ALT_M))
            best = min(best, d)
            i += 1
            if d <= ACCEPT_M + 0.1:  # lat/lon at 1e-7 degrees, altitude in mm
                break
        assert best <= ACCEPT_M + 0.1, f"GCS link: waypoint {k}: closest {best:.2f} m"
    armed = [bool(m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED) for _, m in hb]
    assert True in armed and armed[-1] is False, "armed in flight, disarmed at the end"
    assert abs(track[-1][2]) < 0.3, f"on the ground at the end: {track[-1][2]:.2f} m"
    # The speed reached with the client attached (reported, not asserted).
    w0, w1 = step.get("wall0"), step.get("wall1")
    flight = [(t, m.time_boot_ms) for t, m in pos if w0 <= t <= w1]
    if len(flight) > 1:
        rtf = (flight[-1][1] - flight[0][1]) * 1e-3 / (flight[-1][0] - flight[0][0])
        print(f"\nspeed {FAST:g} with {step['kind']} MAVSDK attached: vehicle time {(flight[-1][1] - flight[0][1]) * 1e-3:.1f} s "
              f"in {flight[-1][0] - flight[0][0]:.2f} s of wall time: real-time factor {rtf:.1f}")
