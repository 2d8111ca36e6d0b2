"""Tolerances of the simavr tests and a readable report of edge errors."""

from __future__ import annotations

from collections.abc import Sequence

from swarmtouch import protocol

from swarmtouch_sim.pattern_timeline import EdgeError

EDGE_TOLERANCE_MS = 2.0
DUTY_TOLERANCE = 0.02  # of full duty: +-2 % duty cycle


def assert_edges_within_tolerance(errors: Sequence[EdgeError], what: str) -> None:
    """Fail with a table of every edge if any is off by more than the tolerances."""
    bad = [e for e in errors if abs(e.time_error_ms) > EDGE_TOLERANCE_MS or abs(e.duty_error) > DUTY_TOLERANCE]
    if bad:
        table = "\n".join(
            f"  {protocol.FINGERS[e.motor].name:6s} expected {e.expected.t_ms:10.3f} ms duty {e.expected.duty:5.1f}  "
            f"measured {e.measured.t_ms:10.3f} ms duty {e.measured.duty:6.2f}  error {e.time_error_ms:+.3f} ms "
            f"{100 * e.duty_error:+.2f} %{'  <--' if e in bad else ''}"
            for e in errors
        )
        raise AssertionError(
            f"{what}: {len(bad)} of {len(errors)} edges outside +-{EDGE_TOLERANCE_MS} ms / +-{100 * DUTY_TOLERANCE:.0f} % duty\n{table}"
        )
