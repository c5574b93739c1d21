"""No STATUSTEXT storms: an identical warning at most once per interval per link, repeats counted.

The wall clock is a ManualClock moved by the test, so the interval is exact and
nothing depends on how fast the machine runs.
"""
from __future__ import annotations

from support.bench import Bench, texts
from support.fakes import m

from firmware_py.notices import MAX_REMEMBERED, REPEAT_INTERVAL_S, RepeatLimiter
from prunefc.wallclock import ManualClock


def test_a_repeated_text_goes_out_once_per_interval_and_then_counts_the_repeats():
    wall = ManualClock()
    lim = RepeatLimiter(wall, interval_s=10.0)
    assert lim.admit("gcs", "command 410 unsupported") == "command 410 unsupported"
    for _ in range(4):
        wall.advance(2.0)                     # a client polling every 2 s
        assert lim.admit("gcs", "command 410 unsupported") is None
    assert lim.admit("api", "command 410 unsupported") == "command 410 unsupported"   # another link: its own
    assert lim.admit("gcs", "something else") == "something else"                     # another text: its own
    wall.advance(2.0)
    assert lim.admit("gcs", "command 410 unsupported") == "command 410 unsupported (4 repeats not shown)"
    wall.advance(10.0)
    assert lim.admit("gcs", "command 410 unsupported") == "command 410 unsupported"   # nothing left out since
    assert lim.suppressed == 4


def test_a_flood_of_distinct_texts_cannot_grow_the_limiter_without_bound():
    wall = ManualClock()
    lim = RepeatLimiter(wall)
    for i in range(5 * MAX_REMEMBERED):
        assert lim.admit("gcs", f"refused #{i}") == f"refused #{i}"
    assert len(lim._seen) <= MAX_REMEMBERED


def test_the_firmware_answers_every_refusal_but_says_why_once_per_interval_per_link(tmp_path):
    b = Bench(tmp_path)
    try:
        b.fw.repeats.interval_s = REPEAT_INTERVAL_S          # the bench turns the limit off; this test is about it
        b.on_ground(armed=False)
        acks, said, said_gcs = [], [], []
        n, n_gcs = len(b.sent), len(b.sent_gcs)
        for _ in range(5):                                    # a client repeating a refused request, 1 s apart
            ack, _ = b.command(31999)
            acks.append(ack.result)
            b.wall.advance(1.0)
        said, said_gcs = texts(b.sent[n:]), texts(b.sent_gcs[n_gcs:])
        assert acks == [m.MAV_RESULT_UNSUPPORTED] * 5            # every request still gets its result
        assert said == ["command 31999 unsupported"] and said_gcs == said
        b.wall.advance(REPEAT_INTERVAL_S)
        n = len(b.sent)
        b.command(31999)
        assert texts(b.sent[n:]) == ["command 31999 unsupported (4 repeats not shown)"]
        # information is never held back: two landings in a row are two texts
        n = len(b.sent)
        b.fw.statustext("landed, disarmed", m.MAV_SEVERITY_INFO)
        b.fw.statustext("landed, disarmed", m.MAV_SEVERITY_INFO)
        assert texts(b.sent[n:]) == ["landed, disarmed"] * 2
    finally:
        b.close()
