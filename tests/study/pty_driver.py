"""A command run on a pty, as a participant's terminal: read its screen, type keys."""

from __future__ import annotations

import os
import re
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


class PtyCommand:
    """``python -m swarmtouch ARGS`` with its stdin and stdout on a new pty (stderr to a file)."""

    def __init__(self, *args: str, stderr_path: Path, cwd: Path = ROOT) -> None:
        self._master, slave = os.openpty()
        env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT / "host"), str(ROOT / "sim")]))
        self.stderr_path = stderr_path
        with open(stderr_path, "wb") as stderr:
            self.process = subprocess.Popen([sys.executable, "-m", "swarmtouch", *args], stdin=slave, stdout=slave,
                                            stderr=stderr, env=env, cwd=cwd, close_fds=True)
        os.close(slave)
        self.screen = ""
        self._seen = 0

    def expect(self, pattern: str, timeout_s: float = 30.0) -> re.Match:
        """Wait until ``pattern`` (a regex) appears after what earlier calls matched; returns the match."""
        regex = re.compile(pattern)
        deadline = time.monotonic() + timeout_s
        while True:
            match = regex.search(self.screen, self._seen)
            if match:
                self._seen = match.end()
                return match
            left = deadline - time.monotonic()
            if left <= 0 or not self._read(left):
                raise AssertionError(f"{pattern!r} did not appear within {timeout_s} s; the screen after the last "
                                     f"match:\n{self.screen[self._seen:]}\nstderr:\n{self.stderr()}")

    def type(self, keys: str) -> None:
        os.write(self._master, keys.encode())

    def wait(self, timeout_s: float = 30.0) -> int:
        """The exit code, reading the screen meanwhile (a full pty would block the child)."""
        deadline = time.monotonic() + timeout_s
        while self.process.poll() is None and time.monotonic() < deadline:
            self._read(0.05)
        return self.process.wait(timeout=max(0.1, deadline - time.monotonic()))

    def kill(self, signum: int = signal.SIGKILL) -> None:
        self.process.send_signal(signum)

    def stderr(self) -> str:
        return self.stderr_path.read_text(errors="replace")

    def close(self) -> None:
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait(timeout=10)
        os.close(self._master)

    def _read(self, timeout_s: float) -> bool:
        ready, _, _ = select.select([self._master], [], [], timeout_s)
        if not ready:
            return self.process.poll() is None
        try:
            data = os.read(self._master, 4096)
        except OSError:  # EIO: the child closed the pty
            return False
        self.screen += data.decode(errors="replace").replace("\r\n", "\n")
        return True
