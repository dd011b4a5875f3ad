"""atnp_sumo: air-taxi networks (the paper's ATNP) over real cities, co-simulated with Eclipse SUMO.

Importing this package needs neither SUMO nor ``SUMO_HOME``: only ``atnp_sumo.sumo`` touches
libsumo, TraCI, sumolib or SUMO's binaries, and it is imported lazily by the commands that need it.
"""

__version__ = "0.1.0"
