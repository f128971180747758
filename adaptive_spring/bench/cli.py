"""``aspring bench``: sim, log, params, set, apply (see ``docs/bench-protocol.md``).

``register(app)`` adds the ``bench`` sub-app to the main typer app; errors are
``AspringError`` subclasses that ``adaptive_spring.cli.main`` prints as one line
``error: <message>`` (exit 2). Every number option is checked by name (finite, in
range) before anything is opened. Ctrl-C (or SIGTERM) closes cleanly: ``bench sim``
exits 0, an interrupted ``bench log`` keeps its CSV and .tlog, prints its summary and
exits 130. ``bench log`` exits 2 when the stand reports a fault or the log cannot be
written (the rows written so far are kept).
"""

from __future__ import annotations

import json
import math
import signal
from pathlib import Path
from typing import Annotated

import typer

from adaptive_spring.bench import protocol as P
from adaptive_spring.bench.protocol import BenchError
from adaptive_spring.scenario import Scenario, scenario_options

SIM_FIELDS = ("m", "T", "A", "h0")  # the task; the stand keeps the default numerics

bench_app = typer.Typer(help="MAVLink bridge to the test stand, and a simulated stand.",
                        no_args_is_help=True)

Connect = Annotated[str, typer.Option(
    "--connect", help="pymavlink connection string: tcp:HOST:PORT, udpout:HOST:PORT, "
    "udpin:HOST:PORT, tcpin:HOST:PORT or DEVICE[,BAUD]")]
KeyFile = Annotated[Path | None, typer.Option(
    "--key-file", help="MAVLink 2 signing key: 64 hex digits or a passphrase (SHA-256)")]
Wait = Annotated[float, typer.Option("--wait", help="seconds to wait for the stand's "
                                     "heartbeat")]
Target = Annotated[str | None, typer.Option(
    "--target", help="the stand's SYS:COMP, where a link carries several "
    "[the first stand heard]")]
AsJson = Annotated[bool, typer.Option("--json", help="print the result as JSON")]


def _number(option: str, value: float, *, lo: float = -math.inf, lo_open: bool = False,
            hi: float = math.inf) -> float:
    """``value`` if finite and within [lo, hi] (lo excluded with ``lo_open``)."""
    low_ok = value > lo if lo_open else value >= lo
    if not (math.isfinite(value) and low_ok and value <= hi):
        bound = (f" {'>' if lo_open else '>='} {lo:g}" if math.isfinite(lo) else "")
        bound += f" and <= {hi:g}" if math.isfinite(hi) else ""
        raise BenchError(f"{option} must be a finite number{bound}, got {value}")
    return value


def _sigterm_as_interrupt() -> None:
    def handler(signum, frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, handler)


def _key(path: Path | None) -> bytes | None:
    from adaptive_spring.bench.signing import load_key

    return None if path is None else load_key(path)


def _host(connect: str, key_file: Path | None, target: str | None, wait: float, *,
          quiet: bool = True, **kw):
    from adaptive_spring.bench.host import Host

    _number("--wait", wait, lo=0, lo_open=True, hi=1e6)
    tgt = P.parse_target(target) if target is not None else None
    return Host(connect, key=_key(key_file), quiet=quiet, target=tgt, **kw)


@bench_app.command()
@scenario_options(only=SIM_FIELDS)
def sim(
    listen: Annotated[str, typer.Option(
        "--listen", help="connection string to serve on, e.g. tcpin:127.0.0.1:5760, "
        "udpin:127.0.0.1:14550, /dev/ttyUSB0,115200")],
    speed: Annotated[float, typer.Option("--speed", help="stand time per wall time")] = 1.0,
    # -- the stand ----------------------------------------------------------------------
    spring_k: Annotated[float, typer.Option(
        "--spring-k", help="installed spring stiffness SPR_K, N*m/rad (0: spring "
        "disengaged)")] = 0.0,
    k_writable: Annotated[bool, typer.Option(
        "--k-writable", help="SPR_K may be set (an adjustable spring); default "
        "read-only")] = False,
    spring_ref: Annotated[float | None, typer.Option(
        "--spring-ref", help="initial SPR_REF, rad")] = None,
    key_file: KeyFile = None,
    seconds: Annotated[float, typer.Option(
        "--seconds", help="stop after this many wall seconds (0: run until Ctrl-C)")] = 0.0,
    sysid: Annotated[int, typer.Option("--sysid", help="the stand's MAVLink system id",
                                       min=1, max=255)] = P.STAND_SYSID,
    compid: Annotated[int, typer.Option("--compid", help="the stand's MAVLink component "
                                        "id", min=1, max=255)] = P.STAND_COMPID,
    *,
    scenario: Scenario,  # from the schema's options (--m, --T, --A, --h0), validated
) -> None:
    """Run the simulated stand (the MuJoCo twin) on a MAVLink link."""
    from adaptive_spring.bench.stand import SimStand

    _number("--speed", speed, lo=0, lo_open=True, hi=1e3)
    _number("--seconds", seconds, lo=0, hi=1e9)
    _number("--spring-k", spring_k)
    if spring_ref is not None:
        _number("--spring-ref", spring_ref)
    key = _key(key_file)
    _sigterm_as_interrupt()
    stand = SimStand(listen=listen, scenario=scenario, speed=speed, spring_k=spring_k,
                     k_writable=k_writable, spring_ref=spring_ref, key=key,
                     ids=(sysid, compid))
    stand.run(seconds=seconds)


@bench_app.command()
def log(
    connect: Connect,
    seconds: Annotated[float, typer.Option(
        "--seconds", help="wall seconds to log, from the first telemetry frame")],
    out: Annotated[Path, typer.Option("--out", help="CSV to write; the .tlog goes "
                                      "beside it")],
    key_file: KeyFile = None,
    wait: Wait = 10.0,
    as_json: AsJson = False,
    parser: Annotated[str, typer.Option(
        "--parser", hidden=True, help="resync (default) or stock (pymavlink's, to "
        "compare)")] = "resync",
    target: Target = None,
) -> None:
    """Log the stand's telemetry at its rate into a CSV that `aspring fit` reads."""
    from adaptive_spring.bench.record import open_outputs

    if parser not in ("resync", "stock"):
        raise BenchError(f"--parser must be resync or stock, got {parser!r}")
    _number("--seconds", seconds, lo=0, lo_open=True, hi=1e9)
    host = _host(connect, key_file, target, wait, parser=parser, quiet=False)
    csv = None
    try:
        csv, tlog = open_outputs(out)  # before connecting: a bad --out loses no session
        host.link.attach_tlog(tlog)
        _sigterm_as_interrupt()
        host.connect(timeout=wait)
        summary = host.record(csv, path=out, tlog_path=out.with_suffix(".tlog"),
                              seconds=seconds, parser=parser, wait=wait)
    finally:
        host.close()
        if csv is not None:
            csv.close()
    typer.echo(json.dumps(summary.to_dict(), indent=2) if as_json else summary.text())
    if summary.fault:
        raise P.StandFault(f"the stand {summary.stand} reports a fault: {summary.fault} "
                           f"({summary.rows} rows logged to {out})")
    if summary.write_error:
        raise BenchError(summary.write_error)
    if summary.interrupted:
        raise typer.Exit(130)
    if summary.rows == 0:
        raise BenchError(f"no telemetry received from {connect} within {wait:g} s")


@bench_app.command()
def params(connect: Connect, key_file: KeyFile = None, wait: Wait = 10.0,
           as_json: AsJson = False, target: Target = None) -> None:
    """List the stand's parameters."""
    host = _host(connect, key_file, target, wait)
    try:
        host.connect(timeout=wait)
        values = host.read_params()
    finally:
        host.close()
    if as_json:
        typer.echo(json.dumps(values, indent=2))
        return
    for name, value in values.items():
        spec = P.PARAM_BY_NAME.get(name)
        unit = spec.unit if spec else ""
        typer.echo(f"{name:<14} {value:>12.7g} {unit}")


def _assignments(items: list[str]) -> list[tuple[str, float]]:
    out = []
    for item in items:
        name, sep, value = item.partition("=")
        try:
            if not sep or not name.strip():
                raise ValueError
            out.append((name.strip(), float(value)))
        except ValueError:
            raise BenchError(f"expected NAME=VALUE with a number, got {item!r}") from None
    return out


@bench_app.command("set")
def set_(
    assignments: Annotated[list[str], typer.Argument(help="NAME=VALUE ...")],
    connect: Connect,
    key_file: KeyFile = None,
    wait: Wait = 10.0,
    no_check: Annotated[bool, typer.Option(
        "--no-check", hidden=True, help="skip the host's limit check (to test the "
        "stand's)")] = False,
    target: Target = None,
) -> None:
    """Set parameters: checked against the stand's limits, acknowledged, read back."""
    pairs = _assignments(assignments)
    host = _host(connect, key_file, target, wait)
    try:
        host.connect(timeout=wait)
        host.read_params()
        if not no_check:
            for name, value in pairs:  # refuse all before sending any
                host.check_value(name, value)
        for name, value in pairs:
            back = host.set_param(name, value, check=not no_check)
            typer.echo(f"{name} = {back:.9g} (acknowledged and read back)")
    finally:
        host.close()


@bench_app.command()
def apply(
    fit_json: Annotated[Path, typer.Argument(help="output of `aspring fit --json`")],
    connect: Connect,
    key_file: KeyFile = None,
    wait: Wait = 10.0,
    clamp: Annotated[bool, typer.Option(
        "--clamp", help="apply the nearest limit when alpha0 is outside [SPR_REF_MIN, "
        "SPR_REF_MAX]")] = False,
    as_json: AsJson = False,
    target: Target = None,
) -> None:
    """Apply a fitted spring (k, alpha0) to the stand, within its limits."""
    from adaptive_spring.bench.apply import apply_fit, load_fit

    k, alpha0 = load_fit(fit_json)
    host = _host(connect, key_file, target, wait)
    try:
        host.connect(timeout=wait)
        result = apply_fit(host, k=k, alpha0=alpha0, clamp=clamp)
    finally:
        host.close()
    if as_json:
        typer.echo(json.dumps(result, indent=2))
        return
    for note in result["notes"]:
        typer.echo(f"note: {note}")
    if result["k_applied"] is not None:
        typer.echo(f"SPR_K = {result['k_applied']:.9g} N*m/rad")
    typer.echo(f"SPR_REF = {result['SPR_REF']:.9g} rad (acknowledged and read back)")


def register(app: typer.Typer) -> None:
    """Add the ``bench`` sub-app to the main CLI (idempotent)."""
    if any(g.name == "bench" for g in app.registered_groups):
        return
    app.add_typer(bench_app, name="bench")
