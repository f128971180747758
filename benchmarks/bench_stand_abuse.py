"""The simulated stand under a connection flood and a garbage flood, then a
well-behaved client: does it still get full-rate telemetry?

Starts ``aspring bench sim --listen tcpin:127.0.0.1:0``, then

1. opens ``--at-once`` TCP connections together (above select()'s 1024, which
   crashed the old stand) and drops them, then makes the rest of ``--connections``
   attempts one after another;
2. sends ``--garbage-mb`` MB of random bytes (with extra 0xFD start bytes) over one
   connection;
3. runs ``aspring bench log --seconds 5`` and reports its rate, gaps and losses.

    python benchmarks/bench_stand_abuse.py [--connections 2000] [--garbage-mb 100] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import resource
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def bench(*args: str) -> list[str]:
    return [sys.executable, "-m", "adaptive_spring", "bench", *args]


def _text(f) -> str:
    f.seek(0)
    return f.read()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--connections", type=int, default=2000)
    ap.add_argument("--at-once", type=int, default=1100)
    ap.add_argument("--garbage-mb", type=int, default=100)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()

    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    want = a.at_once + 256 if hard == resource.RLIM_INFINITY else min(hard, a.at_once + 256)
    resource.setrlimit(resource.RLIMIT_NOFILE, (max(soft, want), hard))
    at_once = min(a.at_once, resource.getrlimit(resource.RLIMIT_NOFILE)[0] - 256)

    env = {**os.environ, "PYTHONPATH": str(REPO), "PYTHONUNBUFFERED": "1"}
    err = tempfile.TemporaryFile("w+")  # the stand's stderr, read at the end
    sim = subprocess.Popen(bench("sim", "--listen", "tcpin:127.0.0.1:0", "--seconds", "600"),
                           stderr=err, text=True, env=env)
    try:
        end = time.monotonic() + 60
        while not (m := re.search(r"listening on tcpin:(\S+):(\d+)", _text(err))):
            if time.monotonic() > end or sim.poll() is not None:
                raise SystemExit(f"the stand did not start:\n{_text(err)}")
            time.sleep(0.1)
        host, port = m.groups()
        addr = (host, int(port))
        res: dict = {"at_once": at_once}

        t = time.perf_counter()
        socks = []
        for _ in range(at_once):
            s = socket.socket()
            s.setblocking(False)
            s.connect_ex(addr)
            socks.append(s)
        for s in socks:
            s.close()
        refused = 0
        for _ in range(a.connections - at_once):
            s = socket.socket()
            s.settimeout(10)
            try:
                s.connect(addr)
            except OSError:
                refused += 1
            s.close()
        res["connect_s"] = time.perf_counter() - t
        res["connect_errors"] = refused

        chunk = bytearray(os.urandom(1 << 16))
        chunk[::97] = bytes([0xFD]) * len(chunk[::97])
        t = time.perf_counter()
        with socket.create_connection(addr, timeout=60) as s:
            for _ in range((a.garbage_mb << 20) // len(chunk)):
                s.sendall(chunk)
        res["garbage_s"] = time.perf_counter() - t
        res["garbage_mb_per_s"] = a.garbage_mb / res["garbage_s"]
        res["stand_alive"] = sim.poll() is None

        with tempfile.TemporaryDirectory() as tmp:
            r = subprocess.run(bench("log", "--connect", f"tcp:{host}:{port}", "--seconds", "5",
                                     "--out", f"{tmp}/after.csv", "--json"),
                               capture_output=True, text=True, env=env, timeout=120)
        s = json.loads(r.stdout) if r.returncode == 0 else {}
        res.update({"log_rc": r.returncode, "rows": s.get("rows"), "rate_hz": s.get("rate_hz"),
                    "time_gaps": s.get("time_gaps"), "seq_lost": s.get("seq_lost")})
    finally:
        sim.terminate()
        sim.wait(30)
    res["stand_log_tail"] = _text(err).strip().splitlines()[-1:]
    if a.json:
        print(json.dumps(res, indent=2))
    else:
        print(f"{a.connections} connection attempts ({at_once} at once): "
              f"{res['connect_s']:.2f} s; {a.garbage_mb} MB garbage: {res['garbage_s']:.2f} s "
              f"({res['garbage_mb_per_s']:.0f} MB/s); stand alive: {res['stand_alive']}; "
              f"then bench log 5 s: {res['rows']} rows, {res['rate_hz']:.1f} Hz, "
              f"{res['time_gaps']} gaps, {res['seq_lost']} lost\n{res['stand_log_tail']}")


if __name__ == "__main__":
    main()
