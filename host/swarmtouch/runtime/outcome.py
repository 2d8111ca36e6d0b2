"""How a run ended, and the exit code that says so: one table for ``swarmtouch run`` and ``demo``.

``completed`` means exactly: the run flew its plan (``loop.guidance_s`` of guidance, or the
preflight of a dry run) and every drone landed on the runtime's command. Anything else (a
drone lost, every drone lost, a landing that timed out, an interrupt, an emergency stop, a
refused start) is not completed, and the exit code says which.
"""

from __future__ import annotations

import enum


class ExitCode(enum.IntEnum):
    """Exit codes of ``swarmtouch run`` and ``swarmtouch demo`` (README: "Exit codes")."""

    #: Flew the plan and landed every drone on command.
    COMPLETED = 0
    #: Nothing flew: the config, the connection, the simulated world or the preflight refused.
    REFUSED = 1
    #: The command line was wrong (argparse's own code).
    USAGE = 2
    #: A fault ended the flight early or took a drone out of it; the rest landed on command.
    FAULT = 3
    #: A second Ctrl-C cut the motors.
    EMERGENCY_STOP = 4
    #: Ctrl-C or SIGTERM: every drone landed on command before the plan's end (128 + SIGINT).
    INTERRUPTED = 130


class EndedBy(str, enum.Enum):
    """What ended a run (``ended_by`` in ``summary.json``); the first cause wins, except that an
    emergency stop overrides every other."""

    PLAN = "plan"
    INTERRUPT = "interrupt"
    FAULT = "fault"
    EMERGENCY_STOP = "emergency_stop"
    REFUSED = "refused"


def exit_code(ended_by: EndedBy | None, completed: bool) -> ExitCode:
    """The exit code of a run that ended by ``ended_by`` (None: it never got to end)."""
    if completed:
        return ExitCode.COMPLETED
    return {EndedBy.INTERRUPT: ExitCode.INTERRUPTED, EndedBy.EMERGENCY_STOP: ExitCode.EMERGENCY_STOP,
            EndedBy.REFUSED: ExitCode.REFUSED}.get(ended_by, ExitCode.FAULT)
