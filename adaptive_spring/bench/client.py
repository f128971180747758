"""The host side of the bench: log telemetry, list, set and apply parameters.

Semantics:

- ``Host`` owns one ``Link`` (role "host"). Everything received goes through
  ``Host.pump``, which keeps the latest PARAM_VALUE of every parameter and hands
  telemetry frames to the active ``TelemetryLog``.
- Setting a parameter (``Host.set_param``): check it against the limits the stand
  advertises (SPR_REF within the stand's SPR_REF_MIN/MAX, the others within the
  ranges of ``protocol.PARAMS``; SPR_REF_MIN/MAX are read-only) and send nothing if
  it fails; drain stale PARAM_VALUE messages (a leftover echo must not be taken
  for the acknowledgement); send PARAM_SET and wait for a PARAM_VALUE with the new
  value (float32 compare) or a PARAM_ERROR, retrying up to ``retries`` times; then
  read it back with PARAM_REQUEST_READ. A refused set raises BenchError naming the
  stand's reason and its unchanged value. Sets not yet acknowledged are "pending"
  and are sent again when the link resumes after a loss.
- Logging (``TelemetryLog``): one CSV row per telemetry frame, written and flushed
  to the OS as it arrives (so a crash or kill of the logger loses nothing; fsync
  only at close: a periodic fsync can stall the receive loop), columns
  ``LOG_COLUMNS``. ``t`` is the
  stand's clock ``time_usec/1e6`` in s; if the stand's clock restarts (stand
  rebooted), a new ``segment`` begins and ``t`` is offset so that it keeps
  increasing by the wall time that passed, ``time_usec`` staying raw. A ``.tlog``
  (pymavlink format: big-endian u64 wall time in us + the frame) of every frame
  sent and received is written beside the CSV. Loss is reported from the stand's
  sequence numbers and from gaps in ``time_usec`` (a step > 1.5 telemetry periods).
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from adaptive_spring.bench import protocol as P
from adaptive_spring.bench.link import BenchError, Link
from adaptive_spring.bench.protocol import mavlink

LOG_COLUMNS = ("t", "alpha", "alpha_dot", "tau_motor", "servo", "spring_ref", "h",
               "time_usec", "seq", "segment")


def say(text: str) -> None:
    print(f"bench: {text}", file=sys.stderr, flush=True)


@dataclass
class LogSummary:
    """What a log run received. Times in s; see the module docstring."""

    csv: str
    tlog: str
    rows: int = 0
    seconds: float = 0.0
    seq_lost: int = 0
    time_gaps: int = 0
    gap_frames: int = 0
    largest_gap_s: float = 0.0
    segments: int = 0
    schema_mismatch: int = 0
    bad_frames: int = 0
    bad_crc: int = 0
    false_starts: int = 0
    garbage_bytes: int = 0
    rejected_signature: int = 0
    link_losses: list[dict] = field(default_factory=list)
    params: dict[str, float] = field(default_factory=dict)
    parser: str = "resync"
    interrupted: bool = False

    def to_dict(self) -> dict:
        d = dict(self.__dict__)
        d["rate_hz"] = self.rows / self.seconds if self.seconds > 0 else 0.0
        return d

    def text(self) -> str:
        d = self.to_dict()
        lines = [
            f"rows: {self.rows} in {self.seconds:.2f} s ({d['rate_hz']:.1f} Hz) -> {self.csv}",
            f"tlog: {self.tlog}",
            f"packet loss (sequence numbers): {self.seq_lost} frames",
            f"time_usec gaps: {self.time_gaps} ({self.gap_frames} frames missing, "
            f"largest {self.largest_gap_s * 1e3:.0f} ms)",
            f"bad frames: {self.bad_frames} ({self.bad_crc} CRC, {self.false_starts} false "
            f"starts), {self.garbage_bytes} garbage bytes skipped",
            f"link losses: {len(self.link_losses)}",
        ]
        if self.rejected_signature:
            lines.append(f"frames rejected for their signature: {self.rejected_signature}")
        if self.segments > 1:
            lines.append(f"stand clock restarted: {self.segments} segments")
        if self.interrupted:
            lines.append("interrupted")
        return "\n".join(lines)


class TelemetryLog:
    """CSV writer of telemetry frames, flushed per row; tracks gaps and segments."""

    def __init__(self, path: Path, *, period_s: float) -> None:
        self.path = path
        path.parent.mkdir(parents=True, exist_ok=True)
        self.f = open(path, "w", buffering=1 << 16)  # noqa: SIM115
        self.f.write(",".join(LOG_COLUMNS) + "\n")
        self.f.flush()
        self.period_us = period_s * 1e6
        self.rows = 0
        self.gaps = self.gap_frames = 0
        self.largest_gap_us = 0.0
        self.segment = 0
        self.offset = 0.0
        self.schema_mismatch = 0
        self._last_usec: int | None = None
        self._last_t = 0.0
        self._last_wall = 0.0

    def add(self, m) -> None:
        if m.array_id != P.SCHEMA_VERSION:
            if self.schema_mismatch == 0:
                say(f"telemetry schema {m.array_id} is not {P.SCHEMA_VERSION}: frames skipped")
            self.schema_mismatch += 1
            return
        now = time.monotonic()
        usec = int(m.time_usec)
        if self._last_usec is not None:
            step = usec - self._last_usec
            if step <= 0:  # the stand's clock restarted
                self.segment += 1
                self.offset = self._last_t + (now - self._last_wall) - usec / 1e6
                say(f"stand clock restarted (segment {self.segment})")
            elif step > 1.5 * self.period_us:
                self.gaps += 1
                self.gap_frames += max(0, round(step / self.period_us) - 1)
                self.largest_gap_us = max(self.largest_gap_us, step)
        self._last_usec = usec
        t = usec / 1e6 + self.offset
        self._last_t, self._last_wall = t, now
        d = m.data
        vals = [d[P.TEL_INDEX[n]] for n in ("alpha", "alpha_dot", "tau_motor", "servo",
                                            "spring_ref", "h")]
        self.f.write(f"{t:.6f}," + ",".join(f"{v:.9g}" for v in vals)
                     + f",{usec},{m.get_seq()},{self.segment}\n")
        self.f.flush()  # a crash of this process loses nothing that was received
        self.rows += 1

    def close(self) -> None:
        if not self.f.closed:
            self.f.flush()
            os.fsync(self.f.fileno())
            self.f.close()


class Host:
    """The host end of a bench link (see the module docstring)."""

    def __init__(self, url: str, *, key: bytes | None = None, tlog: Path | None = None,
                 parser: str = "resync", quiet: bool = False) -> None:
        self.quiet = quiet
        self.link = Link(url, role="host", key=key, tlog=tlog, parser=parser,
                         on_event=self._event)
        self.params: dict[str, float] = {}
        self.param_count: int | None = None
        self.pending: dict[str, float] = {}
        self.log: TelemetryLog | None = None
        self.losses: list[dict] = []
        self.last_telemetry: mavlink.MAVLink_message | None = None
        self._resumed = False

    def _event(self, kind: str, info: str) -> None:
        if kind == "lost":
            self.losses.append({"at_unix": time.time(), "reason": info})
            say(f"link lost: {info}")
        else:
            if self.losses:
                self.losses[-1]["resumed_unix"] = time.time()
                self._resumed = True
            if self.losses or not self.quiet:
                say(f"link up: {info}")

    # -- message pump --------------------------------------------------------------
    def pump(self, timeout: float) -> list:
        msgs = self.link.poll(timeout)
        out = []
        for m in msgs:
            if not m.aspring_ok:
                continue
            t = m.get_type()
            if t == "DEBUG_FLOAT_ARRAY" and m.name == P.TEL_NAME:
                self.last_telemetry = m
                if self.log is not None:
                    self.log.add(m)
            elif t == "PARAM_VALUE":
                self.params[m.param_id] = float(m.param_value)
                self.param_count = m.param_count
            out.append(m)
        if self._resumed:
            self._resumed = False
            self._on_resume()
        return out

    def _on_resume(self) -> None:
        """After a link loss: re-read the parameters, re-send pending setpoints."""
        say("re-reading parameters")
        self.link.send(mavlink.MAVLink_param_request_list_message(
            P.STAND_SYSID, P.STAND_COMPID))
        for name, value in self.pending.items():
            say(f"re-sending pending {name}={value:.9g}")
            self._send_set(name, value)

    def connect(self, *, timeout: float = 10.0) -> None:
        end = time.monotonic() + timeout
        while not self.link.up and time.monotonic() < end:
            self.pump(0.05)
        if not self.link.up:
            if self.link.stats.rejected:
                raise BenchError(f"{self.link.stats.rejected} frames from the stand on "
                                 f"{self.link.url} failed the signature check: wrong "
                                 "--key-file?")
            raise BenchError(f"no heartbeat from the stand on {self.link.url} within "
                             f"{timeout:g} s")

    def close(self) -> None:
        if self.log is not None:
            self.log.close()
        self.link.close()

    # -- parameters ------------------------------------------------------------------
    def read_params(self, *, timeout: float = 1.0, retries: int = 3) -> dict[str, float]:
        """All parameters: REQUEST_LIST, then REQUEST_READ for any missing index."""
        got: dict[int, str] = {}
        self.link.send(mavlink.MAVLink_param_request_list_message(
            P.STAND_SYSID, P.STAND_COMPID))
        for attempt in range(retries + 1):
            end = time.monotonic() + timeout
            while time.monotonic() < end:
                for m in self.pump(0.02):
                    if m.get_type() == "PARAM_VALUE":
                        got[m.param_index] = m.param_id
                if self.param_count is not None and len(got) >= self.param_count:
                    return dict(self.params)
            if attempt == retries:
                break
            if self.param_count is None:
                self.link.send(mavlink.MAVLink_param_request_list_message(
                    P.STAND_SYSID, P.STAND_COMPID))
            else:
                for i in set(range(self.param_count)) - set(got):
                    self.link.send(mavlink.MAVLink_param_request_read_message(
                        P.STAND_SYSID, P.STAND_COMPID, b"", i))
        raise BenchError(f"parameter list incomplete after {retries + 1} tries: got "
                         f"{len(got)} of {self.param_count if self.param_count else '?'}")

    def check_value(self, name: str, value: float) -> None:
        """Refuse (BenchError) a set outside the advertised limits; nothing is sent."""
        if not self.params:
            self.read_params()
        if name not in self.params:
            raise BenchError(f"the stand has no parameter {name!r} "
                             f"(it has {', '.join(sorted(self.params))})")
        if not math.isfinite(value):
            raise BenchError(f"{name}={value}: not a finite number")
        spec = P.PARAM_BY_NAME.get(name)
        if name in ("SPR_REF_MIN", "SPR_REF_MAX"):
            raise BenchError(f"{name} is read-only (the stand's limit); nothing sent")
        if name == "SPR_REF":
            lo, hi = self.params["SPR_REF_MIN"], self.params["SPR_REF_MAX"]
        elif spec is not None:
            lo, hi = spec.lo, spec.hi
        else:
            return
        if not P.in_range(value, lo, hi):
            unit = spec.unit if spec else ""
            raise BenchError(f"{name}={value:g} {unit} is outside the stand's limits "
                             f"[{lo:.6g}, {hi:.6g}]; nothing sent")

    def _send_set(self, name: str, value: float) -> None:
        self.link.send(mavlink.MAVLink_param_set_message(
            P.STAND_SYSID, P.STAND_COMPID, P.param_id(name), value,
            mavlink.MAV_PARAM_TYPE_REAL32))

    def _drain(self, *, quiet_s: float = 0.05, max_s: float = 0.5) -> None:
        """Discard what is queued (stale PARAM_VALUE echoes) until the line is quiet
        of parameter traffic for ``quiet_s``."""
        end = time.monotonic() + max_s
        last = time.monotonic()
        while time.monotonic() < end and time.monotonic() - last < quiet_s:
            for m in self.pump(0.01):
                if m.get_type() in ("PARAM_VALUE", "PARAM_ERROR"):
                    last = time.monotonic()

    def set_param(self, name: str, value: float, *, check: bool = True, retries: int = 3,
                  timeout: float = 1.0) -> float:
        """Set one parameter; returns the read-back value (float32)."""
        if check:
            self.check_value(name, value)
        self._drain()
        self.pending[name] = value
        acked = False
        for _ in range(retries):
            self._send_set(name, value)
            end = time.monotonic() + timeout
            while time.monotonic() < end and not acked:
                batch = self.pump(0.02)
                for i, m in enumerate(batch):
                    t = m.get_type()
                    if t == "PARAM_ERROR" and m.param_id == name:
                        self.pending.pop(name, None)
                        self._refused(name, value, m.error, batch[i + 1:])
                    if (t == "PARAM_VALUE" and m.param_id == name
                            and P.f32_close(m.param_value, value)):
                        acked = True
            if acked:
                break
        if not acked:
            raise BenchError(f"no acknowledgement of {name}={value:g} after {retries} tries")
        self.pending.pop(name, None)
        back = self.read_param(name, timeout=timeout, retries=retries)
        if not P.f32_close(back, value):
            raise BenchError(f"{name}: set {value:.9g} but read back {back:.9g}")
        return back

    def _refused(self, name: str, value: float, code: int, rest: list) -> None:
        """Raise for a PARAM_ERROR, after waiting briefly for the unchanged value."""
        end = time.monotonic() + 0.5
        unchanged = None
        while time.monotonic() < end and unchanged is None:
            for m in rest or self.pump(0.02):
                if m.get_type() == "PARAM_VALUE" and m.param_id == name:
                    unchanged = float(m.param_value)
            rest = []
        why = P.PARAM_ERROR_TEXT.get(code, f"error {code}")
        tail = f"; value on the stand unchanged: {unchanged:.9g}" if unchanged is not None else ""
        raise BenchError(f"stand refused {name}={value:.9g}: {why}{tail}")

    def read_param(self, name: str, *, timeout: float = 1.0, retries: int = 3) -> float:
        for _ in range(retries):
            self.link.send(mavlink.MAVLink_param_request_read_message(
                P.STAND_SYSID, P.STAND_COMPID, P.param_id(name), -1))
            end = time.monotonic() + timeout
            while time.monotonic() < end:
                for m in self.pump(0.02):
                    if m.get_type() == "PARAM_VALUE" and m.param_id == name:
                        return float(m.param_value)
                    if m.get_type() == "PARAM_ERROR" and m.param_id == name:
                        raise BenchError(f"cannot read {name}: "
                                         f"{P.PARAM_ERROR_TEXT.get(m.error, m.error)}")
        raise BenchError(f"no PARAM_VALUE for {name} after {retries} tries")

    # -- logging -----------------------------------------------------------------------
    def record(self, out: Path, *, seconds: float, parser: str = "resync",
               wait: float = 10.0) -> LogSummary:
        """Log telemetry for ``seconds`` of wall time from the first frame (given up,
        with no rows, if no frame arrives within ``wait`` s)."""
        try:
            self.read_params()
        except BenchError as e:
            say(f"warning: {e}")
        rate = self.params.get("TEL_RATE", P.CONTROL_RATE_HZ) or P.CONTROL_RATE_HZ
        tlog = out.with_suffix(".tlog")
        summary = LogSummary(csv=str(out), tlog=str(tlog), params=dict(self.params),
                             parser=parser)
        self.log = TelemetryLog(out, period_s=1.0 / rate)
        first = None
        start = time.monotonic()
        try:
            while first is None or time.monotonic() - first < seconds:
                self.pump(0.05)
                if first is None:
                    if self.log.rows:
                        first = time.monotonic()
                    elif time.monotonic() - start > wait:
                        break
        except KeyboardInterrupt:
            summary.interrupted = True
        finally:
            self.log.close()
            lg, st = self.log, self.link.parser_stats
            summary.rows = lg.rows
            summary.seconds = (time.monotonic() - first) if first else 0.0
            summary.seq_lost = self.link.stats.seq_lost
            summary.time_gaps, summary.gap_frames = lg.gaps, lg.gap_frames
            summary.largest_gap_s = lg.largest_gap_us / 1e6
            summary.segments = lg.segment + 1
            summary.schema_mismatch = lg.schema_mismatch
            summary.bad_frames, summary.bad_crc = st.bad_frames, st.bad_crc
            summary.false_starts, summary.garbage_bytes = st.false_starts, st.garbage_bytes
            summary.rejected_signature = self.link.stats.rejected
            summary.link_losses = list(self.losses)
        return summary


def load_fit(path: Path) -> tuple[float, float]:
    """(k, alpha0) from ``aspring fit --json`` output."""
    try:
        d = json.loads(Path(path).read_text())
    except OSError as e:
        raise BenchError(f"cannot read {path}: {e.strerror}") from None
    except json.JSONDecodeError as e:
        raise BenchError(f"{path} is not JSON: {e.msg} at line {e.lineno}") from None
    if isinstance(d, dict) and "fit" in d and isinstance(d["fit"], dict) and "k" not in d:
        d = d["fit"]
    try:
        k, a0 = float(d["k"]), float(d["alpha0"])
    except (KeyError, TypeError, ValueError):
        raise BenchError(f"{path}: needs numeric keys 'k' and 'alpha0' "
                         "(the output of `aspring fit --json`)") from None
    if not (math.isfinite(k) and math.isfinite(a0)):
        raise BenchError(f"{path}: k={k}, alpha0={a0} must be finite")
    return k, a0


def apply_fit(host: Host, *, k: float, alpha0: float, clamp: bool) -> dict:
    """Apply a fitted spring within the stand's limits; returns what was applied.

    SPR_K is set only if it differs (float32) from k; if the stand refuses it as
    read-only, only the equilibrium is applied (and said so). alpha0 outside
    [SPR_REF_MIN, SPR_REF_MAX] is refused unless ``clamp``; then the nearest limit is
    applied and reported.
    """
    params = host.read_params()
    lo, hi = params["SPR_REF_MIN"], params["SPR_REF_MAX"]
    notes: list[str] = []
    ref = alpha0
    if not P.in_range(alpha0, lo, hi):
        if not clamp:
            raise BenchError(f"fitted alpha0={alpha0:.6g} rad is outside the stand's "
                             f"[SPR_REF_MIN, SPR_REF_MAX] = [{lo:.6g}, {hi:.6g}]; nothing "
                             "applied (use --clamp to apply the nearest limit)")
        ref = min(max(alpha0, lo), hi)
        notes.append(f"alpha0={alpha0:.6g} rad clamped to {ref:.6g} rad")
    result: dict = {"k_fit": k, "alpha0_fit": alpha0, "k_applied": None, "SPR_REF": None}
    k_now = params.get("SPR_K")
    if k_now is not None and P.f32_close(k_now, k):
        result["k_applied"] = k_now
    else:
        try:
            result["k_applied"] = host.set_param("SPR_K", k)
        except BenchError as e:
            if "read-only" not in str(e):
                raise
            notes.append(f"SPR_K is read-only on this stand ({k_now:g} N*m/rad) and differs "
                         f"from the fitted k={k:.6g} N*m/rad: applied only the equilibrium")
    result["SPR_REF"] = host.set_param("SPR_REF", ref)
    result["notes"] = notes
    return result
