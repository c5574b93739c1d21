"""Long ``STATUSTEXT`` put back together: MAVLink 2 sends a text of more than 50 characters in chunks."""
from __future__ import annotations

from prunefc.wallclock import SYSTEM, WallClock

from .wire import text as _text


class StatusTextAssembler:
    """Joins chunked ``STATUSTEXT`` (MAVLink 2 ``id`` + ``chunk_seq``) back into whole texts.

    A text of more than 50 characters arrives as chunks of 50 sharing one
    non-zero ``id``; the last chunk is shorter than 50 (an empty one if the text
    fills its chunks exactly).  Chunks are kept per sender and id; a text is
    complete when its last chunk and every chunk before it have arrived, in any
    order.  Duplicate chunks are ignored (also late ones, for ``max_age_s``).  A text whose chunks stop coming (a lost
    datagram) is given out after ``max_age_s`` with ``[...]`` where chunks are
    missing, so a reason is never silently dropped; at most ``max_pending``
    texts are kept (the oldest is flushed).
    """

    CHUNK = 50

    def __init__(self, max_age_s: float = 2.0, max_pending: int = 32, wall: WallClock = SYSTEM) -> None:
        self._wall = wall
        self.max_age_s = max_age_s
        self.max_pending = max_pending
        self._pending: dict[tuple, dict] = {}
        self._done: dict[tuple, float] = {}     # texts given out recently: late duplicate chunks are ignored

    def feed(self, msg, now: float | None = None) -> list[tuple[int, str]]:
        """Take one STATUSTEXT; returns the (severity, text) now complete (also stale ones flushed)."""
        now = self._wall.monotonic() if now is None else now
        out = self.flush_stale(now)
        text = _text(msg.text)
        msg_id = int(getattr(msg, "id", 0) or 0)
        if not msg_id:
            out.append((int(msg.severity), text))
            return out
        key = (msg.get_srcSystem(), msg.get_srcComponent(), msg_id)
        if key in self._done:
            return out
        entry = self._pending.get(key)
        if entry is None:
            if len(self._pending) >= self.max_pending:
                oldest = min(self._pending, key=lambda k: self._pending[k]["t"])
                out.append(self._join(self._pending.pop(oldest)))
            entry = self._pending[key] = {"t": now, "sev": int(msg.severity), "parts": {}, "last": None}
        seq = int(getattr(msg, "chunk_seq", 0) or 0)
        entry["parts"].setdefault(seq, text)
        if len(text) < self.CHUNK:
            entry["last"] = seq if entry["last"] is None else min(entry["last"], seq)
        last = entry["last"]
        if last is not None and all(i in entry["parts"] for i in range(last + 1)):
            out.append(self._join(self._pending.pop(key)))
            self._done[key] = now
        return out

    def flush_stale(self, now: float | None = None) -> list[tuple[int, str]]:
        """Give out texts whose chunks stopped arriving ``max_age_s`` ago, gaps marked ``[...]``."""
        now = self._wall.monotonic() if now is None else now
        for k in [k for k, t in self._done.items() if now - t >= self.max_age_s]:
            del self._done[k]          # ids are reused after 65535 texts: forget them once stale
        stale = [k for k, e in self._pending.items() if now - e["t"] >= self.max_age_s]
        for k in stale:
            self._done[k] = now
        return [self._join(self._pending.pop(k)) for k in stale]

    @staticmethod
    def _join(entry: dict) -> tuple[int, str]:
        parts = entry["parts"]
        end = entry["last"] if entry["last"] is not None else max(parts)
        text = "".join(parts.get(i, "[...]") for i in range(end + 1))
        if entry["last"] is None:
            text += "[...]"
        return entry["sev"], text
