"""The one boundary to Eclipse SUMO: the only subpackage that imports libsumo, TraCI or sumolib,
or runs SUMO's programs.

Importing this package is cheap and needs no SUMO: each module imports what it needs.

* ``binaries``: finding SUMO and running its programs (``SumoError``)
* ``netbuild``: road networks in the region frame, synthetic or from OpenStreetMap
* ``additional``: vertiports as POIs, and their nearest road positions
* ``config``: ``.sumocfg`` files
* ``mapfiles``: the SUMO mirror of a vertiport map (POIs, CSV, ``.sumocfg``, road positions)
* ``names``: the file names the runs and the SUMO side share (imports nothing)
* ``session``, ``cosim``: a SUMO run through libsumo or TraCI, stepping the air model
* ``ground``, ``background``, ``roadgraph``: ground taxis, background traffic, the road graph

May import: the core modules, :mod:`atnp_sumo.maps` (regions, population) and
:mod:`atnp_sumo.output` (its XML helpers).
"""
