"""The air model (the paper's ATNP): fleet state as parallel arrays, unicycle kinematics, flight
levels, Poisson demand, the simulator that applies the three phases' actions, encounters in
continuous time, and the paper's metrics.

May import: the core modules only. No SUMO, no maps, no files: the phases' protocols are in
:mod:`atnp_sumo.air.policy`, and :mod:`atnp_sumo.control` implements them.
"""
