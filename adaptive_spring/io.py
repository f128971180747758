"""Atomic file writes: a reader never sees a half-written result file.

Each writer writes to a temporary file in the destination's folder, flushes and
fsyncs it, then renames it over the destination (``os.replace`` is atomic on POSIX).
"""

from __future__ import annotations

import os
import stat
import tempfile
from collections.abc import Callable
from pathlib import Path

from adaptive_spring.errors import InputError

MAX_INPUT_BYTES = 16 * 2**20  # 16 MiB: far above any config, key or reference table

_UMASK = os.umask(0)
os.umask(_UMASK)


def _publish(tmp: str, path: Path) -> None:
    # mkstemp creates 0600 files; results are ordinary files (0666 less the umask)
    os.chmod(tmp, 0o666 & ~_UMASK)
    os.replace(tmp, path)


def atomic_write(path: Path | str, data: str | bytes) -> None:
    """Write text or bytes to ``path`` atomically."""
    mode = "wb" if isinstance(data, bytes) else "w"
    _atomic(path, lambda f: f.write(data), mode)


def atomic_write_with(path: Path | str, writer: Callable[[str], None]) -> None:
    """Let ``writer(tmp_path)`` create the file (e.g. matplotlib's savefig), then rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=path.suffix)
    os.close(fd)
    try:
        writer(tmp)
        _publish(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _atomic(path: Path | str, write: Callable, mode: str) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, mode) as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        _publish(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def read_bytes(path: Path | str, *, what: str, max_bytes: int = MAX_INPUT_BYTES) -> bytes:
    """Read a regular file of at most ``max_bytes`` bytes.

    FIFOs, devices and folders are refused without blocking (the file is opened
    non-blocking and checked with ``fstat``), so ``/dev/zero`` or a named pipe never
    hangs or exhausts memory. Raises InputError with one line naming ``what`` and the path.
    """
    path = Path(path)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except OSError as e:
        raise InputError(f"{path}: cannot read {what}: {e.strerror}") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise InputError(f"{path}: {what} is not a regular file")
        if st.st_size > max_bytes:
            raise InputError(
                f"{path}: {what} is {st.st_size} bytes, more than the {max_bytes}-byte limit"
            )
        chunks, total = [], 0
        while True:  # read to EOF, never past the limit (the file may grow meanwhile)
            b = os.read(fd, min(1 << 20, max_bytes + 1 - total))
            if not b:
                break
            chunks.append(b)
            total += len(b)
            if total > max_bytes:
                raise InputError(f"{path}: {what} is larger than the {max_bytes}-byte limit")
    except OSError as e:
        raise InputError(f"{path}: cannot read {what}: {e.strerror}") from None
    finally:
        os.close(fd)
    return b"".join(chunks)


def read_text(path: Path | str, *, what: str, max_bytes: int = MAX_INPUT_BYTES) -> str:
    """``read_bytes`` decoded as UTF-8 (a BOM is dropped); binary content is refused.

    Raises InputError naming the byte offset of the first non-UTF-8 byte, or the NUL
    byte that marks binary content.
    """
    data = read_bytes(path, what=what, max_bytes=max_bytes)
    nul = data.find(b"\0")
    if nul >= 0:
        raise InputError(f"{path}: {what} is binary (NUL byte at offset {nul}), not text")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise InputError(f"{path}: {what} is not UTF-8 text (byte offset {e.start})") from None
