"""Seeded link impairment for one direction: loss, delay, jitter, duplication, cuts and a
serial radio's bandwidth.

Time is whatever clock the caller passes (the emulator passes vehicle nanoseconds in both
real-time and lockstep mode, so impaired runs stay deterministic). Packets are opaque
(bytes or decoded messages); the bandwidth limit needs their size in bytes.

Bandwidth (`bandwidth_bytes_s`, e.g. 5760 for a 57600 baud SiK radio: 10 bits per byte on the
serial line): packets leave one after another at that rate, each taking size / bandwidth; a
packet that would have to wait behind more than `queue_bytes` of earlier ones is dropped, like
a SiK radio's full transmit buffer. Delay and jitter come on top of the serialisation.
"""

from __future__ import annotations

import heapq
import math
import random
from dataclasses import dataclass, field
from typing import Generic, TypeVar

T = TypeVar("T")


@dataclass(frozen=True)
class ImpairmentConfig:
    """What one direction of the link does to packets.

    `cuts_ns` are `(start, end)` windows of the caller's clock during which everything is lost;
    `cut` loses everything until cleared.
    """

    loss: float = 0.0
    delay_ns: int = 0
    jitter_ns: int = 0
    duplicate: float = 0.0
    cut: bool = False
    cuts_ns: tuple[tuple[int, int], ...] = field(default_factory=tuple)
    bandwidth_bytes_s: float | None = None  # None = unlimited
    queue_bytes: int = 2048  # transmit buffer in front of the bandwidth limit (ours)

    def __post_init__(self) -> None:
        for name in ("loss", "duplicate"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"{name} probability {value!r} outside [0, 1]")
        if self.delay_ns < 0 or self.jitter_ns < 0:
            raise ValueError("delay and jitter must be >= 0")
        for start, end in self.cuts_ns:
            if end < start:
                raise ValueError(f"cut window ({start}, {end}) ends before it starts")
        bw = self.bandwidth_bytes_s
        if bw is not None and not (math.isfinite(bw) and bw > 0.0):
            raise ValueError(f"bandwidth {bw!r} bytes/s: must be finite and > 0")
        if self.queue_bytes < 0:
            raise ValueError(f"queue {self.queue_bytes!r} bytes: must be >= 0")

    @property
    def is_transparent(self) -> bool:
        return (
            self.loss == 0.0
            and self.delay_ns == 0
            and self.jitter_ns == 0
            and self.duplicate == 0.0
            and not self.cut
            and not self.cuts_ns
            and self.bandwidth_bytes_s is None
        )


@dataclass(frozen=True)
class ImpairmentStats:
    submitted: int
    lost: int
    duplicated: int
    delivered: int
    overflowed: int = 0  # dropped at the full transmit queue (bandwidth limit)
    delivered_bytes: int = 0  # sizes as given to `submit`


class ImpairedLink(Generic[T]):
    """A queue that loses, delays, jitters and duplicates packets with a seeded RNG.

    Packets delayed by the same amount keep their order; jitter may reorder them, like UDP.
    """

    def __init__(self, config: ImpairmentConfig, seed: int) -> None:
        self.config = config
        self._rng = random.Random(seed)
        self._queue: list[tuple[int, int, T, int]] = []
        self._seq = 0
        self._submitted = 0
        self._lost = 0
        self._duplicated = 0
        self._delivered = 0
        self._overflowed = 0
        self._delivered_bytes = 0
        self._busy_until_ns = 0  # end of the last serialised transmission

    def _is_cut(self, now_ns: int) -> bool:
        if self.config.cut:
            return True
        return any(start <= now_ns < end for start, end in self.config.cuts_ns)

    def _delay(self) -> int:
        jitter = self.config.jitter_ns
        extra = self._rng.randint(0, jitter) if jitter > 0 else 0
        return self.config.delay_ns + extra

    def submit(self, packet: T, now_ns: int, size_bytes: int = 0) -> None:
        """Offer a packet of `size_bytes` sent at `now_ns`; it may be dropped (cut, loss, full
        transmit queue), serialised, delayed or doubled."""
        self._submitted += 1
        cfg = self.config
        if self._is_cut(now_ns) or (cfg.loss > 0.0 and self._rng.random() < cfg.loss):
            self._lost += 1
            return
        copies = 1
        if cfg.duplicate > 0.0 and self._rng.random() < cfg.duplicate:
            copies = 2
            self._duplicated += 1
        for _ in range(copies):
            sent_ns = self._serialise(now_ns, size_bytes)
            if sent_ns is None:
                self._overflowed += 1
                continue
            heapq.heappush(self._queue, (sent_ns + self._delay(), self._seq, packet, size_bytes))
            self._seq += 1

    def _serialise(self, now_ns: int, size_bytes: int) -> int | None:
        """When the packet has left the radio (None: dropped at the full queue)."""
        bw = self.config.bandwidth_bytes_s
        if bw is None:
            return now_ns
        backlog_bytes = max(0, self._busy_until_ns - now_ns) * bw * 1e-9
        if backlog_bytes > self.config.queue_bytes + 1e-3:  # (whole-ns rounding of the ends)
            return None
        start = max(now_ns, self._busy_until_ns)
        self._busy_until_ns = start + math.ceil(size_bytes * 1e9 / bw)
        return self._busy_until_ns

    def pop_due(self, now_ns: int) -> list[T]:
        """Packets whose delivery time has come, in delivery order."""
        out: list[T] = []
        while self._queue and self._queue[0][0] <= now_ns:
            _, _, packet, size = heapq.heappop(self._queue)
            out.append(packet)
            self._delivered_bytes += size
        self._delivered += len(out)
        return out

    def next_due_ns(self) -> int | None:
        return self._queue[0][0] if self._queue else None

    @property
    def stats(self) -> ImpairmentStats:
        return ImpairmentStats(
            self._submitted, self._lost, self._duplicated, self._delivered, self._overflowed,
            self._delivered_bytes,
        )  # fmt: skip
