"""Run directories: what a SwarmTouch run writes (config, versions, per-tick log, events) and
how to read it back (for plots, summaries and replay)."""

from swarmtouch.runlog.reader import RunData, load_run, mcap_messages, mcap_records
from swarmtouch.runlog.writer import RunLogWriter, new_run_dir

__all__ = ["RunData", "RunLogWriter", "load_run", "mcap_messages", "mcap_records", "new_run_dir"]
