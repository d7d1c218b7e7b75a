"""MAVSDK-Python against the PX4 personality: the ground-station features beyond take-off,
offboard velocity and landing, in one flight.

usage: mavsdk_features.py --connect URL

Checks, in order: GPS info and the IMU stream (SET_MESSAGE_INTERVAL for HIGHRES_IMU), a
mission flown to its end, goto_location (DO_REPOSITION), do_orbit, offboard attitude,
manual control in position mode, follow-me, the log list and a log download, and the GPS
failure injection.
Each step checks what the vehicle did (positions, velocities, flight modes), not only the
answers to the commands. The simulator may run faster than real time (--speedup): every wait
here is on telemetry, with generous wall-clock timeouts.
"""
import asyncio
import math
import os
import sys
import tempfile
import warnings

warnings.filterwarnings("ignore", category=FutureWarning)

from mavsdk import System  # noqa: E402
from mavsdk.action import OrbitYawBehavior  # noqa: E402
from mavsdk.failure import FailureType, FailureUnit  # noqa: E402
from mavsdk.follow_me import Config, TargetLocation  # noqa: E402
from mavsdk.mission import MissionItem, MissionPlan  # noqa: E402
from mavsdk.offboard import Attitude  # noqa: E402
from mavsdk.telemetry import FixType, FlightMode  # noqa: E402

from mavsdk_flow import Failure, arg, check, first, grpc_port, start_server  # noqa: E402

EARTH_RADIUS_M = 6_371_000.0


def offset(home, north_m, east_m):
    """Latitude, longitude of the point `north_m`, `east_m` from `home` (flat earth)."""
    lat = home.latitude_deg + math.degrees(north_m / EARTH_RADIUS_M)
    lon = home.longitude_deg + math.degrees(
        east_m / (EARTH_RADIUS_M * math.cos(math.radians(home.latitude_deg))))
    return lat, lon


def item(lat, lon, alt):
    nan = float("nan")
    return MissionItem(lat, lon, alt, 5.0, True, nan, nan, MissionItem.CameraAction.NONE,
                       nan, nan, nan, nan, nan, MissionItem.VehicleAction.NONE)


async def ned(drone):
    return await first(drone.telemetry.position_velocity_ned(), lambda p: True, 5, "position")


async def near(drone, north, east, down, tol, timeout, what):
    def close(p):
        d = p.position
        return math.dist((d.north_m, d.east_m, d.down_m), (north, east, down)) < tol
    return await first(drone.telemetry.position_velocity_ned(), close, timeout, what)


async def mode(drone, wanted, timeout):
    return await first(drone.telemetry.flight_mode(), lambda m: m == wanted, timeout, str(wanted))


async def sensors(drone):
    gps = await first(drone.telemetry.gps_info(), lambda g: g.fix_type == FixType.FIX_3D, 10,
                      "a 3-D GPS fix")
    check(gps.num_satellites >= 6, f"GPS satellites {gps.num_satellites}")
    await drone.telemetry.set_rate_imu(50.0)
    imu = await first(drone.telemetry.imu(), lambda i: True, 5, "IMU")
    check(abs(imu.acceleration_frd.down_m_s2 + 9.81) < 0.3,
          f"resting IMU reads {imu.acceleration_frd.down_m_s2} m/s² down")
    print(f"GPS {gps.num_satellites} satellites, IMU down {imu.acceleration_frd.down_m_s2:.2f}",
          flush=True)


async def mission(drone, home):
    a = offset(home, 12.0, 0.0)
    b = offset(home, 12.0, 12.0)
    await drone.mission.set_return_to_launch_after_mission(False)
    await drone.mission.upload_mission(MissionPlan([item(*a, 8.0), item(*b, 8.0)]))
    await drone.action.arm()
    await drone.mission.start_mission()
    await mode(drone, FlightMode.MISSION, 5)
    await first(drone.mission.mission_progress(), lambda p: p.current == p.total == 2, 60,
                "the mission's end")
    p = await ned(drone)
    check(abs(p.position.down_m + 8.0) < 1.0, f"mission altitude {p.position.down_m}")
    check(p.position.east_m > 1.0, f"mission went east: {p.position.east_m}")
    print(f"mission flown, at {p.position.north_m:.1f}, {p.position.east_m:.1f}", flush=True)


async def goto_and_orbit(drone, home):
    lat, lon = offset(home, 30.0, 0.0)
    await drone.action.goto_location(lat, lon, home.absolute_altitude_m + 12.0, 0.0)
    await mode(drone, FlightMode.HOLD, 5)
    await near(drone, 30.0, 0.0, -12.0, 1.0, 40, "the goto point")
    print("goto reached", flush=True)
    await drone.action.do_orbit(6.0, 2.0, OrbitYawBehavior.HOLD_FRONT_TO_CIRCLE_CENTER,
                                lat, lon, home.absolute_altitude_m + 12.0)

    def on_circle(p):
        r = math.hypot(p.position.north_m - 30.0, p.position.east_m)
        v = math.hypot(p.velocity.north_m_s, p.velocity.east_m_s)
        return abs(r - 6.0) < 0.5 and abs(v - 2.0) < 0.3
    await first(drone.telemetry.position_velocity_ned(), on_circle, 40, "the orbit circle")
    print("orbiting", flush=True)


async def offboard_attitude(drone):
    await drone.offboard.set_attitude(Attitude(0.0, 0.0, 0.0, 0.5))
    await drone.offboard.start()
    await mode(drone, FlightMode.OFFBOARD, 5)
    await drone.offboard.set_attitude(Attitude(20.0, 0.0, 0.0, 0.52))
    await first(drone.telemetry.position_velocity_ned(), lambda p: p.velocity.east_m_s > 1.5, 20,
                "rolled right: eastward")
    await drone.offboard.set_attitude(Attitude(0.0, 0.0, 0.0, 0.5))
    await drone.offboard.stop()
    await mode(drone, FlightMode.HOLD, 5)
    print("attitude flown", flush=True)


async def sticks(drone, pitch, seconds):
    for _ in range(int(seconds / 0.05)):
        await drone.manual_control.set_manual_control_input(pitch, 0.0, 0.5, 0.0)
        await asyncio.sleep(0.05)


async def manual(drone):
    await sticks(drone, 0.0, 0.3)
    await drone.manual_control.start_position_control()
    await mode(drone, FlightMode.POSCTL, 5)
    go = asyncio.ensure_future(sticks(drone, 0.6, 30))
    try:
        await first(drone.telemetry.position_velocity_ned(), lambda p: p.velocity.north_m_s > 4.0,
                    20, "the stick flying north")
    finally:
        go.cancel()
    # Sticks silent: the RC-loss failsafe returns.
    await mode(drone, FlightMode.RETURN_TO_LAUNCH, 10)
    print("manual control flown, RC loss returned", flush=True)


async def follow(drone, home):
    await drone.follow_me.set_config(
        Config(8.0, 3.0, 0.1, Config.FollowAltitudeMode.CONSTANT, 5.0, 180.0))
    await drone.follow_me.start()
    await mode(drone, FlightMode.FOLLOW_ME, 5)
    lat, lon = offset(home, -10.0, 10.0)
    target = TargetLocation(lat, lon, home.absolute_altitude_m, 0.0, 0.0, 0.0)
    for _ in range(400):
        await drone.follow_me.set_target_location(target)
        p = await ned(drone)
        if math.dist((p.position.north_m, p.position.east_m, p.position.down_m),
                     (-13.0, 10.0, -8.0)) < 1.0:
            break
        await asyncio.sleep(0.1)
    else:
        raise Failure(f"never 3 m behind the target at 8 m: {p.position}")
    await drone.follow_me.stop()
    print("followed", flush=True)


async def logs_and_failure(drone):
    entries = await drone.log_files.get_entries()
    check(len(entries) == 1, f"one log (this arming's), got {entries}")
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "flight.ulg")
        async for _ in drone.log_files.download_log_file(entries[0], path):
            pass
        with open(path, "rb") as f:
            data = f.read()
    check(data[:7] == b"ULog\x01\x12\x35", f"downloaded {data[:16]!r}…")
    check(len(data) == entries[0].size_bytes, f"{len(data)} of {entries[0].size_bytes} bytes")
    await drone.param.set_param_int("SYS_FAILURE_EN", 1)
    await drone.failure.inject(FailureUnit.SENSOR_GPS, FailureType.OFF, 0)
    await first(drone.telemetry.gps_info(), lambda g: g.fix_type == FixType.NO_FIX, 10,
                "GPS off")
    await mode(drone, FlightMode.LAND, 20)
    print(f"log downloaded ({len(data)} bytes); GPS failure injected, landing", flush=True)


async def fly(port):
    drone = System(mavsdk_server_address="127.0.0.1", port=port)
    await drone.connect()
    await first(drone.core.connection_state(), lambda s: s.is_connected, 20, "connection")
    await first(drone.telemetry.health(), lambda h: h.is_global_position_ok and h.is_armable, 20,
                "health")
    home = await first(drone.telemetry.home(), lambda h: True, 10, "home")
    await sensors(drone)
    await mission(drone, home)
    await goto_and_orbit(drone, home)
    await offboard_attitude(drone)
    await manual(drone)
    await follow(drone, home)
    await logs_and_failure(drone)


async def main(url):
    server, found, deadline = start_server(url, 20)
    try:
        await fly(await grpc_port(found, deadline))
    finally:
        server.kill()
        server.wait()


if __name__ == "__main__":
    try:
        asyncio.run(asyncio.wait_for(main(arg("connect")), 150))
    except Failure as e:
        print(f"FAIL: {e}", file=sys.stderr, flush=True)
        sys.exit(1)
    print("PASS", flush=True)
    sys.stdout.flush()
    import os
    os._exit(0)
