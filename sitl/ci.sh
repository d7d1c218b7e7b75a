#!/usr/bin/env bash
# Installs the independent MAVLink/UWB peers the rangedock-sitl tests run against, in a venv.
#
# Usage (from .ci/run, before `cargo test --workspace`):
#     source sitl/ci.sh        # exports RANGEDOCK_PYTHON for the tests
# or  bash sitl/ci.sh && export RANGEDOCK_PYTHON="$PWD/target/ci-venv/bin/python"
#
# Env: RANGEDOCK_VENV overrides the venv location (default: <repo>/target/ci-venv).
# Exit status is non-zero if a peer cannot be installed or does not run.
set -euo pipefail

_sitl_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
_venv="${RANGEDOCK_VENV:-$_sitl_root/target/ci-venv}"

if [ ! -x "$_venv/bin/python" ]; then
    python3 -m venv "$_venv"
fi
"$_venv/bin/python" -m pip install --quiet --disable-pip-version-check --upgrade pip >/dev/null
# mavsdk<4 is the gRPC package that bundles mavsdk_server; pyserial for the UWB pty test;
# MAVProxy as the ground station that downloads parameters and missions.
"$_venv/bin/python" -m pip install --quiet --disable-pip-version-check \
    "pymavlink>=2.4.40" "mavsdk<4" "pyserial>=3.5" "MAVProxy>=1.8.70"

# Check that the peers actually run here (mavsdk_server is a bundled native binary).
"$_venv/bin/python" - <<'PY'
import os, subprocess, sys
import pymavlink, serial, mavsdk, MAVProxy
server = os.path.join(os.path.dirname(mavsdk.__file__), "bin", "mavsdk_server")
out = subprocess.run([server, "--help"], capture_output=True, text=True, timeout=30)
if "Usage" not in out.stdout + out.stderr:
    sys.exit(f"mavsdk_server does not run: {out.returncode} {out.stderr[:200]}")
from importlib.metadata import version
print(f"sitl peers: pymavlink {version('pymavlink')}, mavsdk {version('mavsdk')}, "
      f"pyserial {version('pyserial')}, MAVProxy {version('MAVProxy')}")
PY

export RANGEDOCK_PYTHON="$_venv/bin/python"
echo "RANGEDOCK_PYTHON=$RANGEDOCK_PYTHON"
