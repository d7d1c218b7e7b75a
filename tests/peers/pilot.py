"""A pilot with a ground station, played by pymavlink (an independent MAVLink implementation).

ArduPilot: GUIDED, arm, NAV_TAKEOFF to --alt m, two seconds apart (as issue #14 flew it against
a real ArduCopter). PX4: arm and NAV_TAKEOFF (param7 NaN: PX4's MIS_TAKEOFF_ALT), then, once
the climb is done, OFFBOARD. Sends as a GCS (system 255, component 190) and exits 0 when the
sequence is sent; the test judges the outcome from the SITL's ground truth and the service.
"""

import argparse
import math
import sys
import time

from pymavlink import mavutil


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--url", required=True, help="pymavlink connection string")
    parser.add_argument("--autopilot", choices=["px4", "ardupilot"], required=True)
    parser.add_argument("--alt", type=float, default=3.0)
    parser.add_argument("--climb-s", type=float, default=10.0)
    args = parser.parse_args()
    link = mavutil.mavlink_connection(args.url, source_system=255, source_component=190)
    if args.autopilot == "ardupilot":
        # TCP: the autopilot talks to every client; wait for it.
        if link.wait_heartbeat(timeout=30) is None:
            print("no heartbeat from the autopilot", file=sys.stderr)
            return 1

    def command(cmd, *params):
        values = list(params) + [0.0] * (7 - len(params))
        link.mav.command_long_send(1, 1, cmd, 0, *values)

    if args.autopilot == "ardupilot":
        guided = 4
        command(mavutil.mavlink.MAV_CMD_DO_SET_MODE, 1, guided)
        time.sleep(2.0)
        command(mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        time.sleep(2.0)
        command(mavutil.mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, args.alt)
    else:
        nan = math.nan
        command(mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        time.sleep(1.0)
        command(mavutil.mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, nan, nan, nan, nan)
        time.sleep(args.climb_s)
        offboard_main = 6
        command(mavutil.mavlink.MAV_CMD_DO_SET_MODE, 129, offboard_main, 0)
    print("pilot sequence sent")
    return 0


if __name__ == "__main__":
    sys.exit(main())
