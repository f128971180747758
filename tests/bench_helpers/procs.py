"""Real peers for the bench tests: subprocesses with time-stamped output, always reaped.

Every process runs in its own session, so ``ProcGroup.close`` can kill it and its
children by process group; every wait has a timeout. Only loopback addresses are used.
"""

from __future__ import annotations

import json
import math
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
RELAY = Path(__file__).with_name("serial_relay.py")


def env() -> dict[str, str]:
    e = dict(os.environ)
    e["PYTHONUNBUFFERED"] = "1"
    e["PYTHONPATH"] = str(REPO) + os.pathsep + e.get("PYTHONPATH", "")
    return e


def bench_cmd(*args: str) -> list[str]:
    return [sys.executable, "-m", "adaptive_spring", "bench", *args]


class Proc:
    """A subprocess whose stdout/stderr lines are collected with arrival times."""

    def __init__(self, cmd: list[str], *, name: str = "", stdin: bool = False,
                 cwd: Path | None = None) -> None:
        self.name = name or Path(cmd[2] if len(cmd) > 2 else cmd[0]).name
        self.cmd = cmd
        self.p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                  stdin=subprocess.PIPE if stdin else subprocess.DEVNULL,
                                  text=True, env=env(), cwd=cwd or REPO,
                                  start_new_session=True)
        self.out: list[tuple[float, str]] = []
        self.err: list[tuple[float, str]] = []
        self._cv = threading.Condition()
        self._threads = [threading.Thread(target=self._read, args=(s, lst), daemon=True)
                         for s, lst in ((self.p.stdout, self.out), (self.p.stderr, self.err))]
        for t in self._threads:
            t.start()

    def _read(self, stream, lst) -> None:
        for line in stream:
            with self._cv:
                lst.append((time.monotonic(), line.rstrip("\n")))
                self._cv.notify_all()
        with self._cv:
            self._cv.notify_all()

    def send(self, line: str) -> None:
        """Write one line to the process's stdin (``stdin=True``)."""
        assert self.p.stdin is not None
        self.p.stdin.write(line + "\n")
        self.p.stdin.flush()

    @property
    def pid(self) -> int:
        return self.p.pid

    def wait_line(self, pattern: str, *, timeout: float, stream: str = "err",
                  after: float = 0.0) -> tuple[float, re.Match]:
        """First line (arrived after ``after``) matching ``pattern``: (time, match)."""
        rx = re.compile(pattern)
        lst = self.err if stream == "err" else self.out
        end = time.monotonic() + timeout
        with self._cv:
            while True:
                for t, line in lst:
                    if t >= after and (m := rx.search(line)):
                        return t, m
                left = end - time.monotonic()
                if left <= 0 or (self.p.poll() is not None and not any(
                        th.is_alive() for th in self._threads)):
                    raise AssertionError(
                        f"{self.name}: no line matching {pattern!r} within {timeout} s\n"
                        f"{self.text()}")
                self._cv.wait(min(left, 0.1))

    def wait(self, timeout: float) -> int:
        try:
            rc = self.p.wait(timeout)
        except subprocess.TimeoutExpired:
            self.kill()
            raise AssertionError(f"{self.name} did not finish within {timeout} s\n"
                                 f"{self.text()}") from None
        for t in self._threads:
            t.join(2.0)
        return rc

    def signal(self, sig: int) -> None:
        if self.p.poll() is None:
            os.killpg(self.p.pid, sig)

    def kill(self) -> None:
        if self.p.poll() is None:
            try:
                os.killpg(self.p.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            self.p.wait(5)

    def stdout(self) -> str:
        return "\n".join(line for _, line in self.out)

    def stderr(self) -> str:
        return "\n".join(line for _, line in self.err)

    def text(self) -> str:
        return (f"--- {self.cmd}\n--- stdout:\n{self.stdout()}\n--- stderr:\n"
                f"{self.stderr()}")

    def cpu_seconds(self) -> float:
        """utime + stime of the process, s (from /proc)."""
        fields = Path(f"/proc/{self.p.pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class ProcGroup:
    """Starts peers and guarantees they are gone at the end."""

    def __init__(self) -> None:
        self.procs: list[Proc] = []

    def start(self, cmd: list[str], *, name: str = "", stdin: bool = False,
              cwd: Path | None = None) -> Proc:
        p = Proc(cmd, name=name, stdin=stdin, cwd=cwd)
        self.procs.append(p)
        return p

    def sim(self, listen: str, *extra: str, seconds: float = 60.0) -> tuple[Proc, str]:
        """Start ``bench sim``; returns it and the URL it listens on."""
        p = self.start(bench_cmd("sim", "--listen", listen, "--seconds", str(seconds), *extra),
                       name=f"sim {listen}")
        _, m = p.wait_line(r"listening on (\S+)", timeout=30)
        return p, m.group(1)

    def relay(self, *extra: str, seconds: float = 60.0) -> tuple[Proc, dict]:
        p = self.start([sys.executable, str(RELAY), "--seconds", str(seconds), *extra],
                       name="relay")
        _, m = p.wait_line(r"^\{.*\"stand\".*\}$", timeout=10, stream="out")
        return p, json.loads(m.group(0))

    def run(self, cmd: list[str], *, timeout: float, name: str = "") -> Proc:
        p = self.start(cmd, name=name)
        p.wait(timeout)
        return p

    def close(self) -> None:
        for p in self.procs:
            p.signal(signal.SIGTERM)
        end = time.monotonic() + 5
        for p in self.procs:
            try:
                p.p.wait(max(0.1, end - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
            p.kill()

    def __enter__(self) -> ProcGroup:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def to_host(url: str) -> str:
    """The host's connection string for a sim listening on ``url``."""
    scheme, _, rest = url.partition(":")
    if scheme == "tcpin":
        return f"tcp:{rest}"
    if scheme in ("udpin", "udp"):
        return f"udpout:{rest}"
    return url


def summary_json(p: Proc) -> dict:
    """The JSON summary a ``bench log --json`` printed."""
    return json.loads(p.stdout())


def read_csv(path: Path) -> dict[str, list[float]]:
    lines = Path(path).read_text().splitlines()
    cols = lines[0].split(",")
    data: dict[str, list[float]] = {c: [] for c in cols}
    for line in lines[1:]:
        for c, v in zip(cols, line.split(","), strict=True):
            data[c].append(float(v))
    return data


def csv_rows(path: Path) -> int:
    """Data rows on disk now (a CSV being written; a torn last line not counted)."""
    try:
        text = Path(path).read_text()
    except FileNotFoundError:
        return 0
    return max(0, text.count("\n") - 1)


def wait_until(cond, *, timeout: float, what: str, every: float = 0.05) -> None:
    """Poll ``cond()`` until true; AssertionError naming ``what`` after ``timeout`` s."""
    end = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > end:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(every)


def wait_rows(path: Path, n: int, *, timeout: float = 60.0) -> None:
    """Wait until the CSV at ``path`` has at least ``n`` data rows."""
    wait_until(lambda: csv_rows(path) >= n, timeout=timeout, what=f"{n} rows in {path}")


def last_t(path: Path) -> float:
    """Time (first column) of the last complete row of a CSV log; -inf before any."""
    try:
        lines = path.read_text().splitlines()
    except FileNotFoundError:
        return -math.inf
    for line in reversed(lines[1:]):
        try:
            return float(line.split(",", 1)[0])
        except ValueError:
            continue
    return -math.inf
