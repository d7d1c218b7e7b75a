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
import sys
import tempfile
import time

# MAVProxy's console driver is shared with the SITL's own MAVProxy test.
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "sitl",
                                "tests", "peers"))
from common import Failure  # noqa: E402
from mavproxy_gcs import Console  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--master", required=True)
    parser.add_argument("--set", required=True)
    args = parser.parse_args()
    name, value = args.set.split("=")
    with tempfile.TemporaryDirectory() as state_dir:
        gcs = Console(args.master, state_dir, ["--target-component=191", "--source-system=255"])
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
        except Failure as e:
            print(f"FAIL {e}", flush=True)
            return 1
        finally:
            gcs.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
