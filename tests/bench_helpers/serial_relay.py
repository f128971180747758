"""A serial line between two pseudo-terminals, paced to a baud rate, with optional noise.

A bare pty pair has no baud limit, so this relay owns two pty pairs (one slave for
the stand, one for the host), keeps both slaves open in raw mode and copies bytes
between the masters at ``baud/10`` bytes/s per direction (8N1: 10 bit times per
byte), in slices of at most 16 bytes with at most 2 ms of credit, like a UART. A
chunk that would grow a direction's backlog beyond 4096 bytes is dropped whole, as
a full transmit buffer refuses a write.

Noise: ``--garbage-hz F`` injects a burst of 1..``--garbage-max`` random bytes F
times a second into the stand-to-host direction, when that direction is idle
(between frames; a burst inside a frame would destroy it whatever the parser does).
``--garbage-marker`` puts one MAVLink 2 start byte (0xFD) at a random place in each
burst, the worst case for a parser. The bursts take line time like real bytes.

Prints one JSON line ``{"stand": PATH, "host": PATH}`` on stdout when ready, runs
for ``--seconds`` (bounded) or until SIGTERM/SIGINT, then prints a JSON line of
counters on stdout.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import select
import signal
import sys
import time
import tty

SLICE = 16
CREDIT_S = 0.002
BACKLOG = 4096


class Direction:
    def __init__(self, src: int, dst: int, rate: float) -> None:
        self.src, self.dst, self.rate = src, dst, rate
        self.q = bytearray()
        self.next_t = 0.0
        self.bytes = self.dropped = 0

    def pump(self, now: float) -> None:
        while self.q and now >= self.next_t:
            n = min(len(self.q), SLICE)
            try:
                w = os.write(self.dst, self.q[:n])
            except BlockingIOError:
                w = 0
            except OSError:
                w = 0
            if w == 0:  # nobody reads the far end: the line carries the bytes away
                w = n
                self.dropped += n
            del self.q[:w]
            self.bytes += w
            self.next_t = max(self.next_t, now - CREDIT_S) + w / self.rate

    def take(self) -> None:
        try:
            data = os.read(self.src, 65536)
        except (BlockingIOError, OSError):
            return
        if len(self.q) + len(data) > BACKLOG:  # TX buffer full: the write is refused
            self.dropped += len(data)
            return
        self.q += data

    @property
    def idle(self) -> bool:
        return not self.q


def make_pty() -> tuple[int, int, str]:
    master, slave = os.openpty()
    tty.setraw(slave)  # no echo, no line discipline: bytes pass unchanged
    os.set_blocking(master, False)
    return master, slave, os.ttyname(slave)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baud", type=int, default=115200)
    ap.add_argument("--seconds", type=float, default=120.0)
    ap.add_argument("--garbage-hz", type=float, default=0.0)
    ap.add_argument("--garbage-max", type=int, default=24)
    ap.add_argument("--garbage-marker", action="store_true")
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()

    stop = False

    def on_signal(signum, frame):
        nonlocal stop
        stop = True

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)

    ma, sa, pa = make_pty()  # stand side
    mb, sb, pb = make_pty()  # host side
    rate = a.baud / 10.0
    to_host = Direction(ma, mb, rate)
    to_stand = Direction(mb, ma, rate)
    rng = random.Random(a.seed)
    bursts = burst_bytes = 0
    pending: bytes | None = None
    next_g = time.monotonic() + (1.0 / a.garbage_hz if a.garbage_hz > 0 else 1e18)
    print(json.dumps({"stand": pa, "host": pb}), flush=True)
    end = time.monotonic() + a.seconds
    while not stop and time.monotonic() < end:
        r, _, _ = select.select([ma, mb], [], [], 0.001)
        if ma in r:
            to_host.take()
        if mb in r:
            to_stand.take()
        now = time.monotonic()
        if now >= next_g and pending is None:
            n = rng.randint(1, a.garbage_max)
            burst = bytearray(rng.randbytes(n))
            if a.garbage_marker:
                burst[rng.randrange(n)] = 0xFD
            pending = bytes(burst)
            next_g += 1.0 / a.garbage_hz
        if pending is not None and to_host.idle and now >= to_host.next_t:
            to_host.q += pending
            bursts += 1
            burst_bytes += len(pending)
            pending = None
        to_host.pump(now)
        to_stand.pump(now)
    print(json.dumps({"to_host_bytes": to_host.bytes, "to_stand_bytes": to_stand.bytes,
                      "dropped": to_host.dropped + to_stand.dropped, "bursts": bursts,
                      "burst_bytes": burst_bytes}), flush=True)
    for fd in (ma, sa, mb, sb):
        os.close(fd)
    sys.exit(0)


if __name__ == "__main__":
    main()
