"""MAVLink costs with pymavlink (v2, common dialect): what every loop cycle pays per message."""

from __future__ import annotations

from collections.abc import Mapping

from benchmarks.bench_limits import PARSE, attitude_frame, mavlink_pair
from benchmarks.harness import (
    Bench,
    Context,
    Measurement,
    RowSpec,
    Skip,
    require,
    scale,
    time_calls,
)

PACK = "mavlink.pack_set_attitude_target"
PARSE_ATT = "mavlink.parse_attitude"
PARSE_ODOM = "mavlink.parse_odometry"
LINK_SEND = "mavlink.link_encode_validated_set_attitude_target"
LINK_POLL = "mavlink.link_poll_odometry"
LINK_SEND_OBJECT = "mavlink.link_encode_validated_set_attitude_target_object"
WIRE_PARSE_ODOM = "mavlink.wire_parse_odometry"


def odometry_frame(vehicle: object) -> bytes:
    """A realistic ODOMETRY (local NED, body FRD, covariances unknown) as bytes."""
    nan21 = [float("nan")] + [0.0] * 20
    frame: bytes = vehicle.odometry_encode(  # type: ignore[attr-defined]
        123456789,
        1,  # MAV_FRAME_LOCAL_NED
        12,  # MAV_FRAME_BODY_FRD
        1.0,
        2.0,
        -3.0,
        [0.999, 0.01, -0.02, 0.03],
        0.1,
        0.2,
        -0.3,
        0.01,
        0.02,
        0.03,
        nan21,
        nan21,
        0,
        0,
        100,
    ).pack(vehicle)
    return frame


def bench_mavlink(ctx: Context) -> Mapping[str, Measurement]:
    vehicle, gcs = mavlink_pair()
    repeats = ctx.pick(30, 5)
    q = [0.999, 0.01, -0.02, 0.03]
    rates = [0.0, 0.0, 0.1]

    def pack() -> bytes:
        frame: bytes = gcs.set_attitude_target_encode(
            123456, 1, 1, 0b00000011, q, rates[0], rates[1], rates[2], 0.52
        ).pack(gcs)
        return frame

    sat = pack()
    att = attitude_frame(vehicle)
    odom = odometry_frame(vehicle)
    for frame, kind in ((att, "ATTITUDE"), (odom, "ODOMETRY")):
        msg = gcs.parse_char(frame)
        if msg is None or msg.get_type() != kind:
            raise RuntimeError(f"pymavlink did not parse its own {kind} frame")
    check = vehicle.parse_char(sat)
    if check is None or check.get_type() != "SET_ATTITUDE_TARGET":
        raise RuntimeError("pymavlink did not parse its own SET_ATTITUDE_TARGET frame")
    return {
        PACK: Measurement(scale(time_calls(pack, repeats=repeats), 1e6), {"frame_bytes": len(sat)}),
        PARSE_ATT: Measurement(
            scale(time_calls(lambda: gcs.parse_char(att), repeats=repeats), 1e6),
            {"frame_bytes": len(att)},
        ),
        PARSE_ODOM: Measurement(
            scale(time_calls(lambda: gcs.parse_char(odom), repeats=repeats), 1e6),
            {"frame_bytes": len(odom)},
        ),
    }


def bench_link(ctx: Context) -> Mapping[str, Measurement | str]:
    """The project's own send and receive paths (gcs.link): the flight's validated
    SET_ATTITUDE_TARGET (arguments packed into the preallocated frame) and the message-object
    path before it; one `MavlinkLink.poll` of an ODOMETRY datagram as the flight port sets the
    link up (`read_ids`: the lean reader, accounting, dispatch) over an in-memory transport;
    and the reader alone (`flightdefs.wire_parse.FrameReader.parse`)."""
    codec = require("gcs.link.codec", "encode_attitude_target", "attitude_target_args",
                    "AttitudeTargetPacker")  # fmt: skip
    repeats = ctx.pick(30, 5)
    out: dict[str, Measurement | str] = {}
    vehicle, gcs = mavlink_pair()
    q = [0.999, 0.01, -0.02, 0.03]
    q = [x / sum(v * v for v in q) ** 0.5 for x in q]
    packer = codec.AttitudeTargetPacker(gcs)

    def send() -> bytes:
        args = codec.attitude_target_args(1, 1, 123456, q, [0.0, 0.0, 0.1], 0.52)
        frame: bytes = packer.pack(gcs, args)
        return frame

    def send_object() -> bytes:
        msg = codec.encode_attitude_target(gcs, 1, 1, 123456, q, [0.0, 0.0, 0.1], 0.52)
        frame: bytes = msg.pack(gcs)
        return frame

    if send() != send_object():
        raise RuntimeError("the packed SET_ATTITUDE_TARGET differs from pymavlink's")
    out[LINK_SEND] = Measurement(scale(time_calls(send, repeats=repeats), 1e6))
    out[LINK_SEND_OBJECT] = Measurement(scale(time_calls(send_object, repeats=repeats), 1e6))
    try:
        conn = require("gcs.link.connection", "MavlinkLink", "LINK_READ_IDS")
        transport = require("gcs.link.transport", "MockTransport")
        wire = require("flightdefs.wire_parse", "FrameReader")
    except Skip as exc:
        out[LINK_POLL] = out[WIRE_PARSE_ODOM] = str(exc)
        return out
    mock = transport.MockTransport()
    link = conn.MavlinkLink(mock)
    link.set_read_ids(conn.LINK_READ_IDS)
    frame = odometry_frame(vehicle)

    def poll() -> object:
        mock.push_bytes(frame)
        return link.poll(0.0)

    if not poll():
        raise RuntimeError("MavlinkLink.poll did not return the ODOMETRY it was given")
    out[LINK_POLL] = Measurement(scale(time_calls(poll, repeats=repeats), 1e6))
    reader = wire.FrameReader(mavlink_pair()[1], conn.LINK_READ_IDS, raw_others=True)
    out[WIRE_PARSE_ODOM] = Measurement(
        scale(time_calls(lambda: reader.parse(frame), repeats=repeats), 1e6),
        {"frame_bytes": len(frame)},
    )
    return out


BENCHES = [
    Bench(
        "mavlink",
        (
            RowSpec(
                PACK, "us", limit=PARSE, description="encode + pack one SET_ATTITUDE_TARGET (v2)"
            ),
            RowSpec(PARSE_ATT, "us", limit=PARSE, description="parse_char of one ATTITUDE frame"),
            RowSpec(PARSE_ODOM, "us", limit=PARSE, description="parse_char of one ODOMETRY frame"),
        ),
        bench_mavlink,
    ),
    Bench(
        "mavlink.link",
        (
            RowSpec(
                LINK_SEND,
                "us",
                limit=PARSE,
                description="validated SET_ATTITUDE_TARGET arguments + the preallocated "
                "frame (gcs.link.codec AttitudeTargetPacker), the flight's send path",
            ),
            RowSpec(
                LINK_SEND_OBJECT,
                "us",
                limit=PARSE,
                description="the same as a pymavlink message object + pack (before issue 18)",
            ),
            RowSpec(
                LINK_POLL,
                "us",
                limit=PARSE,
                description="gcs.link MavlinkLink.poll of one ODOMETRY datagram (in-memory), "
                "read ids as the flight port sets them",
            ),
            RowSpec(
                WIRE_PARSE_ODOM,
                "us",
                limit=PARSE,
                description="flightdefs.wire_parse FrameReader.parse of one ODOMETRY datagram",
            ),
        ),
        bench_link,
    ),
]
