"""The glove without hardware: its firmware's core running natively behind a pty, an XBee
module emulator in front of it, and a serial line proxy that can cut, garble or rewrite the line.
"""

from swarmtouch_sim.glove.build import EmulatorBuildError, emulator_binary
from swarmtouch_sim.glove.emulator import GloveEmulator, GloveEmulatorError, MotorEvent

__all__ = ["EmulatorBuildError", "GloveEmulator", "GloveEmulatorError", "MotorEvent", "emulator_binary"]
