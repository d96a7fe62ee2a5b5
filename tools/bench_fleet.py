#!/usr/bin/env python3
"""Live fleet benchmark: `chadc-sitl run --vehicles N --stats --duration S` for each N given.

For each N it reports the worst vehicle's tick lateness p50/p99/max (us), the ticks dropped, the
lowest real-time factor, the process's CPU time (user + system) per vehicle as a share of one
core, and the load average during the run (the machine may be shared). The largest N whose worst
p99 is under --p99-us (default 2000) with no tick dropped is printed last.

With --tlogs every vehicle writes its two tlogs (to a temporary directory, as `run` does by
default); the process's thread count is printed either way. With --mavsdk K, K vehicles spread over the fleet are flown while it runs, one MAVSDK (mavsdk
4.x, the repo's venv) each, all at once: connect on the vehicle's own API remote port, arm, take
off to 5 m, land, disarm; each one's result is printed (issue 11's acceptance samples ten of a
hundred). With --flood R, vehicle 0's GCS port is sent R datagrams per second (a valid
HEARTBEAT each, in bursts every millisecond) for the whole run, and the table shows the worst of
the other vehicles beside vehicle 0's own line.

Standard-library Python only (mavsdk for --mavsdk). Ports: every vehicle binds 127.0.0.1 ports
from --port-base (GCS local base, API local base + 1000, API remote base + 2000); the GCS remote
is base + 3000.

  tools/bench_fleet.py --vehicles 10,50,100 --duration 60
  tools/bench_fleet.py --vehicles 100 --duration 60 --mavsdk 10
  tools/bench_fleet.py --vehicles 10 --duration 60 --flood 10000
"""

from __future__ import annotations

import argparse
import asyncio
import os
import socket
import threading
import re
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
LINE = re.compile(
    r"stats: (?:vehicle (\d+) \(sysid \d+\): )?tick lateness p50 (\d+) us, p99 (\d+) us, max (\d+) us over (\d+) ticks; "
    r"real-time factor ([\d.]+) \(requested [^)]*\), (\d+) ticks dropped"
)


HEARTBEAT_GCS = bytes.fromhex("fd09000000ffbe0000000000000006080004033d48")  # sysid 255, compid 190


def flood(port: int, rate: int, stop: threading.Event, sent: list) -> None:
    """rate datagrams/s to 127.0.0.1:port, a burst every millisecond, until stop."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    t0 = time.monotonic()
    n = 0
    while not stop.is_set():
        due = int((time.monotonic() - t0) * rate)
        while n < due:
            try:
                s.sendto(HEARTBEAT_GCS, ("127.0.0.1", port))
            except OSError:
                pass
            n += 1
        time.sleep(0.001)
    sent.append((n, time.monotonic() - t0))
    s.close()


async def fly(i: int, port: int, alt_m: float = 5.0) -> str:
    """One MAVSDK on vehicle i's API remote port: arm, take off to alt_m, land; a one-line result."""
    import mavsdk.asyncio as m
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

    sdk = m.Mavsdk(m.Configuration.create_with_component_type(m.ComponentType.GROUND_STATION))
    await sdk.add_any_connection(f"udpin://0.0.0.0:{port}")
    system = await sdk.first_autopilot(timeout_s=20.0)
    if system is None:
        return f"vehicle {i}: no autopilot on {port}"
    sysid = await system.get_system_id()
    action, telemetry = ActionAsync(system), TelemetryAsync(system)
    t0 = time.monotonic()
    top = 0.0
    try:
        await action.set_takeoff_altitude(alt_m)
        await action.arm()
        await action.takeoff()
        async for p in telemetry.subscribe_position():
            top = max(top, p.relative_altitude_m)
            if p.relative_altitude_m > alt_m - 0.3:
                break
        await action.land()
        async for armed in telemetry.subscribe_armed():
            if not armed:
                break
        landed = None
        async for p in telemetry.subscribe_position():
            landed = p.relative_altitude_m
            break
    except Exception as e:  # noqa: BLE001  (reported, the others go on)
        return f"vehicle {i} (sysid {sysid}): FAILED {e!r} (top {top:.2f} m)"
    finally:
        action.destroy()
        telemetry.destroy()
        sdk.destroy()
    return (f"vehicle {i} (sysid {sysid}): armed, took off to {top:.2f} m, landed at {landed:.2f} m and "
            f"disarmed in {time.monotonic() - t0:.1f} s")


def fly_sample(n: int, k: int, base: int) -> list[str]:
    sample = sorted({round(j * (n - 1) / max(k - 1, 1)) for j in range(k)})

    async def all_flights():
        return await asyncio.gather(*(asyncio.wait_for(fly(i, base + 2000 + i), 120) for i in sample),
                                    return_exceptions=True)

    return [str(r) for r in asyncio.run(all_flights())]


def run(binary: str, n: int, duration: float, base: int, extra: list[str], mavsdk: int = 0,
        flood_rate: int = 0, tlogs: str | None = None) -> dict:
    args = [binary, "run", "--vehicles", str(n), "--stats", "--duration", f"{duration:g}",
            *(["--tlog", os.path.join(tlogs, "fleet.tlog")] if tlogs else ["--no-tlog"]),
            "--gcs-local", f"127.0.0.1:{base}", "--api-local", f"127.0.0.1:{base + 1000}",
            "--api-remote", f"127.0.0.1:{base + 2000}", "--gcs-remote", f"127.0.0.1:{base + 3000}", *extra]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    load0 = os.getloadavg()[0]
    t0 = time.monotonic()
    # The log goes to a file: a pipe read only at the end would fill and stall the tick threads.
    log = tempfile.TemporaryFile(mode="w+")
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=log, text=True, stdin=subprocess.DEVNULL)
    threads = None
    stop, sent = threading.Event(), []
    flooder = None
    if flood_rate:
        flooder = threading.Thread(target=flood, args=(base, flood_rate, stop, sent), daemon=True)
        flooder.start()
    flights = []
    time.sleep(1.0)
    try:
        threads = len(os.listdir(f"/proc/{proc.pid}/task"))
    except OSError:
        pass
    if mavsdk:
        flights = fly_sample(n, mavsdk, base)
    try:
        proc.wait(timeout=duration * 3 + 60)
    finally:
        stop.set()
        if flooder:
            flooder.join(timeout=5)
        if proc.poll() is None:
            proc.kill()
    wall = time.monotonic() - t0
    log.seek(0)
    stderr = log.read()
    log.close()
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    load1 = os.getloadavg()[0]
    if proc.returncode != 0:
        sys.exit(f"run --vehicles {n} failed ({proc.returncode}):\n{stderr[-2000:]}")
    # The last N stats lines are the exit report.
    final = {}
    for m in LINE.finditer(stderr):
        final[int(m.group(1) or 0)] = m
    if len(final) != n:
        sys.exit(f"run --vehicles {n}: {len(final)} stats lines\n{stderr[-2000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    ms = list(final.values())
    others = [final[i] for i in sorted(final) if i != 0] if flood_rate else []
    budget = re.findall(r"stats: vehicle 0 .*receive budget ran out on (\d+) GCS", stderr)
    return {
        "threads": threads,
        "flights": flights,
        "flood": sent[0] if sent else None,
        "vehicle0": final.get(0),
        "others_p99": max((int(m.group(3)) for m in others), default=None),
        "others_max": max((int(m.group(4)) for m in others), default=None),
        "budget0": budget[-1] if budget else None,
        "n": n,
        "p50": max(int(m.group(2)) for m in ms),
        "p99": max(int(m.group(3)) for m in ms),
        "max": max(int(m.group(4)) for m in ms),
        "dropped": max(int(m.group(7)) for m in ms),
        "rtf": min(float(m.group(6)) for m in ms),
        "cpu_per_vehicle_pct": 100.0 * cpu / wall / n,
        "cpu_s": cpu,
        "load": (load0 + load1) / 2,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--vehicles", default="1,10,50,100", help="comma-separated fleet sizes")
    ap.add_argument("--duration", type=float, default=30.0, help="vehicle seconds per run")
    ap.add_argument("--p99-us", type=int, default=2000)
    ap.add_argument("--port-base", type=int, default=30000)
    ap.add_argument("--bin", default=str(REPO / "target" / "release" / "chadc-sitl"))
    ap.add_argument("--mavsdk", type=int, default=0, help="fly this many sampled vehicles with MAVSDK")
    ap.add_argument("--flood", type=int, default=0, help="datagrams/s sent to vehicle 0's GCS port")
    ap.add_argument("--tlogs", action="store_true", help="write every vehicle's tlogs (to a temporary directory)")
    ap.add_argument("extra", nargs="*", help="more `run` arguments (after --)")
    a = ap.parse_args()
    print(f"{'N':>5} {'p50 us':>7} {'p99 us':>7} {'max us':>7} {'dropped':>7} {'min RTF':>8} "
          f"{'CPU %/veh':>9} {'load':>5}")
    best = None
    for n in (int(x) for x in a.vehicles.split(",")):
        with tempfile.TemporaryDirectory() as tmp:
            r = run(a.bin, n, a.duration, a.port_base, a.extra, a.mavsdk, a.flood, tmp if a.tlogs else None)
        print(f"{r['n']:>5} {r['p50']:>7} {r['p99']:>7} {r['max']:>7} {r['dropped']:>7} {r['rtf']:>8.4f} "
              f"{r['cpu_per_vehicle_pct']:>9.2f} {r['load']:>5.1f}", flush=True)
        print(f"  {r['threads']} threads in the process", flush=True)
        for f in r["flights"]:
            print(f"  MAVSDK {f}")
        if r["flood"]:
            k, secs = r["flood"]
            v0 = r["vehicle0"]
            print(f"  flood: {k} datagrams in {secs:.1f} s ({k / secs:.0f}/s) to vehicle 0; vehicle 0 p99 "
                  f"{v0.group(3)} us, max {v0.group(4)} us, receive budget ran out on {r['budget0']} GCS ticks; "
                  f"the other {n - 1}: worst p99 {r['others_p99']} us, worst max {r['others_max']} us")
        if r["p99"] < a.p99_us and r["dropped"] == 0:
            best = n
    print(f"largest N with every vehicle's p99 < {a.p99_us} us and no tick dropped: {best}")


if __name__ == "__main__":
    main()
