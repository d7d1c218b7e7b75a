#!/usr/bin/env python3
"""Runs MAVSDK-Python's example scripts, unchanged, against rangedock-sitl's PX4 personality
and prints a pass/fail table.

    sitl/tools/run_mavsdk_examples.py EXAMPLES_DIR [--sitl BIN] [--only NAME ...]

EXAMPLES_DIR is a checkout of MAVSDK-Python's `examples/` directory (3.x). Run it with an
interpreter that has `mavsdk` installed. Each example gets a fresh simulator (`--autopilot px4
--no-uwb`, real time: the examples pace themselves with wall-clock sleeps) sending to
127.0.0.1:14540, where every example listens (`udpin://0.0.0.0:14540`), and runs in a fresh
working directory holding links to the examples' files (`mission_import.py` reads its `.plan`
from there, `logfile_download.py` writes there).

An example passes when it ends the way it ends against a real PX4 SITL: the scripts that finish
exit 0 within their time limit; the ones that stream for ever are still running at the limit;
either way its output must contain what the script prints on success (and nothing it prints on
failure, since some report a refused command and still exit 0), with no Python traceback. For
the examples whose output cannot show it, the simulator's log must show the flight mode the
example asks for and no failsafe (`SITL_LOG`), and the simulator's ground truth the flight
(`TRUTH_PATH_M`). `logfile_download.py` runs after
`takeoff_and_land.py` on the same simulator: a fresh vehicle has no log to download.

The examples all use UDP port 14540, so one runs at a time; to keep clear of anything else on
that port, run the whole tool in its own network namespace, e.g.
`unshare -rn sh -c 'ip link set lo up && sitl/tools/run_mavsdk_examples.py DIR'`.

Not applicable, and why (a multicopter with no camera, gimbal, winch, gripper, RTK base,
transponder or external-vision hardware):
"""

import argparse
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# name: (kind, time limit s, must print (regex), must not print (regex) or None)
#   kind "ends": exits 0 within the limit; "runs": still streaming at the limit.
APPLICABLE = {
    "all_params": ("ends", 60, r"MIS_TAKEOFF_ALT", None),
    "do_orbit": ("ends", 150, r"--- Landing", None),
    "failure_injection": ("ends", 90, r"-- Disabling failure injection", None),
    "firmware_version": ("ends", 30, r"flight_sw_major: 1", None),
    "follow_me_example": ("ends", 90, r"-- Landing", None),
    "geofence": ("ends", 60, r"Geofence uploaded", None),
    "goto": ("runs", 40, r"Staying connected", None),
    "highres_imu": ("runs", 20, r"HIGHRES_IMU \(105\)", None),
    # A short log comes in one burst: MAVSDK then reports no progress before its success.
    "logfile_download": ("ends", 60, r"Downloading: log 0 from", None),
    "manual_control": ("runs", 40, r"-- Starting manual control", None),
    "mavlink_direct_receive": ("runs", 20, r"ATTITUDE from 1/1", None),
    "mavlink_direct_send": ("ends", 30, r"Sending airspeed 19", None),
    "mission": ("ends", 300, r"Mission progress: 3/3", None),
    "mission_import": ("ends", 30, r"Mission uploaded", None),
    "mission_raw": ("ends", 30, r"-- Done", None),
    "offboard_attitude": ("ends", 60, r"-- Stopping offboard", r"failed with error code"),
    "offboard_position_ned": ("ends", 90, r"-- Stopping offboard", r"failed with error code"),
    "offboard_position_velocity_ned": (
        "ends", 90, r"-- Stopping offboard", r"failed with error code"),
    "offboard_velocity_body": ("ends", 90, r"-- Stopping offboard", r"failed with error code"),
    "offboard_velocity_ned": ("ends", 90, r"-- Stopping offboard", r"failed with error code"),
    "send_status_message": ("ends", 30, r"", None),
    "takeoff_and_land": ("ends", 60, r"-- Landing", None),
    "telemetry": ("runs", 20, r"(?s)(?=.*GPS info: GpsInfo)(?=.*Battery: )(?=.*In air: )"
                  r"(?=.*latitude_deg)", None),
    "telemetry_flight_mode": ("runs", 15, r"FlightMode: ", None),
    "telemetry_is_armed_is_in_air": ("runs", 15, r"(?s)Is_armed: .*Is_in_air: |Is_in_air: .*"
                                     r"Is_armed: ", None),
    "telemetry_status_text": ("runs", 15, r"", None),
    "telemetry_takeoff_and_land": ("ends", 90, r"-- Landing", None),
    "tune": ("ends", 30, r"Tune played", None),
}

# Examples whose flight only the simulator's ground truth shows: the least horizontal path (m)
# the vehicle must fly (manual_control's random sticks fly it about; a vehicle that ignores
# them just hovers where it took off).
TRUTH_PATH_M = {"manual_control": 5.0}

# Examples that need a vehicle that has flown: this example runs first, against the same
# simulator (a log download needs a log, and PX4 writes one per arming).
FLOWN_BEFORE = {"logfile_download": "takeoff_and_land"}

# Files an example writes into its working directory: pattern, and how each must begin.
WRITES = {"logfile_download": ("*.ulog", b"ULog\x01\x12\x35")}

# What the simulator's log must (and must not) show for an example whose own output cannot tell
# (the STATUSTEXTs PX4 sends): the mode the example asks for, and no failsafe meanwhile.
SITL_LOG = {
    "do_orbit": (r"Flight mode: Orbit", r"Failsafe"),
    "follow_me_example": (r"Flight mode: Follow Target", r"Failsafe"),
    "manual_control": (r"Flight mode: Position", r"Failsafe"),
    "mission": (r"Flight mode: Mission", r"Failsafe"),
    "offboard_attitude": (r"Flight mode: Offboard", r"Failsafe"),
}

NOT_APPLICABLE = {
    "calibration": "needs the vehicle turned by hand through six orientations",
    "camera": "camera hardware",
    "camera_params": "camera hardware",
    "ftp_download_file": "a serial port (/dev/ttyACM0) and a separately started mavsdk_server",
    "ftp_list_dir": "a serial port (/dev/ttyACM0) and a separately started mavsdk_server",
    "gimbal": "gimbal hardware",
    "gripper": "gripper hardware",
    "px4_ev_automation": "external-vision (mocap/VIO) hardware",
    "px4_ev_automation_keyboard": "external-vision hardware and a keyboard",
    "rtcm": "RTK corrections for an RTK GPS",
    "rtk_base_ublox": "an RTK base station on a serial port",
    "shell": "an interactive NuttX shell on stdin, not a script that runs to an end",
    "show_debug_output": "connects to no vehicle (an invalid address, to show MAVSDK's logging)",
    "transponder": "an ADS-B transponder",
    "upload_params": "a tool taking a connection and a parameter file as arguments",
    "winch": "winch hardware",
}

__doc__ += "".join(f"- {k}: {v}\n" for k, v in NOT_APPLICABLE.items())


def start_sitl(binary, log, truth):
    sitl = subprocess.Popen(
        [binary, "--autopilot", "px4", "--no-uwb", "--truth-out", str(truth)],
        stdout=subprocess.PIPE, stderr=log, text=True, start_new_session=True)
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        line = sitl.stdout.readline()
        if line.strip() == "READY":
            return sitl
        if not line and sitl.poll() is not None:
            break
    stop(sitl)
    raise SystemExit(f"{binary} did not print READY")


def stop(proc):
    """Stops `proc` and everything it started (an example's mavsdk_server outlives it)."""
    try:
        os.killpg(proc.pid, signal.SIGTERM)
    except ProcessLookupError:
        pass
    try:
        proc.wait(5)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass


def horizontal_path_m(truth):
    """Length of the horizontal path in the simulator's truth file (`t_s,vehicle,n_m,e_m,d_m`)."""
    points = []
    for line in Path(truth).read_text().splitlines()[1:]:
        fields = line.split(",")
        if len(fields) == 5:
            points.append((float(fields[2]), float(fields[3])))
    return sum(math.dist(a, b) for a, b in zip(points, points[1:]))


def start_example(name, examples, cwd, out):
    return subprocess.Popen(
        [sys.executable, "-u", str(Path(examples) / f"{name}.py")],
        cwd=cwd, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
        start_new_session=True)


def run_one(name, examples, binary, workdir):
    kind, limit_s, want, refuse = APPLICABLE[name]
    cwd = Path(workdir) / name
    cwd.mkdir()
    for f in Path(examples).iterdir():
        (cwd / f.name).symlink_to(f.resolve())
    with open(cwd / "sitl.log", "w") as log:
        sitl = start_sitl(binary, log, cwd / "truth.csv")
        if name in FLOWN_BEFORE:
            with open(cwd / "before.txt", "w") as out:
                before = start_example(FLOWN_BEFORE[name], examples, cwd, out)
                try:
                    before.wait(APPLICABLE[FLOWN_BEFORE[name]][1])
                finally:
                    stop(before)
        started = time.monotonic()
        with open(cwd / "output.txt", "w") as out:
            script = start_example(name, examples, cwd, out)
            try:
                code = script.wait(limit_s)
            except subprocess.TimeoutExpired:
                code = None
            elapsed = time.monotonic() - started
            # The simulator first: what it logs after the limit is not the example's doing.
            stop(sitl)
            stop(script)
    text = (cwd / "output.txt").read_text(errors="replace")
    problems = []
    if kind == "ends" and code is None:
        problems.append(f"still running after {limit_s} s")
    elif kind == "ends" and code != 0:
        problems.append(f"exit code {code}")
    elif kind == "runs" and code is not None:
        problems.append(f"ended (exit code {code}) before {limit_s} s")
    if "Traceback" in text:
        problems.append("traceback: " + text.strip().splitlines()[-1][:100])
    if want and not re.search(want, text):
        problems.append(f"no output matching {want!r}")
    if refuse and re.search(refuse, text):
        problems.append(f"printed {refuse!r}")
    if name in WRITES:
        pattern, magic = WRITES[name]
        files = list(cwd.glob(pattern))
        if not files or any(f.read_bytes()[: len(magic)] != magic for f in files):
            problems.append(f"wrote no {pattern} beginning {magic!r}")
    if name in TRUTH_PATH_M:
        path = horizontal_path_m(cwd / "truth.csv")
        if path < TRUTH_PATH_M[name]:
            problems.append(f"flew {path:.1f} m horizontally, less than {TRUTH_PATH_M[name]} m")
    if name in SITL_LOG:
        log = (cwd / "sitl.log").read_text(errors="replace")
        needed, forbidden = SITL_LOG[name]
        if not re.search(needed, log):
            problems.append(f"simulator never logged {needed!r}")
        if re.search(forbidden, log):
            problems.append("simulator: " + re.search(forbidden + ".*", log).group(0)[:80])
    return problems, elapsed, text


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("examples", help="MAVSDK-Python's examples directory")
    parser.add_argument("--sitl", default=None, help="rangedock-sitl binary")
    parser.add_argument("--only", nargs="*", help="run only these examples")
    parser.add_argument("--keep", action="store_true", help="keep the working directories")
    args = parser.parse_args()
    here = Path(__file__).resolve().parent
    binary = args.sitl or str(here.parents[1] / "target" / "debug" / "rangedock-sitl")
    examples = Path(args.examples)
    present = sorted(p.stem for p in examples.glob("*.py"))
    unknown = [n for n in present if n not in APPLICABLE and n not in NOT_APPLICABLE]
    names = args.only or [n for n in present if n in APPLICABLE]
    workdir = tempfile.mkdtemp(prefix="mavsdk-examples-")
    rows = []
    for name in names:
        problems, elapsed, text = run_one(name, examples, binary, workdir)
        verdict = "pass" if not problems else "FAIL"
        rows.append((name, verdict, elapsed, "; ".join(problems)))
        print(f"{name:32} {verdict:4} {elapsed:6.1f} s  {'; '.join(problems)}", flush=True)
    passed = sum(1 for r in rows if r[1] == "pass")
    print()
    print("| example | result | wall s | why not |")
    print("|---|---|---|---|")
    for name, verdict, elapsed, why in rows:
        print(f"| {name} | {verdict} | {elapsed:.0f} | {why} |")
    print(f"\n{passed} of {len(rows)} applicable examples pass")
    for n in sorted(set(present) & set(NOT_APPLICABLE)):
        print(f"not applicable: {n}: {NOT_APPLICABLE[n]}")
    for n in unknown:
        print(f"not classified (new example?): {n}")
    if args.keep:
        print(f"outputs in {workdir}")
    else:
        shutil.rmtree(workdir, ignore_errors=True)
    return 0 if passed == len(rows) and not unknown else 1


if __name__ == "__main__":
    sys.exit(main())
