"""hoexp: simulator-in-the-loop manual-control experiments and objective operator identification.

The science follows Roggenkämper et al., "Objective ARX Model Order Selection for
Multi-Channel Human Operator Identification" (yaw tracking, double-integrator controlled
element, washout-filtered motion, compensatory/pursuit displays, ARX + modified BIC).
"""

__version__ = "0.2.0"
"""The software version; every recording carries it (metadata `software_version`, MCAP library)."""
