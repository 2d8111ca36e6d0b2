"""The glove's supply voltage against the config's warning threshold: one warning per dip.

A pure core (no I/O, no clock): the link feeds it every Status it sees and logs and calls back
when :meth:`SupplyMonitor.update` says a warning is due.
"""

from __future__ import annotations

# The supply must rise this far above the threshold before a new dip warns again: ADC noise of
# a count or two (about 20 mV each at 5 V) must not make a warning per Status.
HYSTERESIS_MV = 100


class SupplyMonitor:
    """Tracks the glove's reported supply.

    Parameters
    ----------
    threshold_mv : int
        Warn below this [mV]; 0 = never warn (the supply is still recorded).
    """

    def __init__(self, threshold_mv: int) -> None:
        self.threshold_mv = threshold_mv
        self.last_mv: int | None = None
        self.low = False

    def update(self, supply_mv: int) -> bool:
        """Record a Status's ``supply_mv``; True when it just fell below the threshold.

        0 means the firmware has not measured yet and changes nothing.
        """
        self.last_mv = supply_mv
        if not self.threshold_mv or not supply_mv:
            return False
        if not self.low and supply_mv < self.threshold_mv:
            self.low = True
            return True
        if self.low and supply_mv >= self.threshold_mv + HYSTERESIS_MV:
            self.low = False
        return False
