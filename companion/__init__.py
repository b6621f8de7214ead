"""selos companion: SELOS path-following guidance for ArduSub-style vehicles.

`companion.core` is the pure guidance core (no sockets, clocks, files or pymavlink);
the other modules are the thin shell around it and the plumbing shared with `sim_bridge`.
"""

__version__ = "0.1.0"
