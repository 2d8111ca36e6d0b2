"""The SwarmTouch runtime: config, the control loop and its phases, timing and the run summary."""

from swarmtouch.runtime.config import RuntimeConfig, load_runtime_config

__all__ = ["RuntimeConfig", "load_runtime_config"]
