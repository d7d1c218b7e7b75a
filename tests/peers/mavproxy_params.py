"""MAVProxy, unchanged, as the ground station that fetches and sets rangedock's parameters:
started with `--target-component 191` it downloads rangedock's parameter list on connecting;
then its component selector (`vehicle 1:191`) points its parameter commands at rangedock, and
`param set NAME VALUE` and `param show NAME` change one and read it back.

usage: mavproxy_params.py --master URL --set NAME=VALUE

Prints `PARAMS <count>` (parameters received), `NAMES <name> ...` (as MAVProxy saved them) and
`SHOW <name> <value>`; exits non-zero when MAVProxy does not get there in time. MAVProxy runs
with its state in a temporary directory; its console output is echoed with a `mavproxy: `
prefix.
"""
import argparse
import os
import queue
import re
import subprocess
import sys
import tempfile
import threading
import time


class Console:
    """MAVProxy's console: lines in, commands out."""

    def __init__(self, master, state_dir):
        exe = os.path.join(os.path.dirname(sys.executable), "mavproxy.py")
        self.proc = subprocess.Popen(
            [sys.executable, exe, f"--master={master}", "--target-component=191",
             f"--state-basedir={state_dir}", "--source-system=255"],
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
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError(f"MAVProxy printed nothing matching {pattern!r} in {timeout} s")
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


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--master", required=True)
    parser.add_argument("--set", required=True)
    args = parser.parse_args()
    name, value = args.set.split("=")
    with tempfile.TemporaryDirectory() as state_dir:
        gcs = Console(args.master, state_dir)
        try:
            n = int(gcs.expect(r"Received (\d+) parameters", 60).group(1))
            print(f"PARAMS {n}", flush=True)
            saved = gcs.expect(r"Saved \d+ parameters to (\S+)", 10).group(1)
            with open(os.path.join(state_dir, saved) if not os.path.isabs(saved) else saved) as f:
                names = [line.split()[0] for line in f if line.strip() and not line.startswith("#")]
            print(f"NAMES {' '.join(names)}", flush=True)
            gcs.send("vehicle 1:191")
            gcs.expect(r"Set vehicle 1:191", 10)
            gcs.send(f"param set {name} {value}")
            time.sleep(1.0)
            gcs.send(f"param show {name}")
            shown = gcs.expect(rf"(?:^|\s){name}\s+(\S+)$", 15).group(1)
            print(f"SHOW {name} {shown}", flush=True)
        except TimeoutError as e:
            print(f"FAIL {e}", flush=True)
            return 1
        finally:
            gcs.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
