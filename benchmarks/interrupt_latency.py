"""How fast `aspring sweep` stops on Ctrl-C (SIGINT) and SIGTERM, in each phase.

Phases: during ``import mujoco`` (the child is held inside the import by a one-page
stderr pipe while ``-X importtime`` writes), while a 2000-scenario grid is queued
(after its first scenario is done), and during one long run (timestep 1e-6 s, about
15 million physics steps). The time is from the signal to the process's exit; the
target is about 1 s. Each case must exit 130 with ``interrupted`` as its last line.

    python benchmarks/interrupt_latency.py [--repeat N]
"""

from __future__ import annotations

import argparse
import fcntl
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _grid() -> str:
    vals = lambda lo, n, step: "[" + ", ".join(f"{lo + i * step:.3f}" for i in range(n)) + "]"  # noqa: E731
    return (f"name: g\ngrid: {{m: {vals(3, 20, 0.25)}, T: {vals(1, 10, 0.1)}, "
            f"A: {vals(0.03, 10, 0.002)}}}\n")  # fmt: skip


PHASES = {
    "import mujoco": ("name: i\nbase: {duration: 2.0, warmup_min: 1.0}\n", "mujoco._version"),
    "grid queued": (_grid(), "[spring 1/2000]"),
    "long run": ("name: long\nbase: {timestep: 0.000001}\nvariants: [{}]\n", "scenarios on"),
}


def once(tmp: Path, phase: str, sig: int) -> float:
    text, needle = PHASES[phase]
    cfg = tmp / "c.yaml"
    cfg.write_text(text)
    pre = ("-X", "importtime") if phase == "import mujoco" else ()
    proc = subprocess.Popen(
        [sys.executable, *pre, "-m", "adaptive_spring", "sweep", str(cfg), "--out",
         str(tmp / "o")], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, cwd=ROOT,
    )  # fmt: skip
    if pre:
        fcntl.fcntl(proc.stderr.fileno(), fcntl.F_SETPIPE_SZ, 4096)
    for line in proc.stderr:
        if needle in line:
            break
    t = time.perf_counter()
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=300)
    took = time.perf_counter() - t
    last = [x for x in err.splitlines() if not x.startswith("import time:")][-1:]
    if proc.returncode != 130 or last != ["interrupted"]:
        raise SystemExit(f"{phase}: exit {proc.returncode}, stderr ends {last}")
    return took


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp())
    print("| phase | signal | median (s) | max (s) |")
    print("|---|---|---|---|")
    for phase in PHASES:
        for sig in (signal.SIGINT, signal.SIGTERM):
            ts = [once(tmp, phase, sig) for _ in range(args.repeat)]
            print(f"| {phase} | {signal.Signals(sig).name} | {statistics.median(ts):.3f} "
                  f"| {max(ts):.3f} |", flush=True)  # fmt: skip
    shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
