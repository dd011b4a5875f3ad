"""The vertiport-operations and energy files: ``vertiport-events.csv`` and ``air-battery.xml``.

``vertiport-events.csv`` has the header ``time_s,vertiport,aircraft,event,pad,stand`` and one
line per event (``land``, ``takeoff``, ``hold_start``, ``hold_end``, ``charge_start``,
``charge_end``, ``board``, ``alight``): the time [s], the vertiport's and the aircraft's ids,
and the index of the pad or stand involved (empty when unlimited or none). Each step's lines
go out in one ``write`` call, so the file is a valid CSV however the run ends.

``air-battery.xml`` follows SUMO's ``battery_file.xsd`` (what ``--battery-output`` writes): a
``<timestep>`` every air step with one ``<vehicle>`` per aircraft. Energies are in Wh as in
SUMO: ``energyConsumed`` and ``energyCharged`` over the step, ``totalEnergyConsumed`` since the
start, ``actualBatteryCapacity`` the charge now, ``maximumBatteryCapacity`` the battery.
``chargingStationId`` is ``NULL`` (SUMO's word) or the vertiport charging the aircraft,
``timeStopped`` the seconds since it parked (the end of its landing roll), ``x, y`` network
coordinates; an aircraft is on no lane, so ``lane`` is left out and ``posOnLane`` is 0.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

import numpy as np

from atnp_sumo.files import open_new_stream, write_error
from atnp_sumo.output.xmlstream import XmlStreamWriter, escape_attr, fixed

EVENTS_FILE = "vertiport-events.csv"
BATTERY_FILE = "air-battery.xml"
HEADER = ("time_s", "vertiport", "aircraft", "event", "pad", "stand")


class VertiportEventLog:
    """``vertiport-events.csv``, truncated and given its header when opened."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self._fd: int | None = open_new_stream(self.path, append=True)
        self._size = 0  # the bytes of whole lines written
        self._write(",".join(HEADER) + "\n")

    def write_events(self, events, vertiport_ids, aircraft_ids) -> None:
        """``events``: ``(t, vertiport, aircraft, kind, pad, stand)`` tuples (indices)."""
        if not events:
            return
        lines = [f"{fixed(t)},{vertiport_ids[v]},{aircraft_ids[a]},{kind},"
                 f"{pad if pad >= 0 else ''},{stand if stand >= 0 else ''}\n"
                 for t, v, a, kind, pad, stand in events]
        self._write("".join(lines))

    def _write(self, text: str) -> None:
        data = text.encode()
        blob = memoryview(data)
        try:
            while blob:
                blob = blob[os.write(self._fd, blob):]
        except OSError as exc:  # disk full, file too large: whole lines only
            with contextlib.suppress(OSError):
                os.ftruncate(self._fd, self._size)
            raise write_error(self.path, exc) from None
        self._size += len(data)

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None


class BatteryWriter:
    """``air-battery.xml``, one ``<timestep>`` per call of :meth:`write_step`."""

    def __init__(self, path: str | Path, aircraft_ids, vertiport_ids, capacity_kwh: float):
        self._xml = XmlStreamWriter(path, "battery-export", schema="battery_file.xsd")
        self._ids = [escape_attr(i) for i in aircraft_ids]
        self._stations = ["NULL"] + [escape_attr(v) for v in vertiport_ids]
        self._capacity = f"{capacity_kwh * 1000:.2f}"

    def write_step(self, t: float, soc_kwh, used_kwh, total_used_kwh, charged_kwh,
                   charging_at, x, y, speed, stopped_s) -> None:
        """Arrays over the fleet; ``charging_at`` the vertiport index or -1."""
        station = np.asarray(charging_at) + 1
        rows = zip(self._ids, (np.round(np.asarray(used_kwh) * 1000, 2) + 0.0).tolist(),
                   (np.round(np.asarray(total_used_kwh) * 1000, 2) + 0.0).tolist(),
                   (np.round(np.asarray(soc_kwh) * 1000, 2) + 0.0).tolist(),
                   station.tolist(),
                   (np.round(np.asarray(charged_kwh) * 1000, 2) + 0.0).tolist(),
                   np.asarray(speed, float).tolist(), np.round(x, 2).tolist(),
                   np.round(y, 2).tolist(), np.asarray(stopped_s, float).tolist(), strict=True)
        body = "".join(
            f'        <vehicle id="{i}" energyConsumed="{used:.2f}" '
            f'totalEnergyConsumed="{total:.2f}" totalEnergyRegenerated="0.00" '
            f'actualBatteryCapacity="{soc:.2f}" maximumBatteryCapacity="{self._capacity}" '
            f'chargingStationId="{self._stations[s]}" energyCharged="{charged:.2f}" '
            f'energyChargedInTransit="0.00" energyChargedStopped="{charged:.2f}" '
            f'speed="{v:.2f}" acceleration="0.00" x="{px:.2f}" y="{py:.2f}" posOnLane="0.00" '
            f'timeStopped="{stop:.2f}"/>\n'
            for i, used, total, soc, s, charged, v, px, py, stop in rows)
        self._xml.write_raw(f'    <timestep time="{fixed(t)}">\n{body}    </timestep>\n')

    def close(self) -> None:
        self._xml.close()
