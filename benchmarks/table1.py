"""End-to-end time of `aspring sweep configs/table1.yaml` against raw MuJoCo stepping.

Both sides run as fresh Python processes, so interpreter start-up and imports count
on both. The raw side (benchmarks/raw_table1.py) steps the same twelve runs (six
baselines, six spring re-runs) with the same warm-up and control rate and does
nothing else. The sweep also fits, runs the six refined-spring re-runs, writes 18
log CSVs, the tables, metadata and three PNG plots. The two are interleaved N times
(this machine is noisy) and the ratio of the medians is printed.

    python benchmarks/table1.py [--repeat N]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


# The CLI sets MUJOCO_GL=disable (no OpenGL probe at import); give the raw side the same.
ENV = {**os.environ, "MUJOCO_GL": "disable"}


def timed(cmd: list[str]) -> float:
    t = time.perf_counter()
    subprocess.run(cmd, check=True, cwd=ROOT, env=ENV, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL)  # fmt: skip
    return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    out = Path(tempfile.mkdtemp()) / "table1"
    sweep = [sys.executable, "-m", "adaptive_spring", "sweep", "configs/table1.yaml",
             "--quiet", "--out", str(out)]  # fmt: skip
    raw = [sys.executable, str(ROOT / "benchmarks" / "raw_table1.py")]
    timed(sweep)  # warm the file cache; also writes the springs the raw side uses
    ts, tr = [], []
    for _ in range(args.repeat):
        tr.append(timed(raw))
        ts.append(timed(sweep))
    ms, mr = statistics.median(ts), statistics.median(tr)
    print(f"aspring sweep (end to end, 18 runs + fit + files + plots): median {ms:.3f} s "
          f"(min {min(ts):.3f})")  # fmt: skip
    print(f"raw MuJoCo stepping of the 12 runs:                         median {mr:.3f} s "
          f"(min {min(tr):.3f})")  # fmt: skip
    print(f"ratio sweep/raw: {ms / mr:.2f} (medians of {args.repeat}), "
          f"{min(ts) / min(tr):.2f} (minima)")  # fmt: skip


if __name__ == "__main__":
    main()
