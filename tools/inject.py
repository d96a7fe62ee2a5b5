#!/usr/bin/env python3
"""Inject disturbances into a running chadc-sitl vehicle, live, over MAVLink (pymavlink).

Every change is a PX4-style parameter write (PARAM_SET, then the vehicle's echoed PARAM_VALUE is
checked for the same type and the same bytes) or, for `motor N off|ok`, MAV_CMD_INJECT_FAILURE.

examples (the paper's strongest gust, in NED: its (-12, -12, -4) m/s in the paper's NWU frame):
  inject.py wind --north -12 --east 12 --down 4 --ramp 20   mean wind, reached by a 1-cosine gust over 20 s
  inject.py wind --north 0 --east 0 --down 0                back to calm (with the last ramp time)
  inject.py motor 1 --effectiveness 0.95                    rotor 1 (front) loses 5 % of its thrust
  inject.py motor 1 off                                      rotor 1 fails (MAV_CMD_INJECT_FAILURE, MOTOR, OFF)
  inject.py motor 1 ok                                       rotor 1 restored
  inject.py controller smc                                  switch the flying controller live (CTL_TYPE)
  inject.py turbulence on --w20 15 --seed 3                 von Karman turbulence, W20 = 15 m/s
  inject.py drag off
  inject.py get SIM_WIND_N CTL_TYPE                         read parameters
  inject.py set MPC_XY_VEL_MAX 8                            write any parameter (type read from the vehicle)
  inject.py list SIM_                                       every parameter whose name starts with SIM_

parameters written:
  SIM_WIND_N, SIM_WIND_E, SIM_WIND_D (REAL32, m/s: the mean wind velocity in NED, where the air moves),
  SIM_WIND_RAMP (REAL32, s, 0 = step), SIM_TURB_EN (INT32 0/1), SIM_TURB_W20 (REAL32, m/s),
  SIM_TURB_SEED (INT32), SIM_DRAG_EN (INT32 0/1), SIM_MOT1_EFF..SIM_MOT4_EFF (REAL32, 0..1),
  CTL_TYPE (INT32: the law, by the names `controller` offers).

connection:
  By default this listens where a ground station listens, udpin:127.0.0.1:14550 (the vehicle's GCS
  link sends there). If QGroundControl already holds 14550, use the vehicle's API link instead:
  --connect udpin:127.0.0.1:14540 (if no MAVSDK app holds it). Last resort: speak first to one of
  the vehicle's own ports, --connect udpout:127.0.0.1:18570 (GCS link; instance i: 18570+i) or
  udpout:127.0.0.1:14580 (API link); the vehicle then serves this script as one more peer of
  that link, beside the client already listening there (for 5 s after the script's last frame).
  With several instances sending to 14550, pick one with --sysid.

exit status: 0 done; 1 no answer / error; 2 the vehicle refused (it echoed another value, or its
COMMAND_ACK was not ACCEPTED).
"""

from __future__ import annotations

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from chadc_mav import (  # noqa: E402
    DEFAULT_CONNECT,
    PARAM_INT32,
    PARAM_REAL32,
    PARAM_TYPE_NAMES,
    MavError,
    Vehicle,
    mavlink,
    result_name,
)

CONTROLLERS = {"chadc-sat": 0, "chadc-sign": 1, "smc": 2, "dofl": 3, "att-smc": 4}
FAILURE_UNIT_MOTOR = 101  # FAILURE_UNIT_SYSTEM_MOTOR
FAILURE_TYPE = {"ok": 0, "off": 1}  # FAILURE_TYPE_OK, FAILURE_TYPE_OFF

EXIT_ERROR = 1
EXIT_REFUSED = 2


def fmt(value) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


class Refused(Exception):
    pass


def set_params(vehicle: Vehicle, writes: list[tuple[str, float, int]]) -> None:
    """Write each (name, value, type) in order; report each; raise Refused after all if any was refused."""
    refused = []
    for name, value, ptype in writes:
        res = vehicle.param_set(name, value, ptype)
        if res.ok:
            print(f"{name} = {fmt(res.value)} ({res.type_name}): ok")
        else:
            why = f": {vehicle.statustexts[-1]}" if vehicle.statustexts else ""
            print(
                f"{name}: REFUSED, asked {fmt(res.asked)} ({PARAM_TYPE_NAMES.get(ptype, ptype)}), "
                f"vehicle has {fmt(res.value)} ({res.type_name}){why}"
            )
            refused.append(name)
    if refused:
        raise Refused(", ".join(refused))


def cmd_wind(vehicle: Vehicle, args) -> None:
    writes = []
    # The ramp first: a change of the mean starts a gust over the ramp time in force at that moment.
    if args.ramp is not None:
        writes.append(("SIM_WIND_RAMP", args.ramp, PARAM_REAL32))
    for name, value in (("SIM_WIND_N", args.north), ("SIM_WIND_E", args.east), ("SIM_WIND_D", args.down)):
        if value is not None:
            writes.append((name, value, PARAM_REAL32))
    set_params(vehicle, writes)


def cmd_motor(vehicle: Vehicle, args) -> None:
    if args.action is None and args.effectiveness is None:
        raise MavError("motor: give off, ok or --effectiveness X")
    if args.action is not None and args.effectiveness is not None:
        raise MavError("motor: give either off/ok or --effectiveness, not both")
    if args.action is not None:
        if not 0 <= args.rotor <= 4:
            raise MavError("motor: rotor must be 1..4, or 0 for all")
        params = (FAILURE_UNIT_MOTOR, FAILURE_TYPE[args.action], args.rotor, 0, 0, 0, 0)
        result = vehicle.command_long(mavlink.MAV_CMD_INJECT_FAILURE, params)
        which = "all rotors" if args.rotor == 0 else f"rotor {args.rotor}"
        if result != mavlink.MAV_RESULT_ACCEPTED:
            why = f": {vehicle.statustexts[-1]}" if vehicle.statustexts else ""
            print(f"INJECT_FAILURE motor {args.action} {which}: {result_name(result)}{why}")
            raise Refused("INJECT_FAILURE")
        print(f"INJECT_FAILURE motor {args.action} {which}: ACCEPTED")
        return
    if not 1 <= args.rotor <= 4:
        raise MavError("motor --effectiveness: rotor must be 1..4")
    if not 0.0 <= args.effectiveness <= 1.0:
        raise MavError("motor --effectiveness: must be within 0..1")
    set_params(vehicle, [(f"SIM_MOT{args.rotor}_EFF", args.effectiveness, PARAM_REAL32)])


def cmd_controller(vehicle: Vehicle, args) -> None:
    set_params(vehicle, [("CTL_TYPE", CONTROLLERS[args.name], PARAM_INT32)])


def cmd_turbulence(vehicle: Vehicle, args) -> None:
    writes = []
    if args.w20 is not None:
        writes.append(("SIM_TURB_W20", args.w20, PARAM_REAL32))
    if args.seed is not None:
        writes.append(("SIM_TURB_SEED", args.seed, PARAM_INT32))
    writes.append(("SIM_TURB_EN", 1 if args.state == "on" else 0, PARAM_INT32))
    set_params(vehicle, writes)


def cmd_drag(vehicle: Vehicle, args) -> None:
    set_params(vehicle, [("SIM_DRAG_EN", 1 if args.state == "on" else 0, PARAM_INT32)])


def cmd_get(vehicle: Vehicle, args) -> None:
    for name in args.names:
        res = vehicle.param_get(name)
        print(f"{name} = {fmt(res.value)} ({res.type_name})")


def cmd_set(vehicle: Vehicle, args) -> None:
    ptype = {"int32": PARAM_INT32, "real32": PARAM_REAL32, None: None}[args.type]
    if ptype is None:
        ptype = vehicle.param_get(args.name).param_type
    set_params(vehicle, [(args.name, args.value, ptype)])


def cmd_list(vehicle: Vehicle, args) -> None:
    params = vehicle.param_list()
    shown = [p for p in params if p.name.startswith(args.prefix or "")]
    for p in shown:
        print(f"{p.name:16} = {fmt(p.value)} ({p.type_name})")
    print(f"({len(shown)} shown of {len(params)} received)", file=sys.stderr)


def number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text}") from None


def add_connection_args(p: argparse.ArgumentParser, suppress: bool) -> None:
    def default(value):
        return argparse.SUPPRESS if suppress else value

    p.add_argument("--connect", default=default(DEFAULT_CONNECT), metavar="URL",
                   help=f"pymavlink connection string (default {DEFAULT_CONNECT})")
    p.add_argument("--sysid", type=int, default=default(None),
                   help="target vehicle's system id (default: the first heard)")
    p.add_argument("--timeout", type=float, default=default(5.0), metavar="S",
                   help="bound on every wait: heartbeat, each parameter echo, each ACK (default 5 s)")
    p.add_argument("--source-system", type=int, default=default(255), metavar="ID",
                   help="our MAVLink system id (default 255)")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="inject.py", description=__doc__.split("\n\n")[0],
        epilog="\n\n".join(__doc__.split("\n\n")[1:]), formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_connection_args(p, suppress=False)
    common = argparse.ArgumentParser(add_help=False)
    add_connection_args(common, suppress=True)  # the same options are also accepted after COMMAND
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    w = sub.add_parser("wind", parents=[common], help="mean wind in NED (SIM_WIND_N/E/D) and its gust ramp time (SIM_WIND_RAMP)")
    w.add_argument("--north", type=number, help="mean wind north component, m/s")
    w.add_argument("--east", type=number, help="mean wind east component, m/s")
    w.add_argument("--down", type=number, help="mean wind down component, m/s")
    w.add_argument("--ramp", type=number, help="1-cosine ramp time to the new mean, s (0 = step); written first")
    w.set_defaults(func=cmd_wind)

    m = sub.add_parser("motor", parents=[common], help="rotor effectiveness (SIM_MOTn_EFF) or failure injection (off/ok)")
    m.add_argument("rotor", type=int, help="rotor 1..4 (1 front, 2 right, 3 rear, 4 left); 0 = all for off/ok")
    m.add_argument("action", nargs="?", choices=["off", "ok"], help="MAV_CMD_INJECT_FAILURE: OFF (thrust 0) or OK")
    m.add_argument("--effectiveness", type=number, metavar="X", help="thrust fraction 0..1 (SIM_MOTn_EFF)")
    m.set_defaults(func=cmd_motor)

    c = sub.add_parser("controller", parents=[common], help="select the flying controller live (CTL_TYPE)")
    c.add_argument("name", choices=list(CONTROLLERS))
    c.set_defaults(func=cmd_controller)

    t = sub.add_parser("turbulence", parents=[common], help="von Karman turbulence on/off (SIM_TURB_EN, SIM_TURB_W20, SIM_TURB_SEED)")
    t.add_argument("state", choices=["on", "off"])
    t.add_argument("--w20", type=number, help="wind speed at 20 ft, m/s (sets the intensity)")
    t.add_argument("--seed", type=int, help="turbulence random seed")
    t.set_defaults(func=cmd_turbulence)

    d = sub.add_parser("drag", parents=[common], help="aerodynamic drag on/off (SIM_DRAG_EN)")
    d.add_argument("state", choices=["on", "off"])
    d.set_defaults(func=cmd_drag)

    g = sub.add_parser("get", parents=[common], help="read parameters by name")
    g.add_argument("names", nargs="+", metavar="NAME")
    g.set_defaults(func=cmd_get)

    s = sub.add_parser("set", parents=[common], help="write any parameter")
    s.add_argument("name")
    s.add_argument("value", type=number)
    s.add_argument("--type", choices=["int32", "real32"], help="default: the type the vehicle reports")
    s.set_defaults(func=cmd_set)

    ls = sub.add_parser("list", parents=[common], help="list parameters (PARAM_REQUEST_LIST)")
    ls.add_argument("prefix", nargs="?", help="only names starting with this")
    ls.set_defaults(func=cmd_list)
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if args.command == "wind" and all(v is None for v in (args.north, args.east, args.down, args.ramp)):
        print("inject.py wind: give at least one of --north, --east, --down, --ramp", file=sys.stderr)
        return EXIT_ERROR
    try:
        with Vehicle(args.connect, timeout_s=args.timeout, sysid=args.sysid, source_system=args.source_system) as v:
            v.wait_heartbeat()
            args.func(v, args)
    except Refused:
        return EXIT_REFUSED
    except (MavError, OSError) as e:
        print(f"inject.py: {e}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
