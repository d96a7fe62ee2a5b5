#!/usr/bin/env python3
"""Benchmark: how long after the process starts does the vehicle's first HEARTBEAT reach the wire?

For each run it binds two UDP listeners on 127.0.0.1 (where a ground station and a MAVSDK app
listen), starts `chadc-sitl run` pointed at them, and times from just before the process is
spawned to the arrival of the first datagram holding a HEARTBEAT on each link (MAVLink 2 or 1,
message id 0, from the vehicle's component 1). Then it stops the vehicle (SIGTERM) and starts the
next run. It prints every run and the median, minimum and maximum; the first HEARTBEAT's sequence
number shows whether it was the very first frame sent (0) or a later one.

Only the Python standard library: run it with any python3 >= 3.8.

usage: tools/bench_first_heartbeat.py [--binary target/release/chadc-sitl] [--runs 20] [--timeout 5]
exit status: 0 done; 1 a run saw no HEARTBEAT within the timeout (or the binary is missing).
"""

from __future__ import annotations

import argparse
import os
import select
import signal
import socket
import statistics
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def heartbeat_seq(datagram: bytes) -> int | None:
    """The sequence number of the first HEARTBEAT frame in `datagram`, else None."""
    i = 0
    while i < len(datagram):
        magic = datagram[i]
        if magic == 0xFD and i + 10 <= len(datagram):
            length, incompat, seq = datagram[i + 1], datagram[i + 2], datagram[i + 4]
            msg_id = int.from_bytes(datagram[i + 7:i + 10], "little")
            if msg_id == 0:
                return seq
            i += 12 + length + (13 if incompat & 1 else 0)
        elif magic == 0xFE and i + 6 <= len(datagram):
            length, seq, msg_id = datagram[i + 1], datagram[i + 2], datagram[i + 5]
            if msg_id == 0:
                return seq
            i += 8 + length
        else:
            return None
    return None


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def one_run(binary: Path, timeout_s: float) -> dict[str, tuple[float, int]]:
    """{link: (ms from spawn to its first HEARTBEAT, that HEARTBEAT's sequence number)}."""
    listeners = {}
    for link in ("GCS", "API"):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        s.setblocking(False)
        listeners[link] = s
    args = [
        str(binary), "run", "--no-tlog",
        "--gcs-remote", "127.0.0.1:%d" % listeners["GCS"].getsockname()[1],
        "--api-remote", "127.0.0.1:%d" % listeners["API"].getsockname()[1],
        "--gcs-local", "127.0.0.1:%d" % free_port(),
        "--api-local", "127.0.0.1:%d" % free_port(),
    ]
    seen: dict[str, tuple[float, int]] = {}
    t0 = time.perf_counter()
    proc = subprocess.Popen(args, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        deadline = t0 + timeout_s
        by_fd = {s.fileno(): link for link, s in listeners.items()}
        while len(seen) < len(listeners) and time.perf_counter() < deadline:
            ready, _, _ = select.select(list(listeners.values()), [], [], 0.05)
            now = time.perf_counter()
            for s in ready:
                link = by_fd[s.fileno()]
                while True:
                    try:
                        data = s.recv(65536)
                    except BlockingIOError:
                        break
                    seq = heartbeat_seq(data)
                    if seq is not None and link not in seen:
                        seen[link] = ((now - t0) * 1e3, seq)
            if proc.poll() is not None:
                break
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        for s in listeners.values():
            s.close()
    return seen


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--binary", type=Path, default=REPO / "target" / "release" / "chadc-sitl")
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--timeout", type=float, default=5.0, help="seconds to wait for a HEARTBEAT per run")
    a = ap.parse_args()
    if not a.binary.is_file() or not os.access(a.binary, os.X_OK):
        print(f"{a.binary}: no such executable (cargo build --release)", file=sys.stderr)
        return 1
    times: dict[str, list[float]] = {"GCS": [], "API": []}
    for k in range(a.runs):
        seen = one_run(a.binary, a.timeout)
        parts = []
        for link in times:
            if link not in seen:
                print(f"run {k + 1}: no HEARTBEAT on the {link} link within {a.timeout} s", file=sys.stderr)
                return 1
            ms, seq = seen[link]
            times[link].append(ms)
            parts.append(f"{link} {ms:7.2f} ms (seq {seq})")
        print(f"run {k + 1:2d}: first HEARTBEAT  " + ", ".join(parts))
    for link, t in times.items():
        print(f"{link} link: first HEARTBEAT {statistics.median(t):.2f} ms after spawn "
              f"(median of {len(t)}; min {min(t):.2f}, max {max(t):.2f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
