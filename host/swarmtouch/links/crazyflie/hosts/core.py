"""The link host's per-tick logic, pure: no threads, no I/O, an injected clock.

The shell (:mod:`.host`) tells it when the runtime was heard and steps it with ``tick(now_s)``;
it answers what to do: say hello (no runtime yet), publish the state, or land every drone because
the runtime has been silent for ``lost_runtime_timeout_s``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from swarmtouch.links.crazyflie.hosts.wire import HELLO_PERIOD_S, HOST_STATE_PERIOD_S

HELLO = "hello"
STATE = "state"
LAND_ALL = "land_all"


@dataclass(frozen=True)
class HostActions:
    """What one tick asks the shell to do."""

    hello: bool = False
    state: bool = False
    land_all: bool = False
    silent_s: float = 0.0


class LinkHostCore:
    """Lost-runtime timer and publish schedule of one link host.

    Parameters
    ----------
    state_period_s, hello_period_s
        How often the state (while assigned) and the hello (while waiting) are published.

    Examples
    --------
    >>> core = LinkHostCore()
    >>> core.assign(0.0, lost_runtime_timeout_s=0.5)
    >>> core.tick(0.6).land_all
    True
    >>> core.tick(0.7).land_all   # once
    False
    """

    def __init__(self, *, state_period_s: float = HOST_STATE_PERIOD_S, hello_period_s: float = HELLO_PERIOD_S) -> None:
        self.state_period_s = state_period_s
        self.hello_period_s = hello_period_s
        self.assigned = False
        self.runtime_lost = False
        self.lost_runtime_timeout_s = math.inf
        self.last_heard_s = -math.inf
        self._next_hello_s = -math.inf
        self._next_state_s = -math.inf

    def assign(self, now_s: float, *, lost_runtime_timeout_s: float) -> None:
        """A runtime took this host's drones (its connect message arrived)."""
        self.assigned = True
        self.runtime_lost = False
        self.lost_runtime_timeout_s = lost_runtime_timeout_s
        self.last_heard_s = now_s

    def release(self) -> None:
        """The runtime closed the link: wait for the next one."""
        self.assigned = False
        self.runtime_lost = False

    def heard(self, now_s: float) -> None:
        """A message from this host's runtime arrived."""
        self.last_heard_s = max(self.last_heard_s, now_s)

    def tick(self, now_s: float) -> HostActions:
        """What to do now."""
        if not self.assigned:
            if now_s < self._next_hello_s:
                return HostActions()
            self._next_hello_s = now_s + self.hello_period_s
            return HostActions(hello=True)
        state = now_s >= self._next_state_s
        if state:
            self._next_state_s = now_s + self.state_period_s
        silent = now_s - self.last_heard_s
        land = False
        if silent > self.lost_runtime_timeout_s:
            # Once per silence: the drones are landing; the runtime may come back, but they stay down
            # until it takes them off again (the in-process link refuses setpoints after a landing).
            land = not self.runtime_lost
            self.runtime_lost = True
        else:
            self.runtime_lost = False
        return HostActions(state=state, land_all=land, silent_s=silent)
