"""How fast the virtual Roomba runs against the wall clock.

It imports nothing, so the command line's parsers can name these in their help
without loading the simulator.
"""

FAST_TIME_SCALE = 50.0
"""Simulated seconds per wall second of ``sim-robot --fast``, and of ``run --sim`` and
``record --sim`` unless ``--speed`` says otherwise."""
MAX_TIME_SCALE = 1e6
"""Served time scales (simulated seconds per wall second) are above 0 and at most this."""
