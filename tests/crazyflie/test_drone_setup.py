"""Per-drone setup through real cflib against the simulated swarm (links/crazyflie/setup.py):
firmware parameters written and read back, and the arming request a Crazyflie 2.1 Brushless
needs, confirmed through the supervisor's bits."""

from __future__ import annotations

import pytest

from swarmtouch.links.crazyflie import CrazyflieSwarmLink, SwarmLinkConfig
from swarmtouch.links.crazyflie.config import PreflightError
from swarmtouch.links.crazyflie.setup import BIT_IS_ARMED, BIT_IS_AUTO_ARMED, DroneSetup, read_supervisor_bits

FAST = SwarmLinkConfig(connect_timeout_s=10.0, estimator_settle_timeout_s=5.0)


def bits(link, i: int) -> int:
    value = read_supervisor_bits(link.drone(i).cf, 5.0)
    assert value is not None, "the supervisor did not answer"
    return value


def test_arming_is_requested_and_confirmed_only_where_the_firmware_needs_it(make_swarm):
    swarm = make_swarm(2, arming_required=(True, False))
    setups = [DroneSetup(arming_required=True), DroneSetup()]
    with CrazyflieSwarmLink(swarm.uris, FAST, setups=setups) as link:
        # A brushless drone boots disarmed and says it is not auto-armed; a brushed one is armed.
        assert not bits(link, 0) & (1 << BIT_IS_ARMED) and not bits(link, 0) & (1 << BIT_IS_AUTO_ARMED)
        assert bits(link, 1) & (1 << BIT_IS_ARMED) and bits(link, 1) & (1 << BIT_IS_AUTO_ARMED)
        link.preflight(reset_estimator=False)
        assert bits(link, 0) & (1 << BIT_IS_ARMED)
        assert swarm.state(0).armed and swarm.state(1).armed
        link.takeoff(0.4, 1.0)
        assert swarm.state(0).pos_m[2] > 0.15 and swarm.state(0).motors_on   # its motors run
        link.land(wait=True)


def test_a_brushless_drone_nobody_will_arm_is_refused_at_preflight(make_swarm):
    swarm = make_swarm(1, arming_required=(True,))
    with CrazyflieSwarmLink(swarm.uris, FAST) as link:   # its type does not say arming_required
        with pytest.raises(PreflightError, match=r"not armed and its firmware does not arm itself .*set "
                                                 r"arming_required = true in its drone type"):
            link.preflight(reset_estimator=False)
        link.takeoff(0.4, 1.0)                              # and indeed: it would not fly
        assert swarm.state(0).pos_m[2] < 0.05 and not swarm.state(0).motors_on


def test_arming_a_locked_drone_fails_preflight_saying_why(make_swarm):
    swarm = make_swarm(1, arming_required=(True,))
    with CrazyflieSwarmLink(swarm.uris, FAST.__class__(connect_timeout_s=10.0, param_timeout_s=0.6),
                            setups=[DroneSetup(arming_required=True)]) as link:
        link.emergency_stop()
        link.flush()
        with pytest.raises(PreflightError, match=r"arming request not confirmed within 0.6 s .*locked after an "
                                                 r"emergency stop: reboot it"):
            link.preflight(reset_estimator=False)


def test_firmware_params_are_written_and_read_back(make_swarm):
    swarm = make_swarm(1)
    params = (("posCtlPid.xKp", 1.5), ("locSrv.extPosStdDev", 1e-3), ("stabilizer.controller", 1.0))
    with CrazyflieSwarmLink(swarm.uris, FAST, setups=[DroneSetup(firmware_params=params)]) as link:
        link.preflight(reset_estimator=False)
        assert swarm.param(0, "posCtlPid.xKp") == pytest.approx(1.5)
        assert swarm.param(0, "locSrv.extPosStdDev") == pytest.approx(1e-3, rel=1e-6)


def test_an_unknown_firmware_param_fails_preflight_naming_it(make_swarm):
    swarm = make_swarm(1)
    with CrazyflieSwarmLink(swarm.uris, FAST, setups=[DroneSetup(firmware_params=(("ring.effect", 7.0),))]) as link:
        with pytest.raises(PreflightError, match=r"firmware_params ring.effect not in this drone's parameter TOC"):
            link.preflight(reset_estimator=False)
