"""``study run --sim``: the glove emulator (optionally behind an XBee pair) for a dry run.

The emulator runs the firmware's own core behind a pty at the real UART speed, and the study
reaches it through the real :class:`~swarmtouch.links.glove.GloveLink`, so a dry run goes
through every part a session with the glove uses. Its motor changes can be logged to a CSV
(``t_ms,mono_s,motor,duty``), which shows what the participant would have felt.
"""

from __future__ import annotations

import threading
from pathlib import Path

from swarmtouch import protocol

MOTOR_LOG_COLUMNS = ("t_ms", "mono_s", "motor", "duty")
_LOG_PERIOD_S = 0.2


class SimulatedGlove:
    """The glove emulator, and with ``xbee`` an XBee module pair in front of it.

    Parameters
    ----------
    xbee : bool
        Reach the glove through emulated XBee modules (API mode ``api_mode``) instead of USB.
    api_mode : int
        The host XBee's API mode, 1 or 2.
    motor_log : Path, optional
        Append every motor change to this CSV while running.

    Raises
    ------
    RuntimeError
        (``EmulatorBuildError``, ``GloveEmulatorError``) when the emulator cannot start.
    """

    def __init__(self, *, xbee: bool = False, api_mode: int = 2, motor_log: Path | None = None) -> None:
        self._xbee_wanted = xbee
        self._api_mode = api_mode
        self._motor_log_path = motor_log
        self._glove = None
        self._xbee = None
        self._stop = threading.Event()
        self._logger: threading.Thread | None = None
        self._logged = 0

    def start(self) -> dict:
        """Start the emulator(s); returns the ``[glove]`` settings that reach them."""
        from swarmtouch_sim.glove import GloveEmulator
        from swarmtouch_sim.glove.xbee_emulator import XBeeModuleEmulator

        self._glove = GloveEmulator(clock="real", baud=protocol.UART_BAUD).start()
        if self._motor_log_path is not None:
            self._motor_log_path.parent.mkdir(parents=True, exist_ok=True)
            with open(self._motor_log_path, "w", encoding="utf-8") as f:
                f.write(",".join(MOTOR_LOG_COLUMNS) + "\n")
            self._logger = threading.Thread(target=self._log_loop, name="study-sim-motor-log", daemon=True)
            self._logger.start()
        if not self._xbee_wanted:
            return {"transport": "serial", "port": self._glove.port}
        self._xbee = XBeeModuleEmulator(self._glove.port, api_mode=self._api_mode).start()
        return {"transport": "xbee", "port": self._xbee.port, "remote": f"{self._xbee.glove_address:016X}",
                "api_mode": self._api_mode}

    def describe(self) -> str:
        via = f" behind emulated XBee modules (API mode {self._api_mode})" if self._xbee_wanted else ""
        return f"the glove emulator (firmware core {'.'.join(map(str, protocol.FIRMWARE_VERSION))}){via}"

    def close(self) -> None:
        self._stop.set()
        if self._logger is not None:
            self._logger.join(timeout=2.0)
        if self._xbee is not None:
            self._xbee.close()
        if self._glove is not None:
            if self._glove.running:
                self._glove.mark()  # every change the emulator made so far is read before the last write
            self._write_log()
            self._glove.close()

    def __enter__(self) -> "SimulatedGlove":
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def _log_loop(self) -> None:
        while not self._stop.wait(_LOG_PERIOD_S):
            self._write_log()

    def _write_log(self) -> None:
        if self._motor_log_path is None or self._glove is None:
            return
        events = self._glove.motor_events(self._logged)
        if not events:
            return
        with open(self._motor_log_path, "a", encoding="utf-8") as f:
            f.writelines(f"{e.t_ms},{e.mono_s:.6f},{e.motor},{e.duty}\n" for e in events)
        self._logged += len(events)
