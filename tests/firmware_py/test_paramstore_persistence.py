"""Persistence under crashes: kill -9 during writes, damaged or unreadable stores, torn tlogs.

- A child process rewrites the real parameter store (every parameter of the
  firmware's table) and reserves signing timestamps in a tight loop, printing
  each generation once its write returned; the parent kills it with SIGKILL at
  seeded random moments (many of them land inside a write) and loads the
  files. The writers are forked by one helper process that has imported the
  firmware's modules once (a fresh interpreter per round spent its time
  importing, not writing).  Oracle: the store always parses (CRC), is *consistent* (every value
  from one generation) and holds the last confirmed generation or the one
  being written; the timestamp file always holds a value at or beyond every
  reservation confirmed.  A restarted load removes the crash's temporary files.
- A corrupt store loads defaults with a STATUSTEXT and is kept aside as
  FILE.corrupt; an unreadable one (a directory in its place) loads defaults
  too; neither stops the firmware.
- A tlog cut at any byte (a crash mid-record) reads with pymavlink up to its
  last whole record.
"""
from __future__ import annotations

import ast
import os
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from support.bench import Bench, texts
from support.deadlines import DEADLINE_S
from support.fakes import m

from firmware_py import params as P
from firmware_py import vehicle as V
from firmware_py.links import SigningTimestampStore
from firmware_py.paramstore import parse_store

ROOT = Path(__file__).resolve().parents[2]

#: the helper: for each line "STORE TSFILE" on stdin it forks a writer (a fresh process, killed with SIGKILL
#: by the test) that rewrites the store and reserves timestamps, confirming each generation on its own pipe;
#: the helper answers with the writer's pid once one write is confirmed, and after the test's "killed"
#: line reaps it and answers "STATUS REPR(OUTPUT)" (the reap waits for the test, so the pid it killed
#: cannot have been reused)
FORKER = r"""
import ctypes, os, signal, sys, traceback
from firmware_py import params as P, vehicle as V
from firmware_py.paramstore import ParamStore
from firmware_py.links import SigningTimestampStore
rows = list(P.PARAMS.values()) + list(V.FIRMWARE_PARAMS.values())


def die_with_parent():
    try:
        ctypes.CDLL(None).prctl(1, signal.SIGKILL)        # PR_SET_PDEATHSIG (Linux)
    except (OSError, AttributeError):
        pass


def writer(store_path, ts_path):
    value = {r.name: r.default for r in rows}
    store = ParamStore(store_path)
    for r in rows:
        store.add(r, (lambda n=r.name: value[n]), (lambda v, n=r.name: value.__setitem__(n, v) or True))
    ts = SigningTimestampStore(ts_path, reserve=10)
    t = ts.start()
    g = 0
    while True:
        g += 1
        for r in rows:                 # generation g: every value says g (within its range)
            value[r.name] = float(min(max(g % 2 + (r.min if r.min > 0 else 0), r.min), r.max)) if r.integer \
                else min(max(r.min + (r.max - r.min) * ((g % 997) / 997.0), r.min), r.max)
        err = store.save()
        assert not err, err
        t += 10
        ts.ensure(t)
        print(g, t, flush=True)


die_with_parent()
for job in sys.stdin:
    rd, wr = os.pipe()
    pid = os.fork()
    if pid == 0:
        die_with_parent()
        os.close(rd)
        os.dup2(wr, 1)
        try:
            writer(*job.split())
        except BaseException:
            traceback.print_exc(file=sys.stdout)
            sys.stdout.flush()
        os._exit(70)
    os.close(wr)
    with os.fdopen(rd, "rb") as out:
        first = out.readline()          # at least one whole write this round
        print(pid, flush=True)
        rest = out.read()               # to the end: the writer has died
    assert sys.stdin.readline() == "killed\n"
    _, status = os.waitpid(pid, 0)
    print(status, repr(first + rest), flush=True)
"""


def _answer(proc: subprocess.Popen) -> str:
    """The helper's next line (it writes one and waits for us), within the deadline."""
    ready, _, _ = select.select([proc.stdout], [], [], DEADLINE_S)
    assert ready, "the forking helper did not answer"
    line = proc.stdout.readline()
    assert line, f"the forking helper exited ({proc.poll()})"
    return line


def _generation_of(values: dict[str, float]) -> set[int]:
    """The generations (mod 997) a loaded store's REAL values say they are from."""
    rows = list(P.PARAMS.values()) + list(V.FIRMWARE_PARAMS.values())
    out = set()
    for r in rows:
        if r.integer or r.max - r.min <= 0:
            continue
        frac = (values[r.name] - r.min) / (r.max - r.min)
        out.add(int(round(frac * 997)) % 997)
    return out


def test_kill_9_during_writes_never_leaves_a_corrupt_or_mixed_store(tmp_path):
    store, tsf = tmp_path / "fw.param", tmp_path / "fw.param.sigts"
    rng = np.random.default_rng(77)
    kills, last_g = 0, 0
    forker = subprocess.Popen([sys.executable, "-c", FORKER], cwd=ROOT, stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True)
    writer = None                                    # a forked writer not yet reaped (its pid stays ours)
    try:
        for round_ in range(12):
            forker.stdin.write(f"{store} {tsf}\n")
            forker.stdin.flush()
            writer = int(_answer(forker))            # the writer has confirmed one whole write
            time.sleep(float(rng.uniform(0.0, 0.05)))
            os.kill(writer, signal.SIGKILL)
            forker.stdin.write("killed\n")
            forker.stdin.flush()
            status, out = _answer(forker).split(" ", 1)
            writer = None
            status = int(status)
            lines = ast.literal_eval(out).decode()
            assert os.WIFSIGNALED(status) and os.WTERMSIG(status) == signal.SIGKILL, (status, lines[-500:])
            kills += 1
            # only whole lines are confirmations: the kill can land while the child writes its last line
            confirmed = [tuple(map(int, ln.split())) for ln in lines.split("\n")[:-1] if ln.strip()]
            g_done, t_done = confirmed[-1]
            values = parse_store(store.read_bytes())      # raises on a torn or mixed file (CRC)
            gens = _generation_of(values)
            assert len(gens) == 1, f"a store mixing generations {gens}"
            g_file = gens.pop()
            assert g_file in (g_done % 997, (g_done + 1) % 997), (g_file, g_done)
            assert SigningTimestampStore(str(tsf)).load() >= t_done
            last_g = g_done
    finally:
        if writer is not None:
            os.kill(writer, signal.SIGKILL)
        forker.stdin.close()
        try:
            forker.wait(DEADLINE_S)
        finally:
            if forker.poll() is None:
                forker.kill()
                forker.wait()
    assert kills == 12 and last_g > 0
    # the next load removes what the crashes left behind
    b = Bench(tmp_path, param_file=str(store))
    b.close()
    assert not list(tmp_path.glob("*.tmp"))
    assert not [t for lvl, t in b.fw.notices if "corrupt" in t]


def test_corrupt_store_loads_defaults_says_so_and_is_kept_aside(tmp_path):
    store = tmp_path / "fw.param"
    good = Bench(tmp_path, param_file=str(store))
    ok, _ = good.fw.set_param("GF_RADIUS", 20.0)
    assert ok
    good.close()
    data = bytearray(store.read_bytes())
    data[data.index(b"GF_RADIUS") + 11] ^= 0x01          # one flipped bit in a value
    store.write_bytes(bytes(data))
    b = Bench(tmp_path, name="again", param_file=str(store))
    try:
        assert b.fw.params.get("GF_RADIUS") == V.FIRMWARE_PARAMS["GF_RADIUS"].default
        notes = [t for lvl, t in b.fw.notices if lvl <= m.MAV_SEVERITY_ERROR]
        assert any("corrupt" in t and "CRC" in t and "fw.param.corrupt" in t for t in notes), notes
        assert (tmp_path / "fw.param.corrupt").read_bytes() == bytes(data)      # nothing lost
        # a GCS that connects later hears it whole (chunked as one text)
        b.fw.run(duration_s=0.0)      # boot notices are sent when the loop starts
        assert any("fw.param.corrupt" in t for t in texts(b.sent))
        ok, _ = b.fw.set_param("GF_RADIUS", 30.0)     # the next save writes a fresh store beside it
        assert ok and parse_store(store.read_bytes())["GF_RADIUS"] == 30.0
    finally:
        b.close()


def test_unreadable_store_loads_defaults_and_never_stops_the_firmware(tmp_path):
    store = tmp_path / "fw.param"
    store.mkdir()                                      # a directory where the file should be
    b = Bench(tmp_path, param_file=str(store))
    try:
        assert any("corrupt" in t or "unreadable" in t for _, t in b.fw.notices)
        assert b.fw.params.get("ADRC_Z_B0") == P.PARAMS["ADRC_Z_B0"].default
        ok, reason = b.fw.set_param("GF_RADIUS", 20.0)   # applied; the reply says it is not persisted
        assert ok and "not saved" in reason
        b.on_ground(armed=True)
        assert b.fw.vehicle.armed
    finally:
        b.close()


TLOG_CHILD = r"""
import sys
from prunefc.dialect import mavlink
from prunefc.tlog import TlogWriter
m = mavlink()
mav = m.MAVLink(None, srcSystem=1, srcComponent=1)
w = TlogWriter(sys.argv[1], flush_every_s=0.01)
long_text = m.MAVLink_statustext_message(4, b"x" * 50, 7, 0)
k = 0
while True:
    k += 1
    w.write(m.MAVLink_attitude_message(k, 0.1, 0.2, 0.3, 0, 0, 0).pack(mav))
    w.write(long_text.pack(mav))
    if k == 2000:
        w.flush()                  # the 4,000 records so far are the OS's: the kill can only add to them
        print("ready", flush=True)
"""


def _record_ends(data: bytes) -> list[int]:
    """Ends of the whole records (8-byte stamp + one MAVLink 2 frame): the oracle for "whole"."""
    ends, i = [], 0
    while i + 8 + 3 <= len(data):
        n = 8 + 12 + data[i + 9] + (13 if data[i + 10] & 1 else 0)
        if i + n > len(data):
            break
        i += n
        ends.append(i)
    return ends


def _pymavlink_count(path) -> int:
    from pymavlink import mavutil

    from prunefc.dialect import use_with_mavutil
    use_with_mavutil()          # pymavlink's own tlog reader (what mavlogdump and MAVExplorer use), prunefc dialect
    log = mavutil.mavlink_connection(str(path), dialect="prunefc")
    n = 0
    while log.recv_match() is not None:
        n += 1
    return n


def test_a_tlog_of_a_killed_writer_reads_whole_with_pymavlink(tmp_path):
    rng = np.random.default_rng(11)
    for round_ in range(3):
        path = tmp_path / f"run{round_}.tlog"
        proc = subprocess.Popen([sys.executable, "-c", TLOG_CHILD, str(path)], cwd=ROOT, stdout=subprocess.PIPE,
                                text=True)
        try:
            assert proc.stdout.readline().strip() == "ready"
            time.sleep(float(rng.uniform(0.0, 0.1)))
            proc.send_signal(signal.SIGKILL)
        finally:
            proc.wait(10)
        data = path.read_bytes()
        ends = _record_ends(data)
        # the writer hands the OS whole records only, so a killed process leaves no torn tail
        assert ends and ends[-1] == len(data), "torn last record"
        assert len(ends) >= 4000
        assert _pymavlink_count(path) == len(ends)


def test_our_reader_survives_a_cut_anywhere(tmp_path):
    """A torn tail (power loss, disk full) costs only the torn record with prunefc.tlog's reader.

    (pymavlink's mmap reader raises on a torn tail instead: see docs/reliability.md.)
    """
    from prunefc.tlog import read_tlog
    path = tmp_path / "run.tlog"
    b = Bench(tmp_path, capture=False, tlog=str(path))      # links send to nobody, but everything is logged
    b.state(n=3000)
    b.fw.close()
    data = path.read_bytes()
    ends = _record_ends(data)
    assert ends[-1] == len(data) and len(ends) > 800
    rng = np.random.default_rng(5)
    for cut in sorted(set(rng.integers(1, len(data), 25).tolist()) | {ends[500] + 3, ends[700] - 1}):
        part = tmp_path / "cut.tlog"
        part.write_bytes(data[:cut])
        n = sum(1 for _ in read_tlog(part))
        assert n == sum(1 for e in ends if e <= cut), cut
