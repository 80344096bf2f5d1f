"""Reassembling chunked STATUSTEXTs (MAVLink 2).

STATUSTEXT carries at most 50 characters. A longer text goes out as several messages that share
a non-zero `id`, numbered by `chunk_seq` from 0; the last chunk is the first one shorter than 50
characters (an empty one when the text is a multiple of 50 long). `id = 0` is a text in one
message. PX4 (`src/modules/mavlink/mavlink_messages.cpp`, the STATUSTEXT stream) and ArduPilot
(`GCS_Common.cpp` `send_statustext`) both chunk this way; read chunk by chunk, PX4's arming
refusal "Arming denied: Resolve system health failures first" reads "Arming denied: Resolve
system health failures firs" and then "t".

Pure: no clock. A text whose chunk was lost is given up, returned as it stands with the gap
marked, once MAX_AGE other STATUSTEXTs have arrived since its last chunk (or when more than
MAX_PENDING_TEXTS are open), so a lost chunk never swallows the texts after it; texts that
interleave with a chunked one (another sender, a one-message text) pass straight through.
"""

from __future__ import annotations

from dataclasses import dataclass, field

STATUSTEXT_CHUNK_CHARS = 50
MAX_PENDING_TEXTS = 4
MAX_AGE = 4  # STATUSTEXTs of other texts after which an unfinished one is given up
LOST_CHUNK_MARK = "[...]"


@dataclass
class _Pending:
    severity: int
    chunks: dict[int, str] = field(default_factory=dict)
    last_seq: int | None = None  # the chunk that ended the text, once seen
    age: int = 0  # STATUSTEXTs of other texts since this one's last chunk

    def complete(self) -> bool:
        return self.last_seq is not None and all(i in self.chunks for i in range(self.last_seq + 1))

    def text(self) -> str:
        top = self.last_seq if self.last_seq is not None else max(self.chunks)
        text = "".join(self.chunks.get(i, LOST_CHUNK_MARK) for i in range(top + 1))
        return text if self.last_seq is not None else text + LOST_CHUNK_MARK


class StatustextAssembler:
    """Feed every STATUSTEXT to `add`; it returns the whole texts, each once, in order."""

    def __init__(self) -> None:
        self._pending: dict[int, _Pending] = {}

    def add(self, text: str, severity: int, text_id: int, chunk_seq: int) -> list[tuple[str, int]]:
        """(text, severity) of every text this message completes (or gives up), oldest first."""
        text = text.split("\0", 1)[0]
        out = self._age(text_id)
        if text_id == 0:
            return [*out, (text, severity)]
        pending = self._pending.setdefault(text_id, _Pending(severity))
        pending.chunks[chunk_seq] = text
        pending.age = 0
        if len(text) < STATUSTEXT_CHUNK_CHARS:
            pending.last_seq = chunk_seq
        if pending.complete():
            del self._pending[text_id]
            out.append((pending.text(), pending.severity))
        elif len(self._pending) > MAX_PENDING_TEXTS:
            oldest = next(iter(self._pending))
            gone = self._pending.pop(oldest)
            out.append((gone.text(), gone.severity))
        return out

    def _age(self, text_id: int) -> list[tuple[str, int]]:
        """Age the other open texts by one message; give up those too old."""
        out = []
        for key in list(self._pending):
            if key == text_id:
                continue
            p = self._pending[key]
            p.age += 1
            if p.age > MAX_AGE:
                del self._pending[key]
                out.append((p.text(), p.severity))
        return out
