"""One ``make`` at a time per build target, across processes.

The glove emulator, the native firmware tests, the UNO ELF, the fuzzer and the simavr harness
are built on demand into one ``build/`` by whichever process needs them first: the test
session, its xdist workers, and every ``swarmtouch demo`` world they start. Two makes of the
same target at once would write the same object files; on a fresh clone that happens at once.
Under the lock the first one builds and the others then find it up to date (a ``make -s`` that
has nothing to do takes ~10 ms). The targets write disjoint directories (build/native, uno,
fuzz, simavr, sim/glove_emulator), so each has its own lock: a demo world checking the emulator
must not wait a minute behind a cold sanitizer build (measured: its 30 s start timeout expired).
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

_in_process: dict[str, threading.Lock] = {}  # flock is per open file: threads of one process queue here first
_in_process_guard = threading.Lock()


def lock_path(build_dir: Path, target: str) -> Path:
    """The lock file of ``target`` in ``build_dir``."""
    return Path(build_dir) / f".make-{target}.lock"


@contextmanager
def build_dir_lock(build_dir: Path, target: str) -> Iterator[None]:
    """Hold the make lock of ``target`` in ``build_dir`` (blocking) for the ``with`` block."""
    path = lock_path(build_dir, target)
    path.parent.mkdir(parents=True, exist_ok=True)
    with _in_process_guard:
        thread_lock = _in_process.setdefault(str(path), threading.Lock())
    with thread_lock, open(path, "a") as handle:
        if fcntl is not None:
            fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            if fcntl is not None:
                fcntl.flock(handle, fcntl.LOCK_UN)
