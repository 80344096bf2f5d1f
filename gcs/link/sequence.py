"""MAVLink sequence accounting of one peer: lost, reordered and duplicated frames (pure).

Every MAVLink frame carries an 8-bit sequence number that the sender increments per frame. A
forward jump of d (1 <= d < 128, modulo 256) means d - 1 frames are missing *so far*; a frame
that is behind the newest one (a jump of 128 or more) is either one of those missing frames
arriving late (the link reordered it: UDP with jitter does) or a frame seen already (a
duplicate). A late arrival takes its frame back out of `lost` and counts as `reordered`, so
under jitter without loss `lost` stays 0. A missing frame is forgotten (stays lost for good)
once 127 newer numbers have passed: past that an 8-bit number is ambiguous.

A frame behind the newest that is not a missing one counts as a duplicate; a sender that
restarted its numbering (a rebooted vehicle) is therefore counted as duplicates until its
numbers pass the old newest one (at most 127 frames), never as loss.
"""

from __future__ import annotations

from collections import OrderedDict

SEQ_MODULO = 256
HALF_WINDOW = 128  # a jump this large (or more) is "behind", not ahead


class SequenceAccount:
    """Counts of one sender's frames, fed one sequence number at a time."""

    def __init__(self) -> None:
        self.lost = 0
        self.reordered = 0
        self.duplicated = 0
        self._last: int | None = None
        self._index = 0  # running count of sequence numbers passed (never wraps)
        self._missing: OrderedDict[int, int] = OrderedDict()  # seq -> its running index

    def add(self, seq: int) -> None:
        """One received frame's sequence number (0..255)."""
        last = self._last
        if last is None:
            self._last = seq
            return
        jump = (seq - last) % SEQ_MODULO
        if jump == 0:
            self.duplicated += 1
            return
        if jump < HALF_WINDOW:
            for k in range(1, jump):
                self._missing[(last + k) % SEQ_MODULO] = self._index + k
                self._missing.move_to_end((last + k) % SEQ_MODULO)
            self.lost += jump - 1
            self._index += jump
            self._last = seq
            self._forget_old()
            return
        if self._missing.pop(seq, None) is not None:
            self.lost -= 1
            self.reordered += 1
        else:
            self.duplicated += 1  # seen already (or a restarted sender: see the docstring)

    def _forget_old(self) -> None:
        oldest_kept = self._index - (HALF_WINDOW - 1)
        missing = self._missing
        while missing:
            seq, index = next(iter(missing.items()))
            if index >= oldest_kept:
                break
            del missing[seq]
