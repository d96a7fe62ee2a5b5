#!/usr/bin/env python3
"""Hostile MAVLink traffic at a chadc-sitl vehicle on loopback, to test that it holds.

Sends datagrams from source ports of their own (a pool of sockets) to one or more of the
vehicle's local ports (127.0.0.1 only), at a paced rate, for a bounded count. Kinds (--kinds,
comma separated; default: every hostile kind):

  random     random bytes, 1..1400 long
  bitflip    a valid frame with one to three bits flipped
  truncated  a valid frame cut short
  badcrc     a valid frame with a wrong checksum
  unknownid  a well-checksummed frame of a message id the dialect does not define
  v1         MAVLink 1 frames (GCS heartbeats and commands), CRC-valid
  badsig     MAVLink 2 frames flagged signed, with a garbage signature (CRC-valid)
  incompat   CRC-valid frames with incompatibility flag 0x02 or 0x80
  big        65 000-byte datagrams of random bytes
  startbytes 65 000-byte datagrams of 0xFE (or 0xFD) only: MAVLink start bytes
  command    CRC-valid COMMAND_LONG / COMMAND_INT with random command ids in 40000..50000
             (not defined) or addressed to another system: parsed and answered, never obeyed
  valid      well-formed GCS traffic addressed to the vehicle (PARAM_REQUEST_READ, TIMESYNC,
             heartbeats from a GCS identity): a flood of legitimate work (not in the default mix)

Examples:
  tools/hostile.py --port 18570 --port 14580 --count 1000000 --rate 15000
  tools/hostile.py --port 18570 --kinds startbytes --rate 40 --duration 30

Prints what it sent (per kind) and the achieved rate. Exit 0 when done, 2 on bad arguments.
"""

from __future__ import annotations

import argparse
import os
import random
import socket
import struct
import sys
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402

MAX_COUNT = 2_000_000
MAX_RATE = 20_000.0
MAX_DURATION_S = 600.0
HOSTILE = ["random", "bitflip", "truncated", "badcrc", "unknownid", "v1", "badsig", "incompat", "big",
           "startbytes", "command"]
ALL_KINDS = HOSTILE + ["valid"]
# Bigger datagrams are rarer in the mix (each costs 65 kB of loopback bandwidth).
WEIGHTS = {"big": 0.02, "startbytes": 0.02}


class _Buf:
    def __init__(self):
        self.data = b""

    def write(self, b):
        self.data += b


def _pack(msg, sysid=255, compid=190) -> bytes:
    return msg.pack(mavlink2.MAVLink(_Buf(), srcSystem=sysid, srcComponent=compid))


def _x25(data: bytes, extra: int) -> int:
    crc = 0xFFFF
    for b in data + bytes([extra]):
        tmp = b ^ (crc & 0xFF)
        tmp = (tmp ^ (tmp << 4)) & 0xFF
        crc = ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF
    return crc


def _recrc(frame: bytearray, extra: int) -> bytearray:
    """Fix the checksum of an unsigned MAVLink 2 frame whose header was edited."""
    n = 10 + frame[1]
    frame[n:n + 2] = struct.pack("<H", _x25(bytes(frame[1:n]), extra))
    return frame


def _samples(rng: random.Random):
    """A few valid frames to mutate."""
    hb = mavlink2.MAVLink_heartbeat_message(mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0,
                                            mavlink2.MAV_STATE_ACTIVE, 3)
    prr = mavlink2.MAVLink_param_request_read_message(1, 1, b"MPC_XY_VEL_MAX", -1)
    ts = mavlink2.MAVLink_timesync_message(0, rng.randrange(1 << 40))
    return [(_pack(hb), hb.crc_extra), (_pack(prr), prr.crc_extra), (_pack(ts), ts.crc_extra)]


def make_pool(kind: str, rng: random.Random, n: int) -> list[bytes]:
    """n datagrams of one kind."""
    base = _samples(rng)
    out: list[bytes] = []
    for _ in range(n):
        frame, extra = rng.choice(base)
        if kind == "random":
            out.append(rng.randbytes(rng.randint(1, 1400)))
        elif kind == "bitflip":
            b = bytearray(frame)
            for _ in range(rng.randint(1, 3)):
                i = rng.randrange(len(b))
                b[i] ^= 1 << rng.randrange(8)
            out.append(bytes(b))
        elif kind == "truncated":
            out.append(frame[:rng.randint(1, len(frame) - 1)])
        elif kind == "badcrc":
            b = bytearray(frame)
            b[-1] ^= 0x5A
            out.append(bytes(b))
        elif kind == "unknownid":
            b = bytearray(frame)
            mid = rng.choice([rng.randint(13_000, 0xFFFFFF), rng.choice([1, 3, 5, 6, 7, 9, 10, 13, 14, 15])])
            b[7:10] = struct.pack("<I", mid)[:3]
            out.append(bytes(_recrc(b, rng.randrange(256))))
        elif kind == "v1":
            hb = mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)
            cmd = mavlink2.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
            msg = rng.choice([hb, cmd])
            m = mavlink2.MAVLink(_Buf(), srcSystem=255, srcComponent=190)
            m.WIRE_PROTOCOL_VERSION = "1.0"
            out.append(msg.pack(m, force_mavlink1=True))
        elif kind == "badsig":
            b = bytearray(frame)
            b[2] |= 0x01
            _recrc(b, extra)
            b += rng.randbytes(13)
            out.append(bytes(b))
        elif kind == "incompat":
            b = bytearray(frame)
            b[2] = rng.choice([0x02, 0x80, 0x03, 0x40])
            out.append(bytes(_recrc(b, extra)))
        elif kind == "big":
            out.append(rng.randbytes(65_000))
        elif kind == "startbytes":
            out.append(bytes([rng.choice([0xFE, 0xFD])]) * 65_000)
        elif kind == "command":
            if rng.random() < 0.5:
                target, cmd_id = 1, rng.randint(40_000, 50_000)
            else:
                target, cmd_id = rng.randint(2, 254), rng.randint(0, 65535)
            p = [rng.uniform(-1e6, 1e6) for _ in range(7)]
            if rng.random() < 0.5:
                msg = mavlink2.MAVLink_command_long_message(target, 1, cmd_id, 0, *p)
            else:
                msg = mavlink2.MAVLink_command_int_message(target, 1, 0, cmd_id, 0, 0, *p[:4],
                                                           rng.randint(-2**31, 2**31 - 1),
                                                           rng.randint(-2**31, 2**31 - 1), p[6])
            out.append(_pack(msg, sysid=rng.randint(2, 250), compid=rng.randint(0, 255)))
        elif kind == "valid":
            msg = rng.choice([
                mavlink2.MAVLink_param_request_read_message(1, 1, b"MPC_XY_VEL_MAX", -1),
                mavlink2.MAVLink_timesync_message(0, rng.randrange(1 << 40)),
                mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3),
            ])
            out.append(_pack(msg, sysid=rng.randint(200, 254), compid=190))
        else:
            raise ValueError(kind)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--host", default="127.0.0.1", help="target address (loopback only)")
    ap.add_argument("--port", type=int, action="append", required=True, help="a vehicle port (repeatable)")
    ap.add_argument("--kinds", default=",".join(HOSTILE), help="comma separated kinds (see above)")
    ap.add_argument("--count", type=int, default=100_000, help=f"datagrams in all (at most {MAX_COUNT})")
    ap.add_argument("--rate", type=float, default=5_000.0, help=f"datagrams per second (at most {MAX_RATE:g})")
    ap.add_argument("--duration", type=float, default=None, help="stop after this many seconds too")
    ap.add_argument("--sources", type=int, default=16, help="source sockets (ports) to send from (1..256)")
    ap.add_argument("--seed", type=int, default=13)
    ap.add_argument("--quiet", action="store_true")
    a = ap.parse_args(argv)
    kinds = [k for k in a.kinds.split(",") if k]
    bad = [k for k in kinds if k not in ALL_KINDS]
    if bad or not kinds:
        print(f"hostile: unknown kinds {bad}; choose from {ALL_KINDS}", file=sys.stderr)
        return 2
    if not a.host.startswith("127."):
        print("hostile: loopback (127.x.x.x) targets only", file=sys.stderr)
        return 2
    if not (1 <= a.count <= MAX_COUNT and 0 < a.rate <= MAX_RATE and 1 <= a.sources <= 256):
        print(f"hostile: --count 1..{MAX_COUNT}, --rate (0, {MAX_RATE:g}], --sources 1..256", file=sys.stderr)
        return 2
    duration = min(a.duration if a.duration is not None else MAX_DURATION_S, MAX_DURATION_S)
    rng = random.Random(a.seed)
    pools = {k: make_pool(k, rng, 64 if k in ("big", "startbytes") else 512) for k in kinds}
    weights = [WEIGHTS.get(k, 1.0) for k in kinds]
    socks = []
    for _ in range(a.sources):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        s.setblocking(False)
        socks.append(s)
    targets = [(a.host, p) for p in a.port]
    sent = {k: 0 for k in kinds}
    errors = 0
    # Pick the schedule up front in chunks (cheap per datagram).
    t0 = time.monotonic()
    n = 0
    batch = 200
    while n < a.count:
        now = time.monotonic() - t0
        if now > duration:
            break
        due = min(a.count, int(now * a.rate) + 1)
        if due <= n:
            time.sleep(min(0.002, (n + 1) / a.rate - now))
            continue
        chosen = rng.choices(kinds, weights, k=min(batch, due - n))
        for k in chosen:
            d = rng.choice(pools[k])
            try:
                socks[n % len(socks)].sendto(d, targets[n % len(targets)])
                sent[k] += 1
            except OSError:
                errors += 1
            n += 1
    elapsed = time.monotonic() - t0
    for s in socks:
        s.close()
    if not a.quiet:
        total = sum(sent.values())
        print(f"hostile: {total} datagrams in {elapsed:.1f} s ({total / max(elapsed, 1e-9):.0f}/s), "
              f"{errors} send errors; " + ", ".join(f"{k} {v}" for k, v in sent.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
