#!/usr/bin/env python3
"""Live fleet benchmark: `chadc-sitl run --vehicles N --stats --duration S` for each N given.

For each N it reports the worst vehicle's tick lateness p50/p99/max (us), the ticks dropped, the
lowest real-time factor, the process's CPU time (user + system) per vehicle as a share of one
core, and the load average during the run (the machine may be shared). The largest N whose worst
p99 is under --p99-us (default 2000) with no tick dropped is printed last.

Standard-library Python only. Ports: every vehicle binds 127.0.0.1 ports from --port-base
(GCS local base, API local base + 1000, API remote base + 2000); the GCS remote is base + 3000.

  tools/bench_fleet.py --vehicles 10,50,100 --duration 60
"""

from __future__ import annotations

import argparse
import os
import re
import resource
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
LINE = re.compile(
    r"stats: (?:vehicle (\d+) \(sysid \d+\): )?tick lateness p50 (\d+) us, p99 (\d+) us, max (\d+) us over (\d+) ticks; "
    r"real-time factor ([\d.]+) \(requested [^)]*\), (\d+) ticks dropped"
)


def run(binary: str, n: int, duration: float, base: int, extra: list[str]) -> dict:
    args = [binary, "run", "--vehicles", str(n), "--no-tlog", "--stats", "--duration", f"{duration:g}",
            "--gcs-local", f"127.0.0.1:{base}", "--api-local", f"127.0.0.1:{base + 1000}",
            "--api-remote", f"127.0.0.1:{base + 2000}", "--gcs-remote", f"127.0.0.1:{base + 3000}", *extra]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    load0 = os.getloadavg()[0]
    t0 = time.monotonic()
    p = subprocess.run(args, capture_output=True, text=True, timeout=duration * 3 + 60)
    wall = time.monotonic() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    load1 = os.getloadavg()[0]
    if p.returncode != 0:
        sys.exit(f"run --vehicles {n} failed ({p.returncode}):\n{p.stderr[-2000:]}")
    # The last N stats lines are the exit report.
    final = {}
    for m in LINE.finditer(p.stderr):
        final[int(m.group(1) or 0)] = m
    if len(final) != n:
        sys.exit(f"run --vehicles {n}: {len(final)} stats lines\n{p.stderr[-2000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    ms = list(final.values())
    return {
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
    ap.add_argument("extra", nargs="*", help="more `run` arguments (after --)")
    a = ap.parse_args()
    print(f"{'N':>5} {'p50 us':>7} {'p99 us':>7} {'max us':>7} {'dropped':>7} {'min RTF':>8} "
          f"{'CPU %/veh':>9} {'load':>5}")
    best = None
    for n in (int(x) for x in a.vehicles.split(",")):
        r = run(a.bin, n, a.duration, a.port_base, a.extra)
        print(f"{r['n']:>5} {r['p50']:>7} {r['p99']:>7} {r['max']:>7} {r['dropped']:>7} {r['rtf']:>8.4f} "
              f"{r['cpu_per_vehicle_pct']:>9.2f} {r['load']:>5.1f}", flush=True)
        if r["p99"] < a.p99_us and r["dropped"] == 0:
            best = n
    print(f"largest N with every vehicle's p99 < {a.p99_us} us and no tick dropped: {best}")


if __name__ == "__main__":
    main()
