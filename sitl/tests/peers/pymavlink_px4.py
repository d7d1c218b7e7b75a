"""pymavlink against the PX4 personality, by hand: arm, takeoff, offboard velocity, offboard
loss → Hold, land, auto-disarm; or (`--scenario no-position`) arming refused without position.

usage: pymavlink_px4.py --connect udpin:127.0.0.1:0 [--scenario flow|no-position]

With port 0 the script prints `LISTENING <port>` once bound; start the simulator sending there.
"""
import time

from common import (NAN, PX4_HOLD, PX4_OFFBOARD, Failure, check, close, command, connect,
                    is_armed, local_position, recv, run, send_velocity, stream_velocity_for,
                    wait_heartbeat, wait_text, arg)
from pymavlink import mavutil

C = mavutil.mavlink


def flow():
    m = connect(arg("connect"))
    hb = wait_heartbeat(m)
    check(hb.autopilot == C.MAV_AUTOPILOT_PX4, f"autopilot {hb.autopilot}")
    check(hb.type == C.MAV_TYPE_QUADROTOR, f"type {hb.type}")
    check(hb.base_mode & C.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, "custom mode flag")
    p0 = local_position(m)

    # PX4 onboard link streams LOCAL_POSITION_NED at ~30 Hz without being asked.
    t0 = time.monotonic()
    n = 0
    while time.monotonic() - t0 < 1.0:
        if m.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=0.2):
            n += 1
    check(20 <= n <= 40, f"LOCAL_POSITION_NED rate {n}/s")

    # AUTOPILOT_VERSION on request.
    command(m, C.MAV_CMD_REQUEST_MESSAGE, [C.MAVLINK_MSG_ID_AUTOPILOT_VERSION], expect=C.MAV_RESULT_ACCEPTED)
    av = recv(m, ["AUTOPILOT_VERSION"], 2.0)
    check(av.capabilities & C.MAV_PROTOCOL_CAPABILITY_MAVLINK2, "MAVLINK2 capability")

    # OFFBOARD refused before any setpoint stream.
    r = command(m, C.MAV_CMD_DO_SET_MODE, [1, 6, 0])
    check(r != C.MAV_RESULT_ACCEPTED, "offboard accepted without setpoints")

    command(m, C.MAV_CMD_COMPONENT_ARM_DISARM, [1], expect=C.MAV_RESULT_ACCEPTED)
    wait_heartbeat(m, 3.0, is_armed)
    command(m, C.MAV_CMD_NAV_TAKEOFF, [NAN] * 7, expect=C.MAV_RESULT_ACCEPTED)
    recv(m, ["EXTENDED_SYS_STATE"], 5.0, lambda s: s.landed_state in (C.MAV_LANDED_STATE_TAKEOFF, C.MAV_LANDED_STATE_IN_AIR))
    # Takeoff ends in Hold at MIS_TAKEOFF_ALT (2.5 m).
    wait_heartbeat(m, 10.0, lambda h: h.custom_mode == PX4_HOLD)
    p = local_position(m)
    check(close(p.z, p0.z - 2.5, 0.3), f"takeoff altitude z={p.z}")

    # Stream setpoints first, then switch to OFFBOARD (PX4 needs the stream before the switch).
    stream_velocity_for(m, 1.0, 0.0, 0.0, 0.0)
    send_velocity(m, 1.0, 0.0, 0.0)
    command(m, C.MAV_CMD_DO_SET_MODE, [129, 6, 0], expect=C.MAV_RESULT_ACCEPTED)
    before = local_position(m)
    last, hb = stream_velocity_for(m, 3.0, 1.0, 0.0, 0.0)
    check(last is not None and hb is not None, "no position or heartbeat while flying offboard")
    check(hb.custom_mode == PX4_OFFBOARD, f"mode {hb.custom_mode} while streaming")
    dx = last.x - before.x
    check(2.2 <= dx <= 3.3, f"moved {dx:.2f} m north in 3 s at 1 m/s")
    check(close(last.vx, 1.0, 0.1), f"vx {last.vx}")
    check(abs(last.y - before.y) < 0.3, f"east drift {last.y - before.y}")

    # Offboard loss: no setpoints → Hold after COM_OF_LOSS_T = 1 s.
    t_stop = time.monotonic()
    wait_heartbeat(m, 4.0, lambda h: h.custom_mode == PX4_HOLD)
    dt = time.monotonic() - t_stop
    check(0.7 <= dt <= 2.5, f"Hold after {dt:.2f} s of offboard loss")

    command(m, C.MAV_CMD_NAV_LAND, [0, 0, 0, NAN, NAN, NAN, NAN], expect=C.MAV_RESULT_ACCEPTED)
    recv(m, ["EXTENDED_SYS_STATE"], 10.0, lambda s: s.landed_state == C.MAV_LANDED_STATE_ON_GROUND)
    wait_heartbeat(m, 6.0, lambda h: not is_armed(h))


def no_position():
    m = connect(arg("connect"))
    wait_heartbeat(m)
    r = command(m, C.MAV_CMD_COMPONENT_ARM_DISARM, [1])
    check(r != C.MAV_RESULT_ACCEPTED, "armed without a position estimate")
    text = wait_text(m, "position", 2.0)
    check(text.severity <= C.MAV_SEVERITY_CRITICAL, f"severity {text.severity}")
    hb = wait_heartbeat(m, 2.0)
    check(not is_armed(hb), "heartbeat says armed")
    # No estimate → no LOCAL_POSITION_NED.
    check(m.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=1.0) is None,
          "LOCAL_POSITION_NED without an estimate")
    # Forced arming (21196) bypasses the check, like PX4.
    command(m, C.MAV_CMD_COMPONENT_ARM_DISARM, [1, 21196], expect=C.MAV_RESULT_ACCEPTED)


def preflight_disarm():
    """Armed and never taking off: disarmed after COM_DISARM_PRFLT (run at --speedup)."""
    m = connect(arg("connect"))
    wait_heartbeat(m)
    command(m, C.MAV_CMD_COMPONENT_ARM_DISARM, [1], expect=C.MAV_RESULT_ACCEPTED)
    wait_heartbeat(m, 3.0, is_armed)
    wait_text(m, "preflight", 15.0)
    wait_heartbeat(m, 3.0, lambda h: not is_armed(h))


if __name__ == "__main__":
    scenario = arg("scenario", "flow")
    run({"flow": flow, "no-position": no_position, "preflight-disarm": preflight_disarm}[scenario])
