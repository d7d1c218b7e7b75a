"""A ground station, played by pymavlink, that talks to rangedock (component 191) through the
autopilot's link, as QGroundControl or MAVProxy would on a vehicle.

Steps (each printed as one line the test reads; values are rangedock's answers):
  PARAMS <count> <name>=<value>...   the full list (PARAM_REQUEST_LIST to component 0)
  SET <name> <value-answered>        for every --set NAME=VALUE, in order
  TELEMETRY <hz>                     NAMED_VALUE_FLOAT rate from component 191 over 3 s
  --fly: take off (ArduPilot: GUIDED, arm, NAV_TAKEOFF; PX4: arm, NAV_TAKEOFF), then
  ACK <command> <result> <from-system>  for an unpermitted start (--foreign-system) and the start
  PHASE <n>                          the first RD_PHASE at docking (4) and at pause (5)
  ABORTED <seconds from ACK to the autopilot showing its hold: BRAKE, or PX4 AUTO.LOITER>
Exits non-zero when an answer does not come in time.
"""

import argparse
import sys
import time

from pymavlink import mavutil

RANGEDOCK = 191
USER_1, USER_2, USER_3 = 31010, 31011, 31012


def fail(text: str) -> int:
    print(f"FAIL {text}", flush=True)
    return 1


class Gcs:
    def __init__(self, url: str, system: int):
        self.link = mavutil.mavlink_connection(url, source_system=system, source_component=190)

    def recv(self, kind, timeout, match=lambda m: True):
        deadline = time.time() + timeout
        while time.time() < deadline:
            m = self.link.recv_match(type=kind, blocking=True, timeout=0.2)
            if m is not None and match(m):
                return m
        return None

    def from_rangedock(self, m) -> bool:
        return m.get_srcComponent() == RANGEDOCK

    def param_list(self):
        self.link.mav.param_request_list_send(1, 0)
        values, count = {}, None
        deadline = time.time() + 10
        while time.time() < deadline and (count is None or len(values) < count):
            m = self.recv("PARAM_VALUE", 1.0, self.from_rangedock)
            if m is not None:
                count = m.param_count
                values[m.param_index] = (m.param_id, m.param_value)
        return count, values

    def param_set(self, name: str, value: float):
        self.link.mav.param_set_send(1, RANGEDOCK, name.encode(), value,
                                     mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
        m = self.recv("PARAM_VALUE", 5, lambda m: self.from_rangedock(m) and m.param_id == name)
        return None if m is None else m.param_value

    def command(self, cmd, param1=0.0):
        self.link.mav.command_long_send(1, RANGEDOCK, cmd, 0, param1, 0, 0, 0, 0, 0, 0)

    def ack(self, cmd, timeout=5):
        return self.recv("COMMAND_ACK", timeout, lambda m: self.from_rangedock(m) and m.command == cmd)

    def phase(self, wanted, timeout):
        return self.recv("NAMED_VALUE_FLOAT", timeout,
                         lambda m: self.from_rangedock(m) and m.name == "RD_PHASE" and m.value == wanted)


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--url", required=True)
    parser.add_argument("--set", action="append", default=[])
    parser.add_argument("--fly", action="store_true")
    parser.add_argument("--autopilot", choices=["px4", "ardupilot"], default="ardupilot")
    parser.add_argument("--foreign-system", type=int)
    args = parser.parse_args()
    gcs = Gcs(args.url, 255)
    if gcs.recv("HEARTBEAT", 30, gcs.from_rangedock) is None:
        return fail("no heartbeat from rangedock")
    count, values = gcs.param_list()
    if count is None or len(values) != count:
        return fail(f"parameter list incomplete: {len(values)} of {count}")
    listed = " ".join(f"{n}={v:g}" for _, (n, v) in sorted(values.items()))
    print(f"PARAMS {count} {listed}", flush=True)
    for item in args.set:
        name, value = item.split("=")
        answered = gcs.param_set(name, float(value))
        if answered is None:
            return fail(f"no PARAM_VALUE for {name}")
        print(f"SET {name} {answered:g}", flush=True)
    started = time.time()
    seen = 0
    while time.time() - started < 3.0:
        if gcs.recv("NAMED_VALUE_FLOAT", 0.5, lambda m: gcs.from_rangedock(m) and m.name == "RD_PHASE"):
            seen += 1
    print(f"TELEMETRY {seen / 3.0:.2f}", flush=True)
    if not args.fly:
        return 0
    return fly(gcs, args)


def fly(gcs: Gcs, args) -> int:
    def autopilot(cmd, *params):
        values = list(params) + [0.0] * (7 - len(params))
        gcs.link.mav.command_long_send(1, 1, cmd, 0, *values)

    if args.autopilot == "ardupilot":
        autopilot(mavutil.mavlink.MAV_CMD_DO_SET_MODE, 1, 4)  # GUIDED
        time.sleep(1.0)
    autopilot(mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    time.sleep(1.0)
    # PX4 reads param7 as AMSL; NaN takes MIS_TAKEOFF_ALT. ArduPilot: metres above home.
    altitude = 3.0 if args.autopilot == "ardupilot" else float("nan")
    autopilot(mavutil.mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, altitude)
    if args.foreign_system is not None:
        # A second ground station on the same radio: the same socket, another system id.
        gcs.link.mav.srcSystem = args.foreign_system
        gcs.command(USER_1)
        gcs.link.mav.srcSystem = 255
        m = gcs.ack(USER_1, timeout=2)
        print(f"ACK {USER_1} {'none' if m is None else m.result} {args.foreign_system}", flush=True)
    # Start as soon as rangedock accepts it (it refuses until airborne and settled).
    deadline = time.time() + 40
    result = None
    while time.time() < deadline:
        gcs.command(USER_1)
        m = gcs.ack(USER_1, timeout=2)
        if m is not None:
            result = m.result
            if result == mavutil.mavlink.MAV_RESULT_ACCEPTED:
                break
        time.sleep(1.0)
    print(f"ACK {USER_1} {result} 255", flush=True)
    if result != mavutil.mavlink.MAV_RESULT_ACCEPTED:
        return fail("start not accepted")
    if gcs.phase(4.0, 20) is None:
        return fail("no docking phase after the start")
    print("PHASE 4", flush=True)
    time.sleep(3.0)
    gcs.command(USER_3, 0.0)
    m = gcs.ack(USER_3)
    print(f"ACK {USER_3} {None if m is None else m.result} 255", flush=True)
    if gcs.phase(5.0, 5) is None:
        return fail("no paused phase after the pause")
    print("PHASE 5", flush=True)
    gcs.command(USER_3, 1.0)
    m = gcs.ack(USER_3)
    print(f"ACK {USER_3} {None if m is None else m.result} 255", flush=True)
    if gcs.phase(4.0, 5) is None:
        return fail("no docking phase after continue")
    time.sleep(2.0)
    gcs.command(USER_2)
    m = gcs.ack(USER_2)
    acked = time.time()
    print(f"ACK {USER_2} {None if m is None else m.result} 255", flush=True)
    # ArduCopter BRAKE (17); PX4 AUTO.LOITER (main 4, sub 3).
    hold = 17 if args.autopilot == "ardupilot" else (4 << 16) | (3 << 24)
    shown = gcs.recv("HEARTBEAT", 5, lambda h: h.get_srcComponent() == 1 and h.custom_mode == hold)
    if shown is None:
        return fail("the autopilot never showed its hold after the abort")
    print(f"ABORTED {time.time() - acked:.2f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
