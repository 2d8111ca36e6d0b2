"""Preflight of one drone: parameters readable, high-level commander on, estimator settled.

The estimator check follows cflib's ``Swarm.reset_estimators``: pulse
``kalman.resetEstimation``, then log ``kalman.varPX/PY/PZ`` until, over a window of samples,
each varies by less than a threshold. Unlike cflib it waits with a deadline and confirms every
parameter write by its echo.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque

from cflib.crazyflie import Crazyflie
from cflib.crazyflie.log import LogConfig

from swarmtouch.links.crazyflie.config import SwarmLinkConfig

KALMAN_ESTIMATOR = 2


class PreflightFailed(Exception):
    """One drone failed preflight; the message says why and what to do."""


def has_param(cf: Crazyflie, name: str) -> bool:
    """True when ``group.name`` is in the drone's parameter TOC."""
    return cf.param.toc.get_element_by_complete_name(name) is not None


def set_param_confirmed(cf: Crazyflie, name: str, value: float, timeout_s: float) -> None:
    """Write a parameter and wait until the drone echoes the new value.

    Raises
    ------
    PreflightFailed
        When the echo does not come in time or carries another value.
    """
    group, short = name.split(".")
    echoed: list[str] = []
    done = threading.Event()

    def on_update(_name: str, value_s: str) -> None:
        echoed.append(value_s)
        done.set()

    cf.param.add_update_callback(group=group, name=short, cb=on_update)
    try:
        cf.param.set_value(name, value)
        if not done.wait(timeout_s):
            raise PreflightFailed(f"no echo of parameter {name} within {timeout_s:.1f} s "
                                  "(the write or its answer was lost); retry preflight")
    finally:
        cf.param.remove_update_callback(group=group, name=short, cb=on_update)
    if not math.isclose(float(echoed[-1]), float(value), rel_tol=1e-6, abs_tol=1e-9):  # floats travel as float32
        raise PreflightFailed(f"parameter {name} echoed {echoed[-1]} instead of {value}")


def wait_for_estimator(cf: Crazyflie, config: SwarmLinkConfig, deadline_s: float) -> None:
    """Block until the position variance has settled, or raise at the deadline."""
    log = LogConfig(name="swarmtouch_kalman_variance", period_in_ms=config.estimator_log_period_ms)
    names = ("kalman.varPX", "kalman.varPY", "kalman.varPZ")
    for name in names:
        if cf.log.toc.get_element_by_complete_name(name) is None:
            raise PreflightFailed(f"log variable {name} is missing: the drone does not run the "
                                  "Kalman estimator; flash a firmware with it")
        log.add_variable(name, "float")
    history: deque[tuple[float, float, float]] = deque(maxlen=config.estimator_window)
    settled = threading.Event()

    def on_data(_ts: int, data: dict, _cfg: LogConfig) -> None:
        history.append(tuple(data[n] for n in names))
        if len(history) == history.maxlen:
            spread = [max(s[k] for s in history) - min(s[k] for s in history) for k in range(3)]
            if max(spread) < config.estimator_variance_threshold:
                settled.set()

    cf.log.add_config(log)
    log.data_received_cb.add_callback(on_data)
    log.start()
    try:
        if not settled.wait(max(deadline_s - time.monotonic(), 0.0)):
            last = history[-1] if history else None
            raise PreflightFailed(
                "position estimate did not settle before the preflight deadline (last variances "
                f"{last}); with motion capture, stream send_extpos() before preflight and check "
                "that the drone's markers are tracked")
    finally:
        log.data_received_cb.remove_callback(on_data)
        log.delete()


def preflight_drone(cf: Crazyflie, config: SwarmLinkConfig, *, reset_estimator: bool, setup=None) -> None:
    """Run every preflight check on one connected drone; raises :class:`PreflightFailed`.

    ``setup`` (a :class:`~swarmtouch.links.crazyflie.setup.DroneSetup`): its firmware parameters
    are written first, and it is armed last.
    """
    from swarmtouch.links.crazyflie import setup as drone_setup  # flightday hook: the drone type's setup

    deadline = time.monotonic() + config.estimator_settle_timeout_s
    try:
        if setup is not None and setup.firmware_params:
            drone_setup.apply_params(cf, setup.firmware_params, config.param_timeout_s)
    except drone_setup.SetupFailed as exc:
        raise PreflightFailed(str(exc)) from None
    for name in ("stabilizer.estimator", "kalman.resetEstimation"):
        if not has_param(cf, name):
            raise PreflightFailed(f"parameter {name} is missing from the drone's TOC; this "
                                  "firmware cannot fly with external positions")
    try:
        cf.param.get_value("stabilizer.estimator", timeout=config.param_timeout_s)
    except Exception as exc:  # noqa: BLE001 - cflib raises bare Exception on timeout
        raise PreflightFailed(f"parameters are not readable: {exc}") from exc
    if has_param(cf, "commander.enHighLevel"):
        set_param_confirmed(cf, "commander.enHighLevel", 1, config.param_timeout_s)
    if config.use_kalman_estimator:
        set_param_confirmed(cf, "stabilizer.estimator", KALMAN_ESTIMATOR, config.param_timeout_s)
    if reset_estimator:
        set_param_confirmed(cf, "kalman.resetEstimation", 1, config.param_timeout_s)
        time.sleep(0.1)
        set_param_confirmed(cf, "kalman.resetEstimation", 0, config.param_timeout_s)
        wait_for_estimator(cf, config, deadline)
    try:  # flightday hook: arm last (an armed brushless drone spins its motors at idle)
        if setup is not None and setup.arming_required:
            drone_setup.arm(cf, config.param_timeout_s)
        else:
            drone_setup.check_not_waiting_for_arming(cf, config.param_timeout_s)
    except drone_setup.SetupFailed as exc:
        raise PreflightFailed(str(exc)) from None
