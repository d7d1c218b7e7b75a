"""MAVSDK-Python against either personality: connect, wait for health, arm, take off,
offboard (PX4) / guided (ArduPilot) velocity NED for a few seconds, check that
telemetry.position_velocity_ned moved as commanded, land, disarm.

usage: mavsdk_flow.py --connect URL --autopilot px4|ardupilot [--takeoff-alt M]

With --takeoff-alt, the script first calls action.set_takeoff_altitude(M) (on PX4 a PARAM_SET
of MIS_TAKEOFF_ALT), reads it back with get_takeoff_altitude, and checks that the take-off
climbs to M and stops there.

mavsdk_server is started here with `-p 0`, so that it binds a free gRPC port itself; the port
is read from its log once it has discovered the vehicle.
"""
import asyncio
import os
import re
import subprocess
import sys
import threading
import time
import warnings

warnings.filterwarnings("ignore", category=FutureWarning)

from mavsdk import System
from mavsdk.offboard import OffboardError, VelocityNedYaw


class Failure(Exception):
    pass


def check(condition, message):
    if not condition:
        raise Failure(message)


async def first(stream, predicate, timeout, what):
    async def go():
        async for item in stream:
            if predicate(item):
                return item
    try:
        return await asyncio.wait_for(go(), timeout)
    except asyncio.TimeoutError:
        raise Failure(f"timed out waiting for {what}")


async def position(drone):
    return await first(drone.telemetry.position_velocity_ned(), lambda p: True, 5, "position")


def start_server(url, timeout):
    """Runs mavsdk_server on `url` with a gRPC port of its choosing; returns it and the port."""
    import mavsdk
    binary = os.path.join(os.path.dirname(mavsdk.__file__), "bin", "mavsdk_server")
    server = subprocess.Popen([binary, "-p", "0", url], stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True)
    found = []

    def read():
        for line in server.stdout:
            print(f"mavsdk_server: {line.rstrip()}", flush=True)
            m = re.search(r"Server set to listen on [^\s]*:(\d+)", line)
            if m and not found:
                found.append(int(m.group(1)))

    threading.Thread(target=read, daemon=True).start()
    return server, found, time.monotonic() + timeout


async def grpc_port(found, deadline):
    while not found:
        if time.monotonic() > deadline:
            raise Failure("mavsdk_server never reported its gRPC port")
        await asyncio.sleep(0.05)
    return found[0]


async def main(url, autopilot, takeoff_alt):
    server, found, deadline = start_server(url, 20)
    try:
        await fly(await grpc_port(found, deadline), autopilot, takeoff_alt)
    finally:
        server.kill()
        server.wait()


async def fly(port, autopilot, takeoff_alt):
    drone = System(mavsdk_server_address="127.0.0.1", port=port)
    await drone.connect()
    await first(drone.core.connection_state(), lambda s: s.is_connected, 20, "connection")
    print("connected", flush=True)
    if autopilot == "ardupilot":
        # ArduPilot streams nothing until asked.
        await drone.telemetry.set_rate_position_velocity_ned(20.0)
        await drone.telemetry.set_rate_position(10.0)
    await first(drone.telemetry.health(),
                lambda h: h.is_local_position_ok and h.is_home_position_ok and h.is_armable,
                20, "health")
    print("healthy", flush=True)
    p0 = await position(drone)

    if takeoff_alt is not None:
        await drone.action.set_takeoff_altitude(takeoff_alt)
        got = await drone.action.get_takeoff_altitude()
        check(abs(got - takeoff_alt) < 1e-3, f"get_takeoff_altitude {got} after setting {takeoff_alt}")
        print(f"takeoff altitude set to {got:.2f}", flush=True)
    await drone.action.arm()
    await first(drone.telemetry.armed(), lambda a: a, 5, "armed")
    # Default takeoff altitude: PX4 MIS_TAKEOFF_ALT 2.5 m; MAVSDK sends 2.0 m to ArduPilot.
    await drone.action.takeoff()
    p = await first(drone.telemetry.position_velocity_ned(),
                    lambda p: p.position.down_m < p0.position.down_m - 1.8, 15, "takeoff altitude")
    print(f"took off to {p.position.down_m:.2f}", flush=True)
    await asyncio.sleep(1.0)
    if takeoff_alt is not None:
        # Climb finished: the vehicle holds at the set altitude.
        await asyncio.sleep(4.0)
        p = await position(drone)
        height = p0.position.down_m - p.position.down_m
        print(f"holding at {height:.2f} m above the start", flush=True)
        check(abs(height - takeoff_alt) < 0.2, f"held {height:.2f} m, set {takeoff_alt} m")
        check(abs(p.velocity.down_m_s) < 0.1, f"still climbing: vd {p.velocity.down_m_s}")

    await drone.offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
    try:
        await drone.offboard.start()
    except OffboardError as e:
        raise Failure(f"offboard start: {e._result.result}")
    before = await position(drone)
    await drone.offboard.set_velocity_ned(VelocityNedYaw(1.0, -0.5, 0.0, 0.0))
    await asyncio.sleep(4.0)
    after = await position(drone)
    dn = after.position.north_m - before.position.north_m
    de = after.position.east_m - before.position.east_m
    print(f"moved north {dn:.2f} m east {de:.2f} m; v = {after.velocity.north_m_s:.2f}, "
          f"{after.velocity.east_m_s:.2f}", flush=True)
    check(3.0 <= dn <= 4.3, f"north displacement {dn:.2f} for 1 m/s over 4 s")
    check(-2.2 <= de <= -1.4, f"east displacement {de:.2f} for -0.5 m/s over 4 s")
    check(abs(after.velocity.north_m_s - 1.0) < 0.15, f"vn {after.velocity.north_m_s}")
    check(abs(after.position.down_m - before.position.down_m) < 0.3, "altitude changed")

    await drone.offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
    await drone.offboard.stop()
    await drone.action.land()
    await first(drone.telemetry.armed(), lambda a: not a, 30, "disarm after landing")
    p = await position(drone)
    check(abs(p.position.down_m - p0.position.down_m) < 0.2, f"landed at {p.position.down_m}")


def arg(name, default=None):
    if f"--{name}" not in sys.argv:
        return default
    return sys.argv[sys.argv.index(f"--{name}") + 1]


if __name__ == "__main__":
    try:
        asyncio.run(asyncio.wait_for(
            main(arg("connect"), arg("autopilot"),
                 None if arg("takeoff-alt") is None else float(arg("takeoff-alt"))), 120))
    except Failure as e:
        print(f"FAIL: {e}", file=sys.stderr, flush=True)
        sys.exit(1)
    print("PASS", flush=True)
    # mavsdk_server may linger; exit hard.
    sys.stdout.flush()
    import os
    os._exit(0)
