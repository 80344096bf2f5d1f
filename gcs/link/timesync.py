"""TIMESYNC clock mapping between the ground station's monotonic clock and the vehicle's boot
clock (pure: fed with explicit timestamps, reads no clock).

Protocol: we send TIMESYNC(tc1=0, ts1=t_local_send_ns); the vehicle answers with
tc1 = its clock at reception (ns) and ts1 echoed. With t_local_recv_ns the round trip is
`rtt = recv - send` and, assuming a symmetric path, `vehicle = local + offset` with
`offset = tc1 - (send + recv) / 2`. The estimate keeps the offset from the sample with the
smallest round trip among the recent ones (queueing only ever adds delay).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass


@dataclass(frozen=True)
class TimesyncSample:
    """One completed exchange."""

    rtt_ns: int
    offset_ns: int
    local_recv_ns: int


class TimesyncEstimator:
    """Maps local monotonic nanoseconds to vehicle boot nanoseconds and back."""

    def __init__(self, window: int = 16, max_rtt_ns: int = 1_000_000_000) -> None:
        self._samples: deque[TimesyncSample] = deque(maxlen=window)
        self.max_rtt_ns = max_rtt_ns
        self.rejected = 0
        self._best_sample: TimesyncSample | None = None  # cached: read on every control step

    def add_reply(self, tc1_ns: int, ts1_ns: int, local_recv_ns: int) -> TimesyncSample | None:
        """Feed a reply (vehicle tc1, our echoed ts1, our receive time); None if implausible."""
        rtt = local_recv_ns - ts1_ns
        if tc1_ns <= 0 or rtt < 0 or rtt > self.max_rtt_ns:
            self.rejected += 1
            return None
        sample = TimesyncSample(rtt, tc1_ns - (ts1_ns + local_recv_ns) // 2, local_recv_ns)
        self._samples.append(sample)
        self._best_sample = None  # the window changed (and may have dropped the best)
        return sample

    @property
    def valid(self) -> bool:
        return bool(self._samples)

    def _best(self) -> TimesyncSample:
        best = self._best_sample
        if best is None:
            if not self._samples:
                raise RuntimeError("no TIMESYNC sample yet")
            best = self._best_sample = min(self._samples, key=lambda s: s.rtt_ns)
        return best

    @property
    def offset_ns(self) -> int:
        """vehicle_ns - local_ns."""
        return self._best().offset_ns

    @property
    def rtt_ns(self) -> int:
        """Smallest recent round-trip time (the link latency is about half of it)."""
        return self._best().rtt_ns

    @property
    def last_rtt_ns(self) -> int:
        return self._samples[-1].rtt_ns if self._samples else 0

    def to_vehicle_ns(self, local_ns: int) -> int:
        return local_ns + self.offset_ns

    def to_local_ns(self, vehicle_ns: int) -> int:
        return vehicle_ns - self.offset_ns
