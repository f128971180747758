"""The Ray executor's overhead: one grid of about N scenarios with the local executor and
with ``--executor ray`` on a local Ray instance, in one run.

    .venv/bin/python benchmarks/ray_overhead.py --n 200 [--duration 10 --warmup 5] [--repeat R]

Each sweep runs in a child process (``aspring sweep --no-plots --logs none --fresh``,
all cores: ``--threads`` for local, ``--workers`` for Ray). Wall time is the child's
from start to exit, so the Ray figure includes starting and shutting down the local
instance; the ``done:`` line of each sweep gives the wall time of the simulating part
alone. CPU time is that of the child's whole process tree (driver, Ray's GCS, raylet
and workers): the user + system time of every process under the child, read from
/proc every 0.1 s (a process's last reading counts; the few short-lived helpers that
end between two readings are missed) and, for those the child reaped, from its
rusage, whichever is larger. With ``--repeat R`` the two run R times, interleaved and
in alternating order (the machine's load drifts), and the medians are compared. The
tables must be equal (max relative difference over all runs printed).
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import re
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from sweep_scale import grid_config  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
TICK = os.sysconf("SC_CLK_TCK")


def _stat(pid: int) -> tuple[int, float] | None:
    """(parent pid, user + system CPU s) of a live process."""
    try:
        f = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    return int(f[1]), (int(f[11]) + int(f[12])) / TICK


def tree_cpu(root: int, stop: threading.Event, seen: dict[int, float]) -> None:
    """Keep the latest CPU s of every process under ``root`` in ``seen`` until ``stop``."""
    while not stop.is_set():
        procs = {}
        for p in Path("/proc").glob("[0-9]*"):
            if (st := _stat(int(p.name))) is not None:
                procs[int(p.name)] = st
        kids: dict[int, list[int]] = {}
        for pid, (ppid, _) in procs.items():
            kids.setdefault(ppid, []).append(pid)
        todo = [root]
        while todo:
            pid = todo.pop()
            if pid in procs:
                seen[pid] = procs[pid][1]
            todo.extend(kids.get(pid, []))
        stop.wait(0.1)


def child(cmd: list[str]) -> tuple[float, float, str]:
    """Run ``cmd``; wall s, CPU s of its process tree, stderr."""
    t = time.perf_counter()
    p = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                         text=True)  # fmt: skip
    stop, seen = threading.Event(), {}
    poll = threading.Thread(target=tree_cpu, args=(p.pid, stop, seen), daemon=True)
    poll.start()
    err = p.stderr.read()
    _, status, ru = os.wait4(p.pid, 0)
    wall = time.perf_counter() - t
    stop.set()
    poll.join()
    if os.waitstatus_to_exitcode(status) not in (0, 3):
        sys.exit(f"{cmd[3:]} failed: {err[-2000:]}")
    reaped = ru.ru_utime + ru.ru_stime  # the child and the descendants it waited for
    return wall, max(reaped, sum(seen.values())), err


def rows(path: Path) -> list[dict]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def max_rel_diff(a: list[dict], b: list[dict]) -> float:
    worst = 0.0
    for ra, rb in zip(a, b, strict=True):
        for c, va in ra.items():
            try:
                fa, fb = float(va), float(rb[c])
            except ValueError:
                if va != rb[c]:
                    return math.inf
                continue
            if math.isnan(fa) and math.isnan(fb):
                continue
            worst = max(worst, abs(fa - fb) / max(1.0, abs(fa)))
    return worst


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=200, help="scenarios (rounded to a grid)")
    ap.add_argument("--duration", type=float, default=10.0, help="logged s per run")
    ap.add_argument("--warmup", type=float, default=5.0, help="warmup_min, s")
    ap.add_argument("--repeat", type=int, default=1, help="interleaved pairs (medians)")
    a = ap.parse_args()
    cores = os.cpu_count() or 1
    res: dict[str, list] = {"local": [], "ray": []}
    with tempfile.TemporaryDirectory(prefix="ray_overhead.") as tmp:
        cfg = Path(tmp) / "scale.yaml"
        cfg.write_text(grid_config(a.n, duration=a.duration, warmup=a.warmup))
        base = [sys.executable, "-m", "adaptive_spring", "sweep", str(cfg), "--no-plots",
                "--logs", "none", "--fresh"]  # fmt: skip
        for rep in range(a.repeat):
            pair = (("local", ["--threads", str(cores)]),
                    ("ray", ["--executor", "ray", "--workers", str(cores)]))  # fmt: skip
            for name, extra in pair if rep % 2 == 0 else pair[::-1]:  # alternate the order
                out = Path(tmp) / name
                wall, cpu, err = child([*base, "--out", str(out), *extra])
                done = re.search(r"^done: (\d+) scenarios in ([\d.]+) s", err, re.M)
                sim = float(done[2]) if done else math.nan
                res[name].append((wall, cpu, sim, rows(out / "table.csv")))
                print(f"{name:5s} run {rep + 1}: wall {wall:.2f} s (simulating {sim:.2f} s), "
                      f"CPU {cpu:.2f} s", flush=True)  # fmt: skip
    n = len(res["local"][0][3])
    print(f"grid: {n} scenarios, duration {a.duration:g} s, warmup_min {a.warmup:g} s, "
          f"{cores} cores, {a.repeat} interleaved pair(s), medians:")  # fmt: skip
    med = {k: [statistics.median(r[j] for r in v) for j in range(3)] for k, v in res.items()}
    for name, (wall, cpu, sim) in med.items():
        print(f"{name:5s}: wall {wall:.2f} s (simulating {sim:.2f} s), CPU {cpu:.2f} s")
    (lw, lc, ls), (rw, rc, rs) = med["local"], med["ray"]
    print(f"ray/local: wall {rw / lw:.3f} (simulating part {rs / ls:.3f}), CPU {rc / lc:.3f}")
    diff = max(max_rel_diff(res["local"][0][3], r[3]) for r in res["ray"] + res["local"])
    print(f"tables: max relative difference {diff:.3g}")


if __name__ == "__main__":
    main()
