"""Foxglove: the run's well-known messages (:mod:`.scene`), the live WebSocket server
(:mod:`.live`) and a layout (``layout.json``) for Foxglove's 3D, Plot, Log and Service Call panels."""
