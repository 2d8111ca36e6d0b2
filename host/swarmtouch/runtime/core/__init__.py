"""The runtime's pure core: the phase machine and the plain data it takes and returns.

No threads, no sockets, no signals, no files, no clock: :class:`PhaseMachine` is stepped with
:class:`TickInputs` and returns :class:`TickOutput`; :mod:`swarmtouch.runtime.runner` is the shell.
"""

from swarmtouch.runtime.core.hand import HandRule
from swarmtouch.runtime.core.flight_day import TELEMETRY_EVERY_TICKS
from swarmtouch.runtime.core.io import (Command, CutMotors, DroneTelemetry, EmergencyStop, GloveNote, GoTo, HoldGuidance, Land,
                                        LandAll, LandDrone, LinkLost, MocapInput, Order, Phase, PlayPattern,
                                        ResumeGuidance, StartPreflight, StopGlove, TakeOff, TickInputs, TickOutput)
from swarmtouch.runtime.core.machine import LANDING_MARGIN_S, STOPPED_BY, PhaseMachine

__all__ = ["Command", "CutMotors", "DroneTelemetry", "EmergencyStop", "GloveNote", "GoTo", "HandRule", "HoldGuidance", "LANDING_MARGIN_S",
           "Land", "LandAll", "LandDrone", "LinkLost", "MocapInput", "Order", "Phase", "PhaseMachine", "PlayPattern",
           "ResumeGuidance", "STOPPED_BY", "StartPreflight", "StopGlove", "TELEMETRY_EVERY_TICKS", "TakeOff", "TickInputs",
           "TickOutput"]
