"""The air side's outputs, written as the run goes so that an interrupted run leaves valid files.

- :class:`TripinfoWriter`: passengers and air taxis in SUMO's tripinfo format;
- :class:`FcdWriter`: airborne taxis per time step in SUMO's FCD format;
- :class:`ConflictLog`: LOS/NMAC events as CSV;
- :func:`write_summary_json`: the run summary, written atomically.

The XML files validate against SUMO's own schemas (``tripinfo_file.xsd``, ``fcd_file.xsd``) and
are byte-identical for identical calls. Nothing here imports SUMO. Beside the writers:
``tripmetrics`` reads tripinfo files (ours and SUMO's) into the same metrics, ``plots`` draws
the figures, ``xmlutil`` holds the XML helpers shared with :mod:`atnp_sumo.sumo`.

May import: the core modules only.
"""

from atnp_sumo.output.events import ConflictLog
from atnp_sumo.output.fcd import FcdWriter, sumo_angle_deg
from atnp_sumo.output.summary import write_summary_json
from atnp_sumo.output.tripinfo import TripinfoWriter
from atnp_sumo.output.xmlstream import XmlStreamWriter

__all__ = [
    "ConflictLog",
    "FcdWriter",
    "TripinfoWriter",
    "XmlStreamWriter",
    "sumo_angle_deg",
    "write_summary_json",
]
