"""The air side's output writers: SUMO-schema validity, read-back by SUMO's tools, well-formed files
after a kill, byte determinism, escaping, the angle convention, the CSV log, the atomic summary."""

from __future__ import annotations

import contextlib
import csv
import json
import math
import os
import re
import signal
import socket
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path
from unittest import mock

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from atnp_sumo.output import (
    ConflictLog,
    FcdWriter,
    TripinfoWriter,
    XmlStreamWriter,
    sumo_angle_deg,
    write_summary_json,
)
from atnp_sumo.output.events import HEADER
from atnp_sumo.output.xmlstream import escape_attr, fixed, format_value

sumo = pytest.importorskip("sumo")
xmlschema = pytest.importorskip("xmlschema")

PROJECT = Path(__file__).resolve().parents[1]
SUMO_HOME = Path(sumo.SUMO_HOME)
XSD = SUMO_HOME / "data" / "xsd"


# ----------------------------------------------------------------------------------------------
# Schemas, loaded from the local files with any network access refused.


@contextlib.contextmanager
def offline():
    """Refuse every socket connection: the XSDs and their includes must come from disk."""
    def refuse(*args, **kwargs):
        raise AssertionError(f"network access attempted: {args!r}")

    with mock.patch.object(socket.socket, "connect", refuse), \
            mock.patch.object(socket, "create_connection", refuse):
        yield


@pytest.fixture(scope="module")
def schemas():
    with offline():
        # "sandbox": only files under the schema's own folder (types/base.xsd) may be loaded.
        return {name: xmlschema.XMLSchema(str(XSD / name), allow="sandbox")
                for name in ("tripinfo_file.xsd", "fcd_file.xsd")}


def schema_errors(schema, path) -> list:
    with offline():
        return list(schema.iter_errors(str(path)))


def assert_valid(schema, path):
    errors = schema_errors(schema, path)
    assert not errors, f"{path.name}: {errors[0]}"


# ----------------------------------------------------------------------------------------------
# Sample content.


def write_sample_trips(path: Path) -> None:
    with TripinfoWriter(path) as out:
        out.write_person("p0", 10.0, 250.5, {"vehicle": "air0", "depart": 40.25,
                                             "routeLength": 8123.456, "timeLoss": 3.0})
        out.write_person("p1", 20.0, None, {"vehicle": "", "depart": None, "routeLength": -1})
        out.write_vehicle("air0", 0.0, 3600.0, 3600.0, 45678.9,
                          taxi={"customers": 2, "occupiedDistance": 16000.25,
                                "occupiedTime": 410.0},
                          departLane="V3", arrivalLane="V7", waitingTime=30.0, waitingCount=1,
                          stopTime=120.0, rerouteNo=4)
        out.write_vehicle("air1", 0.0, None, 3600.0, 100.0, vaporized="end")


def write_sample_fcd(path: Path, geo: bool = False) -> None:
    with FcdWriter(path, geo=geo) as out:
        out.write_step(0.0, ["air0", "air1"], [100.0, -2.5], [200.0, 300.125], [300.0, 600.0],
                       [0.0, math.pi / 2], [55.5, 0.0],
                       lon=[-73.985, -73.9], lat=[40.75, 40.8])
        out.write_step(10.0, ["air1"], [5.0], [6.0], [600.0], [math.pi], [40.0],
                       lon=[-73.95], lat=[40.7], type=["heavyTaxi"])
        out.write_step(20.0, [], [], [], [], [], [], lon=[], lat=[])


# ----------------------------------------------------------------------------------------------
# Formatting and escaping.


def test_fixed_has_exact_decimals_and_no_negative_zero():
    assert fixed(12.5) == "12.50"
    assert fixed(3) == "3.00"
    assert fixed(-0.001) == "0.00"
    assert fixed(-0.0) == "0.00"
    assert fixed(-0.006) == "-0.01"
    assert fixed(1.23456789, 6) == "1.234568"
    for bad in (math.nan, math.inf, -math.inf):
        with pytest.raises(ValueError):
            fixed(bad)


def test_format_value_by_type():
    assert format_value("1.5") == "1.5"  # strings are used as given
    assert format_value(True) == "true"
    assert format_value(np.bool_(False)) == "false"
    assert format_value(7) == "7"
    assert format_value(np.int64(-3)) == "-3"
    assert format_value(np.float32(0.5)) == "0.50"
    assert format_value(2.0) == "2.00"
    with pytest.raises(TypeError):
        format_value(object())


def test_escape_attr_special_characters_round_trip(tmp_path):
    value = 'a&b<c>"d\'e\tf\ng\rh'
    assert escape_attr(value) == "a&amp;b&lt;c&gt;&quot;d'e&#9;f&#10;g&#13;h"
    path = tmp_path / "esc.xml"
    with XmlStreamWriter(path, "tripinfos", schema="tripinfo_file.xsd") as out:
        out.write_element("x", {"v": value})
    assert ET.parse(path).getroot()[0].get("v") == value


@pytest.mark.parametrize("char", ["\x00", "\x01", "\x0b", "\x1f", "\ud800", "\uffff"])
def test_escape_attr_refuses_characters_xml_cannot_hold(char):
    with pytest.raises(ValueError):
        escape_attr(f"id{char}")


_XML_UNWRITABLE = "\ufffe\uffff" + "".join(chr(c) for c in range(32) if c not in (9, 10, 13))


@settings(max_examples=200, deadline=None)
@given(st.text(alphabet=st.characters(blacklist_categories=("Cs",),
                                      blacklist_characters=_XML_UNWRITABLE)))
def test_escaped_text_parses_back_unchanged(text):
    root = ET.fromstring(f'<r v="{escape_attr(text)}"/>')
    assert root.get("v") == text


def test_header_is_sumo_like_and_dateless(tmp_path):
    path = tmp_path / "h.xml"
    XmlStreamWriter(path, "tripinfos", schema="tripinfo_file.xsd").close()
    text = path.read_text()
    assert text.startswith('<?xml version="1.0" encoding="UTF-8"?>\n\n<!-- generated by atnp_sumo ')
    assert 'xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/tripinfo_file.xsd"' in text
    assert 'xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"' in text
    assert not re.search(r"\d{4}-\d\d-\d\d|\d\d:\d\d", text)
    assert text.endswith("</tripinfos>\n")
    assert len(ET.parse(path).getroot()) == 0


def test_header_comment_and_root_attrs(tmp_path):
    path = tmp_path / "h.xml"
    XmlStreamWriter(path, "tripinfos", schema="tripinfo_file.xsd", header_comment="run 7",
                    root_attrs={"version": "1.20"}).close()
    text = path.read_text()
    assert "<!-- run 7 -->" in text
    assert '<tripinfos version="1.20" xmlns:xsi=' in text
    with pytest.raises(ValueError):
        XmlStreamWriter(tmp_path / "c.xml", "r", schema="x.xsd", header_comment="a -- b")
    with pytest.raises(ValueError):
        XmlStreamWriter(tmp_path / "c.xml", "r", schema="x.xsd", flush_every=-1)


# ----------------------------------------------------------------------------------------------
# The stream: complete on disk after every flush.


def test_file_is_complete_after_every_flush(tmp_path):
    path = tmp_path / "s.xml"
    out = XmlStreamWriter(path, "tripinfos", schema="tripinfo_file.xsd")
    for k in range(1, 6):
        out.write_element("e", {"i": k}, [("c", {"n": k}), ("d", {}, [("f", {"g": "h"})])])
        root = ET.parse(path).getroot()  # read while the writer is still open
        assert [int(e.get("i")) for e in root] == list(range(1, k + 1))
        assert root[-1].find("d/f").get("g") == "h"
    out.close()
    out.close()  # idempotent
    assert out.closed
    with pytest.raises(ValueError):
        out.write_element("e", {"i": 9})
    assert len(ET.parse(path).getroot()) == 5


def test_flush_every_n_keeps_the_rest_buffered(tmp_path):
    path = tmp_path / "s.xml"
    out = XmlStreamWriter(path, "tripinfos", schema="tripinfo_file.xsd", flush_every=3)

    def on_disk():
        return len(ET.parse(path).getroot())

    out.write_element("e")
    out.write_element("e")
    assert on_disk() == 0
    out.write_element("e")
    assert on_disk() == 3
    out.write_element("e")
    assert on_disk() == 3
    out.flush()
    assert on_disk() == 4
    out.write_element("e")
    out.close()
    assert on_disk() == 5


def test_flush_every_zero_flushes_only_on_request(tmp_path):
    path = tmp_path / "s.xml"
    with XmlStreamWriter(path, "tripinfos", schema="tripinfo_file.xsd", flush_every=0,
                         fsync=True) as out:
        for _ in range(10):
            out.write_element("e")
        assert len(ET.parse(path).getroot()) == 0
        out.flush()
        assert len(ET.parse(path).getroot()) == 10


def test_context_manager_closes_on_error(tmp_path):
    path = tmp_path / "s.xml"
    with pytest.raises(RuntimeError), \
            XmlStreamWriter(path, "tripinfos", schema="tripinfo_file.xsd", flush_every=0) as out:
        out.write_element("e")
        raise RuntimeError("boom")
    assert out.closed
    assert len(ET.parse(path).getroot()) == 1


# The child keeps writing until it is killed; it says "ready" once `ready` elements are on disk.
_CHILD = r"""
import signal, sys
# the signals' default actions, whatever this test run was started with (a shell's background
# job inherits SIGINT ignored, and the kill under test would then never land)
signal.signal(signal.SIGINT, signal.default_int_handler)
signal.signal(signal.SIGTERM, signal.SIG_DFL)
from atnp_sumo.output import FcdWriter, TripinfoWriter
kind, path, flush_every, ready, limit = sys.argv[1], sys.argv[2], *map(int, sys.argv[3:6])
if kind == "trips":
    out = TripinfoWriter(path, flush_every=flush_every)
    def write(k):
        out.write_person(f"p{k}", k, k + 100.0, {"vehicle": f"air{k % 7}", "depart": k + 5.0,
                                                 "routeLength": 1000.0 + k})
else:
    out = FcdWriter(path, flush_every=flush_every)
    ids = [f"air{i}" for i in range(20)]
    def write(k):
        x = [float(k + i) for i in range(20)]
        out.write_step(10.0 * k, ids, x, x, [300.0] * 20, [0.1 * i for i in range(20)], x)
with out:
    k = 0
    while limit < 0 or k < limit:
        write(k)
        k += 1
        if k == ready:
            print("ready", flush=True)
    print("ready", flush=True)
    import time
    time.sleep(60)
"""


def run_child_until_ready(kind, path, *, flush_every=1, ready=100, limit=-1):
    env = dict(os.environ, PYTHONPATH=str(PROJECT))
    child = subprocess.Popen(
        [sys.executable, "-c", _CHILD, kind, str(path), str(flush_every), str(ready), str(limit)],
        stdout=subprocess.PIPE, env=env, cwd=str(PROJECT))
    assert child.stdout.readline().strip() == b"ready", "child did not start writing"
    return child


def whole_or_torn_last_flush(path, root_tag, element_tag, signum):
    """The file's document; or, where a signal that kills outright cut the last flush's write
    between two memory pages (xmlstream.py's documented limit (1): SIGKILL, or SIGTERM without
    a handler), the document before that flush, which the file must still hold byte for byte,
    followed only by part of that one flush (one element: the child flushes every element)."""
    data = path.read_bytes()
    try:
        return ET.fromstring(data)
    except ET.ParseError:
        if signum == signal.SIGINT:  # Python's handler runs after the write: never torn
            raise
    start = data.rfind(b"<" + element_tag.encode() + b" ")
    assert start > 0, "unparsable, and not a torn flush"
    closing = f"</{root_tag}>\n".encode()
    torn = data[start:]
    assert torn.count(b"<" + element_tag.encode() + b" ") == 1  # one element's write, no more
    assert closing not in torn[:-len(closing)]  # no whole document ends inside the tail
    path.write_bytes(data[:start] + closing)  # what the file held before that flush
    return ET.parse(path).getroot()


@pytest.mark.parametrize("kind", ["trips", "fcd"])
@pytest.mark.parametrize("signum", [signal.SIGKILL, signal.SIGTERM, signal.SIGINT])
def test_killed_writer_leaves_a_valid_file(tmp_path, schemas, kind, signum):
    path = tmp_path / f"{kind}.xml"
    child = run_child_until_ready(kind, path)
    try:
        time.sleep(0.02)  # let it write on: the signal lands mid-run, at no chosen point
        os.kill(child.pid, signum)
        child.wait(timeout=30)
    finally:
        child.kill()  # never left writing forever behind a failed test
    root = whole_or_torn_last_flush(path, "tripinfos" if kind == "trips" else "fcd-export",
                                    "personinfo" if kind == "trips" else "timestep", signum)
    if kind == "trips":
        ids = [e.get("id") for e in root]
        assert ids == [f"p{k}" for k in range(len(ids))]
        assert len(ids) >= 100
        assert_valid(schemas["tripinfo_file.xsd"], path)
    else:
        times = [float(e.get("time")) for e in root]
        assert times == [10.0 * k for k in range(len(times))]
        assert len(times) >= 100
        assert all(len(step) == 20 for step in root)
        assert_valid(schemas["fcd_file.xsd"], path)


def test_a_torn_last_flush_is_told_from_a_broken_file(tmp_path):
    # the check above, on files made to order: a write cut between pages leaves the document
    # before that flush plus part of one element; anything else is still a failure
    from atnp_sumo.output import TripinfoWriter

    path = tmp_path / "trips.xml"
    with TripinfoWriter(path) as out:
        for k in range(3):
            out.write_person(f"p{k}", k, k + 100.0, {"vehicle": "air1", "depart": k + 5.0,
                                                     "routeLength": 1000.0})
    whole = path.read_bytes()
    end = whole.rindex(b"</tripinfos>")
    path.write_bytes(whole[:end] + b'    <personinfo id="p3" depart="3.00" dur')
    root = whole_or_torn_last_flush(path, "tripinfos", "personinfo", signal.SIGKILL)
    assert [e.get("id") for e in root] == ["p0", "p1", "p2"]
    path.write_bytes(whole[:end] + b'    <personinfo id="p3" depart="3.00" dur')
    with pytest.raises(ET.ParseError):  # Ctrl-C cannot tear a write
        whole_or_torn_last_flush(path, "tripinfos", "personinfo", signal.SIGINT)
    broken = whole.replace(b'id="p0"', b'id="p0', 1)  # an earlier element damaged
    path.write_bytes(broken[:broken.rindex(b"</tripinfos>")] + b'    <personinfo id="p3" d')
    with pytest.raises(ET.ParseError):
        whole_or_torn_last_flush(path, "tripinfos", "personinfo", signal.SIGKILL)


def test_kill_loses_only_the_unflushed_elements(tmp_path):
    path = tmp_path / "trips.xml"
    # 120 elements written, flushed every 50: 100 on disk, 20 buffered when the kill comes.
    child = run_child_until_ready("trips", path, flush_every=50, ready=-1, limit=120)
    try:
        os.kill(child.pid, signal.SIGKILL)
        child.wait(timeout=30)
    finally:
        child.kill()
    assert [e.get("id") for e in ET.parse(path).getroot()] == [f"p{k}" for k in range(100)]


# ----------------------------------------------------------------------------------------------
# Tripinfo.


def test_schemas_load_offline_and_do_reject_bad_files(tmp_path, schemas):
    path = tmp_path / "bad.xml"
    with XmlStreamWriter(path, "tripinfos", schema="tripinfo_file.xsd") as out:
        out.write_element("tripinfo", {"id": "v", "depart": "0.00"})  # required attrs missing
    assert schema_errors(schemas["tripinfo_file.xsd"], path)


def test_tripinfo_is_valid_and_sumolib_reads_the_values(tmp_path, schemas):
    import sumolib

    path = tmp_path / "tripinfo.xml"
    write_sample_trips(path)
    assert_valid(schemas["tripinfo_file.xsd"], path)

    p0, p1 = sumolib.output.parse(str(path), "personinfo")
    assert (p0.id, p0.depart, p0.type) == ("p0", "10.00", "airPassenger")
    ride = p0.ride[0]
    assert ride.vehicle == "air0"
    assert (ride.depart, ride.arrival) == ("40.25", "250.50")
    assert ride.waitingTime == "30.25"  # boarding - appearing
    assert ride.duration == "210.25"  # arrival - boarding
    assert (ride.routeLength, ride.timeLoss, ride.arrivalPos) == ("8123.46", "3.00", "0.00")
    # SUMO's meaning: duration = arrival - depart, wait included; traveltime = duration - wait
    assert (p0.duration, p0.waitingTime, p0.timeLoss, p0.traveltime) == (
        "240.50", "30.25", "3.00", "210.25")
    never = p1.ride[0]  # never picked up: SUMO's -1 for what did not happen
    assert (never.vehicle, never.depart, never.arrival, never.waitingTime, never.duration) == (
        "NULL", "-1", "-1", "-1", "-1")  # SUMO writes NULL

    v0, v1 = sumolib.output.parse(str(path), "tripinfo")
    assert (v0.id, v0.depart, v0.arrival, v0.duration, v0.routeLength) == (
        "air0", "0.00", "3600.00", "3600.00", "45678.90")
    assert (v0.departLane, v0.arrivalLane, v0.vType, v0.devices) == (
        "V3", "V7", "airtaxi", "tripinfo_air0 taxi_air0")
    assert (v0.waitingTime, v0.waitingCount, v0.stopTime, v0.rerouteNo) == (
        "30.00", "1", "120.00", "4")
    taxi = v0.taxi[0]
    assert (taxi.customers, taxi.occupiedDistance, taxi.occupiedTime) == (
        "2", "16000.25", "410.00")
    assert (v1.arrival, v1.vaporized, v1.devices, v1.taxi) == ("-1", "end", "tripinfo_air1", None)
    assert (v1.arrivalPos, v1.arrivalSpeed, never.arrivalPos) == ("-1.00", "-1.00", "-1")


def test_sumo_tripinfodiff_tool_reads_our_files(tmp_path):
    orig, new, diff = tmp_path / "a.xml", tmp_path / "b.xml", tmp_path / "diff.xml"
    write_sample_trips(orig)
    with TripinfoWriter(new) as out:
        out.write_person("p0", 10.0, 260.5, {"vehicle": "air1", "depart": 50.25,
                                             "routeLength": 8123.456, "timeLoss": 3.0})
        out.write_vehicle("air0", 0.0, 3610.0, 3610.0, 45678.9, departLane="V3")
    tool = SUMO_HOME / "tools" / "output" / "tripinfoDiff.py"
    env = dict(os.environ, SUMO_HOME=str(SUMO_HOME))
    for extra, tag, attr, expected in (([], "vehicle", "durationDiff", 10.0),
                                       (["--persons"], "personinfo", "rideWaitDiff", 10.0)):
        subprocess.run([sys.executable, str(tool), str(orig), str(new), str(diff), *extra],
                       check=True, env=env, capture_output=True, timeout=60)
        rows = {e.get("id"): e for e in ET.parse(diff).getroot().iter(tag)}
        key = "air0" if tag == "vehicle" else "p0"
        assert float(rows[key].get(attr)) == pytest.approx(expected)


@pytest.mark.parametrize(("ride", "message"), [
    ({"vehicle": "a", "depart": 1.0, "routeLength": 1.0, "from_": "V1"}, "from"),
    ({"vehicle": "a", "routeLength": 1.0}, "depart"),
    ({"vehicle": "a", "depart": -5.0, "routeLength": 1.0}, ">= 0"),
    ({"vehicle": "a b", "depart": 1.0, "routeLength": 1.0}, "SUMO id"),
    ({"vehicle": "a", "depart": 1.0, "routeLength": 1.0, "arrival": 9.0}, "differs"),
])
def test_write_person_rejects_what_the_schema_cannot_hold(tmp_path, ride, message):
    with TripinfoWriter(tmp_path / "t.xml") as out, pytest.raises(ValueError, match=message):
        out.write_person("p", 0.0, 5.0, ride)


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"vaporized": "crashed"}, "vaporized"),
    ({"taxi": {"customers": 1}}, "taxi"),
    ({"waitingCount": -1}, "waitingCount"),
    ({"waitingCount": 1.5}, "waitingCount"),
    ({"speedFactor": 0.0}, "speedFactor"),
    ({"stopTime": None}, "stopTime"),
])
def test_write_vehicle_rejects_what_the_schema_cannot_hold(tmp_path, kwargs, message):
    with TripinfoWriter(tmp_path / "t.xml") as out, pytest.raises(ValueError, match=message):
        out.write_vehicle("v", 0.0, 10.0, 10.0, 5.0, **kwargs)


def test_tripinfo_is_byte_identical_for_the_same_calls(tmp_path):
    write_sample_trips(tmp_path / "a.xml")
    write_sample_trips(tmp_path / "b.xml")
    assert (tmp_path / "a.xml").read_bytes() == (tmp_path / "b.xml").read_bytes()


# ----------------------------------------------------------------------------------------------
# FCD.


@pytest.mark.parametrize(("heading", "angle"), [
    (0.0, 90.0), (math.pi / 2, 0.0), (math.pi, 270.0), (-math.pi / 2, 180.0),
    (3 * math.pi / 4, 315.0), (-math.pi, 270.0), (2 * math.pi, 90.0),
])
def test_sumo_angle_deg_known_headings(heading, angle):
    assert sumo_angle_deg(heading) == pytest.approx(angle, abs=1e-9)


@given(st.floats(min_value=-20.0, max_value=20.0))
def test_sumo_angle_points_the_same_way_as_the_heading(heading):
    angle = sumo_angle_deg(heading)
    assert 0.0 <= angle < 360.0
    # SUMO's angle a points along (east, north) = (sin a, cos a); our heading along (cos, sin).
    a = math.radians(angle)
    assert math.sin(a) == pytest.approx(math.cos(heading), abs=1e-9)
    assert math.cos(a) == pytest.approx(math.sin(heading), abs=1e-9)


def test_sumo_angle_deg_on_arrays():
    out = sumo_angle_deg(np.array([0.0, math.pi / 2, -1e-17]))
    assert isinstance(out, np.ndarray)
    assert out.tolist() == pytest.approx([90.0, 0.0, 90.0])
    assert sumo_angle_deg(math.pi / 2 + 1e-17) < 360.0


def test_fcd_is_valid_with_sumo_values(tmp_path, schemas):
    path = tmp_path / "fcd.xml"
    write_sample_fcd(path)
    assert_valid(schemas["fcd_file.xsd"], path)
    steps = ET.parse(path).getroot().findall("timestep")
    assert [s.get("time") for s in steps] == ["0.00", "10.00", "20.00"]
    first = [v.attrib for v in steps[0]]
    assert first[0] == {"id": "air0", "x": "100.00", "y": "200.00", "z": "300.00",
                        "angle": "90.00", "type": "airtaxi", "speed": "55.50"}
    assert first[1] == {"id": "air1", "x": "-2.50", "y": "300.12", "z": "600.00",
                        "angle": "0.00", "type": "airtaxi", "speed": "0.00"}
    assert [v.attrib for v in steps[1]] == [{"id": "air1", "x": "5.00", "y": "6.00",
                                             "z": "600.00", "angle": "270.00",
                                             "type": "heavyTaxi", "speed": "40.00"}]
    assert len(steps[2]) == 0
    assert '    <timestep time="20.00"/>\n' in path.read_text()


def test_fcd_geo_writes_lon_lat_as_x_y(tmp_path, schemas):
    path = tmp_path / "fcd-geo.xml"
    write_sample_fcd(path, geo=True)
    assert_valid(schemas["fcd_file.xsd"], path)
    vehicle = ET.parse(path).getroot().find("timestep/vehicle")
    assert (vehicle.get("x"), vehicle.get("y")) == ("-73.985000", "40.750000")


def test_fcd_rounding_never_writes_negative_zero_or_360(tmp_path):
    path = tmp_path / "fcd.xml"
    with FcdWriter(path) as out:
        # heading a hair clockwise of north: SUMO angle 359.9999.. rounds to 360.00 -> 0.00
        out.write_step(0.0, ["a"], [-0.001], [-0.004], [0.0], [math.pi / 2 + 1e-6], [-0.001])
    v = ET.parse(path).getroot().find("timestep/vehicle")
    assert (v.get("x"), v.get("y"), v.get("angle"), v.get("speed")) == (
        "0.00", "0.00", "0.00", "0.00")


@pytest.mark.parametrize(("change", "message"), [
    ({"x": [math.nan, 0.0]}, "NaN"),
    ({"y": [0.0]}, "shape"),
    ({"speed": [1.0, -2.0]}, "speed"),
    ({"ids": ["a", "b c"]}, "SUMO id"),
    ({"type": ["t"]}, "type"),
    ({"time": -1.0}, ">= 0"),
])
def test_fcd_rejects_bad_steps(tmp_path, change, message):
    args = {"time": 0.0, "ids": ["a", "b"], "x": [0.0, 1.0], "y": [0.0, 1.0], "z": [0.0, 0.0],
            "heading": [0.0, 0.0], "speed": [1.0, 1.0]} | change
    with FcdWriter(tmp_path / "f.xml") as out, pytest.raises(ValueError, match=message):
        out.write_step(**args)


def test_fcd_times_must_increase_and_geo_needs_lon_lat(tmp_path):
    with FcdWriter(tmp_path / "f.xml") as out:
        out.write_step(10.0, [], [], [], [], [], [])
        with pytest.raises(ValueError, match="increase"):
            out.write_step(10.0, [], [], [], [], [], [])
    with FcdWriter(tmp_path / "g.xml", geo=True) as out, pytest.raises(ValueError, match="lon"):
        out.write_step(0.0, ["a"], [0.0], [0.0], [0.0], [0.0], [0.0])


def test_fcd_is_byte_identical_for_the_same_calls(tmp_path):
    rng = np.random.default_rng(7)
    n = 300
    ids = [f"air{i}" for i in range(n)]
    columns = rng.uniform(-1e4, 1e4, (3, n)), rng.uniform(-4, 4, n), rng.uniform(0, 70, n)
    for name in ("a.xml", "b.xml"):
        with FcdWriter(tmp_path / name) as out:
            (x, y, z), heading, speed = columns
            for k in range(5):
                out.write_step(10.0 * k, ids, x + k, y, z, heading, speed)
    assert (tmp_path / "a.xml").read_bytes() == (tmp_path / "b.xml").read_bytes()


# ----------------------------------------------------------------------------------------------
# Conflict log.


def test_conflict_log_appends_whole_lines(tmp_path):
    path = tmp_path / "conflicts.csv"
    with ConflictLog(path) as log:
        assert path.read_text() == ",".join(HEADER) + "\n"
        assert log.write_events("los", 10.0, ["air1", "air2"], ["air3", "air4"], [900.5, 12.25],
                                2, np.array([1.0, -0.001]), [3.0, 4.0],
                                np.array([-73.9851234, -74.0]), [40.7, 40.8]) == 2
        lines_after_first = path.read_text().splitlines()
        assert log.write_events(["nmac"], [20.0], ["a,b"], ['q"t'], [100.0], [0], [5.0], [6.0],
                                None, None) == 1
        assert log.write_events("los", 30.0, [], [], [], 0, [], [], [], []) == 0
    lines = path.read_text().splitlines()
    assert lines[:3] == lines_after_first
    assert lines[1:] == [
        "10.00,los,air1,air3,900.50,2,1.00,3.00,-73.985123,40.700000",
        "10.00,los,air2,air4,12.25,2,0.00,4.00,-74.000000,40.800000",
        '20.00,nmac,"a,b","q""t",100.00,0,5.00,6.00,,',
    ]
    rows = list(csv.reader(path.open(newline="")))
    assert rows[0] == list(HEADER)
    assert rows[3][2:4] == ["a,b", 'q"t']
    assert all(len(row) == len(HEADER) for row in rows)


def test_conflict_log_rejects_mismatched_columns(tmp_path):
    with ConflictLog(tmp_path / "c.csv") as log:
        with pytest.raises(ValueError, match="b_ids"):
            log.write_events("los", 0.0, ["a"], [], [1.0], 0, [0.0], [0.0])
        with pytest.raises(ValueError, match="dist"):
            log.write_events("los", 0.0, ["a"], ["b"], [1.0, 2.0], 0, [0.0], [0.0])
        with pytest.raises(ValueError, match="level"):
            log.write_events("los", 0.0, ["a"], ["b"], [1.0], 0.5, [0.0], [0.0])
        with pytest.raises(ValueError, match="time"):
            log.write_events("los", math.nan, ["a"], ["b"], [1.0], 0, [0.0], [0.0])
    assert (tmp_path / "c.csv").read_text().count("\n") == 1  # nothing but the header


# ----------------------------------------------------------------------------------------------
# Summary JSON.


def test_summary_json_is_sorted_rounded_and_null_for_nan(tmp_path):
    path = tmp_path / "summary.json"
    write_summary_json(path, {"b": 1.23456789, "a": {"z": math.nan, "y": [np.float64(-0.0),
                              np.int64(3), (1, 2)]}, "c": np.array([0.5, math.inf]),
                              "d": Path("x/y"), 4: True})
    text = path.read_text()
    assert text == (
        '{\n  "4": true,\n  "a": {\n    "y": [\n      0.0,\n      3,\n      [\n        1,\n'
        '        2\n      ]\n    ],\n    "z": null\n  },\n  "b": 1.234568,\n  "c": [\n'
        '    0.5,\n    null\n  ],\n  "d": "x/y"\n}\n')
    assert json.loads(text)["b"] == 1.234568


def test_summary_json_keeps_the_old_file_when_the_data_cannot_be_written(tmp_path):
    path = tmp_path / "summary.json"
    write_summary_json(path, {"ok": 1})
    before = path.read_bytes()
    with pytest.raises(TypeError):
        write_summary_json(path, {"ok": 2, "bad": object()})
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["summary.json"]


def test_summary_json_keeps_the_old_file_when_the_rename_fails(tmp_path, monkeypatch):
    path = tmp_path / "summary.json"
    write_summary_json(path, {"ok": 1})
    before = path.read_bytes()

    def fail(*args):
        raise OSError("disk gone")

    monkeypatch.setattr(os, "replace", fail)
    with pytest.raises(OSError, match="disk gone"):
        write_summary_json(path, {"ok": 2})
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["summary.json"]  # temp file removed


def test_summary_json_is_byte_identical(tmp_path):
    data = {"rates": {"los": 0.1 + 0.2, "nmac": 1 / 3}, "n": 5}
    write_summary_json(tmp_path / "a.json", data)
    write_summary_json(tmp_path / "b.json", dict(reversed(list(data.items()))))
    assert (tmp_path / "a.json").read_bytes() == (tmp_path / "b.json").read_bytes()
