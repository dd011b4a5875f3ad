"""What the tests expect of SUMO's own release, in one place: the release pinned in
pyproject.toml, the quirks of its schemas, and the exact words of its messages that the tests
read. Moving to another release starts here: tests/sumo/test_sumo_release.py checks that every
entry still holds for the installed SUMO, so a quirk SUMO has fixed fails loudly instead of
hiding behind its workaround.
"""

#: every SUMO package (eclipse-sumo, libsumo, sumolib, traci, sumo-data) is of this release
RELEASE = "1.28.0"

#: attributes SUMO writes that its own schema does not declare: (schema, element, attribute)
UNDECLARED_ATTRIBUTES = (("statistic_file.xsd", "rideStatistics", "waitingTime"),)

#: SUMO's schemas that do not load (summary_file.xsd names a type it does not define), so the
#: files they describe are read and checked by hand, not validated
SCHEMAS_THAT_DO_NOT_LOAD = ("summary_file.xsd",)

#: the line SUMO prints past --aggregate-warnings for the rest of one kind of warning
AGGREGATED_WARNINGS = ("Warning: {count} total messages of type: Teleporting vehicle '%'; "
                       "waited too long, lane='%', time=%.")
#: one warning of that kind, as SUMO prints it
TELEPORT_WARNING = "Warning: Teleporting vehicle '{vehicle}'; waited too long, lane='{lane}', " \
                   "time={time}."


def without_undeclared(root, schema: str) -> None:
    """Drop from an ElementTree ``root`` the attributes SUMO writes but ``schema`` does not
    declare (in place), so that the rest can be validated."""
    for name, element, attribute in UNDECLARED_ATTRIBUTES:
        if name == schema:
            for node in root.iter(element):
                node.attrib.pop(attribute, None)
