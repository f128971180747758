"""Reading a knee torque/angle log (CSV) into arrays for a spring fit.

A log is a CSV file with one header line and one row per sample. Only the columns the
fit uses are parsed (angle, torque, optional time and angular velocity); other columns
may hold anything. Units are SI: angle in rad, torque in N*m, time in s, angular
velocity in rad/s.

Column selection: an explicit name (``angle_col`` ...) must exist in the header;
otherwise the first header name found in the candidate list of that quantity is used
(case-insensitive, a unit suffix like ``angle [rad]`` or ``torque(Nm)`` ignored).

Time base: a time column must be strictly increasing and uniform (each step within
``TIME_TOLERANCE`` of the median step); its median step is the sample period ``dt``.
Without a time column, ``dt`` must be given, except for the authors' Gazebo format
(header exactly ``Torque,Angle,Position``), which is 100 Hz by construction. When both
a detected time column and ``dt`` are given, they must agree.

Torque sign: the default is the actuator torque, positive in the joint's positive
direction (the authors' logs and this project's simulator). ``negate_torque`` flips a
log written in the opposite convention.

Every problem raises :class:`~adaptive_spring.errors.LogError` with a one-line message
naming the file, column, line or value. Line numbers count from 1 for the header.
Blank lines at the very end of the file are ignored; any other empty row is an error.
"""

from __future__ import annotations

import csv
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from adaptive_spring.errors import LogError

ANGLE_NAMES = (
    "alpha", "angle", "knee_angle", "q_knee", "knee_q", "knee_pos", "knee_position",
    "joint_angle", "theta", "q",
)  # fmt: skip
TORQUE_NAMES = (
    "tau_motor", "torque", "tau", "knee_torque", "tau_knee", "motor_torque", "effort",
    "knee_effort", "joint_torque",
)  # fmt: skip
TIME_NAMES = ("t", "time", "time_s", "timestamp", "stamp", "t_s", "sec", "seconds")
VELOCITY_NAMES = (
    "alpha_dot", "angle_dot", "knee_velocity", "dq_knee", "qd_knee", "omega", "velocity",
    "knee_vel", "joint_velocity", "dq",
)  # fmt: skip

TIME_TOLERANCE = 0.01  # relative deviation of a time step from the median step
GAZEBO_HEADER = ("Torque", "Angle", "Position")  # the authors' logs: no time column
GAZEBO_DT = 0.01  # s, 100 Hz control and logging rate of the authors' Gazebo runs


@dataclass(frozen=True)
class Log:
    """A parsed log.

    path: the file; alpha: (n,) knee angle, rad; tau: (n,) knee motor torque, N*m, in
    the actuator convention (already negated if asked); dt: sample period, s; t: (n,)
    time, s, or None; omega: (n,) logged angular velocity, rad/s, or None; columns:
    the header names used, by role ("angle", "torque", "time", "velocity"); dt_source:
    where dt came from ("time column", "--dt", "authors' Gazebo format").
    """

    path: Path
    alpha: np.ndarray
    tau: np.ndarray
    dt: float
    t: np.ndarray | None
    omega: np.ndarray | None
    columns: dict[str, str] = field(default_factory=dict)
    dt_source: str = ""
    negated: bool = False

    @property
    def n(self) -> int:
        return int(self.alpha.size)

    def velocity(self) -> np.ndarray:
        """Angular velocity, rad/s: the logged column, else central differences.

        Central differences make ``sum((alpha - a0) * omega) * dt`` telescope to end
        terms only, so it vanishes over whole cycles (see ``energy``).
        """
        if self.omega is not None:
            return self.omega
        if self.n < 2:
            return np.zeros_like(self.alpha)
        return np.gradient(self.alpha, self.dt)


def _norm(name: str) -> str:
    """Header name for matching: lower case, no unit suffix, spaces as underscores."""
    s = name.strip().lower()
    s = re.sub(r"\s*[\[(].*?[\])]\s*$", "", s)  # "angle [rad]", "torque(Nm)"
    return re.sub(r"[\s\-]+", "_", s)


def _pick(
    header: list[str],
    *,
    role: str,
    explicit: str | None,
    candidates: tuple[str, ...],
    required: bool,
    path: Path,
    option: str,
) -> int | None:
    """Index of the column for ``role`` (explicit name, else first candidate found)."""
    if explicit is not None:
        if explicit in header:
            return header.index(explicit)
        stripped = [h.strip() for h in header]
        if explicit.strip() in stripped:
            return stripped.index(explicit.strip())
        raise LogError(
            f"{path}: unknown {role} column {explicit!r} ({option}); "
            f"columns are {', '.join(header)}"
        )
    normed = [_norm(h) for h in header]
    for cand in candidates:
        if cand in normed:
            return normed.index(cand)
    if required:
        raise LogError(
            f"{path}: no {role} column found (looked for {', '.join(candidates[:6])}, ...); "
            f"columns are {', '.join(header)}; name it with {option}"
        )
    return None


def read_log(
    path: str | Path,
    *,
    angle_col: str | None = None,
    torque_col: str | None = None,
    time_col: str | None = None,
    velocity_col: str | None = None,
    dt: float | None = None,
    negate_torque: bool = False,
) -> Log:
    """Read a log CSV.

    Args:
      path: CSV file with a header line.
      angle_col, torque_col, time_col, velocity_col: explicit column names; None means
        auto-detect (time and velocity are optional).
      dt: sample period in s, for a log without a time column.
      negate_torque: flip the torque sign (log in the opposite convention).

    Raises:
      LogError: missing/empty file, unknown or missing column, non-numeric cell, NaN or
        empty row, bad time column, or no way to know dt.
    """
    path = Path(path)
    if dt is not None and not (math.isfinite(dt) and dt > 0):
        raise LogError(f"--dt must be a positive number of seconds, got {dt}")
    if not path.exists():
        raise LogError(f"{path}: no such file")
    if not path.is_file():
        raise LogError(f"{path}: not a regular file")
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise LogError(f"{path}: cannot read: {exc}") from None
    rows = list(csv.reader(text.splitlines()))
    while rows and not any(c.strip() for c in rows[-1]):
        rows.pop()  # trailing blank lines
    if not rows:
        raise LogError(f"{path}: empty file")
    header = [h.strip() for h in rows[0]]
    if not any(header):
        raise LogError(f"{path}: line 1: empty header")
    body = rows[1:]
    if not body:
        raise LogError(f"{path}: no data rows after the header")

    i_angle = _pick(
        header,
        role="angle",
        explicit=angle_col,
        candidates=ANGLE_NAMES,
        required=True,
        path=path,
        option="--angle-col",
    )
    i_torque = _pick(
        header,
        role="torque",
        explicit=torque_col,
        candidates=TORQUE_NAMES,
        required=True,
        path=path,
        option="--torque-col",
    )
    i_time = _pick(
        header,
        role="time",
        explicit=time_col,
        candidates=TIME_NAMES,
        required=False,
        path=path,
        option="--time-col",
    )
    i_vel = _pick(
        header,
        role="velocity",
        explicit=velocity_col,
        candidates=VELOCITY_NAMES,
        required=False,
        path=path,
        option="--velocity-col",
    )
    if i_angle == i_torque:
        raise LogError(f"{path}: angle and torque would both be column {header[i_angle]!r}")
    used = {"angle": i_angle, "torque": i_torque}
    if i_time is not None:
        used["time"] = i_time
    if i_vel is not None:
        used["velocity"] = i_vel

    data = {role: np.empty(len(body)) for role in used}
    width = len(header)
    for r, row in enumerate(body):
        line = r + 2
        if not any(c.strip() for c in row):
            raise LogError(f"{path}: line {line}: empty row")
        if len(row) < width:
            raise LogError(f"{path}: line {line}: {len(row)} fields, the header has {width}")
        for role, j in used.items():
            cell = row[j].strip()
            if not cell:
                raise LogError(f"{path}: line {line}: empty cell in column {header[j]!r}")
            try:
                v = float(cell)
            except ValueError:
                raise LogError(
                    f"{path}: line {line}: non-numeric value {cell!r} in column {header[j]!r}"
                ) from None
            if not math.isfinite(v):
                raise LogError(f"{path}: line {line}: {cell} in column {header[j]!r}")
            data[role][r] = v

    t = data.get("time")
    if t is not None:
        dt_log = _check_time(t, path=path, name=header[i_time])
        if dt is not None and abs(dt - dt_log) > TIME_TOLERANCE * dt_log:
            raise LogError(
                f"{path}: --dt {dt} s disagrees with column {header[i_time]!r} "
                f"(step {dt_log:.6g} s)"
            )
        dt_used, dt_source = dt_log, f"time column {header[i_time]!r}"
    elif dt is not None:
        dt_used, dt_source = float(dt), "--dt"
    elif tuple(header) == GAZEBO_HEADER:
        dt_used, dt_source = GAZEBO_DT, "authors' Gazebo format (100 Hz)"
    else:
        raise LogError(
            f"{path}: no time column (looked for {', '.join(TIME_NAMES[:4])}, ...): "
            "give --dt or --time-col"
        )
    tau = -data["torque"] if negate_torque else data["torque"]
    columns = {role: header[j] for role, j in used.items()}
    return Log(
        path=path, alpha=data["angle"], tau=tau, dt=dt_used, t=t,
        omega=data.get("velocity"), columns=columns, dt_source=dt_source,
        negated=negate_torque,
    )  # fmt: skip


def _check_time(t: np.ndarray, *, path: Path, name: str) -> float:
    """Median step of a strictly increasing, uniform time column, s."""
    if t.size < 2:
        raise LogError(f"{path}: column {name!r}: one sample gives no sample period")
    steps = np.diff(t)
    bad = np.flatnonzero(steps <= 0)
    if bad.size:
        i = int(bad[0])
        raise LogError(
            f"{path}: line {i + 3}: time {t[i + 1]:.6g} in column {name!r} does not increase "
            f"(previous {t[i]:.6g})"
        )
    dt = float(np.median(steps))
    off = np.flatnonzero(np.abs(steps - dt) > TIME_TOLERANCE * dt)
    if off.size:
        i = int(off[0])
        raise LogError(
            f"{path}: line {i + 3}: non-uniform time in column {name!r}: step "
            f"{steps[i]:.6g} s, median {dt:.6g} s"
        )
    return dt


def parse_window(spec: str, *, n: int) -> tuple[int, int]:
    """``START:END`` sample indices (END excluded; either may be empty) -> (start, end).

    Raises:
      LogError: malformed spec, or a window outside ``[0, n)`` or with fewer than 3 samples.
    """
    parts = spec.split(":")
    if len(parts) != 2:
        raise LogError(f"window {spec!r}: expected START:END (sample indices, END excluded)")
    try:
        start = int(parts[0]) if parts[0].strip() else 0
        end = int(parts[1]) if parts[1].strip() else n
    except ValueError:
        raise LogError(f"window {spec!r}: START and END must be integers") from None
    if start < 0 or end > n or end - start < 3:
        raise LogError(
            f"window {start}:{end} outside the data: the log has {n} samples "
            "(need 0 <= START, END <= n, END - START >= 3)"
        )
    return start, end
