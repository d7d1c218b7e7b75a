"""The footprint bench's pymavlink peer: what a user would write instead of rangedock, reduced to
its loop. Set-up (arm, take off, OFFBOARD) first; then, until killed or --max-s, only
receive LOCAL_POSITION_NED -> send a velocity setpoint every 1/--rate-hz s.

usage: pymavlink_loop.py --connect udpin:127.0.0.1:0 --rate-hz 50 [--max-s 300]

Prints `LISTENING <port>` once bound (point the PX4 SITL there), `STEADY` when the loop starts.
"""
import math
import os
import sys
import time

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # noqa: E402

C = mavutil.mavlink
PX4_HOLD = (4 << 16) | (3 << 24)
PX4_OFFBOARD = 6 << 16
MASK_VELOCITY_YAW = 2503  # velocity + absolute yaw
NAN = float("nan")


def arg(name, default=None):
    flag = f"--{name}"
    if flag in sys.argv:
        return sys.argv[sys.argv.index(flag) + 1]
    if default is None:
        raise SystemExit(f"missing {flag}")
    return default


def fail(text):
    print(f"FAIL: {text}", file=sys.stderr, flush=True)
    sys.exit(1)


def wait(m, kind, timeout, condition=lambda msg: True):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        msg = m.recv_match(type=kind, blocking=True, timeout=0.5)
        if msg is not None and msg.get_srcComponent() in (1, 0) and condition(msg):
            return msg
    fail(f"no {kind} within {timeout} s")


def command(m, cmd, params):
    p = list(params) + [0.0] * (7 - len(params))
    for attempt in range(5):
        m.mav.command_long_send(m.target_system, 1, cmd, attempt, *p)
        deadline = time.monotonic() + 1.0
        while time.monotonic() < deadline:
            ack = m.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.2)
            if ack is not None and ack.command == cmd:
                if ack.result != C.MAV_RESULT_ACCEPTED:
                    fail(f"command {cmd} refused: {ack.result}")
                return
    fail(f"command {cmd} never acknowledged")


def send_velocity(m, vn, ve, vd):
    m.mav.set_position_target_local_ned_send(
        0, m.target_system, 1, C.MAV_FRAME_LOCAL_NED, MASK_VELOCITY_YAW,
        0, 0, 0, vn, ve, vd, 0, 0, 0, 0.0, 0)


def velocity_towards(p, target, gain=0.8, limit=0.75):
    vn, ve, vd = (gain * (t - x) for t, x in zip(target, (p.x, p.y, p.z)))
    norm = math.sqrt(vn * vn + ve * ve + vd * vd)
    if norm > limit:
        vn, ve, vd = (v * limit / norm for v in (vn, ve, vd))
    return vn, ve, vd


def main():
    rate_hz = float(arg("rate-hz"))
    max_s = float(arg("max-s", "600"))
    started = time.monotonic()
    m = mavutil.mavlink_connection(arg("connect"), source_system=255, source_component=190,
                                   autoreconnect=False)
    print(f"LISTENING {m.port.getsockname()[1]}", flush=True)
    hb = wait(m, "HEARTBEAT", 20)
    m.target_system = hb.get_srcSystem()
    command(m, C.MAV_CMD_COMPONENT_ARM_DISARM, [1])
    command(m, C.MAV_CMD_NAV_TAKEOFF, [NAN] * 7)
    wait(m, "HEARTBEAT", 20, lambda h: h.custom_mode == PX4_HOLD)
    # PX4 needs the setpoint stream before it accepts OFFBOARD. Keep reading meanwhile: a
    # second of PX4's onboard streams unread fills the socket's default receive buffer, and the
    # kernel then drops what comes next, such as the mode command's COMMAND_ACK.
    for _ in range(20):
        send_velocity(m, 0.0, 0.0, 0.0)
        pause_until = time.monotonic() + 0.05
        while time.monotonic() < pause_until:
            m.recv_match(blocking=True, timeout=max(0.0, pause_until - time.monotonic()))
    command(m, C.MAV_CMD_DO_SET_MODE, [129, 6, 0])
    last = wait(m, "LOCAL_POSITION_NED", 5)
    centre = (last.x, last.y, last.z)
    print("STEADY", flush=True)

    # The loop: newest position in, one setpoint out per period.
    period = 1.0 / rate_hz
    next_send = time.monotonic()
    while time.monotonic() - started < max_s:
        now = time.monotonic()
        if now >= next_send:
            # A slow 2 m circle around the take-off point, tracked by a P-controller.
            a = 0.2 * now
            target = (centre[0] + 2.0 * math.cos(a), centre[1] + 2.0 * math.sin(a), centre[2])
            send_velocity(m, *velocity_towards(last, target))
            next_send += period
            if next_send < now:
                next_send = now + period
        msg = m.recv_match(type="LOCAL_POSITION_NED", blocking=True,
                           timeout=max(0.0, next_send - time.monotonic()))
        if msg is not None:
            last = msg


if __name__ == "__main__":
    main()
