"""pymavlink against the ArduPilot personality, like the ArduPilot wiki's GUIDED velocity
example: no streams until requested, GUIDED, arm, velocity targets ignored while landed,
NAV_TAKEOFF, velocity targets, GUID_TIMEOUT (3 s) → stop, LAND, disarm.
`--scenario no-position`: arming refused without a position estimate.
`--scenario guid-timeout`: GUID_TIMEOUT set to 1 s over the parameter protocol, read back, and
the copter stops 1 s (not 3 s) after the last velocity target.

usage: pymavlink_ardupilot.py --connect tcp:127.0.0.1:PORT [--scenario flow|no-position|guid-timeout]
"""
import time

from common import (MASK_VELOCITY, Failure, check, close, command, connect, is_armed,
                    local_position, recv, run, send_velocity, stream_velocity_for,
                    wait_heartbeat, wait_text, arg)
from pymavlink import mavutil

C = mavutil.mavlink


def flow():
    m = connect(arg("connect"))
    hb = wait_heartbeat(m)
    check(hb.autopilot == C.MAV_AUTOPILOT_ARDUPILOTMEGA, f"autopilot {hb.autopilot}")
    check(hb.custom_mode == 0, f"boots in STABILIZE, got {hb.custom_mode}")
    # Nothing but HEARTBEAT until rates are requested.
    t0 = time.monotonic()
    while time.monotonic() - t0 < 1.5:
        msg = m.recv_match(blocking=True, timeout=0.2)
        check(msg is None or msg.get_type() in ("HEARTBEAT", "STATUSTEXT"),
              f"unrequested {msg and msg.get_type()}")
    command(m, C.MAV_CMD_SET_MESSAGE_INTERVAL, [C.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 100_000],
            expect=C.MAV_RESULT_ACCEPTED)
    p0 = local_position(m)
    # Legacy REQUEST_DATA_STREAM works too (MAVProxy sends it).
    m.mav.request_data_stream_send(m.target_system, 1, C.MAV_DATA_STREAM_EXTENDED_STATUS, 2, 1)
    recv(m, ["SYS_STATUS"], 3.0)

    command(m, C.MAV_CMD_DO_SET_MODE, [1, 4], expect=C.MAV_RESULT_ACCEPTED)
    wait_heartbeat(m, 3.0, lambda h: h.custom_mode == 4)
    command(m, C.MAV_CMD_COMPONENT_ARM_DISARM, [1], expect=C.MAV_RESULT_ACCEPTED)
    wait_heartbeat(m, 3.0, is_armed)

    # Velocity targets while landed do nothing (take off first).
    last, _ = stream_velocity_for(m, 1.0, 1.0, 0.0, -1.0, rate_hz=10, mask=MASK_VELOCITY)
    check(last is not None and abs(last.x - p0.x) < 0.1 and abs(last.z - p0.z) < 0.1,
          f"moved on the ground: {last}")

    command(m, C.MAV_CMD_NAV_TAKEOFF, [0, 0, 0, 0, 0, 0, 3.0], expect=C.MAV_RESULT_ACCEPTED)
    recv(m, ["LOCAL_POSITION_NED"], 8.0, lambda p: p.z < p0.z - 2.85)

    before = local_position(m)
    last, hb = stream_velocity_for(m, 3.0, 1.0, 0.0, 0.0, rate_hz=4, mask=MASK_VELOCITY)
    dx = last.x - before.x
    check(2.2 <= dx <= 3.3, f"moved {dx:.2f} m north in 3 s at 1 m/s")
    check(hb.custom_mode == 4 and is_armed(hb), "still GUIDED and armed")

    # GUID_TIMEOUT: the last target keeps the copter moving for 3 s, then it stops.
    t_stop = time.monotonic()
    p = recv(m, ["LOCAL_POSITION_NED"], 3.0, lambda p: time.monotonic() - t_stop > 2.0)
    check(close(p.vx, 1.0, 0.15), f"vx {p.vx} 2 s after the last target")
    p = recv(m, ["LOCAL_POSITION_NED"], 6.0, lambda p: abs(p.vx) < 0.05)
    dt = time.monotonic() - t_stop
    check(3.0 <= dt <= 5.0, f"stopped {dt:.2f} s after the last target")

    command(m, C.MAV_CMD_DO_SET_MODE, [129, 9], expect=C.MAV_RESULT_ACCEPTED)
    wait_heartbeat(m, 15.0, lambda h: not is_armed(h))
    p = local_position(m)
    check(close(p.z, p0.z, 0.15), f"landed at z={p.z}")


def set_param(m, name, value, kind):
    """PARAM_SET, then the PARAM_VALUE echo and a read back by name must both carry `value`."""
    m.mav.param_set_send(m.target_system, 1, name.encode(), value, kind)
    echo = recv(m, ["PARAM_VALUE"], 3.0, lambda p: p.param_id == name)
    check(close(echo.param_value, value, 1e-6) and echo.param_type == kind,
          f"echo {echo}")
    m.mav.param_request_read_send(m.target_system, 1, name.encode(), -1)
    read = recv(m, ["PARAM_VALUE"], 3.0, lambda p: p.param_id == name)
    check(close(read.param_value, value, 1e-6), f"read back {read}")
    check(read.param_count > 40 and read.param_index < read.param_count, f"index {read}")


def guid_timeout():
    m = connect(arg("connect"))
    wait_heartbeat(m)
    set_param(m, "GUID_TIMEOUT", 1.0, C.MAV_PARAM_TYPE_REAL32)
    command(m, C.MAV_CMD_SET_MESSAGE_INTERVAL, [C.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 50_000],
            expect=C.MAV_RESULT_ACCEPTED)
    p0 = local_position(m)
    command(m, C.MAV_CMD_DO_SET_MODE, [1, 4], expect=C.MAV_RESULT_ACCEPTED)
    command(m, C.MAV_CMD_COMPONENT_ARM_DISARM, [1], expect=C.MAV_RESULT_ACCEPTED)
    command(m, C.MAV_CMD_NAV_TAKEOFF, [0, 0, 0, 0, 0, 0, 3.0], expect=C.MAV_RESULT_ACCEPTED)
    recv(m, ["LOCAL_POSITION_NED"], 8.0, lambda p: p.z < p0.z - 2.85)
    stream_velocity_for(m, 2.0, 1.0, 0.0, 0.0, rate_hz=10, mask=MASK_VELOCITY)
    t_stop = time.monotonic()
    p = recv(m, ["LOCAL_POSITION_NED"], 3.0, lambda p: time.monotonic() - t_stop > 0.6)
    check(close(p.vx, 1.0, 0.15), f"vx {p.vx} 0.6 s after the last target")
    recv(m, ["LOCAL_POSITION_NED"], 4.0, lambda p: abs(p.vx) < 0.05)
    dt = time.monotonic() - t_stop
    print(f"stopped {dt:.2f} s after the last target (GUID_TIMEOUT 1 s)", flush=True)
    check(1.0 <= dt <= 2.5, f"stopped {dt:.2f} s after the last target, GUID_TIMEOUT is 1 s")


def no_position():
    m = connect(arg("connect"))
    wait_heartbeat(m)
    r = command(m, C.MAV_CMD_DO_SET_MODE, [1, 4])
    check(r != C.MAV_RESULT_ACCEPTED, "GUIDED accepted without a position estimate")
    r = command(m, C.MAV_CMD_COMPONENT_ARM_DISARM, [1])
    check(r == C.MAV_RESULT_FAILED, f"arm result {r}")
    wait_text(m, "position", 2.0)
    check(not is_armed(wait_heartbeat(m, 2.0)), "heartbeat says armed")


if __name__ == "__main__":
    run({"flow": flow, "no-position": no_position,
         "guid-timeout": guid_timeout}[arg("scenario", "flow")])
