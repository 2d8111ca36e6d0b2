"""Run :mod:`swarmtouch_sim.world` in its own process and talk to it."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
from pathlib import Path

import swarmtouch_sim


class WorldError(RuntimeError):
    """The simulated world did not start; the message carries its output."""


class WorldProcess:
    """The simulated world (swarm, fake Motive, glove) as a child process.

    Parameters
    ----------
    out : Path, optional
        Where the world writes ``truth.csv`` and the glove's motor events when it quits.
    **options
        Command-line options of ``python -m swarmtouch_sim.world`` (``hand="sweep"``,
        ``peak_speed=1.5``, ``glove="xbee"``, ...).
    """

    def __init__(self, out: Path | None = None, start_timeout_s: float = 30.0, **options) -> None:
        args = [sys.executable, "-m", "swarmtouch_sim.world"]
        for key, value in options.items():
            args += [f"--{key.replace('_', '-')}", str(value)]
        if out is not None:
            args += ["--out", str(out)]
        src = [str(Path(swarmtouch_sim.__file__).resolve().parents[1]), str(Path(__file__).resolve().parents[2] / "host")]
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(src + [os.environ.get("PYTHONPATH", "")])}
        # Its own session: a Ctrl-C in the terminal is for the runtime (which lands the drones),
        # not for the world they fly in.
        self._process = subprocess.Popen(args, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                         text=True, env=env, start_new_session=True)
        self._stderr: list[str] = []
        threading.Thread(target=self._drain_stderr, daemon=True).start()
        self._lock = threading.Lock()
        line = self._read_line(start_timeout_s)
        try:
            self.info = json.loads(line)
        except (json.JSONDecodeError, TypeError):
            self.close()
            raise WorldError(f"the simulated world did not start:\n{line or ''}{''.join(self._stderr[-40:])}") from None

    def _drain_stderr(self) -> None:
        for line in self._process.stderr:
            self._stderr.append(line)

    def _read_line(self, timeout_s: float) -> str | None:
        result: list[str] = []
        reader = threading.Thread(target=lambda: result.append(self._process.stdout.readline()), daemon=True)
        reader.start()
        reader.join(timeout_s)
        return result[0] if result else None

    def command(self, line: str, timeout_s: float = 5.0) -> str:
        """Send one command (``hand``, ``lose-hand 1.0``, ``kill-drone 2``, ``kill-glove``,
        ``pause-mocap 0.3``, ``kill-mocap``, ``lose-body cf2``)."""
        with self._lock:
            self._process.stdin.write(line.strip() + "\n")
            self._process.stdin.flush()
            reply = self._read_line(timeout_s)
        if reply is None or not reply.startswith("ok"):
            raise WorldError(f"world command {line!r} failed: {reply!r}")
        return reply.strip()

    def kill(self) -> None:
        """SIGKILL the world (the swarm, the motion capture and the glove die at once; fault tests)."""
        self._process.kill()
        self._process.wait()

    def close(self, timeout_s: float = 20.0) -> str:
        """Ask the world to quit (writing its logs); returns its stderr."""
        if self._process.poll() is None:
            try:
                self._process.stdin.write("quit\n")
                self._process.stdin.flush()
                self._process.wait(timeout_s)
            except (BrokenPipeError, subprocess.TimeoutExpired):
                self._process.kill()
                self._process.wait()
        return "".join(self._stderr)

    def __enter__(self) -> "WorldProcess":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
