"""Mission items and the upload state machine as pure code (firmware_py.mission): checks, sequence, retries."""
from __future__ import annotations

import math

import pytest

from firmware_py import mission as MS
from prunefc.geodesy import HOME_LAT_DEG, HOME_LON_DEG, ned_from_geodetic

LAT7, LON7 = int(HOME_LAT_DEG * 1e7), int(HOME_LON_DEG * 1e7)


def to_local(lat, lon, alt, relative):
    # home at the origin, 488 m AMSL: a relative altitude is above it
    return ned_from_geodetic(lat, lon, alt + (488.0 if relative else 0.0))


def wp(seq=0, **kw):
    base = dict(seq=seq, frame=MS.FRAME_GLOBAL_REL_INT, command=MS.NAV_WAYPOINT, x=LAT7 + 100, y=LON7 + 100, z=5.0)
    base.update(kw)
    return MS.MissionItem(**base)


@pytest.mark.parametrize("item", [
    wp(), wp(param2=math.nan, param4=math.nan), wp(frame=MS.FRAME_LOCAL_NED, x=20_000, y=-30_000, z=-4.0),
    wp(command=MS.NAV_TAKEOFF, x=0, y=0), wp(command=MS.NAV_LAND, x=0, y=0, z=0.0),
    wp(command=MS.NAV_LOITER_TIME, param1=10.0), wp(command=MS.NAV_RETURN_TO_LAUNCH, frame=MS.FRAME_MISSION),
    wp(command=MS.DO_CHANGE_SPEED, frame=MS.FRAME_MISSION, param2=1.5),
    wp(command=MS.PRUNEFC_DEFORM, frame=MS.FRAME_MISSION, param1=1, param2=math.nan, param3=30.0),
    wp(command=MS.PRUNEFC_DEFORM, frame=MS.FRAME_MISSION, param1=0, param2=0.2, param3=math.nan),
], ids=str)
def test_flyable_items_are_accepted(item):
    assert MS.check_item(item, to_local) == (MS.ACCEPTED, "")


@pytest.mark.parametrize("item, result, word", [
    (wp(command=31999), MS.UNSUPPORTED, "unsupported"),
    (wp(frame=MS.FRAME_MISSION), MS.UNSUPPORTED_FRAME, "frame"),
    (wp(frame=8), MS.UNSUPPORTED_FRAME, "frame"),
    (wp(param1=math.inf), MS.invalid_param(1), "infinite"),
    (wp(param1=-1.0), MS.invalid_param(1), "hold"),
    (wp(param2=500.0), MS.invalid_param(2), "radius"),
    (wp(z=math.nan), MS.invalid_param(7), "altitude"),
    (wp(x=95 * 10 ** 7), MS.invalid_param(5), "latitude"),
    (wp(y=-190 * 10 ** 7), MS.invalid_param(6), "longitude"),
    (wp(x=LAT7 + 10 ** 7), MS.invalid_param(5), "km"),
    (wp(command=MS.NAV_LOITER_TIME, param1=math.nan), MS.invalid_param(1), "loiter"),
    (wp(command=MS.DO_CHANGE_SPEED, frame=MS.FRAME_MISSION, param2=50.0), MS.invalid_param(2), "speed"),
    (wp(command=MS.PRUNEFC_DEFORM, frame=MS.FRAME_MISSION, param1=5, param2=0.2), MS.invalid_param(1), "arm"),
    (wp(command=MS.PRUNEFC_DEFORM, frame=MS.FRAME_MISSION, param1=math.nan, param2=0.2), MS.invalid_param(1), "arm"),
    (wp(command=MS.PRUNEFC_DEFORM, frame=MS.FRAME_MISSION, param1=1, param2=0.3), MS.invalid_param(2), "length"),
    (wp(command=MS.PRUNEFC_DEFORM, frame=MS.FRAME_MISSION, param1=1, param2=math.nan, param3=60.0),
     MS.invalid_param(3), "fold"),
    (wp(command=MS.PRUNEFC_DEFORM, frame=MS.FRAME_MISSION, param1=1, param2=math.nan, param3=math.nan),
     MS.invalid_param(2), "neither"),
])
def test_bad_items_get_their_result_and_reason(item, result, word):
    got, why = MS.check_item(item, to_local)
    assert got == result and word in why, (got, why)


def test_local_position_of_each_frame():
    assert MS.local_position(wp(frame=MS.FRAME_LOCAL_NED, x=25_000, y=-10_000, z=-3.0), to_local) == (2.5, -1.0, -3.0)
    n, e, d = MS.local_position(wp(x=LAT7, y=LON7, z=6.0), to_local)
    assert abs(n) < 0.02 and abs(e) < 0.02 and math.isclose(d, -6.0, abs_tol=1e-9)


def test_upload_in_sequence_commits_only_at_the_last_item():
    store = MS.MissionStore()
    old = [wp(0)]
    store.begin_upload(1, to_local, MS.Limits(), 0.0)
    store.on_item(old[0], 0.1)
    assert store.items == tuple(old)
    r = store.begin_upload(3, to_local, MS.Limits(), 1.0)
    assert r.request_seq == 0
    assert store.on_item(wp(0), 1.1).request_seq == 1
    assert store.items == tuple(old), "the mission in force changed before the upload finished"
    assert store.on_item(wp(2), 1.2).request_seq == 1, "an item out of sequence must be re-requested"
    assert store.on_item(wp(1), 1.3).request_seq == 2
    r = store.on_item(wp(2, current=1), 1.4)
    assert r.ack == MS.ACCEPTED and r.done and store.upload is None
    assert [i.seq for i in store.items] == [0, 1, 2] and store.current == 2


def test_a_bad_item_refuses_the_upload_and_keeps_the_old_mission():
    store = MS.MissionStore()
    store.begin_upload(1, to_local, MS.Limits(), 0.0)
    store.on_item(wp(0), 0.0)
    before = store.items
    store.begin_upload(2, to_local, MS.Limits(), 1.0)
    store.on_item(wp(0), 1.0)
    r = store.on_item(wp(1, command=31999), 1.1)
    assert r.ack == MS.UNSUPPORTED and r.done and "unsupported" in r.reason
    assert store.items == before and store.upload is None
    assert store.on_item(wp(1), 1.2) is None, "an item after the refusal is not asked for"


def test_count_too_large_is_no_space_and_zero_clears():
    store = MS.MissionStore()
    store.begin_upload(1, to_local, MS.Limits(), 0.0)
    store.on_item(wp(0), 0.0)
    r = store.begin_upload(MS.MAX_ITEMS + 1, to_local, MS.Limits(), 1.0)
    assert r.ack == MS.NO_SPACE and len(store) == 1
    r = store.begin_upload(0, to_local, MS.Limits(), 2.0)
    assert r.ack == MS.ACCEPTED and len(store) == 0


def test_a_lost_request_is_resent_after_the_timeout_then_given_up():
    store = MS.MissionStore()
    store.begin_upload(2, to_local, MS.Limits(), 0.0)
    store.on_item(wp(0), 0.0)
    t = 0.0
    assert store.poll(t + MS.ITEM_TIMEOUT_S * 0.5).request_seq is None       # not yet
    resent = []
    for _ in range(MS.ITEM_RETRIES):
        t += MS.ITEM_TIMEOUT_S
        resent.append(store.poll(t).request_seq)
    assert resent == [1] * MS.ITEM_RETRIES
    t += MS.ITEM_TIMEOUT_S
    r = store.poll(t)
    assert r.ack == MS.CANCELLED and r.done and store.upload is None and len(store) == 0
    assert store.poll(t + 10) is None


def test_set_current_and_item_flags():
    store = MS.MissionStore()
    store.begin_upload(2, to_local, MS.Limits(), 0.0)
    store.on_item(wp(0), 0.0)
    store.on_item(wp(1), 0.0)
    assert store.set_current(1) == (True, "")
    assert store.item(1).current == 1 and store.item(0).current == 0
    ok, why = store.set_current(5)
    assert not ok and "5" in why and store.current == 1
    assert store.item(2) is None and store.item(-1) is None
