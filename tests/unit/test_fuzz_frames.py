"""The structure-aware frame generator makes what the fuzzing claims: frames pymavlink accepts
(valid framing and CRC) with hostile contents, in every variant the issue lists, and the same
frames from the same input bytes."""

from __future__ import annotations

import itertools
import math
import random
from collections import Counter

from pymavlink.dialects.v20 import ardupilotmega, common

from fuzz.choices import Choices
from fuzz.mavlink_frames import (
    IFLAG_SIGNED,
    MAGIC_V1,
    MAGIC_V2,
    Endpoint,
    FrameFactory,
    LinkProfile,
    message_specs,
    x25crc,
)

PROFILE = LinkProfile(
    receiver=Endpoint(1, 1),
    sender=Endpoint(255, 190),
    focus=("COMMAND_LONG", "SET_ATTITUDE_TARGET", "ODOMETRY", "STATUSTEXT"),
)


def _frames(n: int, seed: int = 1) -> list[bytes]:
    factory = FrameFactory(common, LinkProfile(**vars(PROFILE)))
    rng = random.Random(seed)
    return [factory.frame(Choices(rng.randbytes(256))) for _ in range(n)]


def test_x25crc_matches_pymavlink() -> None:
    rng = random.Random(0)
    for n in range(0, 300, 7):
        data = rng.randbytes(n)
        assert x25crc(data) == common.x25crc(data).crc


def test_message_specs_follow_the_wire_order_of_every_message() -> None:
    specs = message_specs(ardupilotmega)
    assert len(specs) == len(ardupilotmega.mavlink_map)
    for spec in specs.values():
        cls = ardupilotmega.mavlink_map[spec.msg_id]
        assert [f.name for f in spec.fields] == cls.ordered_fieldnames
        assert spec.size == cls.unpacker.size


def test_most_frames_parse_and_reach_the_message_decoder() -> None:
    """Structure-aware: the bulk of the frames pass framing and CRC, unlike random bytes."""
    parser = common.MAVLink(None)
    parser.robust_parsing = True
    kinds: Counter[str] = Counter()
    for frame in _frames(1500):
        for msg in parser.parse_buffer(frame) or []:
            name = msg.get_type()
            if name == "BAD_DATA":
                kinds["bad"] += 1
            else:
                kinds["unknown" if name.startswith("UNKNOWN") else "ok"] += 1
    total = sum(kinds.values())
    assert kinds["ok"] > 0.7 * total  # bad CRCs (2 %), unknown flags (3 %), unknown ids (4 %)
    assert kinds["bad"] > 0 and kinds["unknown"] > 0


def test_every_variant_the_issue_lists_is_generated() -> None:
    frames = _frames(2000)
    v1 = [f for f in frames if f[0] == MAGIC_V1]
    v2 = [f for f in frames if f[0] == MAGIC_V2]
    signed = [f for f in v2 if f[2] & IFLAG_SIGNED]
    assert v1 and v2 and signed
    specs = {s.msg_id: s for s in message_specs(common).values()}
    truncated = unknown = hostile_float = wrong_target = 0
    parser = common.MAVLink(None)
    parser.robust_parsing = True
    for f in v2:
        msg_id = int.from_bytes(f[7:10], "little")
        if msg_id not in specs:
            unknown += 1
            continue
        if f[1] < specs[msg_id].size:  # zero-trimmed or cut: the receiver zero-fills
            truncated += 1
        for msg in parser.parse_buffer(f) or []:
            if msg.get_type() in ("BAD_DATA",) or msg.get_type().startswith("UNKNOWN"):
                continue
            values = [getattr(msg, n) for n in msg.get_fieldnames()]
            flat = [x for v in values for x in (v if isinstance(v, list) else [v])]
            if any(isinstance(x, float) and not math.isfinite(x) for x in flat):
                hostile_float += 1
            if hasattr(msg, "target_system") and msg.target_system not in (0, 1):
                wrong_target += 1
    assert truncated and unknown and hostile_float and wrong_target
    seqs = [f[4] for f in v2 if f[5] == 255 and f[6] == 190]
    steps = Counter((b - a) % 256 for a, b in itertools.pairwise(seqs))
    assert steps[1] > len(seqs) // 2 and len(steps) > 5  # mostly in order, with jumps


def test_chunks_interleave_garbage_and_split_frames() -> None:
    factory = FrameFactory(common, LinkProfile(**vars(PROFILE)))
    rng = random.Random(3)
    parser = common.MAVLink(None)
    parser.robust_parsing = True
    bad_prefix = 0
    for _ in range(500):
        data, _n = factory.chunk(Choices(rng.randbytes(512)))
        for msg in parser.parse_buffer(data) or []:
            if msg.get_type() == "BAD_DATA" and "prefix" in str(msg.reason):
                bad_prefix += 1
    assert bad_prefix > 0


def test_same_input_same_frames() -> None:
    assert _frames(50, seed=7) == _frames(50, seed=7)
    assert _frames(50, seed=7) != _frames(50, seed=8)


def test_an_exhausted_input_reads_as_zeros() -> None:
    ch = Choices(b"\x05")
    assert ch.uint(1) == 5
    assert ch.uint(4) == 0 and ch.exhausted
    assert ch.below(10) == 0 and not ch.chance(50)
