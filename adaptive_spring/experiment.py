"""One run of the stand: warm-up, a logged window at the control rate, and its energy.

Semantics of a run (all SI units, radians):

- The base-height reference ``h(t) = h0 + A*sin(2*pi*t/T)`` is converted by the IK
  into joint references, which are updated at ``control_rate`` (100 Hz) and held in
  between. The PD runs inside MuJoCo at every physics step, as position actuators
  with ``kp = 300``, ``kv = 1`` and ``ctrl = q_ref + (kv/kp)*qdot_ref``.
- The state starts at ``t = -warmup`` in the IK pose with the reference velocities.
  ``warmup`` is ``warmup_min`` (5 s) rounded up to whole periods, so the start-up
  transient dies out (the PD-held stand bounces at ~4.8 Hz at m = 4.1 kg and ~3.55 Hz
  at 8.1 kg, decaying in ~0.6 s and ~1.1 s) and logging starts at phase 0.
- Then ``duration`` (10 s) is logged at the control rate: sample ``i`` is taken at
  ``t_i = i/control_rate`` right after the reference update, i.e. it is exactly what
  the PD applies during the first physics step of that control interval.
- Energy is taken over whole cycles: the first ``n_cycles = floor(duration/T)``
  periods of the log, samples ``[0, round(n_cycles*T*rate))``. The Joule energy is
  ``E = K*sum(tau_motor**2)*dt`` with ``dt = 1/control_rate``; ``P = E/window``.

Torque sign: positive in the joint's positive direction. Knee angle ``alpha``: the
authors' convention, 0 at a knee bend of 2.73 rad, negative extends the leg. The knee
spring torque is ``tau_spring = -k*(alpha - ref)``, MuJoCo's ``qfrc_spring``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import mujoco
import numpy as np

from adaptive_spring.energy import joule_energy, mean_power
from adaptive_spring.errors import SimulationError
from adaptive_spring.model import Stand, facts
from adaptive_spring.scenario import Scenario
from adaptive_spring.trajectory import base_height, leg_ik, position_control

LOG_COLUMNS = (
    "t",
    "h",
    "h_ref",
    "hip_roll",
    "hip_pitch",
    "alpha",
    "alpha_ref",
    "alpha_dot",
    "tau_motor",
    "tau_spring",
)
# Log columns read from MuJoCo sensors (the MJCF's <sensor> names); the others are the
# time, the references and the spring torque.
SENSOR_COLUMNS = {
    "h": "h",
    "hip_roll": "hip_roll",
    "hip_pitch": "hip_pitch",
    "alpha": "alpha",
    "alpha_dot": "alpha_dot",
    "tau_motor": "tau_knee",
}
COLUMN_INDEX = {c: i for i, c in enumerate(LOG_COLUMNS)}  # name -> position in a tick() row
_SENSOR_IDX = np.array([COLUMN_INDEX[c] for c in SENSOR_COLUMNS])
_COL = COLUMN_INDEX


def _sensor_adr(stand: Stand) -> np.ndarray:
    """sensordata addresses of the SENSOR_COLUMNS, in order."""
    return np.array([stand.sensor_adr[name] for name in SENSOR_COLUMNS.values()])


LOG_UNITS = {
    "t": "s",
    "h": "m",
    "h_ref": "m",
    "hip_roll": "rad",
    "hip_pitch": "rad",
    "alpha": "rad",
    "alpha_ref": "rad",
    "alpha_dot": "rad/s",
    "tau_motor": "N*m",
    "tau_spring": "N*m",
}


@dataclass
class RunResult:
    """A logged run and its energy over whole cycles.

    log: column name -> (n,) array, columns ``LOG_COLUMNS``. window: (start, end)
    sample indices of the whole-cycle energy window, end excluded. E: Joule energy
    over the window, J. P: mean power over the window, W. k, ref: the knee spring
    (N*m/rad, rad). status: "ok" or "failed"; reason says why a run failed.
    """

    scenario: Scenario
    k: float
    ref: float
    log: dict[str, np.ndarray]
    window: tuple[int, int]
    n_cycles: int
    E: float
    P: float
    status: str = "ok"
    reason: str = ""
    wall_s: float = 0.0
    extra: dict = field(default_factory=dict)

    @property
    def dt(self) -> float:
        return 1.0 / self.scenario.control_rate

    def windowed(self, column: str) -> np.ndarray:
        s, e = self.window
        return self.log[column][s:e]

    def summary(self) -> dict:
        """JSON-ready summary with the run's conventions."""
        s = self.scenario
        return {
            "E": self.E,
            "P": self.P,
            "k": self.k,
            "ref": self.ref,
            "window": list(self.window),
            "window_s": [self.window[0] * self.dt, self.window[1] * self.dt],
            "n_cycles": self.n_cycles,
            "status": self.status,
            "reason": self.reason,
            "scenario": s.to_dict(),
            "units": LOG_UNITS,
            "conventions": conventions(s),
        }


def conventions(s: Scenario) -> dict:
    """The conventions every output carries; the stand's numbers are read from the
    compiled built-in model (``model.facts``), the units from the scenario schema."""
    f = facts()
    return {
        "units": "SI (m, kg, s, N*m), angles in rad",
        "torque_sign": "positive in the joint's positive direction; tau_motor is the knee actuator",
        "angle_zero": f"alpha = 0 at a knee bend of {f.cad_knee_bend:g} rad from straight "
        "(authors' CAD pose); negative alpha extends the leg",
        "spring": "tau_spring = -k*(alpha - ref), k >= 0",
        "height": "h = slider coordinate, positive up; hip-to-foot distance = "
        f"{f.hip_foot_offset:g} m + h",
        "timestep_s": s.timestep,
        "integrator": s.integrator,
        "control_rate_hz": s.control_rate,
        "pd": {"kp": f.kp, "kv": f.kv, "ctrl": "q_ref + (kv/kp)*qdot_ref, held between updates"},
        "warmup_s": s.warmup,
        "logged_s": s.duration,
        "energy": f"E = K*sum(tau_motor^2)*dt, K = {s.K}, dt = {1 / s.control_rate} s, "
        "over whole cycles from t = 0",
        "sample_instant": "right after each reference update",
        "scenario_units": s.schema.units(),
    }


def configure(stand: Stand, scenario: Scenario, *, k: float, ref: float) -> None:
    """Apply a scenario's mass, numerics and a spring to the stand, without recompiling."""
    scenario.validate()
    if stand.mass != scenario.m:
        stand.set_mass(scenario.m)
    stand.set_timestep(scenario.timestep)
    stand.set_integrator(scenario.integrator)
    stand.set_spring(k=k, ref=ref)


def references(scenario: Scenario, t: np.ndarray) -> tuple[np.ndarray, ...]:
    """h_ref (n,), q_ref (n, 3), ctrl (n, 3), hdot_ref (n,) and qdot_ref (n, 3) at times
    t (s)."""
    h, hdot = base_height(t, h0=scenario.h0, A=scenario.A, T=scenario.T)
    q, qdot = leg_ik(h, hdot)
    return h, q, position_control(q, qdot), hdot, qdot


def reset(stand: Stand, scenario: Scenario, t0: float) -> None:
    """Put the stand in the IK pose of time t0 with the reference velocities."""
    m, d = stand.model, stand.data
    mujoco.mj_resetData(m, d)
    h, q, _, hdot, qdot = references(scenario, np.array([t0]))
    d.qpos[stand.slider_qpos] = h[0]
    d.qvel[m.jnt_dofadr[m.joint("slider").id]] = hdot[0]
    d.qpos[stand.joint_qpos] = q[0]
    d.qvel[stand.joint_dof] = qdot[0]
    mujoco.mj_forward(m, d)


class Stepper:
    """Advance the stand one control tick at a time, for real-time use (bench sim).

    Time starts at ``t = -scenario.warmup``; each ``tick()`` applies the reference of
    the current tick, samples the stand (see the module docstring) and steps one
    control period. References are computed in blocks, so an open-ended run costs
    the same per tick as a fixed-length one. The spring may change between ticks.
    """

    BLOCK = 1024

    def __init__(self, stand: Stand, scenario: Scenario, *, k: float = 0.0, ref: float = 0.0):
        configure(stand, scenario, k=k, ref=ref)
        self.stand, self.scenario = stand, scenario
        self.n_warm = round(scenario.warmup * scenario.control_rate)
        self.tick_index = 0  # ticks since t = -warmup
        self._block_start = -1
        self._adr = _sensor_adr(stand)
        reset(stand, scenario, self.time)

    @property
    def time(self) -> float:
        """Time of the next tick, s (0 at the end of the warm-up)."""
        return (self.tick_index - self.n_warm) / self.scenario.control_rate

    def _refs(self, i: int) -> tuple[float, float, np.ndarray]:
        b = i - i % self.BLOCK
        if b != self._block_start:
            t = (np.arange(b, b + self.BLOCK) - self.n_warm) / self.scenario.control_rate
            h, q, ctrl, _, _ = references(self.scenario, t)
            self._h, self._alpha, self._ctrl = h, q[:, 2], ctrl
            self._block_start = b
        j = i - b
        return self._h[j], self._alpha[j], self._ctrl[j]

    def advance(self, n: int) -> None:
        """Step n ticks without sampling (warm-up)."""
        m, d = self.stand.model, self.stand.data
        nstep = self.scenario.steps_per_tick
        for _ in range(n):
            d.ctrl[:] = self._refs(self.tick_index)[2]
            mujoco.mj_step(m, d, nstep)
            self.tick_index += 1

    def tick(self, out: np.ndarray | None = None) -> np.ndarray:
        """Sample the stand at the current tick, then step one control period.

        Returns:
          (len(LOG_COLUMNS),) row ordered as ``LOG_COLUMNS`` (written into ``out``
          if given).
        """
        st = self.stand
        m, d = st.model, st.data
        h_ref, alpha_ref, ctrl = self._refs(self.tick_index)
        d.ctrl[:] = ctrl
        mujoco.mj_forward(m, d)  # sensors at t_i with the new reference
        row = np.empty(len(LOG_COLUMNS)) if out is None else out
        row[_SENSOR_IDX] = d.sensordata[self._adr]
        row[_COL["t"]] = self.time
        row[_COL["h_ref"]] = h_ref
        row[_COL["alpha_ref"]] = alpha_ref
        row[_COL["tau_spring"]] = d.qfrc_spring[st.knee_dof]
        mujoco.mj_step(m, d, self.scenario.steps_per_tick)
        self.tick_index += 1
        return row


def run(stand: Stand, scenario: Scenario, *, k: float = 0.0, ref: float = 0.0) -> RunResult:
    """Simulate one scenario with a knee spring (k = 0: none) and log it.

    This is the plain reference loop (one ``Stepper``); ``run_batch`` is the fast path
    and gives bit-identical logs. A diverged run has status "failed" and E = P = nan.
    Raises ConfigError for a non-physical scenario.
    """
    wall = time.perf_counter()
    stepper = Stepper(stand, scenario, k=k, ref=ref)
    stepper.advance(stepper.n_warm)
    n_log = round(scenario.duration * scenario.control_rate)
    rows = np.empty((n_log, len(LOG_COLUMNS)))
    for j in range(n_log):
        stepper.tick(rows[j])
    log = {name: np.ascontiguousarray(rows[:, i]) for i, name in enumerate(LOG_COLUMNS)}
    result = _result(scenario, k, ref, log, divergence(stand.data, log))
    result.wall_s = time.perf_counter() - wall
    return result


@dataclass(frozen=True)
class Job:
    """One run for ``run_batch``: a stand (own compiled model), a scenario and a spring."""

    stand: Stand
    scenario: Scenario
    k: float = 0.0
    ref: float = 0.0


def run_batch(jobs: list[Job], *, nthread: int = 0) -> list[RunResult]:
    """Simulate several runs at once with ``mujoco.rollout`` (the fast path).

    The references are open-loop, so each run's control sequence (held at the control
    rate) is built up front and the whole run executes in C, in parallel over
    ``nthread`` threads (0: the calling thread). Sensor values that rollout records
    at physics step ``j`` are computed at the start of that step, with its control:
    sample ``i`` is step ``i*steps_per_tick`` of the logged part, the same instant as
    in ``run``. Runs shorter than the longest one in the batch are padded with their
    last control; the padding is discarded. Each job needs its own Stand (rollout
    takes one model per run); distinct stands may share nothing but the model file.

    Returns:
      One RunResult per job, in order, bit-identical to ``run`` on the same job.
    """
    from mujoco import rollout

    if not jobs:
        return []
    wall = time.perf_counter()
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    plans = []
    for job in jobs:
        sc = job.scenario
        configure(job.stand, sc, k=job.k, ref=job.ref)
        rate = sc.control_rate
        n_warm = round(sc.warmup * rate)
        n_log = round(sc.duration * rate)
        t = (np.arange(n_warm + n_log) - n_warm) / rate
        h_ref, q_ref, ctrl, _, _ = references(sc, t)
        reset(job.stand, sc, t[0])
        state = np.empty(mujoco.mj_stateSize(job.stand.model, spec))
        mujoco.mj_getState(job.stand.model, job.stand.data, state, spec)
        plans.append(
            (n_warm, n_log, h_ref, q_ref, np.repeat(ctrl, sc.steps_per_tick, axis=0), state)
        )
    nstep = max(p[4].shape[0] for p in plans)
    nu = jobs[0].stand.model.nu
    control = np.empty((len(jobs), nstep, nu))
    for i, p in enumerate(plans):
        c = p[4]
        control[i, : c.shape[0]] = c
        control[i, c.shape[0] :] = c[-1]
    models = [job.stand.model for job in jobs]
    datas = [mujoco.MjData(models[0]) for _ in range(max(1, nthread))]
    with rollout.Rollout(nthread=nthread) as pool:
        state, sens = pool.rollout(models, datas, np.stack([p[5] for p in plans]), control)
    # rollout keeps no warnings, but MuJoCo's reaction to an unstable step (mjWARN_BADQACC)
    # is mj_resetData, which sends the time (state[..., 0]) back to 0: detect that.
    steps = np.diff(state[:, :, 0], axis=1)
    reset_run = ~np.all(steps > 0, axis=1) | ~np.all(np.isfinite(state), axis=(1, 2))
    results = []
    for i, (job, (n_warm, n_log, h_ref, q_ref, _, _)) in enumerate(zip(jobs, plans, strict=True)):
        st, sc = job.stand, job.scenario
        nps = sc.steps_per_tick
        samp = sens[i, n_warm * nps : (n_warm + n_log) * nps : nps]
        cols = dict(zip(SENSOR_COLUMNS, samp[:, _sensor_adr(st)].T, strict=True))
        cols["t"] = np.arange(n_log) / sc.control_rate
        cols["h_ref"] = h_ref[n_warm:]
        cols["alpha_ref"] = q_ref[n_warm:, 2]
        # MuJoCo's qfrc_spring, with its own arithmetic: -k*(qpos - qpos_spring)
        k_knee = st.model.jnt_stiffness[st.knee_joint]
        cols["tau_spring"] = -k_knee * (cols["alpha"] - st.model.qpos_spring[st.knee_qpos])
        log = {c: np.ascontiguousarray(cols[c]) for c in LOG_COLUMNS}
        if reset_run[i]:  # rerun alone with the plain loop, which reports MuJoCo's warning
            results.append(run(st, sc, k=job.k, ref=job.ref))
            continue
        results.append(_result(sc, job.k, job.ref, log, divergence(None, log)))
    share = (time.perf_counter() - wall) / len(jobs)
    for r in results:
        r.wall_s = r.wall_s or share
    return results


def _result(
    scenario: Scenario, k: float, ref: float, log: dict[str, np.ndarray], reason: str
) -> RunResult:
    rate = scenario.control_rate
    n_cycles = scenario.n_cycles
    window = (0, round(n_cycles * scenario.T * rate))
    result = RunResult(scenario, k, ref, log, window, n_cycles, float("nan"), float("nan"))
    if reason:
        result.status, result.reason = "failed", reason
    else:
        tau = result.windowed("tau_motor")
        result.E = joule_energy(tau, dt=1 / rate, K=scenario.K)
        result.P = mean_power(result.E, n_samples=tau.size, dt=1 / rate)
    return result


def divergence(data: mujoco.MjData | None, log: dict[str, np.ndarray]) -> str:
    """Why a run diverged ("" if it did not): a MuJoCo warning or a non-finite log."""
    for i, w in enumerate(data.warning if data is not None else ()):
        if w.number > 0:
            name = mujoco.mjtWarning(i).name
            return f"MuJoCo warning {name} ({w.number}x, last info {w.lastinfo})"
    for name, col in log.items():
        if not np.all(np.isfinite(col)):
            return f"non-finite {name} at t = {log['t'][~np.isfinite(col)][0]:.2f} s"
    return ""


def require_ok(result: RunResult) -> RunResult:
    """Raise SimulationError for a failed run."""
    if result.status != "ok":
        raise SimulationError(f"simulation failed: {result.reason}")
    return result
