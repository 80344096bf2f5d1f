"""MAVLink sequence accounting (gcs/link/sequence.py): reordering and duplicates are not loss
(issue 14: under jitter the gcs's `messages_lost` counted every reordered frame as lost)."""

from __future__ import annotations

import itertools
import random
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from gcs.link import FakeClock, MavlinkLink, MockTransport
from gcs.link.sequence import SequenceAccount
from sitl_plant.link_impairment import ImpairedLink, ImpairmentConfig


def fed(seqs: list[int]) -> SequenceAccount:
    acc = SequenceAccount()
    for s in seqs:
        acc.add(s % 256)
    return acc


def test_in_order_frames_count_nothing_across_the_wrap() -> None:
    acc = fed(list(range(250, 270)))
    assert (acc.lost, acc.reordered, acc.duplicated) == (0, 0, 0)


def test_a_swapped_pair_is_one_reordering_not_two_losses() -> None:
    acc = fed([1, 2, 4, 3, 5])
    assert (acc.lost, acc.reordered, acc.duplicated) == (0, 1, 0)


def test_a_frame_that_never_comes_stays_lost_and_a_repeat_is_a_duplicate() -> None:
    acc = fed([1, 2, 4, 5, 5, 2, 6])
    assert (acc.lost, acc.reordered, acc.duplicated) == (1, 0, 2)


def test_a_late_frame_across_the_wrap_is_reordered() -> None:
    acc = fed([254, 255, 1, 2, 0, 3])
    assert (acc.lost, acc.reordered) == (0, 1)


def test_a_frame_later_than_127_numbers_is_lost_for_good() -> None:
    acc = fed([0, *range(2, 130), 1])  # 1 comes 128 numbers late
    assert acc.lost == 1 and acc.reordered == 0


def test_jitter_without_loss_counts_no_loss_and_loss_is_counted_exactly() -> None:
    # the emulator's own impairment (uniform jitter 0-20 ms on 250 frames/s, 5 % loss): the
    # account says what the impairment did
    for loss in (0.0, 0.05):
        link: ImpairedLink[int] = ImpairedLink(
            ImpairmentConfig(loss=loss, delay_ns=30_000_000, jitter_ns=20_000_000), seed=4
        )
        for i in range(5000):
            link.submit(i, i * 4_000_000)
        arrived = link.pop_due(10**12)
        acc = fed(arrived)
        order_changes = sum(1 for a, b in itertools.pairwise(arrived) if b < a)
        assert order_changes > 100  # the jitter did reorder
        got = set(arrived)
        lost = sum(1 for i in range(max(arrived)) if i not in got)  # a lost tail is unseen
        assert acc.lost == lost and acc.duplicated == 0
        assert lost >= link.stats.lost - 3 and (lost > 200) == (loss > 0)
        assert acc.reordered >= order_changes


def test_the_link_reports_reordering_separately_from_loss() -> None:
    vehicle = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    clock = FakeClock()
    transport = MockTransport(lambda m: [], clock)
    link = MavlinkLink(transport, clock=clock)
    link.target_system = link.target_component = 1
    frames: list[bytes] = []
    for _ in range(300):
        frames.append(bytes(vehicle.heartbeat_encode(2, 12, 1, 0, 3).pack(vehicle)))
        vehicle.seq = (vehicle.seq + 1) % 256
    rng = random.Random(1)
    order = list(range(300))
    for i in range(0, 298, 3):  # swap neighbours now and then, drop frame 100
        if rng.random() < 0.5:
            order[i], order[i + 1] = order[i + 1], order[i]
    order.remove(100)
    for i in order:
        transport.push_bytes(frames[i])
    got: list[Any] = []
    while chunk := link.poll(0):
        got.extend(chunk)
    assert len(got) == 299
    assert link.lost == 1
    assert link.seq_account.reordered > 20
