"""``aspring bench``: sim, log, params, set, apply (see ``docs/bench-protocol.md``).

``register(app)`` adds the ``bench`` sub-app to the main typer app. Run standalone
as ``python -m adaptive_spring.bench.cli bench ...`` (same commands). Errors are
``AspringError``: one line ``error: <message>`` on stderr, exit 2. Ctrl-C (or
SIGTERM) closes cleanly: ``bench sim`` exits 0, an interrupted ``bench log`` keeps
its CSV and .tlog, prints its summary and exits 130.
"""

from __future__ import annotations

import json
import signal
import sys
from pathlib import Path

import typer

from adaptive_spring.errors import AspringError

bench_app = typer.Typer(help="MAVLink bridge to the test stand, and a simulated stand.",
                        no_args_is_help=True)

CONNECT = typer.Option(..., "--connect", help="pymavlink connection string: tcp:HOST:PORT, "
                       "udpout:HOST:PORT, udpin:HOST:PORT, tcpin:HOST:PORT or DEVICE[,BAUD]")
KEY = typer.Option(None, "--key-file", help="MAVLink 2 signing key: 64 hex digits or a "
                   "passphrase (SHA-256)")
OUT = typer.Option(..., "--out", help="CSV to write; the .tlog goes beside it")
ASSIGNMENTS = typer.Argument(..., help="NAME=VALUE ...")
FIT_JSON = typer.Argument(..., help="output of `aspring fit --json`")
WAIT = typer.Option(10.0, "--wait", help="seconds to wait for the stand's heartbeat")


def _sigterm_as_interrupt() -> None:
    def handler(signum, frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, handler)


def _key(path: Path | None) -> bytes | None:
    from adaptive_spring.bench.link import load_key

    return None if path is None else load_key(path)


def _host(connect: str, key_file: Path | None, *, quiet: bool = True, **kw):
    from adaptive_spring.bench.client import Host

    return Host(connect, key=_key(key_file), quiet=quiet, **kw)


@bench_app.command()
def sim(
    listen: str = typer.Option(..., "--listen", help="connection string to serve on, e.g. "
                               "tcpin:127.0.0.1:5760, udpin:127.0.0.1:14550, /dev/ttyUSB0,115200"),
    speed: float = typer.Option(1.0, "--speed", help="stand time per wall time"),
    m: float = typer.Option(4.1, "--m", help="upper-body mass, kg"),
    T: float = typer.Option(1.88, "--T", help="period, s"),
    A: float = typer.Option(0.05, "--A", help="amplitude, m"),
    h0: float = typer.Option(0.2, "--h0", help="mean base height, m"),
    spring_k: float = typer.Option(0.0, "--spring-k", help="installed spring stiffness "
                                   "SPR_K, N*m/rad (0: spring disengaged)"),
    k_writable: bool = typer.Option(False, "--k-writable", help="SPR_K may be set (an "
                                    "adjustable spring); default read-only"),
    spring_ref: float = typer.Option(None, "--spring-ref", help="initial SPR_REF, rad"),
    key_file: Path = KEY,
    seconds: float = typer.Option(0.0, "--seconds", help="stop after this many wall "
                                  "seconds (0: run until Ctrl-C)"),
) -> None:
    """Run the simulated stand (the MuJoCo twin) on a MAVLink link."""
    from adaptive_spring.bench.sim import SimStand
    from adaptive_spring.experiment import Scenario

    scenario = Scenario(m=m, T=T, A=A, h0=h0)
    scenario.validate()
    _sigterm_as_interrupt()
    stand = SimStand(listen=listen, scenario=scenario, speed=speed, spring_k=spring_k,
                     k_writable=k_writable, spring_ref=spring_ref, key=_key(key_file))
    try:
        stand.run(seconds=seconds)
    except KeyboardInterrupt:
        stand.link.close()


@bench_app.command()
def log(
    connect: str = CONNECT,
    seconds: float = typer.Option(..., "--seconds", help="wall seconds to log, from the "
                                  "first telemetry frame"),
    out: Path = OUT,
    key_file: Path = KEY,
    wait: float = WAIT,
    as_json: bool = typer.Option(False, "--json", help="print the summary as JSON"),
    parser: str = typer.Option("resync", "--parser", hidden=True,
                               help="resync (default) or stock (pymavlink's, to compare)"),
) -> None:
    """Log the stand's telemetry at its rate into a CSV that `aspring fit` reads."""
    from adaptive_spring.bench.link import BenchError

    if parser not in ("resync", "stock"):
        raise BenchError(f"--parser must be resync or stock, got {parser!r}")
    if not seconds > 0:
        raise BenchError(f"--seconds must be > 0, got {seconds}")
    _sigterm_as_interrupt()
    host = _host(connect, key_file, tlog=out.with_suffix(".tlog"), parser=parser,
                 quiet=False)
    try:
        host.connect(timeout=wait)
        summary = host.record(out, seconds=seconds, parser=parser, wait=wait)
    except KeyboardInterrupt:
        host.close()
        raise typer.Exit(130) from None
    finally:
        host.close()
    print(json.dumps(summary.to_dict(), indent=2) if as_json else summary.text(), flush=True)
    if summary.interrupted:
        raise typer.Exit(130)
    if summary.rows == 0:
        raise BenchError(f"no telemetry received from {connect} within {wait:g} s")


@bench_app.command()
def params(
    connect: str = CONNECT,
    key_file: Path = KEY,
    wait: float = WAIT,
    as_json: bool = typer.Option(False, "--json", help="print name -> value as JSON"),
) -> None:
    """List the stand's parameters."""
    from adaptive_spring.bench import protocol as P

    host = _host(connect, key_file)
    try:
        host.connect(timeout=wait)
        values = host.read_params()
    finally:
        host.close()
    if as_json:
        print(json.dumps(values, indent=2))
        return
    for name, value in values.items():
        spec = P.PARAM_BY_NAME.get(name)
        unit = spec.unit if spec else ""
        print(f"{name:<14} {value:>12.7g} {unit}")


def _assignments(items: list[str]) -> list[tuple[str, float]]:
    from adaptive_spring.bench.link import BenchError

    out = []
    for item in items:
        name, sep, value = item.partition("=")
        try:
            if not sep or not name:
                raise ValueError
            out.append((name.strip(), float(value)))
        except ValueError:
            raise BenchError(f"expected NAME=VALUE, got {item!r}") from None
    return out


@bench_app.command("set")
def set_(
    assignments: list[str] = ASSIGNMENTS,
    connect: str = CONNECT,
    key_file: Path = KEY,
    wait: float = WAIT,
    no_check: bool = typer.Option(False, "--no-check", hidden=True,
                                  help="skip the host's limit check (to test the stand's)"),
) -> None:
    """Set parameters: checked against the stand's limits, acknowledged, read back."""
    pairs = _assignments(assignments)
    host = _host(connect, key_file)
    try:
        host.connect(timeout=wait)
        host.read_params()
        if not no_check:
            for name, value in pairs:  # refuse all before sending any
                host.check_value(name, value)
        for name, value in pairs:
            back = host.set_param(name, value, check=not no_check)
            print(f"{name} = {back:.9g} (acknowledged and read back)", flush=True)
    finally:
        host.close()


@bench_app.command()
def apply(
    fit_json: Path = FIT_JSON,
    connect: str = CONNECT,
    key_file: Path = KEY,
    wait: float = WAIT,
    clamp: bool = typer.Option(False, "--clamp", help="apply the nearest limit when "
                               "alpha0 is outside [SPR_REF_MIN, SPR_REF_MAX]"),
    as_json: bool = typer.Option(False, "--json", help="print what was applied as JSON"),
) -> None:
    """Apply a fitted spring (k, alpha0) to the stand, within its limits."""
    from adaptive_spring.bench.client import apply_fit, load_fit

    k, alpha0 = load_fit(fit_json)
    host = _host(connect, key_file)
    try:
        host.connect(timeout=wait)
        result = apply_fit(host, k=k, alpha0=alpha0, clamp=clamp)
    finally:
        host.close()
    if as_json:
        print(json.dumps(result, indent=2))
        return
    for note in result["notes"]:
        print(f"note: {note}")
    if result["k_applied"] is not None:
        print(f"SPR_K = {result['k_applied']:.9g} N*m/rad")
    print(f"SPR_REF = {result['SPR_REF']:.9g} rad (acknowledged and read back)")


def register(app: typer.Typer) -> None:
    """Add the ``bench`` sub-app to the main CLI (idempotent)."""
    if any(g.name == "bench" for g in app.registered_groups):
        return
    app.add_typer(bench_app, name="bench")


def main(argv: list[str] | None = None) -> int:
    """Standalone entry point with the main CLI's error conventions."""
    from typer.exceptions import TyperException

    app = typer.Typer(no_args_is_help=True, pretty_exceptions_enable=False,
                      add_completion=False)
    register(app)

    @app.callback()
    def _root() -> None:
        """aspring (bench commands only)."""

    try:
        rv = app(args=argv, prog_name="aspring", standalone_mode=False)
    except typer.Exit as e:
        return e.exit_code
    except (typer.Abort, KeyboardInterrupt):
        return 130
    except TyperException as e:
        msg = e.format_message().splitlines()
        print(f"error: {msg[0] if msg else type(e).__name__}", file=sys.stderr)
        return 2
    except AspringError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return rv if isinstance(rv, int) else 0

if __name__ == "__main__":
    sys.exit(main())
