"""Helpers shared by the peer scripts that exercise rangedock-sitl.

Every wait has a timeout; a failed check raises Failure, which the scripts turn into exit
status 1 with the reason on stderr.
"""
import math
import os
import sys
import time

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # noqa: E402

PX4_HOLD = (4 << 16) | (3 << 24)
PX4_OFFBOARD = 6 << 16
PX4_TAKEOFF = (4 << 16) | (2 << 24)
PX4_LAND = (4 << 16) | (6 << 24)
NAN = float("nan")
MASK_VELOCITY_YAW = 2503  # velocity + absolute yaw (MAVSDK set_velocity_ned)
MASK_VELOCITY = 3527  # velocity only (ArduPilot wiki)


class Failure(Exception):
    pass


def check(condition, message):
    if not condition:
        raise Failure(message)


def connect(url):
    """A pymavlink connection. For `udpin:HOST:0` the OS picks the port, which is printed as
    `LISTENING <port>` so that the test can point the simulator at it (no port is ever chosen
    free, released and bound again)."""
    m = mavutil.mavlink_connection(url, source_system=255, source_component=190, autoreconnect=False)
    if url.startswith("udpin:"):
        print(f"LISTENING {m.port.getsockname()[1]}", flush=True)
    return m


def recv(m, types, timeout, condition=None):
    """Next message of one of `types` satisfying `condition`, or Failure after `timeout` s."""
    deadline = time.monotonic() + timeout
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            raise Failure(f"no {types} {'matching condition ' if condition else ''}within {timeout} s")
        msg = m.recv_match(blocking=True, timeout=min(left, 0.5))
        if msg is None:
            continue
        if msg.get_type() == "STATUSTEXT":
            texts(m).append(msg)
        if msg.get_type() not in types:
            continue
        if msg.get_srcComponent() != 1 and msg.get_type() != "COMMAND_ACK":
            continue
        if condition is None or condition(msg):
            return msg


def texts(m):
    """Every STATUSTEXT seen so far by recv()."""
    if not hasattr(m, "seen_texts"):
        m.seen_texts = []
    return m.seen_texts


def wait_text(m, needle, timeout):
    """A STATUSTEXT containing `needle` (case-insensitive), already seen or arriving in time."""
    for t in texts(m):
        if needle in t.text.lower():
            return t
    return recv(m, ["STATUSTEXT"], timeout, lambda t: needle in t.text.lower())


def wait_heartbeat(m, timeout=10.0, condition=None):
    hb = recv(m, ["HEARTBEAT"], timeout, condition)
    m.target_system = hb.get_srcSystem()
    m.target_component = 1
    return hb


def is_armed(hb):
    return bool(hb.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)


def command(m, cmd, params, timeout=2.0, expect=None):
    """COMMAND_LONG with retries like a GCS; returns the ACK result."""
    p = list(params) + [0.0] * (7 - len(params))
    deadline = time.monotonic() + timeout * 2
    confirmation = 0
    while time.monotonic() < deadline:
        m.mav.command_long_send(m.target_system, 1, cmd, confirmation, *p)
        try:
            ack = recv(m, ["COMMAND_ACK"], timeout, lambda a: a.command == cmd)
        except Failure:
            confirmation += 1
            continue
        if expect is not None:
            check(ack.result == expect, f"command {cmd}: result {ack.result}, expected {expect}")
        return ack.result
    raise Failure(f"command {cmd} never acknowledged")


def local_position(m, timeout=3.0):
    return recv(m, ["LOCAL_POSITION_NED"], timeout)


def send_velocity(m, vn, ve, vd, mask=MASK_VELOCITY_YAW, frame=None):
    if frame is None:
        frame = mavutil.mavlink.MAV_FRAME_LOCAL_NED
    m.mav.set_position_target_local_ned_send(
        0, m.target_system, 1, frame, mask, 0, 0, 0, vn, ve, vd, 0, 0, 0, 0, 0
    )


def stream_velocity_for(m, seconds, vn, ve, vd, rate_hz=20.0, mask=MASK_VELOCITY_YAW):
    """Streams a velocity setpoint for `seconds` while draining input.

    Returns the last LOCAL_POSITION_NED and the last autopilot HEARTBEAT seen meanwhile."""
    last = None
    heartbeat = None
    end = time.monotonic() + seconds
    period = 1.0 / rate_hz
    next_send = time.monotonic()
    while time.monotonic() < end:
        now = time.monotonic()
        if now >= next_send:
            send_velocity(m, vn, ve, vd, mask)
            next_send += period
        msg = m.recv_match(blocking=True, timeout=max(0.0, min(period, next_send - time.monotonic())))
        if msg is not None and msg.get_type() == "LOCAL_POSITION_NED":
            last = msg
        if msg is not None and msg.get_type() == "HEARTBEAT" and msg.get_srcComponent() == 1:
            heartbeat = msg
    return last, heartbeat


def run(main):
    try:
        main()
    except Failure as e:
        print(f"FAIL: {e}", file=sys.stderr, flush=True)
        sys.exit(1)
    print("PASS", flush=True)


def arg(name, default=None):
    """Value of `--name VALUE` on the command line."""
    flag = f"--{name}"
    if flag in sys.argv:
        return sys.argv[sys.argv.index(flag) + 1]
    if default is None:
        raise SystemExit(f"missing {flag}")
    return default


def close(a, b, tol):
    return math.isfinite(a) and abs(a - b) <= tol
