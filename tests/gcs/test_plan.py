"""QGroundControl .plan mission files (gcs.plan): both formats round-trip, the shipped pruning mission is the
same in both, and what this firmware cannot fly (ComplexItem, malformed JSON) is refused with a named error."""
from __future__ import annotations

import json
import math
from importlib import resources
from pathlib import Path

import pytest

from gcs import cli
from gcs.plan import (
    PlanFileError,
    format_plan,
    parse_mission,
    parse_plan,
    read_mission,
    read_mission_notes,
    read_plan,
    write_mission,
)
from gcs.waypoints import Waypoint, WaypointFileError, read_waypoints

REL, LOCAL, MSN = 3, 1, 2
ITEMS = [
    Waypoint(0, 1, REL, 22, 0.0, 0.0, 0.0, math.nan, 0.0, 0.0, 3.0),
    Waypoint(1, 0, REL, 16, 2.0, 0.3, 0.0, math.nan, 47.39776, 8.54561, 4.0),
    Waypoint(2, 0, MSN, 45400, 1.0, math.nan, -20.0, 0.0, 0.0, 0.0, 0.0),
    Waypoint(3, 0, LOCAL, 19, 8.0, 0.0, 0.0, 0.0, 2.5, -1.25, -4.0),
    Waypoint(4, 0, MSN, 20, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0),
]


def _key(w: Waypoint) -> tuple:
    """A waypoint as a comparable tuple (NaN == NaN here: both mean 'default')."""
    return tuple("nan" if isinstance(v, float) and math.isnan(v) else v for v in vars(w).values())


def _mission_file(name: str) -> Path:
    return Path(str(resources.files("prunefc") / "missions" / name))


@pytest.mark.parametrize("suffix", [".plan", ".waypoints"])
def test_both_formats_round_trip_every_field(tmp_path, suffix):
    path = tmp_path / f"m{suffix}"
    write_mission(path, ITEMS)
    back = read_mission(path)
    assert [_key(w) for w in back] == [_key(w) for w in ITEMS]
    text = path.read_text()
    assert text.startswith("{") if suffix == ".plan" else text.startswith("QGC WPL 110\n")


def test_the_plan_is_qgroundcontrols_layout():
    doc = json.loads(format_plan(ITEMS))
    assert doc["fileType"] == "Plan" and doc["version"] == 1
    mission = doc["mission"]
    assert mission["version"] == 2 and len(mission["plannedHomePosition"]) == 3
    assert set(doc) >= {"geoFence", "rallyPoints"}
    first, deform = mission["items"][0], mission["items"][2]
    assert first == {"type": "SimpleItem", "command": 22, "frame": 3, "params": [0.0, 0.0, 0.0, None, 0.0, 0.0, 3.0],
                     "autoContinue": True, "doJumpId": 1}
    assert deform["params"][1] is None                          # NaN (length unchanged) is JSON null
    assert mission["items"][4]["autoContinue"] is False


def test_the_shipped_plan_and_waypoints_files_are_the_same_mission():
    wpl = read_waypoints(_mission_file("pruning.waypoints"))
    plan = read_plan(_mission_file("pruning.plan"))
    assert [w.command for w in wpl] == [22, 16, 45400, 19, 45400, 16, 21]
    assert [_key(w) for w in plan.items] == [_key(w) for w in wpl]
    assert plan.ignored == []
    # and the plan is planned from the HIL world's home
    from prunefc.geodesy import HOME_ALT_M, HOME_LAT_DEG, HOME_LON_DEG
    assert plan.home == (HOME_LAT_DEG, HOME_LON_DEG, HOME_ALT_M)


def test_the_format_is_chosen_by_extension_or_content(tmp_path):
    as_txt = tmp_path / "plan-saved-as.txt"
    as_txt.write_text(format_plan(ITEMS))
    assert [_key(w) for w in read_mission(as_txt)] == [_key(w) for w in ITEMS]
    wpl_text = _mission_file("pruning.waypoints").read_text()
    assert len(parse_mission(wpl_text)) == 7
    # a .plan name with WPL text inside is read as the plan it claims to be, and refused
    wrong = tmp_path / "wrong.plan"
    wrong.write_text(wpl_text)
    with pytest.raises(PlanFileError, match="not JSON"):
        read_mission(wrong)


def _plan_with(**changes) -> dict:
    doc = json.loads(format_plan(ITEMS))
    for path, value in changes.items():
        node = doc
        keys = path.split("__")
        for k in keys[:-1]:
            node = node[int(k)] if k.isdigit() else node[k]
        last = keys[-1]
        if value is KeyError:
            del node[last]
        else:
            node[int(last) if last.isdigit() else last] = value
    return doc


@pytest.mark.parametrize("changes,word", [
    ({"fileType": "Mission"}, "fileType"),
    ({"version": 7}, "plan version"),
    ({"mission__version": 1}, "mission version"),
    ({"mission__items": KeyError}, "'items'"),
    ({"mission__plannedHomePosition": [1, 2]}, "plannedHomePosition"),
    ({"mission__items__1__params": [0, 0, 0]}, "3 values"),
    ({"mission__items__1__params__0": "two"}, "param1"),
    ({"mission__items__1__command": 16.5}, "command"),
    ({"mission__items__1__autoContinue": 1}, "autoContinue"),
    ({"mission__items__1__doJumpId": "x"}, "doJumpId"),
    ({"mission__items__1__type": "Waypoint"}, "SimpleItem"),
    ({"mission__items__1__frame": 300}, "out of range"),
    ({"mission__cruiseSpeed": "fast"}, "cruiseSpeed"),
    ({"geoFence__circles": 5}, "circles must be JSON arrays"),
    ({"rallyPoints": [1]}, "rallyPoints must be JSON objects"),
])
def test_malformed_plans_are_refused_naming_the_key(changes, word):
    with pytest.raises(PlanFileError, match=word):
        parse_plan(json.dumps(_plan_with(**changes)), "m.plan")


def test_a_complex_item_is_refused_saying_only_qgroundcontrol_expands_it():
    doc = _plan_with()
    doc["mission"]["items"].insert(1, {"type": "ComplexItem", "complexItemType": "survey", "version": 5})
    with pytest.raises(PlanFileError, match=r"mission item 1 is a ComplexItem \(survey\).*QGroundControl"):
        parse_plan(json.dumps(doc), "survey.plan")


@pytest.mark.parametrize("text", ["", "[1, 2]", "{\"fileType\": \"Plan\"", "null"])
def test_what_is_no_plan_at_all_is_refused(text):
    with pytest.raises(PlanFileError):
        parse_plan(text, "x.plan")


def test_fence_and_rally_entries_are_named_not_uploaded(tmp_path):
    doc = _plan_with()
    doc["geoFence"]["polygons"] = [{"polygon": [[47.0, 8.0], [47.1, 8.0], [47.1, 8.1]], "inclusion": True}]
    doc["rallyPoints"]["points"] = [[47.3, 8.5, 10.0]]
    path = tmp_path / "fenced.plan"
    path.write_text(json.dumps(doc))
    items, notes = read_mission_notes(path)
    assert len(items) == len(ITEMS)
    assert any("geofence" in n for n in notes) and any("rally" in n for n in notes)


def test_a_missing_or_unreadable_file_is_a_named_error(tmp_path):
    with pytest.raises(WaypointFileError, match="no such mission file"):
        read_mission(tmp_path / "nope.plan")
    binary = tmp_path / "bin.plan"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(WaypointFileError):
        read_mission(binary)


def test_the_cli_refuses_a_bad_plan_before_connecting(tmp_path, capsys):
    doc = _plan_with()
    doc["mission"]["items"][0] = {"type": "ComplexItem", "complexItemType": "CorridorScan"}
    path = tmp_path / "corridor.plan"
    path.write_text(json.dumps(doc))
    # no vehicle anywhere: a connection attempt would time out, a refusal of the file returns at once
    assert cli.main(["--connect", "udpout:127.0.0.1:9", "--timeout", "0.1", "mission", "upload", str(path)]) == 2
    assert "ComplexItem (CorridorScan)" in capsys.readouterr().err


def test_the_shipped_plan_uploads_to_the_firmware_and_downloads_as_the_same_plan(tmp_path):
    """Through the firmware's own mission handler (in process): the .plan's items are stored as sent, and a
    download saved as .plan reads back as the shipped plan's mission (degE7 positions: to 1e-7 deg)."""
    from support.bench import Bench

    from gcs.mission import MissionProtocol

    class Station:
        """What MissionProtocol uses of a gcs Vehicle, wired to the bench (replies delivered at once)."""
        target_system = target_component = 1

        def __init__(self, bench) -> None:
            self.bench, self.wall, self.listeners = bench, bench.wall, []

        def add_listener(self, fn) -> None:
            self.listeners.append(fn)

        def send(self, msg) -> None:
            for reply in self.bench.send(msg):
                for fn in self.listeners:
                    fn(reply)

        def statustexts_since(self, t) -> list[str]:
            return []

    def _same(a: Waypoint, b: Waypoint, tol: float) -> bool:
        return all(abs(x - y) <= tol if not (isinstance(x, float) and math.isnan(x)) else math.isnan(y)
                   for x, y in zip(vars(a).values(), vars(b).values()))

    bench = Bench(tmp_path).on_ground(armed=False)
    try:
        proto = MissionProtocol(Station(bench))
        items = read_mission(_mission_file("pruning.plan"))
        proto.upload(items, timeout=5.0)
        write_mission(tmp_path / "down.plan", proto.download(timeout=5.0))
        back = read_plan(tmp_path / "down.plan").items
        assert len(back) == len(items) == 7
        assert all(_same(a, b, tol=1e-7) for a, b in zip(items, back)), (items, back)
    finally:
        bench.close()
