"""Parameter store persistence: exact round trip, atomic replacement, corrupt files load defaults."""
from __future__ import annotations

import math
import os
import zlib

import pytest

from firmware_py import paramstore as PS
from firmware_py.params import PARAMS, Param


def _store(path, values=None):
    values = values if values is not None else {}
    st = PS.ParamStore(path)
    rows = [Param("A_REAL", 0.6, 0.0, 10.0, "-", "a real", "x.a"),
            Param("B_INT", 1.0, 0.0, 2.0, "-", "an integer", "x.b", integer=True),
            Param("C_REAL", 1e-4, 1e-9, 1e3, "-", "small", "x.c")]
    for row in rows:
        values.setdefault(row.name, row.default)
        st.add(row, (lambda n=row.name: values[n]), (lambda v, n=row.name: values.__setitem__(n, v) or True))
    return st, values


def test_round_trip_is_exact_and_the_file_is_checksummed(tmp_path):
    path = tmp_path / "p.param"
    st, vals = _store(path)
    assert st.set("A_REAL", 0.1 + 0.2) == (True, "")          # a value with no short decimal form
    assert st.set("C_REAL", 3.0000000000000004e-07)[0]
    text = path.read_text()
    body, crc_line = text.rsplit("# crc32 ", 1)
    assert int(crc_line, 16) == zlib.crc32(body.encode())
    st2, vals2 = _store(path, {})
    assert st2.load() == []
    assert vals2["A_REAL"] == 0.1 + 0.2 and vals2["C_REAL"] == 3.0000000000000004e-07
    assert st2.mav_type("B_INT") == PS.MAV_PARAM_TYPE_INT32 and st2.mav_type("A_REAL") == PS.MAV_PARAM_TYPE_REAL32


@pytest.mark.parametrize("value, word", [(11.0, "outside"), (math.nan, "finite"), (math.inf, "finite"),
                                         (-1.0, "outside")])
def test_refused_values_change_nothing_and_write_nothing(tmp_path, value, word):
    path = tmp_path / "p.param"
    st, vals = _store(path)
    ok, reason = st.set("A_REAL", value)
    assert not ok and word in reason
    assert vals["A_REAL"] == 0.6 and not path.exists()
    ok, reason = st.set("B_INT", 1.5)
    assert not ok and "integer" in reason and vals["B_INT"] == 1.0
    assert st.set("NOPE", 1.0) == (False, "unknown parameter NOPE")


@pytest.mark.parametrize("damage", ["truncate", "flip", "garbage", "empty", "binary", "no_crc"])
def test_damaged_store_loads_defaults_and_reports(tmp_path, damage):
    path = tmp_path / "p.param"
    st, _ = _store(path)
    st.set("A_REAL", 2.5)
    data = path.read_bytes()
    if damage == "truncate":
        data = data[: len(data) // 2]
    elif damage == "flip":
        i = data.index(b"2.5")
        data = data[:i] + b"7" + data[i + 1:]
    elif damage == "garbage":
        data = os.urandom(200)
    elif damage == "empty":
        data = b""
    elif damage == "binary":
        data = b"\xff\xfe\x00" * 30
    elif damage == "no_crc":
        data = data[: data.rindex(b"# crc32")]
    path.write_bytes(data)
    st2, vals2 = _store(path, {})
    msgs = st2.load()
    assert len(msgs) == 1 and "corrupt" in msgs[0] and "defaults" in msgs[0]
    assert vals2 == {"A_REAL": 0.6, "B_INT": 1.0, "C_REAL": 1e-4}


def test_a_crash_during_a_write_leaves_the_old_store(tmp_path, monkeypatch):
    path = tmp_path / "p.param"
    st, vals = _store(path)
    st.set("A_REAL", 1.5)
    old = path.read_bytes()

    def boom(*a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(PS.os, "replace", boom)
    ok, reason = st.set("A_REAL", 2.5)
    # applied in memory, but the caller is told it is not persisted
    assert ok and "not saved" in reason
    assert path.read_bytes() == old
    assert [p.name for p in tmp_path.iterdir()] == ["p.param"]     # no temporary file left behind
    monkeypatch.undo()
    st2, vals2 = _store(path, {})
    assert st2.load() == [] and vals2["A_REAL"] == 1.5


def test_unknown_and_out_of_range_entries_are_skipped_one_by_one(tmp_path):
    path = tmp_path / "p.param"
    body = PS.HEADER + "\nA_REAL\t3.5\nGONE_PARAM\t1\nC_REAL\t1e9\n"
    path.write_text(body + f"# crc32 {zlib.crc32(body.encode()):08x}\n")
    st, vals = _store(path, {})
    msgs = st.load()
    assert vals["A_REAL"] == 3.5 and vals["C_REAL"] == 1e-4
    assert any("GONE_PARAM" in m for m in msgs) and any("C_REAL" in m for m in msgs)


def test_the_real_table_round_trips_through_a_store(tmp_path):
    path = tmp_path / "fw.param"
    vals = {n: p.default for n, p in PARAMS.items()}
    st = PS.ParamStore(path)
    for n, p in PARAMS.items():
        st.add(p, (lambda n=n: vals[n]), (lambda v, n=n: vals.__setitem__(n, v) or True))
    assert st.save() == ""
    again = PS.parse_store(path.read_bytes())
    assert again == vals
