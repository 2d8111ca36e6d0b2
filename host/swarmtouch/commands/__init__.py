"""Command-line commands, one module each (see :mod:`swarmtouch.cli`)."""
