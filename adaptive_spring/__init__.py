"""aspring: energy-optimal parallel torsion springs for legged robots.

Library layout (one module per concept): ``model`` (the compiled stand and its run-time
parameters), ``trajectory`` (base-height reference and IK), ``experiment`` (one run:
warm-up, logging, energy), ``energy`` and ``fit`` (energy models and the optimal
spring), ``config`` and ``sweep`` (scenario sets), ``report`` and ``plots`` (result
files), ``bench`` (MAVLink bridge and simulated stand), ``cli`` (the command line).
"""

__version__ = "0.1.0"
