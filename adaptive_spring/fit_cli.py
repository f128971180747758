"""``aspring fit LOG``: the energy-optimal parallel knee spring from a torque/angle log.

Registered on the lead's typer app by :func:`register`. The command reads the log
(:mod:`adaptive_spring.logs`), takes an explicit ``--window START:END`` or finds whole
steady cycles (:mod:`adaptive_spring.window`), fits the spring under the chosen energy
model and variant (:func:`adaptive_spring.fit.fit_model`) and prints a table or, with
``--json``, one JSON object. ``--with LOG2`` adds the measured energy of a log recorded
with the spring installed. Every input problem raises an
:class:`~adaptive_spring.errors.AspringError` subclass; the app's ``main()`` prints it as
``error: <message>`` and exits 2.

Conventions: SI units, angles in rad. The spring is physical: ``tau_spring =
-k*(alpha - alpha0)``, ``k >= 0``, ``alpha0`` in the log's own angle convention; the
motor torque is positive in the joint's positive direction (``--negate-torque`` for logs
in the other); the motor then supplies ``tau - tau_spring``. The paper's ``mu*`` is k*.
JSON floats are full precision; NaN (alpha0 of "no spring") is written as null.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Annotated

import numpy as np
import typer

from adaptive_spring.constants import K_JOULE
from adaptive_spring.energy import (
    MOTOR_GEAR,
    MOTOR_KT,
    MOTOR_R,
    EnergyModel,
    MotorConstants,
    mean_power,
)
from adaptive_spring.errors import ConfigError, FitError, LogError
from adaptive_spring.fit import FitOutcome, fit_model, spring_torque
from adaptive_spring.logs import Log, parse_window, read_log
from adaptive_spring.window import Window, check_angle_moves, find_window


def _range(spec: str, *, option: str) -> tuple[float, float]:
    """``A:B`` -> (A, B) floats, A <= B."""
    parts = spec.split(":")
    try:
        if len(parts) != 2:
            raise ValueError
        a, b = float(parts[0]), float(parts[1])
    except ValueError:
        raise ConfigError(f"{option} {spec!r}: expected A:B (two numbers)") from None
    if not (math.isfinite(a) and math.isfinite(b) and a <= b):
        raise ConfigError(f"{option} {spec!r}: need finite A <= B")
    return a, b


def _clean(v: object) -> object:
    """JSON-safe value: NaN/inf -> None, numpy scalars -> Python."""
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        f = float(v)
        return f if math.isfinite(f) else None
    return v


def _window_of(
    log: Log, *, spec: str | None
) -> tuple[tuple[int, int], str, float | None, float | int | None, Window | None]:
    """(window, source, period_s, n_cycles, auto Window) for a log."""
    if spec is not None:
        start, end = parse_window(spec, n=log.n)
        try:  # the period is only reported here; an explicit window needs none
            auto = find_window(log.alpha, dt=log.dt, tau=log.tau)
            period = auto.period_s
        except (LogError, FitError):  # no period found: report none
            period = None
        n_cyc = (end - start) * log.dt / period if period else None
        return (start, end), "explicit", period, n_cyc, None
    auto = find_window(log.alpha, dt=log.dt, tau=log.tau)
    return (auto.start, auto.end), "auto (whole steady cycles)", auto.period_s, auto.n_cycles, auto


def _model(
    *,
    name: str,
    K: float,
    regen: bool,
    resistance: float,
    torque_constant: float,
    gear_ratio: float,
) -> EnergyModel:
    name = name.strip().lower()
    if name == "joule":
        return EnergyModel(name="joule", K=K)
    if name == "electrical":
        motor = MotorConstants(R=resistance, Kt=torque_constant, G=gear_ratio)
        return EnergyModel(name="electrical", motor=motor, regen=regen)
    raise ConfigError(f"--model {name!r}: use joule or electrical")


def fit_log(
    *,
    log: Log,
    window: str | None,
    model: EnergyModel,
    k: float | None = None,
    k_max: float | None = None,
    ref_range: tuple[float, float] | None = None,
) -> tuple[FitOutcome, dict]:
    """Fit a spring to one log; returns the outcome and the report fields of the window."""
    (start, end), source, period, n_cyc, auto = _window_of(log, spec=window)
    alpha = log.alpha[start:end]
    tau = log.tau[start:end]
    check_angle_moves(alpha, what=f"the window [{start}, {end})")
    omega = log.velocity()[start:end] if model.needs_velocity else None
    out = fit_model(alpha=alpha, tau=tau, dt=log.dt, model=model, omega=omega, k=k,
                    k_max=k_max, ref_range=ref_range)  # fmt: skip
    info = {
        "window": [start, end],
        "window_source": source,
        "window_s": [start * log.dt, end * log.dt],
        "period_s": period,
        "n_cycles": n_cyc,
        "window_mismatch": auto.mismatch if auto is not None else None,
    }
    return out, info


def measured_with(*, log2: Log, window: str | None, model: EnergyModel) -> dict:
    """Energy of a log recorded with the spring installed, over its own window."""
    (start, end), source, period, n_cyc, _ = _window_of(log2, spec=window)
    tau = log2.tau[start:end]
    omega = log2.velocity()[start:end] if model.needs_velocity else None
    E = model.energy(tau, dt=log2.dt, omega=omega)
    return {
        "with_log": str(log2.path),
        "with_window": [start, end],
        "with_window_source": source,
        "with_period_s": period,
        "with_n_cycles": n_cyc,
        "E_with": E,
        "P_with": mean_power(E, n_samples=end - start, dt=log2.dt),
    }


def report(*, log: Log, out: FitOutcome, info: dict, with_info: dict | None = None) -> dict:
    """The JSON object of ``aspring fit --json`` (stable keys first)."""
    f = out.fit
    r: dict = {
        "k": f.k,
        "alpha0": f.alpha0,
        "E0": f.E0,
        "P0": f.P0,
        "E_pred": f.E_pred,
        "P_pred": f.P_pred,
        "ratio_pred": f.ratio_pred,
        "window": info["window"],
        "period_s": info["period_s"],
        "n_cycles": info["n_cycles"],
        "residual_rms": f.residual_rms,
        "model": out.model.describe(),
        "mu": f.k,
        "variant": out.variant,
        "no_spring_helps": out.no_spring_helps,
        "active_bounds": list(out.active),
        "note": out.note,
        "unconstrained": {"k": out.unconstrained_k, "alpha0": out.unconstrained_alpha0},
        "closed_form": None if out.closed_form is None else {
            "k": out.closed_form.k, "alpha0": out.closed_form.alpha0,
            "E_pred": out.closed_form.E_pred, "P_pred": out.closed_form.P_pred,
        },
        "window_source": info["window_source"],
        "window_s": info["window_s"],
        "window_mismatch": info["window_mismatch"],
        "n": f.n,
        "dt": f.dt,
        "dt_source": log.dt_source,
        "log": str(log.path),
        "columns": log.columns,
        "conventions": {
            "units": "SI: N*m, rad, s, J, W",
            "spring": "tau_spring = -k*(alpha - alpha0), k >= 0; paper's mu* = k",
            "torque_sign": "motor torque positive in the joint's positive direction"
            + (" (log negated by --negate-torque)" if log.negated else ""),
            "angle": f"as logged in column {log.columns.get('angle')!r}",
            "motor_torque_with_spring": "tau - tau_spring = tau + k*(alpha - alpha0)",
            "energy_window": "samples [start, end), end excluded",
        },
    }  # fmt: skip
    if with_info is not None:
        r.update(with_info)
        r["ratio_measured"] = with_info["E_with"] / f.E0 if f.E0 else None
        r["ratio_measured_power"] = with_info["P_with"] / f.P0 if f.P0 else None
        r["deviation"] = with_info["P_with"] / f.P_pred - 1.0 if f.P_pred else None
        r["deviation_power_W"] = with_info["P_with"] - f.P_pred
    return _clean(r)  # type: ignore[return-value]


def _g(v: object, fmt: str = ".6g") -> str:
    return "n/a" if v is None else format(v, fmt)


def table(r: dict) -> str:
    """Readable table of a report."""
    m = r["model"]
    if m["name"] == "joule":
        model = f"joule: E = K*sum(tau^2)*dt, K = {m['K']:g}"
    else:
        model = (
            f"electrical ({'with' if m['regen'] else 'no'} regeneration): "
            f"E = sum(R*(tau/(Kt*G))^2 + tau*omega)*dt, R = {m['R_ohm']:g} ohm, "
            f"Kt = {m['Kt_Nm_per_A']:g} N*m/A, G = {m['gear_ratio']:g}"
        )
    s, e = r["window"]
    ncyc = r["n_cycles"]
    ncyc_s = "n/a" if ncyc is None else (f"{ncyc:.0f}" if float(ncyc).is_integer()
                                         else f"{ncyc:.2f} (not whole)")  # fmt: skip
    cols = ", ".join(f"{k}={v}" for k, v in r["columns"].items())
    spring = (
        "none (k = 0)" if r["k"] == 0
        else f"tau_spring = -k*(alpha - alpha0), k = {r['k']:.6g}, alpha0 = {r['alpha0']:.6g}"
    )  # fmt: skip
    rows = [
        ("log", f"{r['log']}  ({cols}; dt = {r['dt']:g} s from {r['dt_source']})"),
        ("window", f"[{s}, {e}) = {r['n']} samples, {r['n'] * r['dt']:.4g} s, "
                   f"{r['window_source']}"),
        ("period", f"{_g(r['period_s'], '.5g')} s"),
        ("n_cycles", ncyc_s),
        ("energy model", model),
        ("variant", r["variant"] + (f" (on bounds: {', '.join(r['active_bounds'])})"
                                    if r["active_bounds"] else "")),
        ("k*", f"{r['k']:.10g} N*m/rad   (paper's mu* = k*)"),
        ("alpha0*", f"{_g(r['alpha0'], '.10g')} rad"),
        ("spring", spring),
        ("E0", f"{r['E0']:.10g} J      P0     {r['P0']:.6g} W   (no spring)"),
        ("E_pred", f"{r['E_pred']:.10g} J      P_pred {r['P_pred']:.6g} W   (with the spring)"),
        ("ratio_pred", f"{r['ratio_pred']:.4%}"),
        ("residual_rms", f"{r['residual_rms']:.4g} N*m (torque left for the motor)"),
    ]  # fmt: skip
    cf = r.get("closed_form")
    if m["name"] == "electrical" and cf is not None:
        rows.append(
            (
                "closed form",
                f"k = {cf['k']:.6g}, alpha0 = {_g(cf['alpha0'])}, "
                f"E_pred = {cf['E_pred']:.6g} J under this model",
            )
        )
    if "E_with" in r:
        ws, we = r["with_window"]
        rows += [
            ("with spring", f"{r['with_log']}  window [{ws}, {we}) {r['with_window_source']}"),
            ("E_with", f"{r['E_with']:.10g} J      P_with {r['P_with']:.6g} W"),
            ("ratio_measured", f"{_g(r['ratio_measured'], '.4%')} (E_with/E0, the paper's "
                               f"way)   {_g(r['ratio_measured_power'], '.4%')} (P_with/P0)"),
            ("deviation", f"{_g(r['deviation'], '+.1%')} (P_with/P_pred - 1)"),
        ]  # fmt: skip
    if r["note"]:
        rows.append(("note", r["note"]))
    w = max(len(a) for a, _ in rows)
    return "\n".join(f"{a:<{w}}  {b}" for a, b in rows) + "\n"


def plot_fit(*, log: Log, r: dict, path: Path) -> None:
    """PNG: torque against angle over the window, the fitted spring line, and the
    torque left for the motor."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s, e = r["window"]
    alpha, tau = log.alpha[s:e], log.tau[s:e]
    k = r["k"]
    a0 = r["alpha0"] if r["alpha0"] is not None else 0.0
    fig, ax = plt.subplots(figsize=(6.4, 4.8), dpi=120)
    ax.plot(alpha, tau, ".", ms=2, label="motor torque, no spring")
    grid = np.linspace(alpha.min(), alpha.max(), 50)
    ax.plot(
        grid,
        spring_torque(grid, k=k, alpha0=a0),
        "k-",
        label=f"spring -k(alpha - alpha0), k = {k:.3g}, alpha0 = {a0:.3g}",
    )
    ax.plot(
        alpha,
        tau - spring_torque(alpha, k=k, alpha0=a0),
        ".",
        ms=2,
        label="torque left for the motor",
    )
    ax.axhline(0.0, color="0.7", lw=0.8)
    ax.set_xlabel("knee angle alpha (rad)")
    ax.set_ylabel("knee torque (N*m)")
    ax.set_title(f"{Path(r['log']).name} [{s}, {e}): ratio_pred {r['ratio_pred']:.2%}")
    ax.legend(fontsize=8)
    fig.tight_layout()
    try:
        fig.savefig(path)
    except OSError as exc:
        raise ConfigError(f"--plot {path}: cannot write: {exc.strerror or exc}") from None
    finally:
        plt.close(fig)


def register(app: typer.Typer) -> None:
    """Add the ``fit`` command to ``app`` (idempotent: a second call does nothing)."""
    if any(c.name == "fit" for c in app.registered_commands):
        return

    @app.command("fit")
    def fit(
        log: Annotated[Path, typer.Argument(help="log CSV (header line, one row per sample)")],
        window: Annotated[
            str | None,
            typer.Option(help="sample window START:END (END excluded) [auto: whole steady cycles]"),
        ] = None,
        angle_col: Annotated[str | None, typer.Option(help="angle column, rad [auto]")] = None,
        torque_col: Annotated[
            str | None, typer.Option(help="motor torque column, N*m [auto]")
        ] = None,
        time_col: Annotated[str | None, typer.Option(help="time column, s [auto]")] = None,
        velocity_col: Annotated[
            str | None,
            typer.Option(
                help="angular velocity column, rad/s (electrical model) [auto, else d(alpha)/dt]"
            ),
        ] = None,
        dt: Annotated[
            float | None, typer.Option(help="sample period, s, for a log without a time column")
        ] = None,
        negate_torque: Annotated[
            bool, typer.Option("--negate-torque", help="the log's torque has the opposite sign")
        ] = False,
        k: Annotated[
            float | None, typer.Option("--k", help="fixed stiffness, N*m/rad: fit alpha0 only")
        ] = None,
        k_max: Annotated[
            float | None, typer.Option("--k-max", help="largest stiffness available, N*m/rad")
        ] = None,
        ref_range: Annotated[
            str | None, typer.Option("--ref-range", help="reachable equilibrium angles A:B, rad")
        ] = None,
        model: Annotated[str, typer.Option(help="energy model: joule or electrical")] = "joule",
        K: Annotated[float, typer.Option("--K", help="Joule-model constant")] = K_JOULE,
        regen: Annotated[
            bool, typer.Option("--regen/--no-regen", help="electrical model: the drive regenerates")
        ] = False,
        resistance: Annotated[
            float, typer.Option(help="electrical model: winding resistance R, ohm")
        ] = MOTOR_R,
        torque_constant: Annotated[
            float, typer.Option(help="electrical model: motor torque constant Kt, N*m/A")
        ] = MOTOR_KT,
        gear_ratio: Annotated[
            float, typer.Option(help="electrical model: gear ratio G (joint/motor torque)")
        ] = MOTOR_GEAR,
        with_log: Annotated[
            Path | None,
            typer.Option("--with", help="log recorded with the spring installed: measured energy"),
        ] = None,
        with_window: Annotated[
            str | None, typer.Option(help="window START:END of the --with log [auto]")
        ] = None,
        as_json: Annotated[bool, typer.Option("--json", help="print one JSON object")] = False,
        plot: Annotated[
            Path | None, typer.Option(help="write a PNG: torque vs angle, spring line, torque left")
        ] = None,
    ) -> None:
        """Energy-optimal parallel spring (k, alpha0) from a torque/angle log."""
        energy_model = _model(
            name=model,
            K=K,
            regen=regen,
            resistance=resistance,
            torque_constant=torque_constant,
            gear_ratio=gear_ratio,
        )
        bounds = None if ref_range is None else _range(ref_range, option="--ref-range")
        read = dict(
            angle_col=angle_col,
            torque_col=torque_col,
            time_col=time_col,
            velocity_col=velocity_col,
            dt=dt,
            negate_torque=negate_torque,
        )
        lg = read_log(log, **read)
        out, info = fit_log(
            log=lg, window=window, model=energy_model, k=k, k_max=k_max, ref_range=bounds
        )
        w_info = None
        if with_log is not None:
            w_info = measured_with(
                log2=read_log(with_log, **read), window=with_window, model=energy_model
            )
        elif with_window is not None:
            raise ConfigError("--with-window needs --with LOG2")
        r = report(log=lg, out=out, info=info, with_info=w_info)
        if plot is not None:
            plot_fit(log=lg, r=r, path=plot)
        if as_json:
            typer.echo(json.dumps(r, indent=2))
        else:
            typer.echo(table(r), nl=False)
