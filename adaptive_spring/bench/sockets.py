"""Socket transports: TCP client, TCP server and UDP, with a cap on peers.

See ``transport`` for the interface, the connection strings and the peer policy.
Times are ``time.monotonic()`` seconds.
"""

from __future__ import annotations

import errno
import socket
import time

from adaptive_spring.bench import protocol as P
from adaptive_spring.bench.protocol import BenchError
from adaptive_spring.bench.transport import MAX_PEERS, RECV_BYTES, TX_BACKLOG, Chunks, Transport

ACCEPT_QUEUE = 256  # pending connections the kernel keeps, and accepted per poll at most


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
            err = self.sock.getsockopt(socket.SOL_SOCKET, socket.SO_ERROR)
            if err:
                self.sock.close()
                self.sock = None
                return
            try:
                self.sock.getpeername()
            except OSError:
                return  # still connecting
            self._up = True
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

    def waitables(self) -> list:
        return [self.sock] if (self.sock is not None and self._up) else []

    def read(self) -> Chunks:
        if not self._up:
            self.poll_connect()
            return []
        assert self.sock is not None
        try:
            data = self.sock.recv(RECV_BYTES)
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
        if len(self._txbuf) > TX_BACKLOG:  # peer not reading: drop the oldest bytes
            del self._txbuf[: len(self._txbuf) - TX_BACKLOG]

    def close(self) -> None:
        if self.sock is not None:
            self.sock.close()
        self.sock, self._up = None, False


class _Slots:
    """Peer bookkeeping shared by the servers: last valid frame per peer."""

    def __init__(self, cap: int) -> None:
        self.cap = cap
        self.alive: dict[object, float] = {}
        self.refused = self.evicted = 0

    def admit(self, peer: object) -> object | None:
        """Make room for ``peer``. Returns the peer to evict, ``peer`` itself if it
        must be refused, or None when there was room."""
        if len(self.alive) < self.cap:
            self.alive[peer] = time.monotonic()
            return None
        oldest = min(self.alive, key=self.alive.__getitem__)
        if time.monotonic() - self.alive[oldest] > P.LINK_TIMEOUT_S:
            self.evicted += 1
            del self.alive[oldest]
            self.alive[peer] = time.monotonic()
            return oldest
        self.refused += 1
        return peer


class _CappedServer(Transport):
    """A server transport with a cap on its peers (``slots``): what it refused and evicted,
    and which peers are alive."""

    slots: _Slots

    @property
    def refused(self) -> int:
        return self.slots.refused

    @property
    def evicted(self) -> int:
        return self.slots.evicted

    def mark_alive(self, source: object) -> None:
        if source in self.slots.alive:
            self.slots.alive[source] = time.monotonic()


class TcpServer(_CappedServer):
    """``tcpin:HOST:PORT``: up to ``max_peers`` peers; everything written goes to all."""

    def __init__(self, host: str, port: int, *, max_peers: int = MAX_PEERS) -> None:
        self.listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self.listener.bind((host, port))
        except OSError as e:
            self.listener.close()
            raise BenchError(f"cannot listen on tcpin:{host}:{port}: {e.strerror}") from None
        self.listener.listen(ACCEPT_QUEUE)  # not the peer cap: extras are accepted, closed
        self.listener.setblocking(False)
        self.url = f"tcpin:{host}:{self.listener.getsockname()[1]}"
        self.peers: dict[int, socket.socket] = {}  # by fileno, the parser's source key
        self.slots = _Slots(max_peers)

    @property
    def connected(self) -> bool:
        return bool(self.peers)

    def waitables(self) -> list:
        return [self.listener, *self.peers.values()]

    def _accept(self) -> None:
        for _ in range(ACCEPT_QUEUE):  # bounded: a flood cannot hold the loop
            try:
                s, _ = self.listener.accept()
            except OSError:  # nothing pending, or out of descriptors: retry next poll
                return
            s.setblocking(False)
            s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            if len(self.peers) >= self.slots.cap:
                self._reap()
            evict = self.slots.admit(s.fileno())
            if evict == s.fileno():
                s.close()
                continue
            if evict is not None:
                self._drop(evict)
            self.peers[s.fileno()] = s

    def _reap(self) -> None:
        """Drop peers that have already closed (a flood's connections queue up behind
        the accept, and would otherwise hold every slot until their EOF is read)."""
        for fd, p in list(self.peers.items()):
            try:
                if p.recv(1, socket.MSG_PEEK) == b"":
                    self._drop(fd)
            except BlockingIOError:
                pass
            except OSError:
                self._drop(fd)

    def read(self) -> Chunks:
        out: Chunks = []
        gone = []
        for fd, p in self.peers.items():
            try:
                data = p.recv(RECV_BYTES)
            except BlockingIOError:
                continue
            except OSError:
                data = b""
            if data:
                out.append((fd, data))
            else:
                gone.append(fd)
        for fd in gone:
            self._drop(fd)
        self._accept()  # after the reads: slots of peers that left are free again
        if gone and not self.peers and not out:
            raise EOFError(f"{self.url}: peer closed the connection")
        return out

    def _drop(self, fd: object) -> None:
        p = self.peers.pop(fd, None)  # type: ignore[arg-type]
        self.slots.alive.pop(fd, None)
        if p is not None:
            p.close()

    def write(self, data: bytes) -> None:
        for fd, p in list(self.peers.items()):
            try:
                p.send(data)  # a full socket buffer drops the frame (telemetry is lossy)
            except BlockingIOError:
                pass
            except OSError:
                self._drop(fd)

    def close(self) -> None:
        for p in self.peers.values():
            p.close()
        self.peers.clear()
        self.slots.alive.clear()
        self.listener.close()


class Udp(_CappedServer):
    """``udpin`` binds and sends to up to ``max_peers`` addresses heard from in the
    last ``LINK_TIMEOUT_S`` (a valid frame refreshes an address); ``udpout`` sends to
    a fixed peer."""

    def __init__(self, host: str, port: int, *, listen: bool,
                 max_peers: int = MAX_PEERS) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.listen = listen
        self.slots = _Slots(max_peers)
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

    def _expire(self) -> None:
        old = time.monotonic() - P.LINK_TIMEOUT_S
        for a in [a for a, t in self.slots.alive.items() if t < old]:
            del self.slots.alive[a]

    def _live(self) -> list:
        if not self.listen:
            return [self.dest]
        self._expire()
        return list(self.slots.alive)

    @property
    def connected(self) -> bool:
        return bool(self._live())

    def forget_peers(self) -> None:
        self.slots.alive.clear()

    def waitables(self) -> list:
        return [self.sock]

    def read(self) -> Chunks:
        out: Chunks = []
        for _ in range(256):  # the queued datagrams, bounded per poll
            try:
                data, addr = self.sock.recvfrom(65536)
            except OSError:  # EAGAIN, or ECONNREFUSED from an earlier send on loopback
                break
            if self.listen and addr not in self.slots.alive:
                self._expire()
                if self.slots.admit(addr) == addr:
                    continue  # full: a new address is refused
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
