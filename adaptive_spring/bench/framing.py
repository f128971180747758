"""Frame parsers: a resyncing MAVLink 1/2 parser, and pymavlink's for comparison.

pymavlink's parser throws away up to ~280 bytes of good frames after a false start
byte: it trusts the false length byte and consumes that many bytes. ``ResyncParser``
checks each candidate header (incompat flags, known message id, plausible length)
before waiting for its payload, and after a failed CRC it resumes the search one
byte after the false start instead of after the frame. pymavlink still does the
CRC and the decoding. Signatures are not checked here (``signing.verify_signature``).

Work per fed byte is bounded: garbage costs a ``find`` per candidate start byte and
at most one CRC per plausible header, and the buffer is compacted once per ``feed``.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

from adaptive_spring.bench import protocol as P
from adaptive_spring.bench.protocol import mavlink

_V1, _V2 = mavlink.PROTOCOL_MARKER_V1, mavlink.PROTOCOL_MARKER_V2
_MAX_PAYLOAD = {mid: cls.unpacker.size for mid, cls in mavlink.mavlink_map.items()}
_MAX_PAYLOAD_V1 = [_MAX_PAYLOAD.get(i, -1) for i in range(256)]
_SIGNED = mavlink.MAVLINK_IFLAG_SIGNED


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

    def add(self, other: ParserStats) -> None:
        for f in fields(self):
            setattr(self, f.name, getattr(self, f.name) + getattr(other, f.name))


class ResyncParser:
    """MAVLink 1/2 stream parser that loses no good frame to a false start byte.

    ``feed(data)`` returns the decoded messages, each with ``_msgbuf`` holding its
    exact wire bytes.
    """

    def __init__(self) -> None:
        self.mav = mavlink.MAVLink(None)  # decoder only: no key, so no signature checks
        self.buf = bytearray()
        self.stats = ParserStats()

    def _candidate_len(self, i: int) -> int:
        """Frame length of the candidate at buf[i]; 0: need more bytes; -1: reject."""
        b = self.buf
        left = len(b) - i
        if b[i] == _V2:
            if left >= 3 and b[i + 2] & ~_SIGNED:
                return -1  # unknown incompat flag: a receiver must drop the frame anyway
            if left < 10:
                return 0
            limit = _MAX_PAYLOAD.get(b[i + 7] | (b[i + 8] << 8) | (b[i + 9] << 16), -1)
            if b[i + 1] > limit:
                return -1
            return 10 + b[i + 1] + 2 + (P.SIG_LEN if b[i + 2] & _SIGNED else 0)
        if left < 6:
            return 0
        if b[i + 1] > _MAX_PAYLOAD_V1[b[i + 5]]:
            return -1
        return 6 + b[i + 1] + 2

    def feed(self, data: bytes) -> list[mavlink.MAVLink_message]:
        b = self.buf
        b += data
        out = []
        st = self.stats
        i, n_buf = 0, len(b)
        while i < n_buf:
            i2, i1 = b.find(_V2, i), b.find(_V1, i)
            j = min(x for x in (i1, i2, n_buf) if x >= 0)
            st.garbage_bytes += j - i
            i = j
            if i == n_buf:
                break
            n = self._candidate_len(i)
            if n == 0 or (n > 0 and n_buf - i < n):
                break  # wait for the rest of the candidate
            if n < 0:
                st.false_starts += 1
                st.garbage_bytes += 1
                i += 1
                continue
            try:
                msg = self.mav.decode(bytearray(b[i:i + n]))
            except mavlink.MAVError:
                st.bad_crc += 1
                st.garbage_bytes += 1
                i += 1  # resume right after the false start, not after its length
                continue
            i += n
            if msg.get_msgId() < 0:  # unknown message: cannot be CRC-checked
                continue
            st.frames += 1
            out.append(msg)
        del b[:i]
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


def make_parser(name: str) -> ResyncParser | StockParser:
    """``resync`` (the default) or ``stock``."""
    return ResyncParser() if name == "resync" else StockParser()
