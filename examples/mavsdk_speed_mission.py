#!/usr/bin/env python3
"""Fly a speed mission on a ground vehicle with MAVSDK-Python (the native `mavsdk` package,
asyncio API), the way MAVSDK's own examples do: connect, read telemetry and parameters, upload
a mission with `mission_raw`, arm, start the mission, change the speed during it, wait for the
end, disarm, download the mission.

The mission is plain MAVLink: DO_CHANGE_SPEED (178) then NAV_DELAY (93) for each leg.

    pip install mavsdk
    python3 mavsdk_speed_mission.py udpin://0.0.0.0:14540 --param FAI_K1=0.7

Nothing here knows the autopilot: any MAVLink vehicle that flies DO_CHANGE_SPEED and NAV_DELAY
missions will do. Every step prints one line starting with "--"; the script exits 1 on the first
step that fails.
"""

import argparse
import asyncio
import math
import sys

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.mission_raw import MissionItem, MissionRawAsync
from mavsdk.asyncio.plugins.param import ParamAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

# MAVLink constants used below (see common.xml).
MAV_FRAME_MISSION = 2
MAV_CMD_NAV_DELAY = 93
MAV_CMD_DO_CHANGE_SPEED = 178
MAV_MISSION_TYPE_MISSION = 0
SPEED_TYPE_GROUND = 1


def make_item(seq, command, params):
    # Unused parameters: the values the command's definition gives them, not NaN.
    return MissionItem(seq, MAV_FRAME_MISSION, command, 1 if seq == 0 else 0, 1, *params,
                       0, 0, 0.0, MAV_MISSION_TYPE_MISSION)


def build_mission(legs):
    """Two items per leg (speed in m/s, duration in s)."""
    items = []
    for speed_m_s, duration_s in legs:
        items.append(make_item(len(items), MAV_CMD_DO_CHANGE_SPEED,
                               (SPEED_TYPE_GROUND, speed_m_s, -1.0, 0.0)))
        items.append(make_item(len(items), MAV_CMD_NAV_DELAY, (duration_s, -1.0, -1.0, -1.0)))
    return items


async def ground_speed(telemetry):
    async for pos_vel in telemetry.subscribe_position_velocity_ned():
        return pos_vel.velocity.north_m_s


async def wait_speed(telemetry, target_m_s, tolerance_m_s, timeout_s):
    """The first forward speed within tolerance of target (None on timeout)."""
    async def watch():
        async for pos_vel in telemetry.subscribe_position_velocity_ned():
            if abs(pos_vel.velocity.north_m_s - target_m_s) <= tolerance_m_s:
                return pos_vel
    try:
        return await asyncio.wait_for(watch(), timeout_s)
    except TimeoutError:
        return None


async def wait_mission_finished(mission_raw, timeout_s):
    async def watch():
        async for progress in mission_raw.subscribe_mission_progress():
            print(f"-- Mission progress: {progress.current}/{progress.total}")
            if progress.total > 0 and progress.current == progress.total:
                return True
    try:
        return await asyncio.wait_for(watch(), timeout_s)
    except TimeoutError:
        return False


def fail(text):
    print(f"-- FAILED: {text}")
    sys.exit(1)


async def run(args):
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as mavsdk:
        await mavsdk.add_any_connection(args.url)
        print("Waiting for the vehicle to connect...")
        system = await mavsdk.first_autopilot(timeout_s=args.timeout)
        if system is None:
            fail("no autopilot found")
        print(f"-- Connected: autopilot {(await system.autopilot_type()).name}, "
              f"vehicle {(await system.vehicle_type()).name}")

        telemetry = TelemetryAsync(system)
        action = ActionAsync(system)
        param = ParamAsync(system)
        mission_raw = MissionRawAsync(system)

        print("Waiting for the vehicle to be ready...")
        async for health in telemetry.subscribe_health():
            if health.is_armable and health.is_home_position_ok:
                print(f"-- Ready: local position ok {health.is_local_position_ok}, "
                      f"global position ok {health.is_global_position_ok}")
                break

        async for battery in telemetry.subscribe_battery():
            if math.isfinite(battery.voltage_v):
                print(f"-- Battery: {battery.voltage_v:.2f} V")
                break
        print(f"-- Speed: {await ground_speed(telemetry):.3f} m/s")
        print(f"-- Flight mode: {(await telemetry.flight_mode()).name}")

        all_params = await param.get_all_params()
        print(f"-- Parameters: {len(all_params.float_params)} float, "
              f"{len(all_params.int_params)} int")
        for assignment in args.param:
            name, value = assignment.split("=")
            await param.set_param_float(name, float(value))
            print(f"-- Parameter {name} = {await param.get_param_float(name):g}")

        legs = [(args.speed, args.seconds), (args.speed / 2.0, args.seconds)]
        items = build_mission(legs)
        await mission_raw.upload_mission(items)
        print(f"-- Mission uploaded: {len(items)} items")

        await action.arm()
        print("-- Armed")

        await mission_raw.start_mission()
        print("-- Mission started")
        moving = await wait_speed(telemetry, args.speed, 0.25 * args.speed, args.seconds)
        if moving is None:
            fail(f"the vehicle did not reach {args.speed} m/s")
        print(f"-- Moving: {moving.velocity.north_m_s:.3f} m/s at {moving.position.north_m:.2f} m")

        new_speed = 1.5 * args.speed
        await action.set_current_speed(new_speed)
        faster = await wait_speed(telemetry, new_speed, 0.25 * args.speed, args.seconds)
        if faster is None:
            fail(f"the vehicle did not change to {new_speed} m/s")
        print(f"-- Speed changed: {faster.velocity.north_m_s:.3f} m/s")

        if not await wait_mission_finished(mission_raw, 4 * args.seconds + 30.0):
            fail("the mission did not finish")
        print("-- Mission finished")
        stopped = await wait_speed(telemetry, 0.0, 0.1, args.seconds)
        if stopped is None:
            fail("the vehicle did not stop")
        print(f"-- Stopped at {stopped.position.north_m:.2f} m")

        await action.disarm()
        print("-- Disarmed")
        async for armed in telemetry.subscribe_armed():
            if not armed:
                break

        downloaded = await mission_raw.download_mission()
        summary = [(item.command, item.param1, item.param2) for item in downloaded]
        print(f"-- Mission downloaded: {len(downloaded)} items {summary}")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("url", nargs="?", default="udpin://0.0.0.0:14540")
    parser.add_argument("--speed", type=float, default=1.0, help="first leg's speed, m/s")
    parser.add_argument("--seconds", type=float, default=8.0, help="each leg's duration, s")
    parser.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                        help="a float parameter to set first (repeatable)")
    parser.add_argument("--timeout", type=float, default=30.0, help="discovery timeout, s")
    asyncio.run(run(parser.parse_args()))


if __name__ == "__main__":
    main()
