"""The footprint bench's MAVSDK peer: a MAVSDK-Python client of a mavsdk_server the bench
started. Set-up (health, arm, take off, offboard start) first; then, until killed or --max-s,
only: newest position_velocity_ned -> set_velocity_ned every 1/--rate-hz s. (mavsdk_server
itself also re-sends the last offboard setpoint at its own fixed rate.)

usage: mavsdk_loop.py --port GRPC_PORT --rate-hz 50 [--max-s 300]

Prints `STEADY` when the loop starts.
"""
import asyncio
import math
import sys
import time
import warnings

warnings.filterwarnings("ignore", category=FutureWarning)

from mavsdk import System  # noqa: E402
from mavsdk.offboard import VelocityNedYaw  # noqa: E402


def arg(name, default=None):
    flag = f"--{name}"
    if flag in sys.argv:
        return sys.argv[sys.argv.index(flag) + 1]
    if default is None:
        raise SystemExit(f"missing {flag}")
    return default


async def first(stream, predicate, timeout, what):
    async def go():
        async for item in stream:
            if predicate(item):
                return item
    try:
        return await asyncio.wait_for(go(), timeout)
    except asyncio.TimeoutError:
        print(f"FAIL: timed out waiting for {what}", file=sys.stderr, flush=True)
        sys.exit(1)


async def main():
    rate_hz = float(arg("rate-hz"))
    max_s = float(arg("max-s", "600"))
    started = time.monotonic()
    drone = System(mavsdk_server_address="127.0.0.1", port=int(arg("port")))
    await drone.connect()
    await first(drone.core.connection_state(), lambda s: s.is_connected, 30, "connection")
    await first(drone.telemetry.health(),
                lambda h: h.is_local_position_ok and h.is_home_position_ok and h.is_armable,
                30, "health")
    await drone.action.arm()
    await drone.action.takeoff()
    p0 = await first(drone.telemetry.position_velocity_ned(), lambda p: True, 5, "position")
    await first(drone.telemetry.position_velocity_ned(),
                lambda p: p.position.down_m < -1.8, 20, "take-off altitude")
    await drone.offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
    await drone.offboard.start()
    latest = [p0]

    async def follow():
        async for p in drone.telemetry.position_velocity_ned():
            latest[0] = p

    asyncio.ensure_future(follow())
    await asyncio.sleep(0.2)
    centre = latest[0].position
    print("STEADY", flush=True)

    period = 1.0 / rate_hz
    next_send = time.monotonic()
    while time.monotonic() - started < max_s:
        now = time.monotonic()
        a = 0.2 * now
        p = latest[0].position
        target = (centre.north_m + 2.0 * math.cos(a), centre.east_m + 2.0 * math.sin(a),
                  centre.down_m)
        v = [0.8 * (t - x) for t, x in zip(target, (p.north_m, p.east_m, p.down_m))]
        norm = math.sqrt(sum(x * x for x in v))
        if norm > 0.75:
            v = [x * 0.75 / norm for x in v]
        await drone.offboard.set_velocity_ned(VelocityNedYaw(v[0], v[1], v[2], 0.0))
        next_send += period
        if next_send < time.monotonic():
            next_send = time.monotonic() + period
        await asyncio.sleep(max(0.0, next_send - time.monotonic()))


if __name__ == "__main__":
    asyncio.run(main())
    sys.stdout.flush()
    import os
    os._exit(0)
