"""MAVLink link adapter: transports (real and mock), the connection (framing, lockstep pacing,
parameters), the codec both ways (validated setpoint encoding in codec, telemetry decoding in
telemetry), TIMESYNC clock mapping, one command-with-retry (commands) and the MAVLink numbers
in one module (mavlink_ids)."""

from gcs.link.codec import (
    SetpointError,
    encode_actuator_control_target,
    encode_attitude_target,
    validate_actuator_controls,
    validate_attitude_target,
)
from gcs.link.commands import CommandResult, CommandRetry
from gcs.link.connection import MavlinkLink, decode_param_value
from gcs.link.timesync import TimesyncEstimator
from gcs.link.transport import (
    Clock,
    FakeClock,
    LinkError,
    LockstepClock,
    MockTransport,
    PymavlinkTransport,
    SystemClock,
    TcpTransport,
    Transport,
    UdpTransport,
    open_transport,
)
from gcs.link.url import ConnectUrl, parse_connect_url

__all__ = [
    "Clock",
    "CommandResult",
    "CommandRetry",
    "ConnectUrl",
    "FakeClock",
    "LinkError",
    "LockstepClock",
    "MavlinkLink",
    "MockTransport",
    "PymavlinkTransport",
    "SetpointError",
    "SystemClock",
    "TcpTransport",
    "TimesyncEstimator",
    "Transport",
    "UdpTransport",
    "decode_param_value",
    "encode_actuator_control_target",
    "encode_attitude_target",
    "open_transport",
    "parse_connect_url",
    "validate_actuator_controls",
    "validate_attitude_target",
]
