"""File names and prefixes shared by the runs and the SUMO side, in a module that imports nothing
(the air core, which runs without SUMO, needs them to know a run folder's files)."""

#: what ``sumo -c RUN/<name>.sumocfg`` puts before the name of each output file it writes
REPLAY_PREFIX = "replay-"
#: the legs a door-to-door run fed SUMO live, as a route file its .sumocfg (and its replay)
#: loads
DOOR_LEGS_FILE = "door-legs.rou.xml"
