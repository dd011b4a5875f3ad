"""The one boundary to Eclipse SUMO: the only subpackage that imports libsumo, TraCI or sumolib,
or runs SUMO's programs.

Importing this package is cheap and needs no SUMO: each module imports what it needs.

* ``binaries``: finding SUMO and running its programs (``SumoError``)
* ``netbuild``: road networks in the region frame, synthetic or from OpenStreetMap
* ``additional``: vertiports as POIs, and their nearest road positions
* ``config``: ``.sumocfg`` files
"""
