"""Telemetry frame loss under injected garbage: pymavlink's parser vs ResyncParser.

Offline and deterministic: a 100 Hz stream of real telemetry frames (plus a 1 Hz
heartbeat) as the simulated stand sends them, with a burst of 1..24 random bytes
between frames 10 times a second, fed to each parser in 16-byte slices (as the
serial relay delivers them). Three noise kinds: plain random bytes, bursts that
always contain one 0xFD start byte (the worst case), and bursts that contain a
whole plausible header (0xFD, a length byte, incompat 0) followed by random bytes.

    python benchmarks/bench_garbage.py [--seconds 60] [--json]

The live test (tests/test_bench_faults.py) measures the same over the
115200-baud pty relay with separate processes.
"""

from __future__ import annotations

import argparse
import json
import random
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from adaptive_spring.bench import protocol as P  # noqa: E402
from adaptive_spring.bench.framing import ResyncParser, StockParser  # noqa: E402
from adaptive_spring.bench.protocol import mavlink  # noqa: E402


def stream(*, seconds: float, kind: str, seed: int = 1) -> tuple[bytes, int]:
    """Bytes on the wire and the number of telemetry frames in them."""
    rng = random.Random(seed)
    mav = mavlink.MAVLink(None, srcSystem=P.STAND_SYSID, srcComponent=P.STAND_COMPID)
    out = bytearray()
    n = round(seconds * 100)
    for i in range(n):
        if i % 100 == 0:
            out += P.heartbeat_message(role="stand").pack(mav)
            mav.seq = (mav.seq + 1) % 256
        vals = [rng.uniform(-3, 3) for _ in P.TEL_FIELDS]
        out += P.telemetry_message(time_usec=i * 10_000, values=vals).pack(mav)
        mav.seq = (mav.seq + 1) % 256
        if kind != "none" and i % 10 == 5:
            burst = bytearray(rng.randbytes(rng.randint(1, 24)))
            if kind == "marker":
                burst[rng.randrange(len(burst))] = 0xFD
            elif kind == "header":
                burst[0:3] = bytes([0xFD, rng.randint(0, 255), 0])
            out += burst
    return bytes(out), n


def count(parser, data: bytes) -> int:
    got = 0
    for i in range(0, len(data), 16):
        for m in parser.feed(data[i:i + 16]):
            got += m.get_type() == "DEBUG_FLOAT_ARRAY"
    return got


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    rows = []
    for kind in ("none", "random", "marker", "header"):
        data, n = stream(seconds=a.seconds, kind=kind)
        stock, mine = count(StockParser(), data), count(ResyncParser(), data)
        rows.append({"noise": kind, "frames": n, "stock": stock, "resync": mine,
                     "stock_pct": 100 * stock / n, "resync_pct": 100 * mine / n})
    if a.json:
        print(json.dumps(rows, indent=2))
        return
    print(f"{'noise':<8} {'frames':>7} {'stock':>14} {'resync':>14}")
    for r in rows:
        print(f"{r['noise']:<8} {r['frames']:>7} {r['stock']:>7} {r['stock_pct']:5.1f} % "
              f"{r['resync']:>7} {r['resync_pct']:5.1f} %")


if __name__ == "__main__":
    main()
