"""One ``make`` at a time in a build directory, across processes.

The glove emulator, the native firmware tests, the UNO ELF and the simavr harness are built on
demand into one ``build/`` by whichever process needs them first: the test session, its xdist
workers, and every ``swarmtouch demo`` world they start. Two makes of the same target at once
would write the same object files; on a fresh clone that happens at once. Under the lock the
first one builds and the others then find everything up to date (a ``make -s`` that has
nothing to do takes ~10 ms).
"""

from __future__ import annotations

import threading
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

try:
    import fcntl
except ImportError:  # not POSIX: one process at a time is all we can promise
    fcntl = None  # type: ignore[assignment]

LOCK_NAME = ".make.lock"

_in_process = threading.Lock()  # flock is per open file, so threads of one process queue here first


@contextmanager
def build_dir_lock(build_dir: Path) -> Iterator[None]:
    """Hold ``build_dir``'s make lock (blocking) for the ``with`` block; creates the directory."""
    build_dir = Path(build_dir)
    build_dir.mkdir(parents=True, exist_ok=True)
    with _in_process, open(build_dir / LOCK_NAME, "a") as handle:
        if fcntl is not None:
            fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            if fcntl is not None:
                fcntl.flock(handle, fcntl.LOCK_UN)
