"""MAVProxy, the ground station, against either personality, driven through its console:
on connecting it downloads the full parameter list; then `wp list`, `fence list` and
`rally list` download the (empty) mission, fence and rally lists, and `param set` / `param show`
change a parameter and read it back.

usage: mavproxy_gcs.py --master URL --autopilot px4|ardupilot

MAVProxy runs with its state in a temporary directory; its console output is echoed with a
`mavproxy: ` prefix.
"""
import os
import queue
import re
import subprocess
import sys
import tempfile
import threading
import time

from common import Failure, arg, check

EXPECTED = {
    "px4": {
        "names": ["MIS_TAKEOFF_ALT", "COM_OF_LOSS_T", "COM_OBL_RC_ACT", "MPC_XY_VEL_MAX",
                  "NAV_DLL_ACT"],
        # PX4's empty mission has no items; ArduPilot's holds home as item 0.
        "mission_items": 0,
        "set": ("MIS_TAKEOFF_ALT", "3.5"),
    },
    "ardupilot": {
        "names": ["GUID_TIMEOUT", "WPNAV_SPEED", "PILOT_SPEED_UP", "FS_GCS_ENABLE",
                  "SR0_POSITION", "SR0_EXT_STAT", "SR1_EXTRA1"],
        "mission_items": 1,
        "set": ("GUID_TIMEOUT", "2"),
    },
}


class Console:
    """MAVProxy's console: its lines in, commands out (`extra`: more command-line options)."""

    def __init__(self, master, state_dir, extra=()):
        exe = os.path.join(os.path.dirname(sys.executable), "mavproxy.py")
        self.proc = subprocess.Popen(
            [sys.executable, exe, f"--master={master}", f"--state-basedir={state_dir}", *extra],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
            text=True, cwd=state_dir)
        self.lines = queue.Queue()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.proc.stdout:
            line = line.rstrip()
            print(f"mavproxy: {line}", flush=True)
            self.lines.put(line)

    def send(self, command):
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()

    def expect(self, pattern, timeout):
        """The match of the first console line matching `pattern` within `timeout` s."""
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise Failure(f"MAVProxy printed nothing matching {pattern!r} in {timeout} s")
            try:
                line = self.lines.get(timeout=left)
            except queue.Empty:
                continue
            found = re.search(pattern, line)
            if found:
                return found

    def close(self):
        self.proc.kill()
        self.proc.wait()


def main():
    autopilot = arg("autopilot")
    expected = EXPECTED[autopilot]
    with tempfile.TemporaryDirectory() as state_dir:
        gcs = Console(arg("master"), state_dir)
        try:
            # "Received N parameters" is printed once N == the param_count the vehicle reports.
            n = int(gcs.expect(r"Received (\d+) parameters", 60).group(1))
            saved = gcs.expect(r"Saved \d+ parameters to (\S+)", 10).group(1)
            with open(saved) as f:
                names = [line.split()[0] for line in f if line.strip() and not line.startswith("#")]
            print(f"parameters: {n} received, {len(names)} saved", flush=True)
            check(len(names) == n, f"saved {len(names)} of {n} parameters")
            for name in expected["names"]:
                check(name in names, f"{name} not in the parameter list")

            gcs.send("wp list")
            items = int(gcs.expect(r"Requesting (\d+) waypoints", 15).group(1))
            check(items == expected["mission_items"], f"mission of {items} items")
            if items:
                gcs.expect(rf"Saved {items} waypoints", 15)
            gcs.send("fence list")
            check(gcs.expect(r"Requesting (\d+) fence items", 15).group(1) == "0", "fence")
            gcs.send("rally list")
            check(gcs.expect(r"Requesting (\d+) rally items", 15).group(1) == "0", "rally")

            name, value = expected["set"]
            gcs.send(f"param set {name} {value}")
            time.sleep(1.0)
            gcs.send(f"param show {name}")
            shown = gcs.expect(rf"(?:^|\s){name}\s+(\S+)$", 15).group(1)
            check(float(shown) == float(value), f"{name} shows {shown} after setting {value}")
            print(f"mission {items} items, fence 0, rally 0; {name} set to {shown}", flush=True)
        finally:
            gcs.close()


if __name__ == "__main__":
    try:
        main()
    except Failure as e:
        print(f"FAIL: {e}", file=sys.stderr, flush=True)
        sys.exit(1)
    print("PASS", flush=True)
