"""Per-drone setup from its drone type: firmware parameters (written and read back) and arming.

Called from the per-drone preflight (:func:`swarmtouch.links.crazyflie.preflight.preflight_drone`),
so it runs wherever the per-drone link code runs.

Arming: a firmware built with ``CONFIG_MOTORS_REQUIRE_ARMING`` (the Crazyflie 2.1 Brushless; the
brushed Crazyflie 2.x arms itself at boot) runs no motor until a client asks. cflib sends the
request with ``cf.supervisor.send_arming_request(True)`` (CRTP protocol 12 and later: supervisor
port, ``CMD_ARM_SYSTEM``; older firmware: the platform port's legacy command, which
``cf.platform.send_arming_request`` also sends but is deprecated). The request has no reliable
answer of its own, so :func:`arm` reads the supervisor's state bitfield
(:func:`read_supervisor_bits`) until bit 1, "is armed", is set. Arming is the last step of
preflight: an armed brushless drone spins its motors at idle thrust.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass

from cflib.crazyflie import Crazyflie
from cflib.crtp.crtpstack import CRTPPacket, CRTPPort

#: Supervisor bitfield positions (cflib.crazyflie.supervisor).
BIT_CAN_BE_ARMED, BIT_IS_ARMED, BIT_IS_AUTO_ARMED, BIT_IS_LOCKED, BIT_IS_CRASHED = 0, 1, 2, 6, 7
#: How often :func:`arm` reads the bitfield while it waits [s].
ARM_POLL_S = 0.1
#: The supervisor's state request (channel 0) and its answer (the request with the high bit set).
CMD_GET_STATE_BITFIELD, SUPERVISOR_CH_INFO = 0x0C, 0


class SetupFailed(Exception):
    """A drone's setup failed; the message says why and what to do."""


@dataclass(frozen=True)
class DroneSetup:
    """What one drone's type asks of its link (picklable: it may travel to a link process).

    Attributes
    ----------
    arming_required : bool
        Send the arming request at the end of preflight and check that it took.
    firmware_params : tuple of (str, float)
        ``("group.name", value)`` pairs written at preflight's start and read back.
    """

    arming_required: bool = False
    firmware_params: tuple[tuple[str, float], ...] = ()

    def __bool__(self) -> bool:
        return self.arming_required or bool(self.firmware_params)


def same_value(read: float, wanted: float) -> bool:
    """A parameter read back equals what was written (floats travel as float32)."""
    return math.isclose(float(read), float(wanted), rel_tol=1e-6, abs_tol=1e-9)


def apply_params(cf: Crazyflie, params: tuple[tuple[str, float], ...], timeout_s: float) -> None:
    """Write every parameter (waiting for its echo), then read each back; raises :class:`SetupFailed`."""
    from swarmtouch.links.crazyflie.preflight import PreflightFailed, has_param, set_param_confirmed

    missing = [name for name, _ in params if not has_param(cf, name)]
    if missing:
        raise SetupFailed(f"firmware_params {', '.join(missing)} not in this drone's parameter TOC; fix the names "
                          "in the drone type (or flash a firmware that has them)")
    for name, value in params:
        try:
            set_param_confirmed(cf, name, value, timeout_s)
        except PreflightFailed as exc:
            raise SetupFailed(f"firmware_params {name} = {value:g}: {exc}") from None
    for name, value in params:
        try:
            read = cf.param.get_value(name, timeout=timeout_s)
        except Exception as exc:  # noqa: BLE001 - cflib raises bare Exception on timeout
            raise SetupFailed(f"firmware_params {name}: written, but reading it back failed ({exc}); retry") from None
        if not same_value(read, value):
            raise SetupFailed(f"firmware_params {name}: wrote {value:g}, the drone reads back {read}; "
                              "the firmware may clamp it: check the value")


def read_supervisor_bits(cf: Crazyflie, timeout_s: float) -> int | None:
    """The supervisor's state bitfield, or None when no answer came within ``timeout_s``.

    cflib's ``supervisor.read_bitfield()`` waits 0.2 s and on a timeout returns its last value
    or 0, which cannot be told from "no bit set" (a loaded host misses that window): this asks
    again until the answer itself arrives.
    """
    answers: list[int] = []
    answered = threading.Event()

    def on_packet(pk) -> None:
        data = bytes(pk.data)
        if pk.channel == SUPERVISOR_CH_INFO and len(data) >= 3 and data[0] == CMD_GET_STATE_BITFIELD | 0x80:
            answers.append(int.from_bytes(data[1:3], "little"))
            answered.set()

    cf.add_port_callback(CRTPPort.SUPERVISOR, on_packet)
    try:
        deadline = time.monotonic() + timeout_s
        while not answered.is_set():
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            pk = CRTPPacket()
            pk.set_header(CRTPPort.SUPERVISOR, SUPERVISOR_CH_INFO)
            pk.data = (CMD_GET_STATE_BITFIELD,)
            cf.send_packet(pk)
            answered.wait(min(0.25, left))
    finally:
        cf.remove_port_callback(CRTPPort.SUPERVISOR, on_packet)
    return answers[-1]


def arm(cf: Crazyflie, timeout_s: float) -> int:
    """Ask the drone to arm and wait until its supervisor says it is armed; returns the bitfield.

    Raises
    ------
    SetupFailed
        Not armed within ``timeout_s``, saying what the supervisor reports.
    """
    deadline = time.monotonic() + timeout_s
    bits = 0
    while True:
        cf.supervisor.send_arming_request(True)  # repeated: a radio may drop one
        bits = read_supervisor_bits(cf, max(ARM_POLL_S, deadline - time.monotonic())) or 0
        if bits & (1 << BIT_IS_ARMED):
            return bits
        if time.monotonic() >= deadline:
            break
        time.sleep(ARM_POLL_S)
    why = [text for bit, text in ((BIT_IS_LOCKED, "locked after an emergency stop: reboot it"),
                                  (BIT_IS_CRASHED, "crashed: put it upright and recover it"))
           if bits & (1 << bit)]
    raise SetupFailed(f"arming request not confirmed within {timeout_s:.1f} s (supervisor bits 0x{bits:04X}"
                      f"{': ' + '; '.join(why) if why else ''}); check the drone and retry")


#: The CRTP protocol version from which the firmware has the supervisor port (cflib's own test).
SUPERVISOR_PROTOCOL = 12


def check_not_waiting_for_arming(cf: Crazyflie, timeout_s: float) -> None:
    """Refuse a drone that is neither armed nor arms itself while nobody will ask it to.

    A Crazyflie 2.1 Brushless whose type lacks ``arming_required`` would accept the takeoff and
    never spin up: better said now. Firmware older than protocol 12 has no supervisor port to ask.
    """
    if cf.platform.get_protocol_version() < SUPERVISOR_PROTOCOL:
        return
    bits = read_supervisor_bits(cf, timeout_s)
    if bits is None:
        raise SetupFailed(f"its supervisor did not answer within {timeout_s:.1f} s (a lost reply); retry preflight")
    if not bits & ((1 << BIT_IS_ARMED) | (1 << BIT_IS_AUTO_ARMED)):
        raise SetupFailed(f"not armed and its firmware does not arm itself (supervisor bits 0x{bits:04X}: a "
                          "Crazyflie 2.1 Brushless?); set arming_required = true in its drone type")
