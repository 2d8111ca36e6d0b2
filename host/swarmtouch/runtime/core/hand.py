"""When the operator's hand is fresh, stale or lost: one rule, derived from the config.

The hand's *age* is the run-clock time since the last motion-capture frame that tracked it
arrived. Two thresholds, both from the config, and nothing else anywhere decides it:

- ``age <= controller.hand.lost_after_s`` (0.2 s): **fresh**. The controller is given that frame
  each tick (a frame it has already seen is recognised by its time stamp and changes nothing).
- older: **stale**. The controller is given no frame: its hand estimate has zero velocity (the
  hand-velocity estimator's own loss rule, the same number), and the next frame restarts its
  filter there instead of differencing across the gap.
- ``age > loop.hand_lost_hold_s`` (0.5 s): **lost**. Guidance holds the formation where it is
  until the hand is back (fault ``hand not tracked``, then ``hand_found``); the preflight waits
  for the hand; the console shows it untracked.

(Before this rule the runtime gave the controller frames up to 0.12 s old, a third number; for
time-stamped frames, which every source delivers, the two thresholds give the controller the
same frames.)
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class HandRule:
    """The hand's freshness thresholds [s] (see the module docstring).

    Attributes
    ----------
    stale_after_s : float
        Older than this the controller gets no frame (``controller.hand.lost_after_s``).
    lost_after_s : float
        Older than this the hand is lost and guidance holds (``loop.hand_lost_hold_s``).
    """

    stale_after_s: float
    lost_after_s: float

    @classmethod
    def from_config(cls, config) -> "HandRule":
        """The rule of a :class:`~swarmtouch.runtime.config.RuntimeConfig`."""
        return cls(config.controller.hand.lost_after_s, config.loop.hand_lost_hold_s)

    def fresh(self, age_s: float) -> bool:
        """The controller is given the hand's last frame."""
        return age_s <= self.stale_after_s

    def lost(self, age_s: float) -> bool:
        """Guidance holds; the hand counts as untracked."""
        return age_s > self.lost_after_s
