"""QGC WPL 110 mission files (gcs.waypoints) with pymavlink's MAVWPLoader (MAVProxy's wp load/save) as the oracle,
and the gcs mission protocol (gcs.mission) against the real firmware handler in-process."""
from __future__ import annotations

import math

import pytest
from pymavlink import mavwp

from gcs.errors import GcsError
from gcs.mission import MissionProtocol
from gcs.waypoints import Waypoint, WaypointFileError, parse_waypoints, read_waypoints, write_waypoints

REL, LOCAL, MSN = 3, 1, 2
ITEMS = [
    Waypoint(0, 1, REL, 22, 0.0, 0.0, 0.0, math.nan, 0.0, 0.0, 3.0),
    Waypoint(1, 0, REL, 16, 2.0, 0.3, 0.0, math.nan, 47.39776, 8.54561, 4.0),
    Waypoint(2, 0, MSN, 45400, 1.0, 0.25, -20.0, 0.0, 0.0, 0.0, 0.0),
    Waypoint(3, 0, LOCAL, 19, 8.0, 0.0, 0.0, 0.0, 2.5, -1.25, -4.0),
    Waypoint(4, 0, MSN, 20, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
]


def _same(a: Waypoint, b: Waypoint, tol: float = 0.0) -> bool:
    for f in Waypoint.__dataclass_fields__:
        x, y = getattr(a, f), getattr(b, f)
        if isinstance(x, float) and math.isnan(x):
            if not math.isnan(y):
                return False
        elif abs(x - y) > tol:
            return False
    return True


def test_round_trip(tmp_path):
    p = tmp_path / "m.waypoints"
    write_waypoints(p, ITEMS)
    assert p.read_text().startswith("QGC WPL 110\n")
    back = read_waypoints(p)
    assert len(back) == len(ITEMS) and all(_same(a, b) for a, b in zip(ITEMS, back))


def test_pymavlink_reads_what_we_write(tmp_path):
    p = tmp_path / "m.waypoints"
    write_waypoints(p, ITEMS)
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(p)) == len(ITEMS)
    for w, ours in zip(loader.wpoints, ITEMS):
        theirs = Waypoint(w.seq, w.current, w.frame, w.command, w.param1, w.param2, w.param3, w.param4, w.x, w.y,
                          w.z, w.autocontinue)
        assert _same(theirs, ours, tol=1e-5), (theirs, ours)       # MISSION_ITEM is float32


def test_we_read_what_pymavlink_writes(tmp_path):
    src, out = tmp_path / "a.waypoints", tmp_path / "b.waypoints"
    write_waypoints(src, ITEMS)
    loader = mavwp.MAVWPLoader()
    loader.load(str(src))
    loader.save(str(out))                     # pymavlink's own text: %f, tabs
    back = read_waypoints(out)
    assert len(back) == len(ITEMS) and all(_same(a, b, tol=1e-5) for a, b in zip(ITEMS, back))


@pytest.mark.parametrize("text, word", [
    ("", "first line"), ("QGC WPL 100\n", "first line"),
    ("QGC WPL 110\n0\t0\t3\t16\t0\t0\t0\t0\t1\t2\t3\n", "12"),
    ("QGC WPL 110\n0\t0\t3\t16\t0\t0\t0\t0\tx\t2\t3\t1\n", "could not convert"),
    ("QGC WPL 110\n1\t0\t3\t16\t0\t0\t0\t0\t1\t2\t3\t1\n", "expected"),
])
def test_bad_files_name_their_line(text, word):
    with pytest.raises(WaypointFileError) as e:
        parse_waypoints(text)
    assert word in str(e.value)


def test_comments_and_blank_lines_are_skipped():
    text = "QGC WPL 110\n# a pruning mission\n\n0\t1\t3\t22\t0\t0\t0\tnan\t0\t0\t3\t1\n"
    (w,) = parse_waypoints(text)
    assert w.command == 22 and math.isnan(w.param4)


# --- the protocol, against the firmware's own handler (in-process bench) ------------------------------------
class _BenchVehicle:
    """What MissionProtocol uses of gcs.client.Vehicle, wired to a firmware bench (replies delivered at once)."""

    def __init__(self, bench) -> None:
        self.bench = bench
        self.wall = bench.wall
        self.target_system, self.target_component = 1, 1
        self._listeners = []
        self.texts: list[str] = []

    def add_listener(self, fn) -> None:
        self._listeners.append(fn)

    def send(self, msg) -> None:
        for reply in self.bench.send(msg):
            if reply.get_type() == "STATUSTEXT":
                self.texts.append(reply.text)
            for fn in self._listeners:
                fn(reply)

    def statustexts_since(self, t) -> list[str]:
        # long texts arrive in 50-character chunks (gcs.statustext reassembles them in the real client)
        return ["".join(self.texts)]


@pytest.fixture
def proto(tmp_path):
    from support.bench import Bench
    b = Bench(tmp_path).on_ground(armed=False)
    yield MissionProtocol(_BenchVehicle(b)), b
    b.close()


def test_upload_then_download_through_the_firmware(proto):
    p, bench = proto
    p.upload(ITEMS, timeout=5.0)
    assert len(bench.fw.handler.missions) == len(ITEMS)
    back = p.download(timeout=5.0)
    assert len(back) == len(ITEMS)
    for a, b in zip(ITEMS, back):
        assert _same(Waypoint(**{**a.__dict__, "current": b.current}), b, tol=1e-6), (a, b)


def test_a_refused_upload_raises_with_the_result(proto):
    p, bench = proto
    bad = ITEMS[:2] + [Waypoint(2, 0, MSN, 45400, 1.0, 0.4, math.nan, 0.0, 0.0, 0.0, 0.0)]
    with pytest.raises(GcsError) as e:
        p.upload(bad, timeout=5.0)
    assert "INVALID_PARAM2" in str(e.value) and "length" in str(e.value)
    assert len(bench.fw.handler.missions) == 0


@pytest.mark.parametrize("words, want", [
    (["m.txt"], ("script", "m.txt")), (["upload", "a"], ("upload", "a")), (["download", "a"], ("download", "a")),
    (["start"], ("start", None)), (["start", "a"], ("start", "a")),
])
def test_mission_command_words(words, want):
    from gcs.cli import _mission_words
    assert _mission_words(words) == want


@pytest.mark.parametrize("words", [["upload"], ["download"], ["upload", "a", "b"], ["a", "b"]])
def test_mission_command_bad_usage_exits_2(words, capsys):
    from gcs.cli import main
    assert main(["mission", *words]) == 2
    assert "mission" in capsys.readouterr().err
