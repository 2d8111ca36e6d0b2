"""Simulators for SwarmTouch: everything the host talks to, so the system runs without hardware."""
