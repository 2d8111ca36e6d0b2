"""The operator console: a live page of the swarm, the hand and the glove, with Land and Emergency stop.

:mod:`.snapshot` turns the runtime's tick state into plain data, :mod:`.glove_levels` says how
strongly each glove motor is driven now, :mod:`.publisher` hands snapshots from the 80 Hz loop to
:mod:`.server` (aiohttp, its own thread) without ever waiting, and ``static/`` is the page.
"""
