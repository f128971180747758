"""A MAVLink 2 link: transports, a resyncing parser, signing, heartbeats, link loss.

Transports take pymavlink connection strings (only these):

- ``tcp:HOST:PORT`` connect; ``tcpin:HOST:PORT`` listen, any number of peers, each
  gets everything sent;
- ``udpin:HOST:PORT`` (also ``udp:``) bind and send to every address heard from in
  the last 3 s; ``udpout:HOST:PORT`` send to HOST:PORT (it sends first, so a
  ``udpin`` peer learns it);
- anything else is a serial device ``DEVICE[,BAUD]`` (8N1, default 115200 baud).

A port of 0 in a listening URL binds a free port; ``Link.url`` then names it.

Why not ``mavutil``: its TCP client busy-loops on EOF (``recv`` returns b"" forever
while ``select`` reports the socket readable) and prints to stdout; its parser
throws away up to ~280 bytes of good frames after a false start byte (it trusts
the false length byte and consumes that many bytes); and pymavlink's
``check_signature`` stores a stream's timestamp *before* checking the signature,
so one forged frame with a future timestamp locks the genuine sender out of that
link id. This module keeps pymavlink for packing, CRC and decoding, and fixes the
three:

- EOF or a reset on a stream closes the transport; ``Link`` reopens it with back-off.
- ``ResyncParser`` checks each candidate header (incompat flags, known message id,
  plausible length) before waiting for its payload, and after a failed CRC it
  resumes the search one byte after the false start instead of after the frame.
- ``verify_signature`` checks the HMAC first and only then updates the stream's
  timestamp, so forged frames change no state.

Times are ``time.monotonic()`` seconds unless a name says otherwise.
"""

from __future__ import annotations

import errno
import hashlib
import os
import select
import socket
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from adaptive_spring.bench import protocol as P
from adaptive_spring.bench.protocol import mavlink
from adaptive_spring.errors import AspringError


class BenchError(AspringError):
    """A bench command failed: bad URL, no stand, refused parameter, ..."""


class LinkLost(BenchError):
    """The peer stopped sending heartbeats (or closed the stream)."""


# -- transports ---------------------------------------------------------------------
Chunks = list[tuple[object, bytes]]  # (source, bytes): one parser per source


class Transport:
    """Byte pipe with select()-able fds. ``read`` returns (source, bytes) chunks, none
    when nothing is there; it raises EOFError when the stream ended (peer closed,
    device gone); a server raises it only when its last peer left."""

    url: str

    def fds(self) -> list[int]:  # empty: nothing to wait on (e.g. not connected)
        raise NotImplementedError

    def read(self) -> Chunks:
        raise NotImplementedError

    def write(self, data: bytes) -> None:
        raise NotImplementedError

    def close(self) -> None:
        raise NotImplementedError

    @property
    def connected(self) -> bool:
        return True


def _hostport(rest: str, url: str) -> tuple[str, int]:
    host, sep, port = rest.rpartition(":")
    if not sep or not host or not port.isdigit():
        raise BenchError(f"bad connection string {url!r}: expected HOST:PORT after the scheme")
    return host, int(port)


class TcpClient(Transport):
    """``tcp:HOST:PORT``. Connection attempts are non-blocking, retried at most every
    ``retry_s``."""

    def __init__(self, host: str, port: int, *, retry_s: float = 0.25) -> None:
        self.addr = (host, port)
        self.url = f"tcp:{host}:{port}"
        self.retry_s = retry_s
        self.sock: socket.socket | None = None
        self._up = False
        self._next_try = 0.0
        self._txbuf = bytearray()
        self.poll_connect()

    def poll_connect(self) -> None:
        if self._up:
            return
        if self.sock is not None:  # connection in progress: done yet?
            _, w, _ = select.select([], [self.sock], [], 0)
            if not w:
                return
            err = self.sock.getsockopt(socket.SOL_SOCKET, socket.SO_ERROR)
            if err == 0:
                self._up = True
            else:
                self.sock.close()
                self.sock = None
            return
        if time.monotonic() < self._next_try:
            return
        self._next_try = time.monotonic() + self.retry_s
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.sock.setblocking(False)
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        err = self.sock.connect_ex(self.addr)
        if err == 0:
            self._up = True
        elif err not in (errno.EINPROGRESS, errno.EALREADY, errno.EWOULDBLOCK):
            self.sock.close()
            self.sock = None

    @property
    def connected(self) -> bool:
        return self._up

    def fds(self) -> list[int]:
        return [self.sock.fileno()] if (self.sock is not None and self._up) else []

    def read(self) -> Chunks:
        if not self._up:
            self.poll_connect()
            return []
        assert self.sock is not None
        try:
            data = self.sock.recv(65536)
        except BlockingIOError:
            return []
        except OSError as e:
            raise EOFError(f"{self.url}: {e.strerror}") from None
        if not data:  # readable and empty: EOF (stock pymavlink spins here)
            raise EOFError(f"{self.url}: connection closed by peer")
        return [(None, data)]

    def write(self, data: bytes) -> None:
        if not self._up:
            return
        assert self.sock is not None
        self._txbuf += data
        try:
            n = self.sock.send(self._txbuf)
            del self._txbuf[:n]
        except BlockingIOError:
            pass
        except OSError:
            self._txbuf.clear()
            return  # the next read reports the EOF
        if len(self._txbuf) > 65536:  # peer not reading: drop the oldest bytes
            del self._txbuf[: len(self._txbuf) - 65536]

    def close(self) -> None:
        if self.sock is not None:
            self.sock.close()
        self.sock, self._up = None, False


class TcpServer(Transport):
    """``tcpin:HOST:PORT``: any number of peers (as a companion computer's router
    offers); everything written goes to all of them."""

    def __init__(self, host: str, port: int) -> None:
        self.listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self.listener.bind((host, port))
        except OSError as e:
            self.listener.close()
            raise BenchError(f"cannot listen on tcpin:{host}:{port}: {e.strerror}") from None
        self.listener.listen(8)
        self.listener.setblocking(False)
        self.url = f"tcpin:{host}:{self.listener.getsockname()[1]}"
        self.peers: list[socket.socket] = []

    @property
    def connected(self) -> bool:
        return bool(self.peers)

    def fds(self) -> list[int]:
        return [self.listener.fileno()] + [p.fileno() for p in self.peers]

    def read(self) -> Chunks:
        while True:
            try:
                s, _ = self.listener.accept()
            except (BlockingIOError, OSError):
                break
            s.setblocking(False)
            s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self.peers.append(s)
        out: Chunks = []
        gone = []
        for p in self.peers:
            try:
                data = p.recv(65536)
            except BlockingIOError:
                continue
            except OSError:
                data = b""
            if data:
                out.append((p.fileno(), data))
            else:
                gone.append(p)
        for p in gone:
            self._drop(p)
        if gone and not self.peers and not out:
            raise EOFError(f"{self.url}: peer closed the connection")
        return out

    def _drop(self, p: socket.socket) -> None:
        self.peers.remove(p)
        p.close()

    def write(self, data: bytes) -> None:
        for p in list(self.peers):
            try:
                p.send(data)  # a full socket buffer drops the frame (telemetry is lossy)
            except BlockingIOError:
                pass
            except OSError:
                self._drop(p)

    def close(self) -> None:
        for p in self.peers:
            p.close()
        self.peers = []
        self.listener.close()


class Udp(Transport):
    """``udpin`` binds and sends to every address heard from in the last
    ``LINK_TIMEOUT_S``; ``udpout`` sends to a fixed peer."""

    def __init__(self, host: str, port: int, *, listen: bool) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.listen = listen
        self.peers: dict[tuple[str, int], float] = {}
        if listen:
            try:
                self.sock.bind((host, port))
            except OSError as e:
                self.sock.close()
                raise BenchError(f"cannot bind udpin:{host}:{port}: {e.strerror}") from None
            self.url = f"udpin:{host}:{self.sock.getsockname()[1]}"
        else:
            self.dest = (host, port)
            self.url = f"udpout:{host}:{port}"
        self.sock.setblocking(False)

    def _live(self) -> list[tuple[str, int]]:
        if not self.listen:
            return [self.dest]
        old = time.monotonic() - P.LINK_TIMEOUT_S
        return [a for a, t in self.peers.items() if t >= old]

    @property
    def connected(self) -> bool:
        return bool(self._live())

    def forget_peers(self) -> None:
        self.peers.clear()

    def fds(self) -> list[int]:
        return [self.sock.fileno()]

    def read(self) -> Chunks:
        out: Chunks = []
        while True:  # take every queued datagram
            try:
                data, addr = self.sock.recvfrom(65536)
            except OSError:  # EAGAIN, or ECONNREFUSED from an earlier send on loopback
                break
            if self.listen:
                self.peers[addr] = time.monotonic()
            out.append((addr, data))
        return out

    def write(self, data: bytes) -> None:
        for addr in self._live():
            try:
                self.sock.sendto(data, addr)
            except OSError:
                pass  # nobody listening (ECONNREFUSED on loopback) or buffer full

    def close(self) -> None:
        self.sock.close()


class Serial(Transport):
    """A serial device (``DEVICE[,BAUD]``) in raw 8N1, read and written non-blocking."""

    def __init__(self, device: str, baud: int) -> None:
        import serial  # pyserial, imported lazily: only serial links need it

        self.device, self.baud = device, baud
        self.url = f"{device},{baud}"
        try:
            self.port = serial.Serial(device, baud, timeout=0, write_timeout=0,
                                      rtscts=False, dsrdtr=False, xonxoff=False)
        except (serial.SerialException, OSError, ValueError) as e:
            raise BenchError(f"cannot open serial device {device}: {e}") from None
        self.port.reset_input_buffer()  # stale bytes from before we opened it
        self.fd = self.port.fileno()
        os.set_blocking(self.fd, False)

    def fds(self) -> list[int]:
        return [self.fd]

    def read(self) -> Chunks:
        try:
            data = os.read(self.fd, 65536)
        except BlockingIOError:
            return []
        except OSError as e:
            raise EOFError(f"{self.device}: {e.strerror}") from None
        if not data:
            raise EOFError(f"{self.device}: device closed")
        return [(None, data)]

    def write(self, data: bytes) -> None:
        try:
            os.write(self.fd, data)
        except OSError:
            pass  # output buffer full: the frame is dropped, as a UART FIFO would

    def close(self) -> None:
        try:
            self.port.close()
        except OSError:
            pass


def open_transport(url: str) -> Transport:
    """Open a transport from a pymavlink connection string (see the module docstring)."""
    for scheme in ("tcpin:", "tcp:", "udpin:", "udpout:", "udp:"):
        if url.startswith(scheme):
            host, port = _hostport(url[len(scheme):], url)
            if scheme == "tcpin:":
                return TcpServer(host, port)
            if scheme == "tcp:":
                return TcpClient(host, port)
            return Udp(host, port, listen=scheme != "udpout:")
    device, _, baud = url.partition(",")
    if not device or (baud and not baud.isdigit()):
        raise BenchError(f"bad connection string {url!r}: expected tcp:, tcpin:, udpin:, "
                         "udpout: or DEVICE[,BAUD]")
    if not os.path.exists(device):
        raise BenchError(f"serial device {device} does not exist")
    return Serial(device, int(baud or 115200))


# -- parsing --------------------------------------------------------------------------
_V1, _V2 = mavlink.PROTOCOL_MARKER_V1, mavlink.PROTOCOL_MARKER_V2
_MAX_PAYLOAD = {mid: cls.unpacker.size for mid, cls in mavlink.mavlink_map.items()}


@dataclass
class ParserStats:
    """frames: decoded; bad_crc: candidate frames that failed the CRC (corrupt or
    false starts that got that far); false_starts: start bytes rejected from the
    header alone; garbage_bytes: bytes skipped between frames."""

    frames: int = 0
    bad_crc: int = 0
    false_starts: int = 0
    garbage_bytes: int = 0

    @property
    def bad_frames(self) -> int:
        return self.bad_crc + self.false_starts


class ResyncParser:
    """MAVLink 1/2 stream parser that loses no good frame to a false start byte.

    ``feed(data)`` returns the decoded messages, each with ``_msgbuf`` holding its
    exact wire bytes. Signatures are not checked here (see ``verify_signature``).
    """

    def __init__(self) -> None:
        self.mav = mavlink.MAVLink(None)  # decoder only: no key, so no signature checks
        self.buf = bytearray()
        self.stats = ParserStats()

    def _candidate_len(self) -> int:
        """Frame length of the candidate at buf[0]; 0: need more bytes; -1: reject."""
        b = self.buf
        if b[0] == _V2:
            if len(b) >= 3 and b[2] & ~mavlink.MAVLINK_IFLAG_SIGNED:
                return -1  # unknown incompat flag: a receiver must drop the frame anyway
            if len(b) < 10:
                return 0
            msgid = b[7] | (b[8] << 8) | (b[9] << 16)
            limit = _MAX_PAYLOAD.get(msgid)
            if limit is None or b[1] > limit:
                return -1
            sig = P.SIG_LEN if b[2] & mavlink.MAVLINK_IFLAG_SIGNED else 0
            return 10 + b[1] + 2 + sig
        if len(b) < 6:
            return 0
        limit = _MAX_PAYLOAD.get(b[5])
        if limit is None or b[1] > limit:
            return -1
        return 6 + b[1] + 2

    def feed(self, data: bytes) -> list[mavlink.MAVLink_message]:
        b = self.buf
        b += data
        out = []
        st = self.stats
        while b:
            i2, i1 = b.find(_V2), b.find(_V1)
            i = min(x for x in (i1, i2, len(b)) if x >= 0)
            if i:
                st.garbage_bytes += i
                del b[:i]
                if not b:
                    break
            n = self._candidate_len()
            if n == 0 or (n > 0 and len(b) < n):
                break  # wait for the rest of the candidate
            if n < 0:
                st.false_starts += 1
                st.garbage_bytes += 1
                del b[:1]
                continue
            frame = bytearray(b[:n])
            try:
                msg = self.mav.decode(frame)
            except mavlink.MAVError:
                st.bad_crc += 1
                st.garbage_bytes += 1
                del b[:1]  # resume right after the false start, not after its length
                continue
            del b[:n]
            if msg.get_msgId() < 0:  # unknown message: cannot be CRC-checked
                continue
            st.frames += 1
            out.append(msg)
        return out


class StockParser:
    """pymavlink's own parser (robust mode, as mavutil uses it), for comparison."""

    def __init__(self) -> None:
        self.mav = mavlink.MAVLink(None)
        self.mav.robust_parsing = True
        self.stats = ParserStats()

    def feed(self, data: bytes) -> list[mavlink.MAVLink_message]:
        out = []
        msgs = self.mav.parse_buffer(data) or []
        for m in msgs:
            if m.get_type() == "BAD_DATA":
                self.stats.bad_crc += 1
                self.stats.garbage_bytes += len(m.data)
            elif m.get_msgId() >= 0:
                self.stats.frames += 1
                out.append(m)
        return out


# -- signing ---------------------------------------------------------------------------
def load_key(path: str | Path) -> bytes:
    """A 32-byte signing key from a file: 64 hex digits, or else SHA-256 of the
    file's stripped text (a passphrase, as MAVProxy's ``signing setup`` does)."""
    try:
        text = Path(path).read_text().strip()
    except OSError as e:
        raise BenchError(f"cannot read key file {path}: {e.strerror}") from None
    if not text:
        raise BenchError(f"key file {path} is empty")
    try:
        if len(text) == 64:
            return bytes.fromhex(text)
    except ValueError:
        pass
    return hashlib.sha256(text.encode()).digest()


def signing_time_now() -> int:
    """MAVLink signing timestamp: units of 10 us since 2015-01-01 00:00 UTC."""
    return int((time.time() - 1420070400) * 100_000)


@dataclass
class SignatureState:
    """Receiver side of MAVLink 2 signing. ``streams`` maps (link_id, sysid, compid)
    to the newest accepted timestamp; ``counts`` tallies outcomes."""

    key: bytes
    streams: dict[tuple[int, int, int], int] = field(default_factory=dict)
    counts: dict[str, int] = field(default_factory=dict)
    max_age: int = 6_000_000  # a new stream may be up to 60 s old (as pymavlink)


def _stream(msg: mavlink.MAVLink_message) -> tuple[int, int, int]:
    """(link_id, sysid, compid) of a signed frame."""
    return (msg.get_msgbuf()[-13], msg.get_srcSystem(), msg.get_srcComponent())


def verify_signature(state: SignatureState, msg: mavlink.MAVLink_message) -> str:
    """Check a received frame's signature. Returns "signed" (valid), "unsigned",
    "bad-signature" or "replay" (valid but not newer than its stream).

    Unlike pymavlink's check_signature, nothing is recorded before the HMAC matches,
    so a forged frame with a future timestamp cannot lock a genuine sender out.
    """
    buf = bytes(msg.get_msgbuf())
    if not (len(buf) > P.SIG_LEN and buf[0] == _V2 and buf[2] & mavlink.MAVLINK_IFLAG_SIGNED):
        verdict = "unsigned"
    elif hashlib.sha256(state.key + buf[:-6]).digest()[:6] != buf[-6:]:
        verdict = "bad-signature"
    else:
        tlow, thigh = struct.unpack("<IH", buf[-12:-6])
        ts = tlow | (thigh << 32)
        stream = _stream(msg)
        last = state.streams.get(stream)
        if last is not None and ts <= last:
            verdict = "replay"
        elif last is None and ts + state.max_age < signing_time_now():
            verdict = "replay"
        else:
            state.streams[stream] = ts
            verdict = "signed"
    state.counts[verdict] = state.counts.get(verdict, 0) + 1
    return verdict


# -- the link ---------------------------------------------------------------------------
@dataclass
class LinkStats:
    """Counters of one Link. seq_lost: frames missing from the peer's sequence
    numbers (not counted across a link loss, where the 8-bit counter is ambiguous);
    received: frames from the peer; rejected: frames dropped for their signature."""

    received: int = 0
    seq_lost: int = 0
    rejected: int = 0
    sent: int = 0
    losses: int = 0
    reopen: int = 0


class Link:
    """One end of a bench link.

    role "host" (255/190) or "stand" (1/1). ``poll(timeout)`` waits up to timeout s,
    reads and parses, sends the 1 Hz heartbeat, tracks the peer's heartbeat and
    returns the messages received from the peer. Each message gets ``aspring_auth``
    ("none" when signing is off, else a ``verify_signature`` verdict) and
    ``aspring_ok`` (accepted under the signing rules of ``protocol``).

    Link state: ``up`` after the first peer heartbeat; lost after
    ``LINK_TIMEOUT_S`` without one or at a stream EOF, reported through
    ``on_event("lost", reason)``; the transport is then closed and reopened (a
    listening stand just waits for the next peer). ``on_event("up", info)`` reports
    the first heartbeat and every resumption.
    """

    def __init__(
        self,
        url: str,
        *,
        role: str,
        key: bytes | None = None,
        link_id: int = 0,
        tlog: Path | str | None = None,
        parser: str = "resync",
        on_event: Callable[[str, str], None] | None = None,
        timeout_s: float = P.LINK_TIMEOUT_S,
    ) -> None:
        if role not in ("host", "stand"):
            raise ValueError(role)
        self.role = role
        self.requested_url = url
        self.transport = open_transport(url)
        self.url = self.transport.url
        sysid, compid = ((P.HOST_SYSID, P.HOST_COMPID) if role == "host"
                         else (P.STAND_SYSID, P.STAND_COMPID))
        self.peer_id = ((P.STAND_SYSID, P.STAND_COMPID) if role == "host"
                        else (P.HOST_SYSID, P.HOST_COMPID))
        self.packer = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.sig: SignatureState | None = None
        if key is not None:
            s = self.packer.signing
            s.secret_key, s.sign_outgoing, s.link_id = key, True, link_id
            s.timestamp = signing_time_now()
            self.sig = SignatureState(key=key)
        self.unsigned_ok = P.UNSIGNED_OK_HOST if role == "host" else P.UNSIGNED_OK_STAND
        self.parser_name = parser
        self.parsers: dict[object, ResyncParser | StockParser] = {}
        self._retired = ParserStats()  # counters of parsers of closed sources
        self.stats = LinkStats()
        self.on_event = on_event or (lambda kind, info: None)
        self.timeout_s = timeout_s
        self.up = False
        self.ever_up = False
        self.last_heartbeat: float | None = None
        self.lost_at: float | None = None
        self._last_seq: int | None = None
        self._next_hb = 0.0
        self._was_connected = False
        self._tlog = open(tlog, "wb") if tlog is not None else None  # noqa: SIM115

    # sending ------------------------------------------------------------------------
    def send(self, msg: mavlink.MAVLink_message) -> None:
        if self.sig is not None:  # signing time follows the wall clock, never goes back
            s = self.packer.signing
            s.timestamp = max(s.timestamp, signing_time_now())
        buf = msg.pack(self.packer)
        self.packer.seq = (self.packer.seq + 1) % 256
        self.transport.write(buf)
        self.stats.sent += 1
        self._log(buf)

    def _log(self, buf: bytes) -> None:
        # tlog: 8-byte big-endian wall time in us, then the frame (pymavlink's format)
        if self._tlog is not None:
            self._tlog.write(struct.pack(">Q", int(time.time() * 1e6) & ~3) + bytes(buf))

    def send_heartbeat(self) -> None:
        self.send(P.heartbeat_message(role=self.role))

    # receiving ----------------------------------------------------------------------
    def poll(self, timeout: float) -> list[mavlink.MAVLink_message]:
        now = time.monotonic()
        connected = self.transport.connected
        if connected and not self._was_connected:
            self._next_hb = now  # greet at once: a udpin/tcpin peer learns us from it
        self._was_connected = connected
        if now >= self._next_hb:
            self.send_heartbeat()
            self._next_hb = now + P.HEARTBEAT_PERIOD_S
        timeout = max(0.0, min(timeout, self._next_hb - now))
        fds = self.transport.fds()
        if not fds:  # not connected: read() retries the connection
            time.sleep(min(timeout, 0.005))
            ready = True
        else:
            ready = bool(select.select(fds, [], [], timeout)[0])
        out = []
        if ready:
            try:
                chunks = self.transport.read()
            except EOFError as e:
                chunks = []
                self._lose(str(e))
            for source, data in chunks:
                out += self._handle(self._parser(source).feed(data))
        self._check_timeout()
        if self._tlog is not None:
            self._tlog.flush()
        return out

    def _parser(self, source: object) -> ResyncParser | StockParser:
        p = self.parsers.get(source)
        if p is None:
            if len(self.parsers) > 64:  # sources come and go (UDP ports, TCP peers)
                self._retire()
            p = self.parsers[source] = (
                ResyncParser() if self.parser_name == "resync" else StockParser())
        return p

    def _retire(self) -> None:
        for p in self.parsers.values():
            for f in ("frames", "bad_crc", "false_starts", "garbage_bytes"):
                setattr(self._retired, f, getattr(self._retired, f) + getattr(p.stats, f))
        self.parsers.clear()

    @property
    def parser_stats(self) -> ParserStats:
        """Parser counters summed over every source this link has had."""
        total = ParserStats(**self._retired.__dict__)
        for p in self.parsers.values():
            for f in ("frames", "bad_crc", "false_starts", "garbage_bytes"):
                setattr(total, f, getattr(total, f) + getattr(p.stats, f))
        return total

    def _handle(self, msgs: list) -> list:
        out = []
        for m in msgs:
            if (m.get_srcSystem(), m.get_srcComponent()) != self.peer_id:
                continue  # not our peer (e.g. our own echo or another system)
            if self.sig is None:
                m.aspring_auth, m.aspring_ok = "none", True
            else:
                m.aspring_auth = verify_signature(self.sig, m)
                if m.aspring_auth == "signed":  # a clock-less end adopts the newest time
                    ps = self.packer.signing
                    ps.timestamp = max(ps.timestamp, self.sig.streams[_stream(m)] + 1)
                m.aspring_ok = m.aspring_auth == "signed" or (
                    m.aspring_auth == "unsigned" and m.get_msgId() in self.unsigned_ok)
                if not m.aspring_ok:
                    self.stats.rejected += 1
            seq = m.get_seq()
            if self._last_seq is not None:
                self.stats.seq_lost += (seq - self._last_seq - 1) % 256
            self._last_seq = seq
            self.stats.received += 1
            self._log(m.get_msgbuf())
            if m.get_type() == "HEARTBEAT" and m.aspring_ok:
                self._heartbeat()
            out.append(m)
        return out

    def _heartbeat(self) -> None:
        now = time.monotonic()
        self.last_heartbeat = now
        if not self.up:
            self.up = True
            if self.ever_up:
                down = now - (self.lost_at or now)
                self.on_event("up", f"link resumed after {down:.1f} s")
            else:
                self.on_event("up", "peer heartbeat received")
            self.ever_up = True

    def _check_timeout(self) -> None:
        if self.up and self.last_heartbeat is not None:
            silent = time.monotonic() - self.last_heartbeat
            if silent > self.timeout_s:
                self._lose(f"no heartbeat for {silent:.1f} s")

    def _lose(self, reason: str) -> None:
        was_up = self.up
        self.up = False
        self._last_seq = None
        if was_up:
            self.lost_at = time.monotonic()
            self.stats.losses += 1
            self.on_event("lost", reason)
        self._reopen()

    def _reopen(self) -> None:
        """Close and reopen the transport; a listening end keeps its socket."""
        t = self.transport
        if isinstance(t, TcpServer):
            return  # the listener stays; the next peer is accepted on read
        if isinstance(t, Udp):
            t.forget_peers()
            return  # a datagram socket has no connection to reopen
        self.stats.reopen += 1
        t.close()
        try:
            self.transport = open_transport(self.requested_url)
        except BenchError:
            self.transport = _Closed(self.requested_url)
        self._retire()  # a reopened stream starts a fresh parser

    def wait_up(self, timeout: float) -> bool:
        """Poll until the peer's heartbeat arrives; returns whether it did."""
        end = time.monotonic() + timeout
        while not self.up and time.monotonic() < end:
            self.poll(min(0.05, max(0.0, end - time.monotonic())))
        return self.up

    def close(self) -> None:
        self.transport.close()
        if self._tlog is not None:
            self._tlog.close()
            self._tlog = None


class _Closed(Transport):
    """A device that could not be reopened yet; the next read (0.5 s on) retries."""

    def __init__(self, url: str) -> None:
        self.url = url
        self._next = time.monotonic() + 0.5

    def fds(self) -> list[int]:
        return []

    def read(self) -> Chunks:
        if time.monotonic() >= self._next:
            raise EOFError(f"{self.url}: still closed")
        return []

    def write(self, data: bytes) -> None:
        pass

    def close(self) -> None:
        pass

    @property
    def connected(self) -> bool:
        return False
