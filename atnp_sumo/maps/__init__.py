"""Geography and the vertiport maps: regions and their projections, gridded population
(GeoNames, GeoTIFF/ASCII rasters), land and water, the road lattice, and the paper's Algorithm
GenerateVertiports with its arrival rates.

May import: the core modules (``errors``, ``files``, ``config``). Nothing here runs SUMO; the
road network is converted by ``python -m atnp_sumo.build`` through :mod:`atnp_sumo.sumo`.
"""
