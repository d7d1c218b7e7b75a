"""Reads the SITL's UWB tag pty with plain serial I/O and decodes NLink NodeFrame2 with an
independent few-line decoder (struct), checking ranges against the true distance.

usage: uwb_nodeframe2.py --device PATH --truth-m RANGE --noise-m STD [--seconds S]
       [--expect-silence]
"""
import struct
import sys
import time

import serial


def arg(name, default=None):
    flag = f"--{name}"
    if flag in sys.argv:
        return sys.argv[sys.argv.index(flag) + 1]
    if default is None:
        raise SystemExit(f"missing {flag}")
    return default


def frames(buf):
    """Yields (frame bytes, rest) for every valid NodeFrame2 in buf, resyncing on garbage."""
    out = []
    i = 0
    while True:
        j = buf.find(b"\x55\x04", i)
        if j < 0 or len(buf) - j < 4:
            return out, buf[j:] if j >= 0 else b""
        (length,) = struct.unpack_from("<H", buf, j + 2)
        if length < 120 or (length - 120) % 13:
            i = j + 1
            continue
        if len(buf) - j < length:
            return out, buf[j:]
        frame = buf[j:j + length]
        if sum(frame[:-1]) & 0xFF == frame[-1] and frame[118] == (length - 120) // 13:
            out.append(frame)
            i = j + length
        else:
            i = j + 1


def i24(b):
    return int.from_bytes(b, "little", signed=True)


def decode(frame):
    role, ident, system_ms = struct.unpack_from("<BBI", frame, 4)
    n = frame[118]
    nodes = []
    for k in range(n):
        o = 119 + 13 * k
        nodes.append({
            "role": frame[o], "id": frame[o + 1],
            "distance_m": i24(frame[o + 2:o + 5]) / 1000.0,
            "fp_dbm": -frame[o + 5] / 2.0, "rx_dbm": -frame[o + 6] / 2.0,
            "time_ms": struct.unpack_from("<I", frame, o + 7)[0],
        })
    return {"role": role, "id": ident, "system_ms": system_ms, "nodes": nodes}


def main():
    device = arg("device")
    seconds = float(arg("seconds", "2"))
    port = serial.Serial(device, 921600, timeout=0.1)
    buf = b""
    decoded = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        buf += port.read(4096)
        got, buf = frames(buf)
        decoded.extend(decode(f) for f in got)
    if "--expect-silence" in sys.argv:
        if decoded:
            print(f"FAIL: {len(decoded)} frames during a dropout window", file=sys.stderr)
            sys.exit(1)
        print("PASS")
        return
    truth = float(arg("truth-m"))
    noise = float(arg("noise-m"))
    ranges = [n["distance_m"] for f in decoded for n in f["nodes"] if (n["role"], n["id"]) == (1, 0)]
    rate = len(decoded) / seconds
    problems = []
    if not 15 <= rate <= 35:
        problems.append(f"frame rate {rate:.1f} Hz")
    if any(f["role"] != 2 or f["id"] != 1 for f in decoded):
        problems.append("reporting node is not tag id 1")
    if len(ranges) < 10:
        problems.append(f"only {len(ranges)} anchor ranges")
    else:
        mean = sum(ranges) / len(ranges)
        worst = max(abs(r - truth) for r in ranges)
        if abs(mean - truth) > 3 * noise / len(ranges) ** 0.5 + 0.002:
            problems.append(f"mean {mean:.4f} vs truth {truth:.4f}")
        if worst > 5 * noise + 0.002:
            problems.append(f"worst error {worst:.3f}")
        print(f"{len(decoded)} frames, {len(ranges)} ranges, mean {mean:.4f} m, truth {truth:.4f} m")
    if problems:
        print("FAIL: " + "; ".join(problems), file=sys.stderr)
        sys.exit(1)
    print("PASS")


if __name__ == "__main__":
    main()
