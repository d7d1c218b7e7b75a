"""pymavlink against the ArduPilot personality: the ground-station features beyond GUIDED
take-off and velocity targets, in one flight. An AUTO mission uploaded with the mission
protocol and started by MAV_CMD_MISSION_START (take-off item, waypoint, each reported by
MISSION_ITEM_REACHED); MAV_CMD_DO_REPOSITION as COMMAND_INT from LOITER (switches to GUIDED);
SET_POSITION_TARGET_GLOBAL_INT in GUIDED; RC_CHANNELS_OVERRIDE flying LOITER (mid throttle
holds, pitch forward flies north, full throttle climbs), and LOITER sinking again once the
overrides lapse (RC_OVERRIDE_TIME).

usage: pymavlink_ardupilot_features.py --connect tcp:127.0.0.1:PORT
"""
import math
import time

from common import Failure, arg, check, command, connect, recv, run, wait_heartbeat
from pymavlink import mavutil

C = mavutil.mavlink
GUIDED, AUTO, LOITER = 4, 3, 5
EARTH_RADIUS_M = 6_371_000.0


def offset(origin, north_m, east_m):
    lat = origin.lat * 1e-7 + math.degrees(north_m / EARTH_RADIUS_M)
    lon = origin.lon * 1e-7 + math.degrees(
        east_m / (EARTH_RADIUS_M * math.cos(math.radians(origin.lat * 1e-7))))
    return int(round(lat * 1e7)), int(round(lon * 1e7))


def near(m, north, east, down, tol, timeout, what):
    def close(p):
        return math.dist((p.x, p.y, p.z), (north, east, down)) < tol
    try:
        return recv(m, ["LOCAL_POSITION_NED"], timeout, close)
    except Failure:
        raise Failure(f"never reached {what} ({north}, {east}, {down})")


def upload(m, items):
    """The mission protocol: MISSION_COUNT, then each item as the autopilot asks for it."""
    m.mav.mission_count_send(m.target_system, 1, len(items), C.MAV_MISSION_TYPE_MISSION)
    while True:
        msg = recv(m, ["MISSION_REQUEST_INT", "MISSION_ACK"], 5.0)
        if msg.get_type() == "MISSION_ACK":
            check(msg.type == C.MAV_MISSION_ACCEPTED, f"mission upload: {msg.type}")
            return
        seq = msg.seq
        command_id, (x, y), z = items[seq]
        m.mav.mission_item_int_send(m.target_system, 1, seq, C.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                    command_id, 0, 1, 0, 0, 0, 0, x, y, z,
                                    C.MAV_MISSION_TYPE_MISSION)


def mode(m, number, timeout=5.0):
    return wait_heartbeat(m, timeout, lambda h: h.custom_mode == number)


def rc(m, pitch, throttle):
    m.mav.rc_channels_override_send(m.target_system, 1, 1500, pitch, throttle, 1500,
                                    65535, 65535, 65535, 65535)


def overridden(m, seconds, pitch, throttle):
    """Sends the override at 10 Hz for `seconds`; the last LOCAL_POSITION_NED."""
    last = None
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        rc(m, pitch, throttle)
        # Everything that arrived meanwhile: the newest position, not a backlog.
        send_by = time.monotonic() + 0.1
        while (left := send_by - time.monotonic()) > 0:
            msg = m.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=left)
            if msg is not None:
                last = msg
    check(last is not None, "no LOCAL_POSITION_NED while overriding")
    return last


def mission(m, origin):
    north = offset(origin, 15.0, 0.0)
    upload(m, [(C.MAV_CMD_NAV_WAYPOINT, offset(origin, 0, 0), 0.0),
               (C.MAV_CMD_NAV_TAKEOFF, offset(origin, 0, 0), 5.0),
               (C.MAV_CMD_NAV_WAYPOINT, north, 5.0)])
    command(m, C.MAV_CMD_DO_SET_MODE, [1, GUIDED], expect=C.MAV_RESULT_ACCEPTED)
    command(m, C.MAV_CMD_COMPONENT_ARM_DISARM, [1], expect=C.MAV_RESULT_ACCEPTED)
    command(m, C.MAV_CMD_MISSION_START, [0, 0], expect=C.MAV_RESULT_ACCEPTED)
    mode(m, AUTO)
    recv(m, ["MISSION_ITEM_REACHED"], 20.0, lambda r: r.seq == 1)
    recv(m, ["MISSION_ITEM_REACHED"], 20.0, lambda r: r.seq == 2)
    near(m, 15.0, 0.0, -5.0, 2.5, 5.0, "the mission's waypoint")
    print("mission flown", flush=True)


def reposition(m, origin):
    command(m, C.MAV_CMD_DO_SET_MODE, [1, LOITER], expect=C.MAV_RESULT_ACCEPTED)
    x, y = offset(origin, 15.0, 15.0)
    for _ in range(3):
        m.mav.command_int_send(m.target_system, 1, C.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                               C.MAV_CMD_DO_REPOSITION, 0, 0, -1, 1, 0, math.nan, x, y, 8.0)
        try:
            ack = recv(m, ["COMMAND_ACK"], 2.0, lambda a: a.command == C.MAV_CMD_DO_REPOSITION)
            break
        except Failure:
            continue
    else:
        raise Failure("DO_REPOSITION never acknowledged")
    check(ack.result == C.MAV_RESULT_ACCEPTED, f"DO_REPOSITION: {ack.result}")
    mode(m, GUIDED)
    near(m, 15.0, 15.0, -8.0, 0.5, 20.0, "the reposition point")
    lat, lon = offset(origin, 0.0, 15.0)
    for _ in range(5):
        m.mav.set_position_target_global_int_send(
            0, m.target_system, 1, C.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 0x0DF8, lat, lon, 6.0,
            0, 0, 0, 0, 0, 0, 0, 0)
    near(m, 0.0, 15.0, -6.0, 0.5, 20.0, "the GLOBAL_INT target")
    print("reposition and GLOBAL_INT target flown", flush=True)


def sticks(m):
    command(m, C.MAV_CMD_DO_SET_MODE, [1, LOITER], expect=C.MAV_RESULT_ACCEPTED)
    p = overridden(m, 2.0, 1500, 1500)
    check(abs(p.z + 6.0) < 0.3, f"mid throttle held {p.z}")
    p = overridden(m, 2.0, 1100, 1900)
    check(p.vx > 4.0 and p.vz < -0.5, f"pitch forward, full throttle: v {p.vx}, {p.vz}")
    p = overridden(m, 4.0, 1500, 1500)
    check(math.hypot(p.vx, p.vy) < 0.3, f"centred sticks stop: {p.vx}, {p.vy}")
    # The overrides lapse after RC_OVERRIDE_TIME: throttle at its minimum, LOITER sinks.
    height = -p.z
    recv(m, ["LOCAL_POSITION_NED"], 15.0, lambda q: -q.z < height - 1.5)
    print("RC override flew LOITER; its lapse sinks", flush=True)


def main():
    m = connect(arg("connect"))
    wait_heartbeat(m)
    for msg_id in (C.MAVLINK_MSG_ID_LOCAL_POSITION_NED, C.MAVLINK_MSG_ID_GLOBAL_POSITION_INT):
        command(m, C.MAV_CMD_SET_MESSAGE_INTERVAL, [msg_id, 100_000], expect=C.MAV_RESULT_ACCEPTED)
    origin = recv(m, ["GLOBAL_POSITION_INT"], 5.0)
    mission(m, origin)
    reposition(m, origin)
    sticks(m)


if __name__ == "__main__":
    run(main)
