"""pymavlink as the independent MAVLink 2 signing peer of rangedock-sitl (ArduPilot personality,
TCP, signing enforced with --signing-key-file).

--key HEX   the 32-byte key pymavlink signs with (64 hex digits), or "none" (unsigned)
--expect obeyed   pymavlink verifies every SITL frame with the key (goodsig > 0, badsig = 0,
                  every message signed), and the SITL obeys its signed GUIDED + arm
--expect ignored  for 3 s pymavlink sends GUIDED + arm signed with --key (a wrong key, or
                  none); a second, passive connection verifying with --observer-key (the
                  SITL's key) sees every SITL frame validly signed, no COMMAND_ACK, and the
                  copter still disarmed in STABILIZE

usage: signing_peer.py --connect tcp:127.0.0.1:PORT --key HEX|none --expect obeyed|ignored
       [--observer-key HEX]
"""
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "sitl", "tests", "peers"))

from common import Failure, check, command, connect, is_armed, recv, run, wait_heartbeat, arg  # noqa: E402
from pymavlink import mavutil  # noqa: E402

C = mavutil.mavlink


def signed_connection(url, key):
    m = connect(url)
    if key != "none":
        m.setup_signing(bytes.fromhex(key), sign_outgoing=True)
    return m


def obeyed(url, key):
    m = signed_connection(url, key)
    hb = wait_heartbeat(m, 10.0)
    check(hb.get_signed(), "the SITL's HEARTBEAT is not signed")
    command(m, C.MAV_CMD_DO_SET_MODE, [1, 4], expect=C.MAV_RESULT_ACCEPTED)
    wait_heartbeat(m, 3.0, lambda h: h.custom_mode == 4)
    command(m, C.MAV_CMD_COMPONENT_ARM_DISARM, [1], expect=C.MAV_RESULT_ACCEPTED)
    wait_heartbeat(m, 3.0, is_armed)
    command(m, C.MAV_CMD_COMPONENT_ARM_DISARM, [0], expect=C.MAV_RESULT_ACCEPTED)
    s = m.mav.signing
    check(s.goodsig_count > 0, f"pymavlink verified no signature (sig_count {s.sig_count})")
    check(s.badsig_count == 0, f"{s.badsig_count} SITL signatures failed pymavlink's check")
    check(s.reject_count == 0, f"pymavlink rejected {s.reject_count} SITL frames")
    print(f"verified {s.goodsig_count} SITL signatures", flush=True)


def ignored(url, key, observer_key):
    sender = signed_connection(url, key)
    observer = signed_connection(url, observer_key)
    hb = wait_heartbeat(observer, 10.0)
    check(hb.get_signed(), "the SITL's HEARTBEAT is not signed")
    target = hb.get_srcSystem()
    end = time.monotonic() + 3.0
    acks = 0
    last = hb
    while time.monotonic() < end:
        sender.mav.command_long_send(target, 1, C.MAV_CMD_DO_SET_MODE, 0, 1, 4, 0, 0, 0, 0, 0)
        sender.mav.command_long_send(target, 1, C.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        sender.mav.heartbeat_send(C.MAV_TYPE_GCS, C.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        deadline = time.monotonic() + 0.2
        while time.monotonic() < deadline:
            msg = observer.recv_match(blocking=True, timeout=0.05)
            if msg is None or msg.get_type() == "BAD_DATA":
                continue
            check(msg.get_signed(), f"unsigned {msg.get_type()} from the SITL")
            if msg.get_type() == "COMMAND_ACK":
                acks += 1
            if msg.get_type() == "HEARTBEAT" and msg.get_srcComponent() == 1:
                last = msg
        sender.recv_match(blocking=False)  # drain; with a wrong key every frame fails
    check(acks == 0, f"the SITL answered {acks} commands it should have ignored")
    check(not is_armed(last), "the copter armed on an unsigned or wrongly signed command")
    check(last.custom_mode == 0, f"the mode changed to {last.custom_mode}")
    last = wait_heartbeat(observer, 3.0)
    check(not is_armed(last) and last.custom_mode == 0, "armed or GUIDED after the attempts")
    s = observer.mav.signing
    check(s.goodsig_count > 0 and s.badsig_count == 0,
          f"observer: {s.goodsig_count} good, {s.badsig_count} bad SITL signatures")


def main():
    url = arg("connect")
    key = arg("key")
    expect = arg("expect")
    if expect == "obeyed":
        obeyed(url, key)
    elif expect == "ignored":
        ignored(url, key, arg("observer-key"))
    else:
        raise SystemExit(f"unknown --expect {expect}")


run(main)
