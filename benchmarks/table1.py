"""End-to-end time of `aspring sweep configs/table1.yaml` against raw MuJoCo stepping.

Both sides run as fresh Python processes, so interpreter start-up and imports count
on both. The raw side (benchmarks/raw_table1.py) steps the same twelve runs (six
baselines, six spring re-runs) with the same warm-up and control rate and does
nothing else. The sweep also fits, runs the six refined-spring re-runs, writes 18
log CSVs, the tables, metadata and three PNG plots. The two are interleaved N times
(this machine is noisy) and the ratio of the medians is printed.

    python benchmarks/table1.py [--repeat N] [--no-refine] [--no-plots]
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
    ap.add_argument(
        "--no-refine",
        action="store_true",
        help="time the sweep without the refinement (12 runs, like the raw side)",
    )
    ap.add_argument("--no-plots", action="store_true", help="time the sweep without the PNGs")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp())
    config = ROOT / "configs" / "table1.yaml"
    if args.no_refine:
        text = config.read_text().replace("refine: true", "refine: false")
        config = tmp / "table1.yaml"
        config.write_text(text)
    # --fresh: every timed sweep simulates; without it the store would serve its rows
    sweep = [sys.executable, "-m", "adaptive_spring", "sweep", str(config), "--quiet",
             "--fresh", "--out", str(tmp / "table1")]  # fmt: skip
    if args.no_plots:
        sweep.append("--no-plots")
    what = "12 runs" if args.no_refine else "18 runs"
    what += " + fit + files" + ("" if args.no_plots else " + plots")
    raw = [sys.executable, str(ROOT / "benchmarks" / "raw_table1.py")]
    timed(sweep)  # warm the file cache; also writes the springs the raw side uses
    ts, tr = [], []
    for _ in range(args.repeat):
        tr.append(timed(raw))
        ts.append(timed(sweep))
    ms, mr = statistics.median(ts), statistics.median(tr)
    print(f"aspring sweep (end to end, {what}): median {ms:.3f} s (min {min(ts):.3f})")
    print(f"raw MuJoCo stepping of the 12 runs: median {mr:.3f} s (min {min(tr):.3f})")
    print(f"ratio sweep/raw: {ms / mr:.2f} (medians of {args.repeat}), "
          f"{min(ts) / min(tr):.2f} (minima)")  # fmt: skip


if __name__ == "__main__":
    main()
