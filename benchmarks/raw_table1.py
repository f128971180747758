"""Raw MuJoCo stepping of the twelve Table 1 runs, the baseline of benchmarks/table1.py.

What a user would write by hand: load the model once, and for each of the six
scenarios run the baseline and the spring re-run (springs taken from
results/table1/reference.csv, or k = 7 N*m/rad if absent), with the references held at
100 Hz and the PD in MuJoCo's position actuators, recording the sensors at each
tick. No fitting, files or plots. Same warm-up and logged duration as the sweep.
"""

import csv
import math
import sys
from pathlib import Path

import mujoco
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = [(4.1, 1.88, 0.05, 0.2), (4.1, 1.88, 0.08, 0.2), (4.1, 1.88, 0.05, 0.15),
             (8.1, 1.88, 0.05, 0.2), (4.1, 0.94, 0.05, 0.2), (4.1, 3.77, 0.05, 0.2)]  # fmt: skip
L, OFF, BEND, KP, KV = 0.28, 0.105, 2.73, 300.0, 1.0


def springs() -> list[tuple[float, float]]:
    path = ROOT / "results" / "table1" / "reference.csv"
    if path.exists():
        with open(path) as f:
            return [(float(r["k"]), float(r["alpha0"])) for r in csv.DictReader(f)]
    return [(7.0, -2.45)] * len(SCENARIOS)


def main() -> None:
    m = mujoco.MjModel.from_xml_path(str(ROOT / "models" / "leg_stand.xml"))
    d = mujoco.MjData(m)
    knee = m.joint("knee").id
    total = 0.0
    for (mass, T, A, h0), (k, ref) in zip(SCENARIOS, springs(), strict=True):
        for kk, rr in ((0.0, 0.0), (k, ref)):
            m.body_mass[m.body("base").id] = mass
            mujoco.mj_setConst(m, d)
            m.jnt_stiffness[knee] = kk
            m.qpos_spring[m.jnt_qposadr[knee]] = rr
            n_warm = round(max(1, math.ceil(5.0 / T - 1e-9)) * T * 100)
            t = (np.arange(n_warm + 1000) - n_warm) / 100
            w = 2 * np.pi / T
            h, hd = h0 + A * np.sin(w * t), A * w * np.cos(w * t)
            c = (OFF + h) / (2 * L)
            beta = 2 * np.arccos(c)
            bd = -2 / np.sqrt(1 - c**2) * hd / (2 * L)
            q = np.stack([0 * beta, -beta / 2, beta - BEND], 1)
            ctrl = q + KV / KP * np.stack([0 * bd, -bd / 2, bd], 1)
            mujoco.mj_resetData(m, d)
            d.qpos[:] = [h[0], *q[0]]
            d.qvel[:] = [hd[0], 0, -bd[0] / 2, bd[0]]
            log = np.empty((1000, m.nsensordata))
            for i in range(n_warm + 1000):
                d.ctrl[:] = ctrl[i]
                if i >= n_warm:
                    mujoco.mj_forward(m, d)
                    log[i - n_warm] = d.sensordata
                mujoco.mj_step(m, d, 10)
            total += float(np.sum(log[:, -1] ** 2))
    print(f"raw: 12 runs, sum tau^2 = {total:.6g}", file=sys.stderr)


if __name__ == "__main__":
    main()
