"""MAVLink costs with pymavlink (v2, common dialect): what every loop cycle pays per message."""

from __future__ import annotations

from collections.abc import Mapping

from benchmarks.bench_limits import PARSE, attitude_frame, mavlink_pair
from benchmarks.harness import Bench, Context, Measurement, RowSpec, scale, time_calls

PACK = "mavlink.pack_set_attitude_target"
PARSE_ATT = "mavlink.parse_attitude"
PARSE_ODOM = "mavlink.parse_odometry"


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
]
