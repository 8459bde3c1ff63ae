"""Closed-loop simulation and the ``uvdar-escape`` command line (the simulation itself is
tracked by the simulation issue; the command line already renders and demonstrates)."""
