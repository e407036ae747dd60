"""The standard streams captured at the file-descriptor level, for C and C++ libraries that write
to them directly (urdfdom's diagnostics on the standard error, PyBullet's banner on the standard
output). File descriptors 1 and 2 belong to the whole process: one capture at a time."""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
import tempfile
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

_LOCK = threading.RLock()


@dataclass
class Captured:
    """What was written to the descriptor while the capture was open (set when it closes)."""

    text: str = ""


@contextmanager
def captured(fd: int) -> Iterator[Captured]:
    """While open, what is written to file descriptor ``fd`` (1: stdout, 2: stderr) goes to a
    temporary file instead; its text is in the yielded record once the block has run (whether or
    not it raised)."""
    stream = sys.stdout if fd == 1 else sys.stderr if fd == 2 else None
    record = Captured()
    with _LOCK, tempfile.TemporaryFile() as capture:
        if stream is not None:
            stream.flush()
        _flush_c_streams()  # what C buffered before the capture goes where it was meant to
        saved = os.dup(fd)
        try:
            os.dup2(capture.fileno(), fd)
            yield record
        finally:
            _flush_c_streams()  # what C buffered is written while still redirected
            os.dup2(saved, fd)
            os.close(saved)
            capture.seek(0)
            record.text = capture.read().decode("utf-8", errors="replace")


def _flush_c_streams() -> None:
    """fflush(NULL): C's stdio buffers (a library's printf to a pipe waits there until exit)."""
    with contextlib.suppress(OSError, AttributeError):  # no C library to ask on this platform
        ctypes.CDLL(None).fflush(None)
