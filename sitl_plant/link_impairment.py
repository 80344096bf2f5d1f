"""Seeded link impairment for one direction: loss (independent and in bursts), delay, jitter,
duplication, cuts and a serial radio's bandwidth.

Time is whatever clock the caller passes (the emulator passes vehicle nanoseconds in both
real-time and lockstep mode, so impaired runs stay deterministic). Packets are opaque
(bytes or decoded messages); the bandwidth limit needs their size in bytes.

Bandwidth (`bandwidth_bytes_s`, e.g. 5760 for a 57600 baud SiK radio: 10 bits per byte on the
serial line): packets leave one after another at that rate, each taking size / bandwidth; a
packet that would have to wait behind more than `queue_bytes` of earlier ones is dropped, like
a SiK radio's full transmit buffer. Delay and jitter come on top of the serialisation.

Lockstep markers (`submit(..., express=True)`): in lockstep the vehicle clock stands still
between the GCS's ticks, so a frame that has to wait in the radio's queue past the end of its
tick is only delivered once the GCS sends the next tick; when that frame is the end-of-tick
marker (the SYSTEM_TIME the GCS waits for before ticking), the GCS cannot tell a queued
marker from a lost one and the lockstep stalls. An express frame therefore leaves at once
(it jumps the queue), but its bytes are still charged to the radio: the transmitter stays busy
for its size / bandwidth after the frames already queued, so every frame behind it is delayed
exactly as if it had gone through, and it counts towards the queue's fill. It is never dropped
at the full queue (the marker stands for the emulator's tick handshake, not telemetry a radio
would carry; dropping it would lose the tick, not a sample). Loss, cuts, bursts, duplication,
delay and jitter apply to it as to any frame. The bandwidth the telemetry gets is thus exactly
what it would get with the marker queued; only the marker's own queueing wait is skipped.

Bursty loss (`BurstLoss`) is the two-state Gilbert-Elliott channel: a Markov chain over the
packets of one direction, in a Good or a Bad state; each packet is lost with `loss_good` in Good
and `loss_bad` in Bad, then the chain moves Good -> Bad with `p_good_to_bad` and Bad -> Good with
`p_bad_to_good` (per packet). In the long run the chain is Bad a fraction
pi_B = p_gb / (p_gb + p_bg) of the packets, so the mean loss is
(1 - pi_B) loss_good + pi_B loss_bad, a Bad spell lasts 1 / p_bg packets on average and a Good
one 1 / p_gb. `BurstLoss.from_mean(loss, burst_packets)` is the usual special case
(Gilbert's: loss_good 0, loss_bad 1): every Bad packet lost, so the loss comes in runs of mean
length `burst_packets`. It runs beside the independent `loss` (a packet survives only if both
let it through) on its own seeded generator.
"""

from __future__ import annotations

import heapq
import math
import random
from dataclasses import dataclass, field
from typing import Generic, TypeVar

T = TypeVar("T")


@dataclass(frozen=True)
class BurstLoss:
    """Gilbert-Elliott two-state loss, per packet (see the module docstring)."""

    # Same shape as position_control.PositionControlConfig's fields by coincidence (duplicates).

    p_good_to_bad: float
    p_bad_to_good: float
    loss_good: float = 0.0
    loss_bad: float = 1.0

    def __post_init__(self) -> None:
        for name in ("p_good_to_bad", "p_bad_to_good", "loss_good", "loss_bad"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0.0 <= value <= 1.0):
                raise ValueError(f"burst loss {name} {value!r} outside [0, 1]")
        if self.p_bad_to_good == 0.0 and self.p_good_to_bad > 0.0:
            raise ValueError("burst loss p_bad_to_good 0: the first burst would never end")

    @staticmethod
    def from_mean(loss: float, burst_packets: float) -> BurstLoss:
        """Runs of lost packets of mean length `burst_packets` (>= 1), `loss` of all packets
        lost in the long run (0 <= loss < 1)."""
        if not (math.isfinite(loss) and 0.0 <= loss < 1.0):
            raise ValueError(f"burst loss {loss!r}: need 0 <= loss < 1")
        if not (math.isfinite(burst_packets) and burst_packets >= 1.0):
            raise ValueError(f"burst length {burst_packets!r} packets: need >= 1")
        p_bg = 1.0 / burst_packets
        p_gb = loss * p_bg / (1.0 - loss)
        if p_gb > 1.0:
            raise ValueError(
                f"burst loss {loss:g} in bursts of {burst_packets:g} packets: the gaps between "
                "bursts would be shorter than one packet"
            )
        return BurstLoss(p_gb, p_bg)

    @property
    def bad_fraction(self) -> float:
        """pi_B: the long-run share of packets sent in the Bad state."""
        total = self.p_good_to_bad + self.p_bad_to_good
        return 0.0 if total == 0.0 else self.p_good_to_bad / total

    @property
    def mean_loss(self) -> float:
        pi_b = self.bad_fraction
        return (1.0 - pi_b) * self.loss_good + pi_b * self.loss_bad

    @property
    def mean_burst_packets(self) -> float:
        """Mean length of a Bad spell, in packets."""
        return math.inf if self.p_bad_to_good == 0.0 else 1.0 / self.p_bad_to_good


@dataclass(frozen=True)
class ImpairmentConfig:
    """What one direction of the link does to packets.

    `cuts_ns` are `(start, end)` windows of the caller's clock during which everything is lost;
    `cut` loses everything until cleared; `loss` is independent per packet, `burst` the
    Gilbert-Elliott bursty loss on top.
    """

    loss: float = 0.0
    delay_ns: int = 0
    jitter_ns: int = 0
    duplicate: float = 0.0
    cut: bool = False
    cuts_ns: tuple[tuple[int, int], ...] = field(default_factory=tuple)
    bandwidth_bytes_s: float | None = None  # None = unlimited
    queue_bytes: int = 2048  # transmit buffer in front of the bandwidth limit (ours)
    burst: BurstLoss | None = None  # Gilbert-Elliott bursty loss (None = none)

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
            and (self.burst is None or self.burst.mean_loss == 0.0)
        )


@dataclass(frozen=True)
class ImpairmentStats:
    submitted: int
    lost: int
    duplicated: int
    delivered: int
    overflowed: int = 0  # dropped at the full transmit queue (bandwidth limit)
    delivered_bytes: int = 0  # sizes as given to `submit`
    burst_lost: int = 0  # of `lost`: by the Gilbert-Elliott chain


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
        # the burst chain has its own generator: adding bursts never changes the other draws
        self._burst_rng = random.Random(f"burst:{seed}")
        self._burst_bad = False  # Gilbert-Elliott state (starts Good)
        self._burst_lost = 0

    def _is_cut(self, now_ns: int) -> bool:
        if self.config.cut:
            return True
        return any(start <= now_ns < end for start, end in self.config.cuts_ns)

    def _delay(self) -> int:
        jitter = self.config.jitter_ns
        extra = self._rng.randint(0, jitter) if jitter > 0 else 0
        return self.config.delay_ns + extra

    def submit(self, packet: T, now_ns: int, size_bytes: int = 0, express: bool = False) -> None:
        """Offer a packet of `size_bytes` sent at `now_ns`; it may be dropped (cut, loss, full
        transmit queue), serialised, delayed or doubled. `express`: a lockstep marker, which
        jumps the bandwidth queue with its bytes charged (see the module docstring)."""
        self._submitted += 1
        cfg = self.config
        burst_lost = cfg.burst is not None and self._burst_step(cfg.burst)
        if self._is_cut(now_ns) or (cfg.loss > 0.0 and self._rng.random() < cfg.loss):
            self._lost += 1
            return
        copies = 1
        if cfg.duplicate > 0.0 and self._rng.random() < cfg.duplicate:
            copies = 2
            self._duplicated += 1
        for _ in range(copies):
            sent_ns = self._serialise(now_ns, size_bytes, express)
            if sent_ns is None:
                self._overflowed += 1
                continue
            delay_ns = self._delay()
            if burst_lost:
                continue  # lost on the air: it took its air time (and its draws), no delivery
            heapq.heappush(self._queue, (sent_ns + delay_ns, self._seq, packet, size_bytes))
            self._seq += 1
        if burst_lost:
            self._lost += 1
            self._burst_lost += 1

    def _burst_step(self, burst: BurstLoss) -> bool:
        """One packet through the Gilbert-Elliott chain: lost in the current state?, then the
        state transition (every packet moves the chain, cut or not)."""
        rng = self._burst_rng
        lost = rng.random() < (burst.loss_bad if self._burst_bad else burst.loss_good)
        flip = burst.p_bad_to_good if self._burst_bad else burst.p_good_to_bad
        if rng.random() < flip:
            self._burst_bad = not self._burst_bad
        return lost

    def _serialise(self, now_ns: int, size_bytes: int, express: bool = False) -> int | None:
        """When the packet has left the radio (None: dropped at the full queue). An express
        packet leaves now; its air time still extends the transmitter's busy time."""
        bw = self.config.bandwidth_bytes_s
        if bw is None:
            return now_ns
        backlog_bytes = max(0, self._busy_until_ns - now_ns) * bw * 1e-9
        if not express and backlog_bytes > self.config.queue_bytes + 1e-3:  # (ns rounding)
            return None
        start = max(now_ns, self._busy_until_ns)
        self._busy_until_ns = start + math.ceil(size_bytes * 1e9 / bw)
        return now_ns if express else self._busy_until_ns

    def pop_due(self, now_ns: int) -> list[T]:
        """Packets whose delivery time has come, in delivery order."""
        out: list[T] = []
        while self._queue and self._queue[0][0] <= now_ns:
            _, _, packet, size = heapq.heappop(self._queue)
            out.append(packet)
            self._delivered_bytes += size
        self._delivered += len(out)
        return out

    def due(self, now_ns: int) -> bool:
        """Whether `pop_due(now_ns)` would hand out anything."""
        queue = self._queue
        return bool(queue) and queue[0][0] <= now_ns

    def next_due_ns(self) -> int | None:
        return self._queue[0][0] if self._queue else None

    @property
    def stats(self) -> ImpairmentStats:
        return ImpairmentStats(
            self._submitted, self._lost, self._duplicated, self._delivered, self._overflowed,
            self._delivered_bytes, self._burst_lost,
        )  # fmt: skip
